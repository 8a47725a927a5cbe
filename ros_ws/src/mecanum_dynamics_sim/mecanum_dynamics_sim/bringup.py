"""sim_stack: kinematics_node and sim_node in one process, so that cmd_vel drives the simulated vehicle.

    sim_stack [--ros-args -r __ns:=/robot1 -p rho_front:=0.15 ...]

cmd_vel -> kinematics_node -> wheel_commands -> sim_node -> odom, ground_truth, joint_states, /clock.
Both nodes share the process's arguments (namespace, remappings, parameters: vehicle geometry
parameters reach both nodes, so they agree). The kinematics node's own odometry is switched off
(``publish_odom:=false``): the simulator publishes ``odom`` from its encoders.
"""

from __future__ import annotations

import rclpy
from mecanum_kinematics.node import KinematicsNode, run_until_shutdown
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from .node import SimNode, interruptible


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    kinematics = KinematicsNode(parameter_overrides=[Parameter('publish_odom', value=False)])
    sim = SimNode()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(kinematics)
    executor.add_node(sim)
    run_until_shutdown(interruptible(executor.spin), kinematics.publish_zero)


if __name__ == '__main__':
    main()
