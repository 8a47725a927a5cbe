"""bag_record / bag_play across real processes, playback plans, reception stamps.

The bag files themselves (rosbag2 v9, message types) are tested in mecanum_ros_common.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist
from hypothesis import given
from hypothesis import strategies as st

from mecanum_bringup.playback import SubscriberWait, parse_remaps, schedule
from mecanum_bringup.record_node import reception_stamp
from mecanum_ros_common.bagcheck import twist_cdr
from mecanum_ros_common.bagio import BagMessage, bag_topics, deserialize_all, write_bag

TALKER = str(Path(__file__).with_name('talker.py'))


def test_schedule_keeps_timing_rate_offset_and_remaps():
    messages = [BagMessage('/a', 't/msg/T', s, b'') for s in (3_000_000_000, 1_000_000_000, 2_000_000_000)]
    plan = schedule(messages, rate=2.0, start_offset=0.5, remaps=parse_remaps(['a:=/robot1/a']))
    assert [round(p.due_s, 9) for p in plan] == [0.25, 0.75]
    assert {p.topic for p in plan} == {'/robot1/a'}
    with pytest.raises(ValueError):
        schedule(messages, rate=0.0)
    with pytest.raises(ValueError):
        parse_remaps(['nonsense'])


def test_playing_waits_until_the_match_has_settled():
    """The publisher counts a subscriber a moment before the subscriber has matched it: playing at
    that first count lost a best-effort subscriber its first messages."""
    wait = SubscriberWait(count=2, settle_s=0.5)
    assert not wait.ready(10.0, [1])  # the recorder only
    assert not wait.ready(10.1, [2])  # both counted: settling
    assert not wait.ready(10.5, [2])
    assert wait.ready(10.6, [2])


@given(count=st.integers(1, 3), settle=st.floats(0.0, 2.0),
       seen=st.lists(st.tuples(st.floats(0.0, 1.0), st.lists(st.integers(0, 4), min_size=2, max_size=2)),
                     max_size=30))
def test_playing_never_starts_before_every_topic_kept_its_subscribers_settle_s(count, settle, seen):
    wait, now, since = SubscriberWait(count, settle), 0.0, None
    for step, matched in seen:
        now += step
        everywhere = all(n >= count for n in matched)
        since = (since if since is not None else now) if everywhere else None
        assert wait.ready(now, matched) == (everywhere and now - since >= settle)


def test_messages_are_stamped_with_their_reception_time():
    now = 2_000_000_000
    assert reception_stamp({'received_timestamp': 1_999_000_000, 'source_timestamp': 1}, now) == 1_999_000_000
    # no reception time from the middleware, or one later than the recorder's clock: the clock
    for info in (None, {}, {'received_timestamp': 0}, {'received_timestamp': now + 1}):
        assert reception_stamp(info, now) == now


@pytest.mark.ros
@pytest.mark.parametrize(('storage', 'select', 'stop'),
                         [('mcap', 'named', 'SIGINT'), ('sqlite3', 'all', 'SIGTERM')])
def test_record_then_play_back_across_processes(tmp_path, processes, ros_probe, storage, select, stop):
    from diagnostic_msgs.msg import DiagnosticArray

    bag = tmp_path / 'recorded'
    seen = ros_probe.collect(Twist, '/cmd_vel')
    topics = ['cmd_vel', 'odom', 'diag'] if select == 'named' else ['--all']
    recorder = processes.start('bag_record', *topics, '-o', str(bag), '-s', storage)
    # The recorder subscribes once it sees the talker's topics; the talker starts sending once the
    # recorder and this probe (on cmd_vel) are matched.
    talker = processes.start(TALKER, '40', '2')
    ros_probe.wait_for(lambda: any(m.linear.x == 39.0 for m in seen), 40, 'the talker to finish')
    time.sleep(0.5)
    if stop == 'SIGTERM':
        recorder.terminate()
        recorder.wait(20)
    assert processes.stop(recorder) == 0  # SIGINT (or already ended by SIGTERM), exit code 0
    processes.stop(talker)
    recorded_topics = set(bag_topics(bag))
    assert {'/cmd_vel', '/odom', '/diag'} <= recorded_topics
    assert '/rosout' not in recorded_topics and '/parameter_events' not in recorded_topics

    recorded = deserialize_all(bag)
    assert [m.linear.x for _, m in recorded['/cmd_vel']] == [float(k) for k in range(40)]
    # wall-clock reception stamps in order, spread over the talker's 40 periods of 20 ms
    stamps = [s for s, _ in recorded['/cmd_vel']]
    assert stamps == sorted(stamps) and 0.5e9 <= stamps[-1] - stamps[0] < 30e9
    assert abs(stamps[-1] - time.time_ns()) < 120e9
    assert [m.pose.pose.position.y for _, m in recorded['/odom']] == [0.01 * k for k in range(40)]
    assert recorded['/diag'][7][1].status[0].name == 'status 7'
    assert recorded['/diag'][7][1].status[0].message == 'ünïcode ok'
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    topics = [t['topic_metadata'] for t in info['topics_with_message_count']]
    qos = {t['name']: t['offered_qos_profiles'] for t in topics}
    assert qos['/odom'][0]['reliability'] == 'best_effort'
    assert qos['/cmd_vel'][0]['reliability'] == 'reliable'

    # Play it back at double speed onto renamed topics and compare the messages.
    replayed = ros_probe.collect(Twist, '/robot1/cmd_vel')
    replayed_diag = ros_probe.collect(DiagnosticArray, '/diag')
    player = processes.start('bag_play', str(bag), '-r', '2', '--remap', 'cmd_vel:=/robot1/cmd_vel',
                             '--wait-for-subscribers', '30', '--topics', 'cmd_vel', 'diag')
    ros_probe.wait_for(lambda: len(replayed) >= 40 and len(replayed_diag) >= 40, 40, 'the replayed bag')
    assert [m.linear.x for m in replayed] == [float(k) for k in range(40)]
    assert [m.angular.z for m in replayed] == [-0.5 * k for k in range(40)]
    assert [d.status[0].name for d in replayed_diag] == [f'status {k}' for k in range(40)]
    player.wait(30)
    assert player.returncode == 0


@pytest.mark.parametrize('damage', ['missing', 'garbage metadata', 'no storage file'])
def test_bag_play_refuses_a_missing_or_damaged_bag_in_one_line(tmp_path, console_script, damage):
    import subprocess

    bag = tmp_path / 'bag'
    if damage != 'missing':
        write_bag(bag, [BagMessage('/cmd_vel', 'geometry_msgs/msg/Twist', 1_000_000_000, twist_cdr(1.0))])
        if damage == 'garbage metadata':
            (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [this is: not a bag')
        else:
            for storage_file in bag.glob('*.mcap'):
                storage_file.unlink()
    done = subprocess.run([console_script('bag_play'), str(bag)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    assert f'bag_play: cannot play {bag}' in done.stderr and 'Traceback' not in done.stderr


@pytest.mark.parametrize('where', ['under a file', 'a name too long', 'an existing bag'])
def test_bag_record_that_cannot_write_its_output_refuses_in_one_line(tmp_path, console_script, where):
    """A name too long made the check for an existing output raise (a traceback)."""
    import subprocess

    before = None
    if where == 'under a file':
        (tmp_path / 'file').write_text('not a directory')
        output = tmp_path / 'file' / 'bag'
    elif where == 'a name too long':
        output = tmp_path / ('b' * 300)  # longer than any file system's name limit
    else:
        output = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', 'geometry_msgs/msg/Twist', 1,
                                                         twist_cdr(1.0))])
        before = sorted((p.name, p.read_bytes()) for p in output.iterdir())
    done = subprocess.run([console_script('bag_record'), 'cmd_vel', '-o', str(output)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert done.stderr.startswith('bag_record: cannot start: ') and 'Traceback' not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    if before is not None:
        assert sorted((p.name, p.read_bytes()) for p in output.iterdir()) == before


@pytest.mark.ros
def test_bag_play_start_offset_and_loop_across_processes(tmp_path, processes, ros_probe):
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', 'geometry_msgs/msg/Twist',
                                                  1_000_000_000 + k * 20_000_000, twist_cdr(float(k)))
                                       for k in range(10)])
    # --start-offset 0.09 s: the first five messages (0 .. 80 ms) are skipped
    seen = ros_probe.collect(Twist, '/offset/cmd_vel')
    player = processes.start('bag_play', str(bag), '--start-offset', '0.09', '--wait-for-subscribers', '30',
                             '--remap', 'cmd_vel:=/offset/cmd_vel')
    assert player.wait(60) == 0
    ros_probe.wait_for(lambda: len(seen) >= 5, what='the messages after the offset')
    assert [m.linear.x for m in seen] == [5.0, 6.0, 7.0, 8.0, 9.0]
    # --loop: the bag again and again, in order, until stopped
    looped = ros_probe.collect(Twist, '/loop/cmd_vel')
    player = processes.start('bag_play', str(bag), '--loop', '--wait-for-subscribers', '30',
                             '--remap', 'cmd_vel:=/loop/cmd_vel')
    ros_probe.wait_for(lambda: len(looped) >= 25, what='three passes of the bag')
    assert processes.stop(player) == 0
    values = [m.linear.x for m in looped]
    assert values[:25] == [float(k % 10) for k in range(25)]
