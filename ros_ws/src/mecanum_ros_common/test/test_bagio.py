"""Writing and reading bags (rosbag2 v9 metadata, both storages) and message types by name."""

from __future__ import annotations

import pytest
import yaml
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from mecanum_ros_common.bagio import BagMessage, bag_topics, read_bag, write_bag
from mecanum_ros_common.msgtypes import import_message, message_type, split_type


def twist(x: float) -> bytes:
    msg = Twist()
    msg.linear.x = x
    return serialize_message(msg)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_written_bag_reads_back_and_has_v9_metadata(tmp_path, storage):
    messages = [BagMessage('/cmd_vel', 'geometry_msgs/msg/Twist', 1_000_000_000 + k * 10_000_000, twist(k))
                for k in range(5)]
    bag = write_bag(tmp_path / 'bag', messages, storage)
    assert [m.data for m in read_bag(bag)] == [m.data for m in messages]
    assert bag_topics(bag) == {'/cmd_vel': 'geometry_msgs/msg/Twist'}
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    assert info['message_count'] == 5
    assert info['duration']['nanoseconds'] == 40_000_000
    topic = info['topics_with_message_count'][0]['topic_metadata']
    assert topic['type_description_hash'] == message_type('geometry_msgs/msg/Twist').rihs01
    assert topic['type_description_hash'].startswith('RIHS01_')
    assert topic['serialization_format'] == 'cdr'
    assert (bag / info['relative_file_paths'][0]).is_file()


def test_type_names_and_definitions():
    assert split_type('nav_msgs/Odometry') == ('nav_msgs', 'msg', 'Odometry')
    assert import_message('nav_msgs/msg/Odometry') is Odometry
    with pytest.raises(ValueError):
        split_type('not a type')
    with pytest.raises(LookupError):
        import_message('no_such_pkg/msg/Nothing')
    definition = message_type('nav_msgs/msg/Odometry').definition
    # The dependencies are appended in rosbag2's 'ros2msg' form.
    assert 'MSG: std_msgs/Header' in definition and 'MSG: geometry_msgs/PoseWithCovariance' in definition


def test_a_type_missing_from_the_rosbags_store_comes_from_the_installed_msg_file(tmp_path):
    """nav_msgs/msg/Goals is newer than rosbags' Jazzy type store: definition from share/nav_msgs/msg,
    hash from the installed .json; rosbags' own RIHS01 of the registered definition must agree."""
    from rosbags.typesys import Stores, get_typestore

    from mecanum_ros_common import msgtypes

    assert 'nav_msgs/msg/Goals' not in get_typestore(Stores.ROS2_JAZZY).fielddefs
    info = message_type('nav_msgs/msg/Goals')
    assert info.definition.startswith('std_msgs/Header header\ngeometry_msgs/PoseStamped[] goals')
    assert 'MSG: geometry_msgs/PoseStamped' in info.definition
    assert info.rihs01 == msgtypes._typestore().hash_rihs01('nav_msgs/msg/Goals')
    bag = write_bag(tmp_path / 'goals',
                    [BagMessage('/goals', info.name, 1, serialize_message(import_message(info.name)()))])
    assert bag_topics(bag) == {'/goals': 'nav_msgs/msg/Goals'}


