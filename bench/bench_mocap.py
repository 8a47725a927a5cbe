"""Benchmark of the mocap bridge (not a test): DTrack2 parse throughput and UDP-in -> publish latency.

1. parse_frame frames/s against bodies and markers per frame, with three baselines measured in the
   same run on the same datagrams: bytes.split() alone (tokenising, no numbers), the parser's Python path
   (what runs without numba) and its reference (per-block, float()) path. The numba compile (or cache
   load) is done before timing. Target: >= 20 000 frames/s at 20 bodies + 50 markers.
2. Latency: mocap_node (a real process, stamp_source=receive) fed by dtrack_sender at 300 Hz with
   20 bodies + 50 markers. UDP in -> published, the target's measure, is the node's own
   /diagnostics percentile from the kernel's arrival stamp of each datagram (SO_TIMESTAMPNS, so the
   wait in the socket buffer counts) to the last publish of its frame. Target: p99 <= 2 ms. A
   subscriber in this process also measures arrival - header.stamp (the same kernel stamp) of
   mocap/bodies: that adds DDS delivery to another process and is printed for information.

Run: ./dev bench   (or .venv/bin/python bench/bench_mocap.py [--no-latency])
"""

from __future__ import annotations

import argparse
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from mocap_bridge import dtrack
from mocap_bridge.dtrack import format_frame, parse_frame, parse_frames
from mocap_bridge.udp import free_udp_port


def datagrams(bodies: int, markers: int, count: int = 64) -> list[bytes]:
    rng = np.random.default_rng(bodies * 1000 + markers)
    out = []
    for k in range(count):
        rows = []
        for i in range(bodies):
            a, b = rng.uniform(-math.pi, math.pi, 2)
            rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
            rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
            rows.append((i, 1.0, rng.uniform(-3, 3, 3), rz @ rx))
        marks = [(j + 1, 1.0, rng.uniform(-3, 3, 3)) for j in range(markers)]
        out.append(format_frame(k, k / 60, bodies=rows, markers=marks, calibrated_bodies=bodies).encode())
    return out


def rate(fn, data: list[bytes], seconds: float = 0.6) -> float:
    """Best of 3 runs of frames/s."""
    best = 0.0
    for _ in range(3):
        n = 0
        start = time.perf_counter()
        while True:
            for d in data:
                fn(d)
            n += len(data)
            elapsed = time.perf_counter() - start
            if elapsed > seconds / 3:
                break
        best = max(best, n / elapsed)
    return best


def batch_rate(data: list[bytes], seconds: float = 0.6) -> float:
    """frames/s of parse_frames over the whole list (a recorded stream), best of 3."""
    best = 0.0
    for _ in range(3):
        n = 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds / 3:
            parse_frames(data)
            n += len(data)
        best = max(best, n / (time.perf_counter() - start))
    return best


def bench_parse() -> None:
    start = time.perf_counter()
    dtrack.warm_up()  # numba compile or cache load: kept out of the per-frame numbers
    state = 'numba-compiled scanner' if dtrack.USE_COMPILED else 'NO numba: Python path only'
    print(f'parse throughput (frames/s; best of 3; {state}, warm-up {time.perf_counter() - start:.2f} s)')
    print(f'{"bodies":>6} {"markers":>7} {"bytes":>6} {"parse_frame":>12} {"parse_frames":>13} '
          f'{"bytes.split":>12} {"python":>8} {"reference":>10} {"split/parse":>11} {"split/batch":>11}')
    for bodies, markers in [(1, 0), (5, 10), (20, 0), (0, 50), (20, 50), (50, 100)]:
        data = datagrams(bodies, markers, 256)
        fast = rate(parse_frame, data)
        batch = batch_rate(data)
        split = rate(bytes.split, data)
        python = rate(dtrack.parse_frame_python, data, 0.3)
        ref = rate(dtrack.parse_frame_reference, data, 0.3)
        print(f'{bodies:6d} {markers:7d} {len(data[0]):6d} {fast:12.0f} {batch:13.0f} {split:12.0f} '
              f'{python:8.0f} {ref:10.0f} {split / fast:11.2f} {split / batch:11.2f}')
        if (bodies, markers) == (20, 50):
            for what, value in (('parse_frame (one datagram)', fast), ('parse_frames (recorded)', batch)):
                verdict = 'meets' if value >= 20_000 else 'BELOW'
                print(f'  -> 20 bodies + 50 markers, {what}: {value:.0f} frames/s ({verdict} the 20 000 '
                      f'target), {split / value:.2f} x the time of bytes.split() alone')


def executable(name: str) -> str:
    candidate = Path(sys.executable).with_name(name)
    return str(candidate) if candidate.exists() else shutil.which(name) or name


def bench_latency(seconds: float = 4.0) -> None:
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(101, 200)))
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    port = free_udp_port()
    node_proc = subprocess.Popen([executable('mocap_node'), '--ros-args', '-p', f'port:={port}',
                                  '-p', 'bind_address:=127.0.0.1', '-p', 'stamp_source:=receive',
                                  '-p', 'diagnostics_period:=0.5'],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    rclpy.init()
    node = rclpy.create_node('bench_mocap_probe')
    arrivals: list[float] = []
    diag: dict[str, str] = {}

    def on_bodies(msg: PoseArray) -> None:
        now = time.time()
        arrivals.append(now - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if 'DTrack2' in status.name:
                diag.clear()
                diag.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(PoseArray, 'mocap/bodies', on_bodies,
                             QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT))
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        deadline = time.monotonic() + 30
        while node.count_publishers('mocap/bodies') == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)  # discovery both ways
        frames = int(300 * seconds)
        subprocess.run([executable('dtrack_sender'), '--port', str(port), '--rate', '300',
                        '--frames', str(frames), '--bodies', '20', '--markers', '50'],
                       check=True, stdout=subprocess.DEVNULL)
        time.sleep(1.5)
        lat = np.array(arrivals[50:]) * 1e3  # skip the warm-up
        print(f'UDP in -> published (300 Hz, 20 bodies + 50 markers, '
              f'{len(arrivals)}/{frames} frames received)')
        if diag:
            p99 = float(diag.get('latency_ms_p99', 'nan'))
            verdict = 'meets' if p99 <= 2.0 else 'ABOVE'
            print(f'  kernel arrival -> published, in mocap_node: p50 {diag.get("latency_ms_p50")} ms, '
                  f'p99 {p99:.3f} ms (last 1000 frames; {verdict} the 2 ms p99 target)')
        if len(lat):
            p50, p99 = np.percentile(lat, [50, 99])
            print(f'  kernel arrival -> subscriber callback in another process (+ DDS): p50 {p50:.3f} ms, '
                  f'p99 {p99:.3f} ms, max {lat.max():.3f} ms')
    finally:
        executor.shutdown()
        os.killpg(node_proc.pid, signal.SIGINT)
        try:
            node_proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(node_proc.pid, signal.SIGKILL)
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--no-latency', action='store_true')
    args = ap.parse_args()
    bench_parse()
    if not args.no_latency:
        bench_latency()


if __name__ == '__main__':
    main()
