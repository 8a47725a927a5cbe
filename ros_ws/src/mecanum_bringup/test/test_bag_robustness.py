"""Bags that survive a killed recorder, hostile bag_play input, Jazzy's bag layout, threads.

A recording is synced every flush interval (so a kill keeps all but the last interval, readable by
rosbags itself, not only by this suite's reader); a kill during a sync is mended on reading; a topic
filter never widens to "everything"; bad files and arguments end bag_play with one line and exit 2.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import threading
import time
from io import BytesIO
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.storage_mcap import read_string

from mecanum_bringup.bagio import (
    BagError,
    BagMessage,
    BagWriter,
    bag_topics,
    read_bag,
    recover_bag,
    write_bag,
)
from mecanum_bringup.msgtypes import message_type

TALKER = str(Path(__file__).with_name('talker.py'))
TWIST = 'geometry_msgs/msg/Twist'


def twist(x: float) -> bytes:
    msg = Twist()
    msg.linear.x = x
    return serialize_message(msg)


def independent_values(bag: Path, topic: str = '/cmd_vel') -> list[float]:
    """linear.x of every message on ``topic``, read by rosbags' AnyReader (not this suite's reader)."""
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        return [deserialize_message(data, Twist).linear.x
                for _, _, data in reader.messages(connections=connections)]


def product_values(bag: Path, topic: str = '/cmd_vel') -> list[float]:
    return [deserialize_message(m.data, Twist).linear.x for m in read_bag(bag, [topic])]


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


# --- flushing: a recording that is never closed -------------------------------------------------

@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@settings(max_examples=8)
@given(steps=st.lists(st.floats(0.0, 0.7), min_size=1, max_size=12), interval=st.floats(0.2, 2.0))
def test_an_unclosed_bag_holds_every_message_older_than_one_flush_interval(tmp_path_factory, storage,
                                                                           steps, interval):
    """After a write at time t, rosbags itself reads every message written up to t - interval from
    the open (never closed, as if killed now) bag, in order."""
    clock = FakeClock()
    bag = tmp_path_factory.mktemp('bag') / 'bag'
    writer = BagWriter(bag, storage, flush_interval=interval, clock=clock)
    writer.add_topic('/cmd_vel', TWIST)
    written_at = []
    for k, step in enumerate(steps):
        clock.now += step
        writer.write('/cmd_vel', 1_000_000_000 + k, twist(float(k)))
        written_at.append(clock.now)
        on_disk = independent_values(bag)
        old_enough = sum(1 for t in written_at if t <= clock.now - interval)
        assert on_disk == [float(i) for i in range(len(on_disk))]  # a prefix, in order
        assert len(on_disk) >= old_enough
    writer.close()
    assert independent_values(bag) == [float(k) for k in range(len(steps))]


def test_the_flush_timer_syncs_a_stream_that_stopped(tmp_path):
    clock = FakeClock()
    writer = BagWriter(tmp_path / 'bag', 'mcap', flush_interval=1.0, clock=clock)
    writer.add_topic('/cmd_vel', TWIST)
    writer.write('/cmd_vel', 1, twist(1.0))
    clock.now = 1.5
    writer.flush_if_due()  # what the recorder's timer calls: no write needed
    assert independent_values(tmp_path / 'bag') == [1.0]
    writer.close()


def test_a_chunk_that_fills_up_between_syncs_leaves_a_complete_file(tmp_path):
    """rosbags writes a chunk by itself once it holds 1 MiB: the file stays complete (footer at the
    end, not a chunk after it), with no time-based sync at all (the clock stands still)."""
    from std_msgs.msg import String

    writer = BagWriter(tmp_path / 'bag', 'mcap', clock=FakeClock())
    writer.add_topic('/big', 'std_msgs/msg/String')
    for k in range(10):
        writer.write('/big', 1_000 + k, serialize_message(String(data=str(k) * 400_000)))
        with AnyReader([tmp_path / 'bag']) as reader:
            on_disk = [deserialize_message(data, String).data[0] for _, _, data in reader.messages()]
        assert on_disk == [str(i) for i in range(len(on_disk))]
    assert len(on_disk) >= 8  # all but the chunk still filling
    writer.close()


@pytest.mark.parametrize('interval', [0.0, -1.0, float('nan'), float('inf')])
def test_a_flush_interval_must_be_a_positive_number(tmp_path, interval):
    with pytest.raises(ValueError, match='flush interval'):
        BagWriter(tmp_path / 'bag', 'mcap', flush_interval=interval)


# --- a kill during a sync: mended on reading ------------------------------------------------------

def _mcap_bag_with_two_flushes(path: Path) -> tuple[bytes, int, int]:
    """(the MCAP file after its second sync, where that sync began writing, messages of the first)."""
    clock = FakeClock()
    writer = BagWriter(path, 'mcap', clock=clock)
    writer.add_topic('/cmd_vel', TWIST)
    for k in range(10):
        writer.write('/cmd_vel', 1_000_000_000 + k * 1000, twist(float(k)))
    writer.flush()
    second_sync_start = writer._writer.storage._data_end
    for k in range(10, 25):
        writer.write('/cmd_vel', 1_000_000_000 + k * 1000, twist(float(k)))
    writer.flush()
    data = (path / 'bag.mcap').read_bytes()
    writer.close()
    return data, second_sync_start, 10


@settings(max_examples=40)
@given(cut=st.floats(0.0, 1.0), keep_metadata=st.booleans())
def test_a_kill_during_an_mcap_sync_keeps_what_the_previous_sync_wrote(tmp_path_factory, cut, keep_metadata):
    """A kill anywhere in a sync leaves a prefix of what it wrote after the previous chunk: reading
    mends it (cut at the last whole record, footer) and both readers see the earlier messages."""
    source = tmp_path_factory.mktemp('source') / 'bag'
    data, start, flushed = _mcap_bag_with_two_flushes(source)
    bag = tmp_path_factory.mktemp('torn') / 'bag'
    bag.mkdir()
    size = start + round(cut * (len(data) - 1 - start))
    (bag / 'bag.mcap').write_bytes(data[:size])
    if keep_metadata:  # what the first sync wrote: stale now
        (bag / 'metadata.yaml').write_text((source / 'metadata.yaml').read_text())
    assert recover_bag(bag)
    values = product_values(bag)
    assert values == [float(k) for k in range(len(values))] and len(values) >= flushed
    assert independent_values(bag) == values
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == len(values)
    assert recover_bag(bag) == []  # mended once, then a finished bag


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_without_metadata_yaml_is_reindexed_from_its_storage_file(tmp_path, storage):
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000 + k, twist(float(k)))
                                       for k in range(7)], storage)
    (bag / 'metadata.yaml').unlink()
    assert product_values(bag) == [float(k) for k in range(7)]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 7 and info['storage_identifier'] == storage
    topic = info['topics_with_message_count'][0]['topic_metadata']
    assert topic['type_description_hash'] == message_type(TWIST).rihs01
    assert independent_values(bag) == [float(k) for k in range(7)]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_finished_bag_is_read_without_opening_anything_for_writing(tmp_path, monkeypatch, storage):
    """A read-only bag (a mount, another user's files) reads: only a torn one needs writing."""
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000, twist(2.0))], storage)
    before = {f: f.read_bytes() for f in bag.iterdir()}
    real_open = Path.open

    def read_only(self, mode='r', *args, **kwargs):
        if set(mode) & set('wax+'):
            raise PermissionError(13, 'Read-only file system', str(self))
        return real_open(self, mode, *args, **kwargs)

    monkeypatch.setattr(Path, 'open', read_only)
    assert recover_bag(bag) == []
    assert product_values(bag) == [2.0]
    monkeypatch.undo()
    assert {f: f.read_bytes() for f in bag.iterdir()} == before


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
    kept = independent_values(bag)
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


