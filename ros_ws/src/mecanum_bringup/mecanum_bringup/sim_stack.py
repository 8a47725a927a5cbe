"""sim_stack: kinematics_node and sim_node in one process, so that cmd_vel drives the simulated vehicle.

    sim_stack [--ros-args -r __ns:=/robot1 -p rho_front:=0.15 ...]

cmd_vel -> kinematics_node -> wheel_commands -> sim_node -> odom, ground_truth, joint_states, /clock.
Both nodes share the process's arguments (namespace, remappings, parameters: vehicle geometry
parameters reach both nodes, so they agree). The kinematics node's own odometry is switched off
(``publish_odom:=false``): the simulator publishes ``odom`` from its encoders.

Executor: one SingleThreadedExecutor for both nodes. rclpy 7.1's MultiThreadedExecutor busy-loops
while a callback is queued (ros2/rclpy#1452, fixed by ros2/rclpy#1547, not in the Jazzy wheels):
here it starved kinematics_node's 50 Hz wheel_commands timer down to about 16 Hz while a recorder
was subscribed, so the simulator's command timeout stopped the vehicle between commands. Every
callback of the two nodes is short (the simulator advances one publish period per tick), so one
thread keeps both at their rates.
"""

from __future__ import annotations

from mecanum_dynamics_sim.node import SimNode

from .stacks import run_beside_kinematics


def main(args: list[str] | None = None) -> None:
    run_beside_kinematics(SimNode, 'sim_node', args=args)


if __name__ == '__main__':
    main()
