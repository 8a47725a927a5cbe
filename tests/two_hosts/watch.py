"""Robot side's watcher: prints how fast the vehicle goes (one line per message, flushed).

Usage: watch.py TOPIC (nav_msgs/Odometry: the simulator's ground_truth or the driver's odom). The
test process lives in neither namespace, so it reads the vehicle's state from this output.
"""

import math
import sys

import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('robot_watch')

    def show(msg: Odometry) -> None:
        twist = msg.twist.twist
        print(f'speed {math.hypot(twist.linear.x, twist.linear.y):.4f}', flush=True)

    node.create_subscription(Odometry, sys.argv[1], show, 10)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
