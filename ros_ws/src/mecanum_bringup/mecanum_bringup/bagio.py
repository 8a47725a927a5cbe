"""rosbag2 bags through the rosbags container: writing serialized messages, reading them back.

Pure core (no rclpy). The bytes are CDR exactly as rclpy/DDS produced them (raw subscriptions); this
module never encodes or decodes a message. Bags are rosbag2 metadata version 9 with sqlite3 or mcap
storage, each topic registered with its type, 'ros2msg' definition, RIHS01 type hash and the offered
QoS profiles, which is what `ros2 bag info/play` of a stock Jazzy install read.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin

from .msgtypes import MessageType, message_type

STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}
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


class BagWriter:
    """A rosbag2 bag being written; topics are added once, messages appended in any order."""

    def __init__(self, path: Path | str, storage: str = 'mcap') -> None:
        if storage not in STORAGES:
            raise ValueError(f'storage must be one of {sorted(STORAGES)}, not {storage!r}')
        self.path = Path(path)
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str | MessageType, qos: Sequence[Qos] = ()) -> None:
        if topic in self._connections:
            return
        info = msgtype if isinstance(msgtype, MessageType) else message_type(msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, info.name, msgdef=info.definition, rihs01=info.rihs01,
            serialization_format='cdr', offered_qos_profiles=list(qos))
        self.counts[topic] = 0

    def has_topic(self, topic: str) -> bool:
        return topic in self._connections

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], int(stamp_ns), bytes(data))
        self.counts[topic] += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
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


def bag_topics(path: Path | str) -> dict[str, str]:
    """topic → message type of a bag."""
    with Reader(Path(path)) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def read_bag(path: Path | str, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """The messages of a bag in time order (optionally only some topics)."""
    wanted = None if topics is None else set(topics)
    with Reader(Path(path)) as reader:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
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
