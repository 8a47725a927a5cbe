"""The shared message builder (node and mocap_to_bag): topics, no pose for untracked bodies, /tf."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mocap_bridge import messages
from mocap_bridge.dtrack import format_frame, parse_frame
from mocap_bridge.messages import MessageBuilder, cloud_points

FRAME = parse_frame(format_frame(
    4, 12.0, bodies=[(0, 1.0, np.array([1.0, 2.0, 3.0]), np.eye(3)), (1, -1.0, None, None),
                     (5, 0.9, np.array([-1.0, 0.0, 0.5]), np.diag([-1.0, -1.0, 1.0]))],
    markers=[(3, 1.0, np.array([0.1, 0.2, 0.3]))]))


def test_topics_and_untracked_bodies():
    builder = MessageBuilder({0: 'chair', 1: 'hand_left'}, 'room', vehicle='chair', publish_tf=False)
    assert set(builder.topics()) == {'mocap/chair/pose', 'mocap/hand_left/pose', 'mocap/bodies',
                                     'mocap/markers', 'mocap/vehicle/odom'}
    out = dict(builder.build_frame(100.5, FRAME))
    assert 'mocap/hand_left/pose' not in out  # not tracked: no message at all
    assert out['mocap/chair/pose'].header.frame_id == 'room'
    stamp = out['mocap/chair/pose'].header.stamp
    assert (stamp.sec, stamp.nanosec) == (100, 500_000_000)
    bodies = out['mocap/bodies']
    assert [p.position.x for p in bodies.poses] == [1.0, -1.0]  # tracked ids 0 and 5 (unnamed)
    assert bodies.poses[1].orientation.z == 1.0  # 180 deg about z
    ids, xyz = cloud_points(out['mocap/markers'])
    assert ids.tolist() == [3]
    np.testing.assert_allclose(xyz, [[0.1, 0.2, 0.3]], atol=1e-7)
    odom = out['mocap/vehicle/odom']
    assert odom.child_frame_id == 'base_link' and odom.twist.covariance[0] == -1.0  # first sample


def test_tf_when_tf2_msgs_exists(monkeypatch):
    class FakeTFMessage:
        def __init__(self, transforms):
            self.transforms = transforms

    monkeypatch.setattr(messages, 'TFMessage', FakeTFMessage)
    monkeypatch.setattr(messages, 'TF_AVAILABLE', True)
    builder = MessageBuilder({0: 'chair', 5: 'wheel_left'}, 'mocap')
    assert builder.topics()['/tf'] is FakeTFMessage
    tf = dict(builder.build_frame(1.0, FRAME))['/tf']
    assert [t.child_frame_id for t in tf.transforms] == ['mocap/chair', 'mocap/wheel_left']
    assert tf.transforms[0].header.frame_id == 'mocap'
    assert (tf.transforms[0].transform.translation.x, tf.transforms[0].transform.translation.z) == (1.0, 3.0)


def test_6di_hybrid_bodies_are_published_by_their_own_names_and_can_be_the_vehicle():
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    frame = parse_frame(format_frame(
        7, 3.0, bodies=[(0, 1.0, np.array([1.0, 0.0, 0.0]), np.eye(3))],
        hybrids=[(0, 2, 0.1, np.array([0.5, 0.25, 0.1]), rot), (1, 0, 0.0, None, None),
                 (2, 1, 0.2, np.array([9.0, 9.0, 9.0]), np.eye(3))]))
    assert frame.hybrid_tracked.tolist() == [True, False, True]
    builder = MessageBuilder({0: 'chair'}, vehicle='wheel_hub', publish_tf=False,
                             hybrid_names={0: 'wheel_hub', 1: 'glove'})
    assert {'mocap/wheel_hub/pose', 'mocap/glove/pose'} <= set(builder.topics())
    out = dict(builder.build_frame(1.0, frame))
    hub = out['mocap/wheel_hub/pose'].pose  # 6di id 0, not the 6d body 0 ('chair')
    assert (hub.position.x, hub.position.y, hub.position.z) == (0.5, 0.25, 0.1)
    np.testing.assert_allclose([hub.orientation.z, hub.orientation.w], [np.sqrt(0.5)] * 2, atol=1e-12)
    assert out['mocap/chair/pose'].pose.position.x == 1.0
    assert 'mocap/glove/pose' not in out  # 6di state 0: not tracked
    assert len(out['mocap/bodies'].poses) == 1  # mocap/bodies stays the 6d bodies (index = 6d id)
    assert out['mocap/vehicle/odom'].pose.pose.position.x == 0.5


def _frames(count: int) -> list:
    """A vehicle (id 0) and a named body (id 5) moving, two unnamed bodies, markers; bodies that
    are untracked in some frames (the reused poses change places in mocap/bodies)."""
    out = []
    for k in range(count):
        a = 0.1 * k
        rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        out.append(parse_frame(format_frame(
            k, 10.0 + k / 100, bodies=[(0, 1.0 if k % 4 != 3 else -1.0, np.array([0.01 * k, 0.0, 0.2]), rz),
                                       (2, 1.0 if k % 2 else -1.0, np.array([1.0, 2.0, 0.1]), np.eye(3)),
                                       (4, 0.8, np.array([0.5, 0.5, 0.1 * k]), rz),
                                       (5, 0.9 if k % 3 else -1.0, np.array([-1.0, 0.0, 0.5]), rz.T)],
            markers=[(3, 1.0, np.array([0.1, 0.2, 0.3]))])))
    return out


@settings(max_examples=40)
@given(st.lists(st.sets(st.sampled_from(sorted(MessageBuilder({0: 'chair', 5: 'hand'}, vehicle='chair')
                                                .topics()))), min_size=8, max_size=8))
def test_topics_left_out_change_no_message_of_the_others(wanted_per_frame):
    """The node builds only the topics with subscribers, into reused Pose objects: what it does build
    equals the full build, also for the vehicle odometry after frames in which nobody wanted it (the
    twist filter steps) and for bodies that were untracked or unwanted in the frame before."""
    full = MessageBuilder({0: 'chair', 5: 'hand'}, vehicle='chair')
    part = MessageBuilder({0: 'chair', 5: 'hand'}, vehicle='chair', reuse_poses=True)  # as the node
    for k, (frame, wanted) in enumerate(zip(_frames(8), wanted_per_frame, strict=True)):
        everything = full.build_frame(k / 100, frame)
        some = part.build_frame(k / 100, frame, wanted)
        assert some == [(topic, msg) for topic, msg in everything if topic in wanted]  # field by field
