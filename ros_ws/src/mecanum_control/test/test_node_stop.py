"""trajectory_follower's stop inside this process, its executor never spun (starved) or its shutdown
stop cut short at once: what it publishes on a wheel-level output. Deterministic: no DDS peer, the
publishers' ``publish`` recorded."""

from __future__ import annotations

import numpy as np
import pytest
from nav_msgs.msg import Odometry

pytestmark = pytest.mark.ros


@pytest.fixture
def follower(request):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from mecanum_control.node import TrajectoryFollower

    rclpy.init(args=['--ros-args', '-p', f'controller:={request.param}', '-p', 'feedback_topic:=fb_stop'])
    node = TrajectoryFollower()
    sent: list[tuple[str, object]] = []
    for pub in (node.effort_pub, node.speed_pub):
        pub.publish = lambda msg, topic=pub.topic_name: sent.append((topic, msg))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    moving = Odometry()
    moving.header.stamp.sec = 1
    moving.pose.pose.orientation.w = 1.0
    moving.twist.twist.linear.x, moving.twist.twist.linear.y = 0.4, 0.1
    node._on_feedback(moving)  # the last feedback: moving (nothing listens: the run has not started)
    yield node, executor, sent
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.mark.parametrize('follower', ['computed_torque', 'computed_torque_speed'], indirect=True)
@pytest.mark.parametrize('cut_short', [False, True])
def test_a_stop_starved_or_cut_short_publishes_only_set_points_along_it_and_ends_on_zero(
        follower, monkeypatch, cut_short):
    """The stop begins (lost feedback) but the executor is starved: its first message is already a
    set point along the vehicle's motion, none a moment (a drive would hold an open-loop braking
    moment past standstill). Then Ctrl-C, its stop played out or cut short at once: the last
    message is zero set points, nothing on the way reverses a wheel."""
    import mecanum_control.node as node_module

    node, executor, sent = follower
    node.begin_stop('no feedback for 0.6 s', abandoned=True)
    assert [topic for topic, _ in sent] == ['/wheel_commands']  # the starved stop: one set point
    if cut_short:
        monkeypatch.setattr(node_module, 'SHUTDOWN_STOP_MAX_S', 0.0)
    node.stop_for_shutdown(executor)
    assert {topic for topic, _ in sent} == {'/wheel_commands'}
    wheels = np.array([msg.velocity for _, msg in sent])
    start = node.vehicle.geometry.inverse(0.4, 0.1, 0.0)
    assert np.all(wheels * np.sign(start) >= 0.0) and np.all(np.abs(wheels) <= np.abs(start) + 1e-9)
    assert np.all(wheels[-1] == 0.0) and len(wheels) > (1 if cut_short else 10)
