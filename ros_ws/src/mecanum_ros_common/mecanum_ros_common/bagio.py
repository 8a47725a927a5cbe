"""rosbag2 bags through the rosbags container: writing serialized messages, reading them back.

Pure core (no rclpy). The bytes are CDR exactly as rclpy/DDS produced them (raw subscriptions); this
module never encodes or decodes a message. Bags are rosbag2 metadata version 9 with sqlite3 or mcap
storage, each topic registered with its type, 'ros2msg' definition, RIHS01 type hash and the offered
QoS profiles, which is what `ros2 bag info/play` of a stock Jazzy install read.

Written bags are synced to disk every flush interval and their metadata.yaml rewritten each time
(bagstore), so a killed recording stays a readable bag; reading first mends what a kill during a
sync can leave (``recover_bag``).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import ClassVar

import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, Writer, WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import read_string

from .bagstore import ROS_DISTRO, McapStorage, Sqlite3Storage, repair_mcap, repair_sqlite3, storage_kind
from .msgtypes import MessageType, message_type

STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}
FLUSH_INTERVAL_S = 1.0  # a killed recording loses at most about this much
_INFINITE_NS = 2**62  # rmw reports "infinite" durations as huge values; the bag stores "default"


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    stamp_ns: int  # receive (record) time, ns since the epoch
    data: bytes    # serialized CDR


def _qos_time(nanoseconds: int) -> QosTime:
    if nanoseconds <= 0 or nanoseconds >= _INFINITE_NS:
        return QosTime(0, 0)
    return QosTime(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def make_qos(*, history: int = 1, depth: int = 10, reliability: int = 1, durability: int = 2,
             deadline_ns: int = 0, lifespan_ns: int = 0, liveliness: int = 1,
             liveliness_lease_ns: int = 0, avoid_ros_namespace_conventions: bool = False) -> Qos:
    """A rosbag2 QoS entry from the rmw enum values (rclpy's policies carry the same integers)."""
    return Qos(
        history=QosHistory(history), depth=int(depth), reliability=QosReliability(reliability),
        durability=QosDurability(durability), deadline=_qos_time(deadline_ns),
        lifespan=_qos_time(lifespan_ns), liveliness=QosLiveliness(liveliness),
        liveliness_lease_duration=_qos_time(liveliness_lease_ns),
        avoid_ros_namespace_conventions=bool(avoid_ros_namespace_conventions))


class BagError(Exception):
    """A bag that cannot be read as asked (missing, damaged, or without the wanted topics) or
    cannot be written."""


class BagExistsError(BagError, FileExistsError):
    """The bag to write exists already: bags are never overwritten."""


@dataclass(frozen=True)
class MatchingQos:
    """The QoS that takes every offered profile (as ros2 bag record and play choose it)."""

    best_effort: bool      # any publisher best effort: a reliable reader would match none of those
    transient_local: bool  # every publisher transient local (latched), and there is one


def _policy(value: object) -> int:
    return int(getattr(value, 'value', value))  # rosbags' Enum or rclpy's IntEnum: the rmw integer


def matching_qos(offered: Sequence[object]) -> MatchingQos:
    """The matching QoS of offered profiles, rclpy's QoSProfile or rosbags' Qos alike (anything with
    ``reliability`` and ``durability`` policies carrying the rmw integers)."""
    best_effort = QosReliability.BEST_EFFORT.value
    transient_local = QosDurability.TRANSIENT_LOCAL.value
    return MatchingQos(
        best_effort=any(_policy(q.reliability) == best_effort for q in offered),
        transient_local=bool(offered) and all(_policy(q.durability) == transient_local for q in offered))


class _Writer(Writer):
    """rosbags' Writer with the storages of bagstore (synced to disk, Jazzy's metadata)."""

    STORAGE_PLUGINS: ClassVar = {StoragePlugin.SQLITE3: Sqlite3Storage, StoragePlugin.MCAP: McapStorage}


@dataclass(frozen=True)
class TopicRecord:
    """One topic of a bag as metadata.yaml lists it."""

    name: str
    msgtype: str
    offered_qos: tuple[Qos, ...]
    type_hash: str
    message_count: int


def bag_info(storage: str, file_name: str, topics: Sequence[TopicRecord], first_ns: int,
             last_ns: int) -> dict:
    """The ``rosbag2_bagfile_information`` of a version 9 bag with one storage file."""
    count = sum(t.message_count for t in topics)
    start = first_ns if count else 2**63 - 1
    duration = max(0, last_ns - first_ns) if count else 0
    return {
        'version': 9,
        'storage_identifier': storage,
        'relative_file_paths': [file_name],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': dump_qos_v9(list(t.offered_qos)),
                                'type_description_hash': t.type_hash},
             'message_count': t.message_count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


def write_metadata(path: Path, info: dict) -> None:
    """metadata.yaml, replaced atomically (a reader or a kill never sees half a file)."""
    text = yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False)
    temporary = path / 'metadata.yaml.tmp'
    with temporary.open('w', encoding='utf8') as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path / 'metadata.yaml')


