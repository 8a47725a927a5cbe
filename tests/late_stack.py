"""Test helper process: a stack whose publisher exists long before it runs, as sim_node's does
while its first tick compiles the simulator's kernels.

    late_stack.py STALL_S

Subscribes to cmd_vel (best effort, as kinematics_node) and publishes one JointState on
wheel_commands at construction, stands still STALL_S seconds, prints ``streaming <wall ns>`` and
then publishes at 50 Hz until stopped."""

import sys
import time

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import ExternalShutdownException
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState


def main() -> None:
    stall = float(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('late_stack')
    wheels = node.create_publisher(JointState, 'wheel_commands', 10)
    node.create_subscription(Twist, 'cmd_vel', lambda _msg: None, qos_profile_sensor_data)
    wheels.publish(JointState(velocity=[0.0] * 4))
    time.sleep(stall)
    print(f'streaming {time.time_ns()}', flush=True)
    node.create_timer(0.02, lambda: wheels.publish(JointState(velocity=[0.0] * 4)))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
