"""System test of the mocap bridge: a recorded DTrack2 stream → the bridge → a bag, judged against the
poses the stream was written from (tests/fixtures/make_fixtures.py: mocap_truth, closed form).

Two routes, both must give every frame's pose of both bodies (positions within 1 µm — the file
holds mm with 6 decimals — and orientations within 1e-6 in quaternion components, up to sign):
- live: mocap_node (UDP) fed by dtrack_sender replaying the file at its recorded 60 Hz, recorded
  with bag_record (its own process);
- offline: mocap_to_bag converts the same file into a bag.
The vehicle body's mocap/vehicle/odom carries the same pose as its mocap/vehicle/pose.
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from syslib import FIXTURES, REPO_ROOT, session, wait_until

from mecanum_bringup.bagio import deserialize_all

sys.path.insert(0, str(FIXTURES))
from make_fixtures import MOCAP_BODIES, MOCAP_FRAMES, mocap_truth

STREAM = FIXTURES / 'mocap_two_bodies.dtrack'
POSE_TOPICS = [f'/mocap/{name}/pose' for name in MOCAP_BODIES]
NAMES = '[' + ','.join(f"'{n}'" for n in MOCAP_BODIES) + ']'


def expected(body: int) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for k in range(MOCAP_FRAMES):
        position, yaw = mocap_truth(k)[body]
        out.append((np.array(position), np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])))
    return out


def assert_poses_equal_the_file(messages: list, body: int) -> None:
    want = expected(body)
    assert len(messages) == len(want), f'{MOCAP_BODIES[body]}: {len(messages)} of {len(want)} frames'
    for k, ((_, msg), (position, quaternion)) in enumerate(zip(messages, want, strict=True)):
        pose = getattr(msg.pose, 'pose', msg.pose)
        got_p = np.array([pose.position.x, pose.position.y, pose.position.z])
        got_q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
        np.testing.assert_allclose(got_p, position, atol=1e-6, err_msg=f'frame {k}')
        if np.dot(got_q, quaternion) < 0:
            got_q = -got_q
        np.testing.assert_allclose(got_q, quaternion, atol=1e-6, err_msg=f'frame {k}')


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    with session(tmp_path_factory.mktemp('mocap')) as (processes, probe, tmp):
        port = free_udp_port()
        processes.start('mocap_node', '--ros-args', '-p', f'port:={port}', '-p', 'bind_address:=127.0.0.1',
                        '-p', f'body_names:={NAMES}', '-p', 'vehicle_body:=vehicle')
        topics = [*POSE_TOPICS, '/mocap/vehicle/odom']
        wait_until(lambda: all(probe.node.count_publishers(t) >= 1 for t in topics), 40, 'mocap_node')
        recorder = processes.start('bag_record', *topics, '-o', str(tmp / 'bag'))
        wait_until(lambda: all(probe.node.count_subscribers(t) >= 1 for t in topics), 40, 'the recorder')
        sender = processes.start('dtrack_sender', '--input', str(STREAM), '--port', str(port), '--rate', '60')
        sender.wait(60)
        assert sender.returncode == 0
        time.sleep(1.0)
        assert processes.stop(recorder) == 0
        return deserialize_all(tmp / 'bag')


@pytest.mark.ros
@pytest.mark.parametrize('body', range(len(MOCAP_BODIES)), ids=MOCAP_BODIES)
def test_live_bridge_publishes_every_pose_of_the_file(live, body):
    assert_poses_equal_the_file(live[POSE_TOPICS[body]], body)


@pytest.mark.ros
def test_live_vehicle_odom_carries_the_vehicle_pose(live):
    assert_poses_equal_the_file(live['/mocap/vehicle/odom'], 0)


def test_offline_conversion_gives_every_pose_of_the_file(tmp_path):
    bag = tmp_path / 'bag'
    result = subprocess.run(
        [str(Path(sys.executable).with_name('mocap_to_bag')), str(STREAM), '-o', str(bag),
         '--names', ','.join(MOCAP_BODIES), '--vehicle', 'vehicle'],
        capture_output=True, text=True, timeout=60, cwd=REPO_ROOT)
    assert result.returncode == 0, result.stderr
    recorded = deserialize_all(bag)
    for body, topic in enumerate(POSE_TOPICS):
        key = topic if topic in recorded else topic.lstrip('/')
        assert_poses_equal_the_file(recorded[key], body)
