"""nav_msgs/Odometry and the odom -> base_link transform: the glue every odom-publishing node shares
(kinematics_node, sim_node, driver_node)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.node import Node

try:  # TF needs tf2_msgs, which a stock Jazzy install has and the PyPI wheels do not.
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the installation
    TFMessage = None


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def odometry_message(stamp: Time, frame_id: str, child_frame_id: str, x: float, y: float, yaw: float,
                     vx: float, vy: float, wz: float,
                     pose_covariance_diagonal: Sequence[float] | None = None,
                     twist_covariance_diagonal: Sequence[float] | None = None) -> Odometry:
    """A planar pose in ``frame_id`` and a body twist in ``child_frame_id`` (REP-105)."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(x)
    msg.pose.pose.position.y = float(y)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(float(yaw))
    msg.twist.twist.linear.x = float(vx)
    msg.twist.twist.linear.y = float(vy)
    msg.twist.twist.angular.z = float(wz)
    if pose_covariance_diagonal is not None:
        msg.pose.covariance = np.diag(pose_covariance_diagonal).ravel().tolist()
    if twist_covariance_diagonal is not None:
        msg.twist.covariance = np.diag(twist_covariance_diagonal).ravel().tolist()
    return msg


class OdometryPublisher:
    """Publishes odom on ``topic`` and, where tf2_msgs exists, the same pose on /tf."""

    def __init__(self, node: Node, topic: str = 'odom', depth: int = 10) -> None:
        self.odom_pub = node.create_publisher(Odometry, topic, depth)
        self.tf_pub = None
        if TFMessage is not None:
            self.tf_pub = node.create_publisher(TFMessage, '/tf', depth)
        else:
            node.get_logger().info('tf2_msgs is not installed: odom is published without TF')

    def publish(self, msg: Odometry, publish_tf: bool = True) -> None:
        self.odom_pub.publish(msg)
        if self.tf_pub is None or not publish_tf:
            return
        transform = TransformStamped()
        transform.header = msg.header
        transform.child_frame_id = msg.child_frame_id
        transform.transform.translation.x = msg.pose.pose.position.x
        transform.transform.translation.y = msg.pose.pose.position.y
        transform.transform.rotation = msg.pose.pose.orientation
        self.tf_pub.publish(TFMessage(transforms=[transform]))
