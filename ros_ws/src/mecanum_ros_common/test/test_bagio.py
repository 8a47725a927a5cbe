"""Writing and reading bags (rosbag2 v9 metadata, both storages) and message types by name."""

from __future__ import annotations

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from mecanum_ros_common.bagcheck import twist_cdr
from mecanum_ros_common.bagio import (
    BagError,
    BagMessage,
    BagWriter,
    MatchingQos,
    bag_topics,
    make_qos,
    matching_qos,
    read_bag,
    recorded_qos,
    write_bag,
)
from mecanum_ros_common.msgtypes import import_message, message_type, split_type

TWIST = 'geometry_msgs/msg/Twist'


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_written_bag_reads_back_and_has_v9_metadata(tmp_path, storage):
    messages = [BagMessage('/cmd_vel', TWIST, 1_000_000_000 + k * 10_000_000, twist_cdr(k))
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




EXISTING = {
    'an empty directory': lambda path: path.mkdir(),
    'a file': lambda path: path.write_text('not a bag'),
    'a finished bag': lambda path: write_bag(path, [BagMessage('/cmd_vel', TWIST, 1, twist_cdr(1.0))]),
}


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('existing', sorted(EXISTING))
def test_a_bag_is_never_written_over_anything_that_exists(tmp_path, storage, existing):
    """FileExistsError (what callers such as mocap_to_bag catch) and BagError; nothing touched."""
    path = tmp_path / 'bag'
    EXISTING[existing](path)
    before = sorted((p.relative_to(tmp_path), p.stat().st_mtime_ns, p.stat().st_size)
                    for p in [path, *path.rglob('*')])
    with pytest.raises(FileExistsError, match='exists already') as error:
        BagWriter(path, storage)
    assert isinstance(error.value, BagError)
    assert sorted((p.relative_to(tmp_path), p.stat().st_mtime_ns, p.stat().st_size)
                  for p in [path, *path.rglob('*')]) == before


POLICIES = st.tuples(st.sampled_from([0, 1, 2, 3]), st.sampled_from([0, 1, 2, 3]))


@given(offered=st.lists(POLICIES, max_size=5))
def test_the_matching_qos_takes_every_offered_profile_from_rclpy_and_from_a_bag_alike(offered):
    """Best effort when any publisher is (a reliable reader would miss it), transient local only
    when every publisher is; rclpy's profiles and the bag's entries give the same answer."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from_rclpy = [QoSProfile(depth=10, reliability=ReliabilityPolicy(r), durability=DurabilityPolicy(d))
                  for r, d in offered]
    from_bag = [make_qos(reliability=r, durability=d) for r, d in offered]
    expected = MatchingQos(best_effort=any(r == 2 for r, _ in offered),
                           transient_local=bool(offered) and all(d == 1 for _, d in offered))
    assert matching_qos(from_rclpy) == matching_qos(from_bag) == expected


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_the_recorded_qos_comes_back_from_the_bag(tmp_path, storage):
    with BagWriter(tmp_path / 'bag', storage) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry', [make_qos(reliability=1), make_qos(reliability=2)])
        writer.add_topic('/map', 'nav_msgs/msg/Odometry', [make_qos(durability=1)])
        writer.add_topic('/cmd_vel', TWIST)
    assert recorded_qos(tmp_path / 'bag') == {
        '/odom': MatchingQos(best_effort=True, transient_local=False),
        '/map': MatchingQos(best_effort=False, transient_local=True),
        '/cmd_vel': MatchingQos(best_effort=False, transient_local=False)}
