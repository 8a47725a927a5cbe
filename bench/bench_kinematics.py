"""Benchmark: cmd_vel -> wheel_commands round trip through kinematics_node, against a bare rclpy echo.

Both run as separate processes on the same DDS set-up, both take cmd_vel best effort (the node's
default, so the echo is the same path); this process publishes cmd_vel (reliable) at 100 Hz
and 500 Hz and matches every reply by the value it carries. Prints p50/p99 latency of each, their
ratio (target <= 1.3) and lost messages (target: none at 500 Hz once discovery is done), then the
batch throughput of MecanumGeometry.inverse against a plain per-twist loop.

Run: ./dev bench  (or .venv/bin/python bench/bench_kinematics.py)
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(101, 200)))

import rclpy
from geometry_msgs.msg import Twist
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from mecanum_kinematics import MecanumGeometry

ECHO = '''
import rclpy
import rclpy.executors
from geometry_msgs.msg import Twist
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node('echo')
pub = node.create_publisher(JointState, 'echo/wheel_commands', 100)
def echo(msg):
    out = JointState()
    out.header.stamp = node.get_clock().now().to_msg()
    out.velocity = [msg.linear.x] * 4
    pub.publish(out)
node.create_subscription(Twist, 'echo/cmd_vel', echo,
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
'''
COUNT = {100: 500, 500: 2000}
SCALE = 1e-5  # vx = k * SCALE identifies message k in the reply


def round_trip(node, executor, prefix: str, rate: float, decode) -> tuple[np.ndarray, int]:
    sent: dict[int, float] = {}
    latencies: dict[int, float] = {}

    def on_reply(msg: JointState) -> None:
        k = decode(msg)
        if k in sent and k not in latencies:
            latencies[k] = time.perf_counter() - sent[k]

    qos = QoSProfile(depth=100)
    sub = node.create_subscription(JointState, f'{prefix}/wheel_commands', on_reply, qos)
    pub = node.create_publisher(Twist, f'{prefix}/cmd_vel', qos)
    deadline = time.monotonic() + 20
    while (pub.get_subscription_count() == 0 or node.count_publishers(f'{prefix}/wheel_commands') == 0) \
            and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    for _ in range(20):  # let discovery settle both ways
        executor.spin_once(timeout_sec=0.01)
    count = COUNT[int(rate)]
    period = 1.0 / rate
    start = time.perf_counter()
    for k in range(1, count + 1):
        msg = Twist()
        msg.linear.x = k * SCALE
        target = start + k * period
        while time.perf_counter() < target:
            executor.spin_once(timeout_sec=max(0.0, target - time.perf_counter()))
        sent[k] = time.perf_counter()
        pub.publish(msg)
    drain = time.monotonic() + 2.0
    while len(latencies) < count and time.monotonic() < drain:
        executor.spin_once(timeout_sec=0.01)
    node.destroy_subscription(sub)
    node.destroy_publisher(pub)
    return np.array(sorted(latencies.values())), count - len(latencies)


def main() -> None:
    venv_bin = Path(sys.executable).parent
    geometry = MecanumGeometry()
    radius = geometry.wheel_radius
    children = [
        subprocess.Popen([sys.executable, '-c', ECHO]),
        subprocess.Popen([str(venv_bin / 'kinematics_node'), '--ros-args', '-r', '__ns:=/bench',
                          '-p', 'max_linear_accel:=0.0', '-p', 'max_angular_accel:=0.0',
                          '-p', 'publish_rate:=1.0', '-p', 'cmd_timeout:=100.0'],
                         stdout=subprocess.DEVNULL),
    ]
    rclpy.init()
    node = rclpy.create_node('bench_kinematics')
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    try:
        print(f'{"rate":>6} {"path":>10} {"p50 ms":>8} {"p99 ms":>8} {"lost":>5}')
        for rate in (100.0, 500.0):
            results = {}
            for name, prefix, decode in (
                ('echo', 'echo', lambda m: round(m.velocity[0] / SCALE) if m.velocity else -1),
                ('kinematics', 'bench',
                 lambda m: round(m.velocity[0] * radius / SCALE) if m.velocity else -1),
            ):
                lat, lost = round_trip(node, executor, prefix, rate, decode)
                p50, p99 = np.percentile(lat, 50) * 1e3, np.percentile(lat, 99) * 1e3
                results[name] = (p50, p99)
                print(f'{rate:6.0f} {name:>10} {p50:8.3f} {p99:8.3f} {lost:5d}')
            ratio50 = results['kinematics'][0] / results['echo'][0]
            ratio99 = results['kinematics'][1] / results['echo'][1]
            print(f'{rate:6.0f} ratio kinematics/echo: p50 {ratio50:.2f}, p99 {ratio99:.2f} (target <= 1.3)')
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        for child in children:
            child.terminate()
            child.wait()

    rng = np.random.default_rng(1)
    n = 100_000
    twists = rng.uniform(-1, 1, (n, 3))
    t0 = time.perf_counter()
    batch = geometry.inverse(twists[:, 0], twists[:, 1], twists[:, 2])
    t_batch = time.perf_counter() - t0
    m = 5_000
    t0 = time.perf_counter()
    for row in twists[:m]:
        geometry.inverse(*row)
    t_loop = (time.perf_counter() - t0) * n / m
    assert batch.shape == (n, 4)
    print(f'batch inverse: {n / t_batch:.3g} twists/s; per-twist loop {n / t_loop:.3g} twists/s; '
          f'speed-up {t_loop / t_batch:.0f}x')


if __name__ == '__main__':
    main()