def test_a_writer_is_safe_from_many_threads(tmp_path):
    writer = BagWriter(tmp_path / 'bag', 'sqlite3', flush_interval=0.01)
    writer.add_topic('/cmd_vel', TWIST)

    def burst(base: int) -> None:
        for k in range(50):
            writer.write('/cmd_vel', base + k, twist(float(base + k)))

    threads = [threading.Thread(target=burst, args=(1000 * n,)) for n in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    writer.close()
    assert sorted(product_values(tmp_path / 'bag')) == sorted(float(1000 * n + k) for n in range(4)
                                                              for k in range(50))


# --- topic filters ---------------------------------------------------------------------------------

NAMES = ['/cmd_vel', '/odom', '/diag', '/a', '/b']


@settings(max_examples=30)
@given(in_bag=st.sets(st.sampled_from(NAMES), min_size=1), asked=st.lists(st.sampled_from(NAMES), max_size=4))
def test_a_topic_filter_never_widens_to_every_topic(tmp_path_factory, in_bag, asked):
    bag = write_bag(tmp_path_factory.mktemp('bag') / 'bag',
                    [BagMessage(t, TWIST, 1_000 + k, twist(float(k))) for k, t in enumerate(sorted(in_bag))])
    if not set(asked) & in_bag:
        with pytest.raises(BagError) as error:
            list(read_bag(bag, asked))
        assert all(t in str(error.value) for t in in_bag)  # it says which topics the bag has
    else:
        assert {m.topic for m in read_bag(bag, asked)} == set(asked) & in_bag


@pytest.mark.ros
@pytest.mark.parametrize('topics', [['odom'], []])
def test_bag_play_with_a_filter_that_matches_nothing_publishes_nothing(tmp_path, console_script, ros_probe,
                                                                       topics):
    """The issue's case: --topics odom on a bag of /cmd_vel played all 133 Twists at 0.3 m/s."""
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000_000 * k, twist(0.3))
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
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_bag_play_refuses_hostile_input_in_one_line(tmp_path, console_script, case):
    storage, damage, arguments = CASES[case]
    messages = [] if damage == 'empty' else [BagMessage('/cmd_vel', TWIST, 1_000_000_000 + k * 10_000_000,
                                                        twist(float(k))) for k in range(50)]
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


# --- Jazzy's layout -------------------------------------------------------------------------------

def _mcap_channel_metadata(path: Path) -> dict[str, dict[str, str]]:
    """topic → channel metadata, read from the MCAP summary by rosbags' own reader."""
    from rosbags.rosbag2.storage_mcap import McapReader

    reader = McapReader(path)
    reader.open()
    try:
        out = {}
        for channel in reader.channels.values():
            stream, entries = BytesIO(channel.metadata), {}
            while stream.tell() < len(channel.metadata):
                key = read_string(stream)
                entries[key] = read_string(stream)
            out[channel.topic] = entries
        return out
    finally:
        reader.close()


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bags_carry_what_jazzys_rosbag2_writes(tmp_path, storage):
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000, twist(1.0))], storage)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['ros_distro'] == 'jazzy'
    (storage_file,) = [bag / name for name in info['relative_file_paths']]
    if storage == 'mcap':
        channel = _mcap_channel_metadata(storage_file)['/cmd_vel']
        assert channel['topic_type_hash'] == message_type(TWIST).rihs01
        assert 'offered_qos_profiles' in channel
    else:
        with sqlite3.connect(storage_file) as db:
            assert db.execute('SELECT ros_distro FROM schema').fetchone()[0] == 'jazzy'
    assert bag_topics(bag) == {'/cmd_vel': TWIST}
