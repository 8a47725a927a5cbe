"""bag_record killed outright, a recording from the spin thread, hostile bag_play input.

A recorder killed outright leaves a bag that rosbags itself reads (bagcheck: deliberately not this
suite's reader) and that this suite's reader agrees with; bad files and arguments end bag_play with
one line and exit 2; a topic filter that matches nothing plays nothing. The bag module's own
robustness (flushing, mending, threads, layout) is tested in mecanum_ros_common.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist
from rclpy.serialization import deserialize_message

from mecanum_ros_common.bagcheck import independent_messages, twist_cdr
from mecanum_ros_common.bagio import BagMessage, BagWriter, read_bag, write_bag

TALKER = str(Path(__file__).with_name('talker.py'))
TWIST = 'geometry_msgs/msg/Twist'


def product_values(bag: Path, topic: str = '/cmd_vel') -> list[float]:
    return [deserialize_message(m.data, Twist).linear.x for m in read_bag(bag, [topic])]


def _metadata_count(bag: Path, topic: str) -> int:
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    except (OSError, TypeError, KeyError):
        return 0
    return sum(t['message_count'] for t in info['topics_with_message_count']
               if t['topic_metadata']['name'] == topic)


@pytest.mark.ros
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_record_killed_outright_leaves_a_readable_bag(tmp_path, processes, ros_probe, storage):
    """SIGKILL (power loss, OOM) once a sync reported 100 messages: rosbags reads the bag as it is,
    every message from the first on, as many as that sync had; this suite's reader agrees."""
    bag = tmp_path / 'killed'
    seen = ros_probe.collect(Twist, '/cmd_vel')
    recorder = processes.start('bag_record', 'cmd_vel', 'odom', 'diag', '-o', str(bag), '-s', storage)
    talker = processes.start(TALKER, '1000000', '2')
    ros_probe.wait_for(lambda: len(seen) >= 100, 60, '100 messages from the talker')
    ros_probe.wait_for(lambda: _metadata_count(bag, '/cmd_vel') >= 100, 60,
                       'a sync of the recording with 100 messages')
    os.kill(recorder.pid, signal.SIGKILL)
    recorder.wait(30)
    processes.stop(talker)
    kept = [m.linear.x for m in independent_messages(bag, '/cmd_vel', Twist)]
    assert len(kept) >= 100 and kept == [float(k) for k in range(len(kept))]
    if storage == 'sqlite3':  # plain SQLite agrees: the rows are committed
        with sqlite3.connect(next(bag.glob('*.db3'))) as db:
            rows = db.execute('SELECT count(*) FROM messages JOIN topics ON topics.id = topic_id '
                              "WHERE topics.name = '/cmd_vel'").fetchone()[0]
        assert rows == len(kept)
    assert product_values(bag) == kept


# --- threads (drive_demo --storage sqlite3) -------------------------------------------------------

@pytest.mark.ros
def test_a_sqlite3_recording_is_written_from_the_spin_thread(tmp_path, ros_probe):
    """The writer is made in the main thread, discovery and messages come in the spin thread, the
    bag is closed in the main thread again: as drive_demo does it."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from mecanum_bringup.demo import Spinner
    from mecanum_bringup.record_node import Recorder

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('thread_recorder', context=context)
    writer = BagWriter(tmp_path / 'bag', 'sqlite3')
    recorder = Recorder(node, writer, ['/threads'])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = Spinner(executor)
    spinner.start()
    publisher = ros_probe.node.create_publisher(Twist, '/threads', 10)
    try:
        k = 0
        deadline = time.monotonic() + 60
        while writer.counts.get('/threads', 0) < 5 and time.monotonic() < deadline:
            spinner.check()
            msg = Twist()
            msg.linear.x = float(k)
            publisher.publish(msg)
            k += 1
            time.sleep(0.02)
        spinner.check()
    finally:
        recorder.close()
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        node.destroy_node()
        context.try_shutdown()
    assert len(product_values(tmp_path / 'bag', '/threads')) >= 5



@pytest.mark.ros
@pytest.mark.parametrize('topics', [['odom'], []])
def test_bag_play_with_a_filter_that_matches_nothing_publishes_nothing(tmp_path, console_script, ros_probe,
                                                                       topics):
    """The issue's case: --topics odom on a bag of /cmd_vel played all 133 Twists at 0.3 m/s."""
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000_000 * k, twist_cdr(0.3))
                                       for k in range(133)])
    seen = ros_probe.collect(Twist, '/cmd_vel')
    done = subprocess.run([console_script('bag_play'), str(bag), '--topics', *topics],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert '/cmd_vel' in done.stderr and 'Traceback' not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    time.sleep(0.5)
    assert seen == []


# --- hostile bag_play input: one line, exit 2 ------------------------------------------------------

def _corrupt_sqlite(bag: Path) -> None:
    db = next(bag.glob('*.db3'))
    data = bytearray(db.read_bytes())
    for offset in range(4096, len(data), 7):  # every page but the first (the header)
        data[offset] = (data[offset] + 0x5A) % 256
    db.write_bytes(bytes(data))


def _storage_mismatch(bag: Path, declared: str) -> None:
    path = bag / 'metadata.yaml'
    text = path.read_text()
    actual = 'mcap' if declared == 'sqlite3' else 'sqlite3'
    path.write_text(text.replace(f'storage_identifier: {actual}', f'storage_identifier: {declared}'))


def _garbage_without_metadata(bag: Path) -> None:
    (bag / 'metadata.yaml').unlink()
    next(bag.glob('*.mcap')).write_bytes(bytes(range(256)) * 20)


CASES = {
    'unreadable storage file, no metadata.yaml': ('mcap', _garbage_without_metadata, []),
    'corrupted sqlite3': ('sqlite3', _corrupt_sqlite, []),
    'metadata says sqlite3, file is mcap': ('mcap', lambda bag: _storage_mismatch(bag, 'sqlite3'), []),
    'metadata says mcap, file is sqlite3': ('sqlite3', lambda bag: _storage_mismatch(bag, 'mcap'), []),
    'tiny rate': ('mcap', None, ['-r', '1e-300']),
    'huge rate': ('mcap', None, ['-r', '1e300']),
    'start offset past the end': ('mcap', None, ['--start-offset', '1e300']),
    'no messages': ('mcap', 'empty', []),
    'negative settle time': ('mcap', None, ['--settle', '-0.5']),
    'settle time not a number': ('mcap', None, ['--settle', 'nan']),
    'no subscriber to wait for': ('mcap', None, ['--wait-for-subscribers', '5', '--min-subscribers', '0']),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_bag_play_refuses_hostile_input_in_one_line(tmp_path, console_script, case):
    storage, damage, arguments = CASES[case]
    messages = [] if damage == 'empty' else [BagMessage('/cmd_vel', TWIST, 1_000_000_000 + k * 10_000_000,
                                                        twist_cdr(float(k))) for k in range(50)]
    bag = tmp_path / 'bag'
    with BagWriter(bag, storage) as writer:
        writer.add_topic('/cmd_vel', TWIST)
        for message in messages:
            writer.write(message.topic, message.stamp_ns, message.data)
    if callable(damage):
        damage(bag)
    done = subprocess.run([console_script('bag_play'), str(bag), *arguments], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert 'Traceback' not in done.stderr
    assert 'bag_play: cannot play' in done.stderr or 'bag_play: error' in done.stderr


