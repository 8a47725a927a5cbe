"""What the bag tests share: a second, independent reader, and the message they write (pure core;
rclpy and geometry_msgs imported lazily).

The reader is rosbags' own AnyReader, sharing no code with ``bagio``: a test that reads a bag written
by bagio back through bagio only shows that the module agrees with itself; read through this it
shows that a reader other than ours (as ``ros2 bag`` would) sees the same messages. Deliberately
not bagio.
"""

from __future__ import annotations

from pathlib import Path

from rosbags.highlevel import AnyReader


def independent_messages(bag: Path | str, topic: str, cls: type) -> list:
    """Every message on ``topic`` as rosbags' AnyReader reads it, decoded by rclpy into ``cls``."""
    from rclpy.serialization import deserialize_message

    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:  # rosbags reads an empty selection as every topic
            return []
        return [deserialize_message(bytes(data), cls)
                for _, _, data in reader.messages(connections=connections)]


def twist_cdr(x: float) -> bytes:
    """A serialized geometry_msgs/Twist with linear.x = ``x`` (the value the tests follow)."""
    from geometry_msgs.msg import Twist
    from rclpy.serialization import serialize_message

    msg = Twist()
    msg.linear.x = x
    return serialize_message(msg)
