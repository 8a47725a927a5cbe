"""The shared message builder (node and mocap_to_bag): topics, no pose for untracked bodies, /tf."""

from __future__ import annotations

import numpy as np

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
