"""System test of the mocap bridge: a recorded DTrack2 stream → the bridge → a bag, judged against the
poses the stream was written from (tests/fixtures/make_fixtures.py: mocap_truth, closed form).

Two routes, both must give every frame's pose of both bodies (positions within 1 µm — the file
holds mm with 6 decimals — and orientations within 1e-6 in quaternion components, up to sign):
- live: mocap_node (UDP) fed by dtrack_sender replaying the file at its recorded 60 Hz, recorded
  with bag_record (its own process);
- offline: mocap_to_bag converts the same file into a bag.
The vehicle body's mocap/vehicle/odom carries the same pose as its mocap/vehicle/pose.
And a C3D file (three markers, 60 frames, written with the c3d library from closed-form positions):
mocap_to_bag and, live, dtrack_sender --input file.c3d → mocap_node give mocap/markers clouds whose
points are the file's positions within 2e-6 m (float32 metres), every frame, ids 1..3 in label order,
and (offline) the file's labels on mocap/marker_names, once, in id order.
Inputs that give no bag (random bytes as a .dtrack, a truncated C3D): mocap_to_bag exits 2 with one
line naming the file and leaves no bag folder behind.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from syslib import FIXTURES, REPO_ROOT, session, wait_until

from mecanum_ros_common.bagio import deserialize_all
from mocap_bridge.udp import free_udp_port

sys.path.insert(0, str(FIXTURES))
from make_fixtures import C3D_FRAMES, C3D_MARKERS, MOCAP_BODIES, MOCAP_FRAMES, c3d_truth, mocap_truth

STREAM = FIXTURES / 'mocap_two_bodies.dtrack'
C3D = FIXTURES / 'mocap_markers.c3d'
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


def cloud_xyz(msg) -> tuple[np.ndarray, np.ndarray]:
    """(ids, xyz) of a sensor_msgs/PointCloud2 with fields x, y, z (float32) and id (uint32)."""
    fields = {f.name: f.offset for f in msg.fields}
    dtype = np.dtype({'names': ['x', 'y', 'z', 'id'], 'formats': ['<f4', '<f4', '<f4', '<u4'],
                      'offsets': [fields['x'], fields['y'], fields['z'], fields['id']],
                      'itemsize': msg.point_step})
    points = np.frombuffer(bytes(msg.data), dtype=dtype, count=msg.width * msg.height)
    return points['id'].astype(int), np.stack([points['x'], points['y'], points['z']], axis=1).astype(float)


def assert_clouds_equal_the_c3d(messages: list) -> None:
    assert len(messages) == C3D_FRAMES, f'{len(messages)} of {C3D_FRAMES} marker frames'
    for k, (_, msg) in enumerate(messages):
        ids, xyz = cloud_xyz(msg)
        assert list(ids) == [1, 2, 3], f'frame {k}'
        np.testing.assert_allclose(xyz, np.array(c3d_truth(k)), atol=2e-6, err_msg=f'frame {k}')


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


def to_bag(source: Path, bag: Path, *args: str) -> dict:
    result = subprocess.run([str(Path(sys.executable).with_name('mocap_to_bag')), str(source), '-o', str(bag),
                             *args], capture_output=True, text=True, timeout=60, cwd=REPO_ROOT)
    assert result.returncode == 0, result.stderr
    return deserialize_all(bag)


def test_offline_c3d_conversion_gives_every_marker_of_the_file(tmp_path):
    recorded = to_bag(C3D, tmp_path / 'bag')
    assert_clouds_equal_the_c3d(recorded['/mocap/markers'])  # named as bag_record names it
    assert [msg.data.split('\n') for _, msg in recorded['/mocap/marker_names']] == [list(C3D_MARKERS)]


@pytest.mark.parametrize('damage', ['random', 'truncated'])
def test_offline_conversion_of_a_file_that_gives_no_bag_says_why_and_leaves_nothing(tmp_path, damage):
    source = tmp_path / ('run.dtrack' if damage == 'random' else 'cut.c3d')
    source.write_bytes(np.random.default_rng(7).bytes(4000) if damage == 'random'
                       else C3D.read_bytes()[:700])
    result = subprocess.run([str(Path(sys.executable).with_name('mocap_to_bag')), str(source),
                             '-o', str(tmp_path / 'out' / 'bag')], capture_output=True, text=True,
                            timeout=60, cwd=REPO_ROOT)
    assert result.returncode == 2, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith(f'mocap_to_bag: {source}: ') and 'Traceback' not in result.stderr
    out = tmp_path / 'out'
    assert not out.exists() or list(out.iterdir()) == []  # no bag, no hidden staging folder


@pytest.mark.ros
def test_live_c3d_replay_gives_every_marker_of_the_file(tmp_path, processes, ros_probe):
    port = free_udp_port()
    processes.start('mocap_node', '--ros-args', '-p', f'port:={port}', '-p', 'bind_address:=127.0.0.1')
    wait_until(lambda: ros_probe.node.count_publishers('/mocap/markers') >= 1, 40, 'mocap_node')
    recorder = processes.start('bag_record', 'mocap/markers', '-o', str(tmp_path / 'bag'))
    wait_until(lambda: ros_probe.node.count_subscribers('/mocap/markers') >= 1, 40, 'the recorder')
    sender = processes.start('dtrack_sender', '--input', str(C3D), '--port', str(port), '--rate', '60')
    sender.wait(60)
    assert sender.returncode == 0
    time.sleep(1.0)
    assert processes.stop(recorder) == 0
    assert_clouds_equal_the_c3d(deserialize_all(tmp_path / 'bag')['/mocap/markers'])


def test_offline_conversion_gives_every_pose_of_the_file(tmp_path):
    recorded = to_bag(STREAM, tmp_path / 'bag', '--names', ','.join(MOCAP_BODIES), '--vehicle', 'vehicle')
    for body, topic in enumerate(POSE_TOPICS):
        assert_poses_equal_the_file(recorded[topic], body)
