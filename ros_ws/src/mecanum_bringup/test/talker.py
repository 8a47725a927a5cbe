"""Test helper process: publishes numbered Twist, Odometry (best effort) and DiagnosticArray messages."""

import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.qos import qos_profile_sensor_data


def main() -> None:
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    # Subscribers to wait for per topic (e.g. the recorder, plus a test probe on cmd_vel).
    wanted = {'cmd_vel': int(sys.argv[2]) if len(sys.argv) > 2 else 1, 'odom': 1, 'diag': 1}
    rclpy.init()
    node = rclpy.create_node('talker')
    twist = node.create_publisher(Twist, 'cmd_vel', 10)
    odom = node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
    diag = node.create_publisher(DiagnosticArray, 'diag', 10)
    state = {'k': 0}

    def tick() -> None:
        k = state['k']
        if k >= count:
            return
        # Start only once someone listens on every topic, so the recording sees message 0.
        publishers = {'cmd_vel': twist, 'odom': odom, 'diag': diag}
        if k == 0 and any(publishers[t].get_subscription_count() < n for t, n in wanted.items()):
            return
        msg = Twist()
        msg.linear.x = float(k)
        msg.angular.z = -0.5 * k
        twist.publish(msg)
        o = Odometry()
        o.header.frame_id = 'odom'
        o.pose.pose.position.y = 0.01 * k
        odom.publish(o)
        d = DiagnosticArray()
        d.status.append(DiagnosticStatus(name=f'status {k}', message='ünïcode ok'))
        diag.publish(d)
        state['k'] = k + 1

    node.create_timer(0.02, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
