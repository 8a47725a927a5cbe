"""Bags that survive a killed writer, Jazzy's bag layout, threads, topic filters (bagio, bagstore).

A bag is synced every flush interval (so a kill keeps all but the last interval, readable by rosbags
itself, not only by bagio's reader); a kill during a sync is mended on reading; a topic filter never
widens to "everything". The independent reads (bagcheck, rosbags' AnyReader and McapReader) are
deliberately not bagio: they check our bags with another reader.
"""

from __future__ import annotations

import sqlite3
import threading
from io import BytesIO
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2.storage_mcap import read_string

from mecanum_ros_common.bagcheck import independent_messages, twist_cdr
from mecanum_ros_common.bagio import (
    BagError,
    BagMessage,
    BagWriter,
    bag_topics,
    read_bag,
    recover_bag,
    write_bag,
)
from mecanum_ros_common.msgtypes import message_type

TWIST = 'geometry_msgs/msg/Twist'


def independent_values(bag: Path, topic: str = '/cmd_vel') -> list[float]:
    """linear.x of every message on ``topic``, read by rosbags' AnyReader (not bagio's reader)."""
    return [m.linear.x for m in independent_messages(bag, topic, Twist)]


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
        writer.write('/cmd_vel', 1_000_000_000 + k, twist_cdr(float(k)))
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
    writer.write('/cmd_vel', 1, twist_cdr(1.0))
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
        on_disk = [m.data[0] for m in independent_messages(tmp_path / 'bag', '/big', String)]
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
        writer.write('/cmd_vel', 1_000_000_000 + k * 1000, twist_cdr(float(k)))
    writer.flush()
    second_sync_start = writer._writer.storage._data_end
    for k in range(10, 25):
        writer.write('/cmd_vel', 1_000_000_000 + k * 1000, twist_cdr(float(k)))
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
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000 + k, twist_cdr(float(k)))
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
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000, twist_cdr(2.0))], storage)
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




def test_a_writer_is_safe_from_many_threads(tmp_path):
    writer = BagWriter(tmp_path / 'bag', 'sqlite3', flush_interval=0.01)
    writer.add_topic('/cmd_vel', TWIST)

    def burst(base: int) -> None:
        for k in range(50):
            writer.write('/cmd_vel', base + k, twist_cdr(float(base + k)))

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
    messages = [BagMessage(t, TWIST, 1_000 + k, twist_cdr(float(k))) for k, t in enumerate(sorted(in_bag))]
    bag = write_bag(tmp_path_factory.mktemp('bag') / 'bag', messages)
    if not set(asked) & in_bag:
        with pytest.raises(BagError) as error:
            list(read_bag(bag, asked))
        assert all(t in str(error.value) for t in in_bag)  # it says which topics the bag has
    else:
        assert {m.topic for m in read_bag(bag, asked)} == set(asked) & in_bag



# --- Jazzy's layout -------------------------------------------------------------------------------

def _mcap_channel_metadata(path: Path) -> dict[str, dict[str, str]]:
    """topic → channel metadata, read from the MCAP summary by rosbags' own reader (deliberately
    not bagio: an independent check of what our writer put there)."""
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
    bag = write_bag(tmp_path / 'bag', [BagMessage('/cmd_vel', TWIST, 1_000, twist_cdr(1.0))], storage)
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