class BagWriter:
    """A rosbag2 bag being written; topics are added once, messages appended in any order.

    Every ``flush_interval`` seconds (checked on each write and by ``flush_if_due``) the storage
    file is synced and metadata.yaml rewritten, so a recording killed at any moment is a readable
    bag holding all but the last interval. Thread-safe (one lock around the storage)."""

    def __init__(self, path: Path | str, storage: str = 'mcap', *,
                 flush_interval: float = FLUSH_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if storage not in STORAGES:
            raise ValueError(f'storage must be one of {sorted(STORAGES)}, not {storage!r}')
        if not (math.isfinite(flush_interval) and flush_interval > 0.0):
            raise ValueError(f'the flush interval must be a positive number of seconds, '
                             f'not {flush_interval!r}')
        self.path = Path(path)
        if self.path.exists():
            raise BagExistsError(f'{self.path} exists already; bags are never overwritten')
        self.storage = storage
        self.flush_interval = float(flush_interval)
        self._clock = clock
        self._lock = threading.Lock()
        try:
            self._writer = _Writer(self.path, version=9, storage_plugin=STORAGES[storage])
            self._writer.open()
        except WriterError as error:
            raise BagError(str(error)) from error
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._flush()  # metadata.yaml from the start: readable even if killed in the first interval

    def add_topic(self, topic: str, msgtype: str | MessageType, qos: Sequence[Qos] = ()) -> None:
        with self._lock:
            if topic in self._connections:
                return
            info = msgtype if isinstance(msgtype, MessageType) else message_type(msgtype)
            self._connections[topic] = self._writer.add_connection(
                topic, info.name, msgdef=info.definition, rihs01=info.rihs01,
                serialization_format='cdr', offered_qos_profiles=list(qos))
            self.counts[topic] = 0
            self._dirty = True

    def has_topic(self, topic: str) -> bool:
        return topic in self._connections

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        with self._lock:
            self._writer.write(self._connections[topic], int(stamp_ns), bytes(data))
            self.counts[topic] += 1
            self._dirty = True
            self._flush_if_due()

    def flush_if_due(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._flush_if_due()

    def flush(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._flush()

    def _flush_if_due(self) -> None:
        if self._writer.storage.tail_missing or (
                self._dirty and self._clock() - self._flushed_at >= self.flush_interval):
            self._flush()

    def _info(self) -> dict:
        writer = self._writer
        topics = [TopicRecord(c.topic, c.msgtype, tuple(c.ext.offered_qos_profiles), c.digest,
                              writer.counts[c.id]) for c in writer.connections]
        return bag_info(self.storage, writer.storage.path.name, topics, writer.min_timestamp,
                        writer.max_timestamp)

    def _flush(self, *, last: bool = False) -> None:
        info = self._info()
        serialized = yaml.safe_dump(info, sort_keys=False)  # the copy inside the storage file
        if last:
            self._writer.storage.close(9, serialized)
        else:
            self._writer.storage.sync(serialized)
        write_metadata(self.path, info)
        self._flushed_at = self._clock()
        self._dirty = False  # an idle recording is not rewritten every interval

    def close(self) -> None:
        """Finish the bag; safe to call twice."""
        with self._lock:
            if self._writer is not None:
                self._flush(last=True)
                self._writer.storage = None
                self._writer = None

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_bag(path: Path | str, messages: Iterable[BagMessage], storage: str = 'mcap') -> Path:
    """Write BagMessages (e.g. generated fixtures) into a new bag."""
    with BagWriter(path, storage) as writer:
        for message in messages:
            writer.add_topic(message.topic, message.msgtype)
            writer.write(message.topic, message.stamp_ns, message.data)
    return Path(path)


def _storage_files(path: Path) -> list[Path]:
    return sorted(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3') and p.is_file())


def reindex(path: Path | str, storage_file: Path | str) -> dict:
    """Rebuild metadata.yaml from the storage file alone (what ``ros2 bag reindex`` does)."""
    path, storage_file = Path(path), Path(storage_file)
    kind = storage_kind(storage_file)
    with Reader(storage_file) as reader:
        channels = getattr(reader.storage, 'channels', {})  # MCAP: the channel metadata holds the hash
        topics = [TopicRecord(c.topic, c.msgtype, tuple(c.ext.offered_qos_profiles),
                              c.digest or _channel_hash(channels.get(c.id)), c.msgcount)
                  for c in reader.connections]
        first, last = reader.start_time, reader.end_time - 1
    info = bag_info(kind or '', storage_file.name, topics, first, last)
    write_metadata(path, info)
    return info


def _channel_hash(channel: object) -> str:
    metadata = getattr(channel, 'metadata', b'') or b''
    stream = BytesIO(metadata)
    while stream.tell() < len(metadata):
        key, value = read_string(stream), read_string(stream)
        if key == 'topic_type_hash':
            return value
    return ''


def recover_bag(path: Path | str) -> list[str]:
    """Mend a bag that a killed recorder left behind; what was done (nothing for a finished bag).

    A torn MCAP tail is cut at the last whole record and closed with a footer, an unfinished SQLite
    transaction rolled back, and metadata.yaml rebuilt from the storage file when it is missing or
    the storage needed mending (as ``ros2 bag reindex``)."""
    path = Path(path)
    if not path.is_dir():
        return []
    done = []
    try:
        files = _storage_files(path)
        for storage_file in files:
            kind = storage_kind(storage_file)
            if kind == 'mcap' and repair_mcap(storage_file):
                done.append(f'{storage_file.name}: torn end cut off, footer written')
            elif kind == 'sqlite3' and repair_sqlite3(storage_file):
                done.append(f'{storage_file.name}: unfinished transaction rolled back')
        if len(files) == 1 and (done or not (path / 'metadata.yaml').exists()):
            reindex(path, files[0])
            done.append('metadata.yaml rebuilt from the storage file')
    except Exception as error:  # unwritable, or a storage file too damaged to index
        raise BagError(f'cannot mend the unfinished bag ({", ".join(done) or "nothing done"}): '
                       f'{type(error).__name__}: {error}') from error
    return done


def _check_storage(path: Path) -> None:
    """The storage files are what metadata.yaml says they are (a mismatch would read as empty)."""
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        declared, names = str(info['storage_identifier']), [str(n) for n in info['relative_file_paths']]
    except (OSError, yaml.YAMLError, KeyError, TypeError, IndexError):
        return  # the Reader says what is wrong with the metadata
    for name in names:
        storage_file = path / Path(name).name
        kind = storage_kind(storage_file)
        if storage_file.exists() and kind != declared:
            raise BagError(f'metadata.yaml says storage {declared!r}, but {storage_file.name} is '
                           f'{"an " + kind + " file" if kind else "neither an MCAP nor an SQLite file"}')


@contextmanager
def open_bag(path: Path | str) -> Iterator[Reader]:
    """An open rosbags Reader of a bag, mended first if a recording was killed; BagError for
    anything wrong with the bag (missing, damaged, not what its metadata says)."""
    path = Path(path)
    try:
        recover_bag(path)
        if path.is_dir():
            _check_storage(path)
        with Reader(path) as reader:
            yield reader
    except (BagError, GeneratorExit):
        raise
    except Exception as error:  # a damaged file can make the parsers raise anything
        raise BagError(f'{type(error).__name__}: {error}') from error


def recorded_qos(path: Path | str) -> dict[str, MatchingQos]:
    """topic → the QoS that matches the profiles its publishers offered when it was recorded."""
    with open_bag(path) as reader:
        return {c.topic: matching_qos(list(getattr(c.ext, 'offered_qos_profiles', []) or []))
                for c in reader.connections}


def bag_topics(path: Path | str) -> dict[str, str]:
    """topic → message type of a bag."""
    with open_bag(path) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def read_bag(path: Path | str, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """The messages of a bag in time order; with ``topics`` only those (BagError when none of them
    is in the bag: an empty selection never means "everything")."""
    wanted = None if topics is None else set(topics)
    with open_bag(path) as reader:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None and not connections:
            present = ', '.join(sorted({c.topic for c in reader.connections})) or 'no topics'
            asked = ', '.join(sorted(wanted)) or 'no topics'
            raise BagError(f'none of the topics asked for ({asked}) is in the bag; it has {present}')
        if connections:
            for connection, stamp, data in reader.messages(connections=connections):
                yield BagMessage(connection.topic, connection.msgtype, int(stamp), bytes(data))


def deserialize_all(path: Path | str,
                    topics: Iterable[str] | None = None) -> dict[str, list[tuple[int, object]]]:
    """topic → [(stamp_ns, message object)] with rclpy's deserializer (imports rclpy lazily)."""
    from rclpy.serialization import deserialize_message

    from .msgtypes import import_message

    out: dict[str, list[tuple[int, object]]] = {}
    classes: dict[str, type] = {}
    for message in read_bag(path, topics):
        cls = classes.setdefault(message.msgtype, import_message(message.msgtype))
        out.setdefault(message.topic, []).append((message.stamp_ns, deserialize_message(message.data, cls)))
    return out
