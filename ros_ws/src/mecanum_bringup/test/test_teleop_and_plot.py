"""The scripted teleop (ideal poses from the SE(2) exponential) and the path PNG."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry

from mecanum_bringup.pathplot import Path2D, path_from_messages, plot_paths
from mecanum_bringup.teleop_script import (
    THESIS_SIMPLE_TRAJECTORIES,
    Segment,
    command_at,
    ideal_poses,
    samples,
    total_duration,
)
from mecanum_kinematics import MecanumGeometry


def test_script_is_the_thesis_simple_trajectories_and_ends_stopped():
    names = [s.name for s in THESIS_SIMPLE_TRAJECTORIES]
    assert names[0] == 'forward' and 'left strafe' in names and names[-1] == 'stop'
    assert any(s.vx > 0 and s.vy > 0 for s in THESIS_SIMPLE_TRAJECTORIES)  # diagonal
    assert any(s.wz != 0 and s.vx == s.vy == 0 for s in THESIS_SIMPLE_TRAJECTORIES)  # rotation about C
    last = list(samples(THESIS_SIMPLE_TRAJECTORIES, 20.0))[-1]
    assert last[1] == (0.0, 0.0, 0.0)
    assert command_at(THESIS_SIMPLE_TRAJECTORIES, 1e6) == (0.0, 0.0, 0.0)


def test_script_stays_below_the_120_rpm_wheel_limit():
    geometry = MecanumGeometry()
    for s in THESIS_SIMPLE_TRAJECTORIES:
        assert np.max(np.abs(geometry.inverse(s.vx, s.vy, s.wz))) < 120 * 2 * math.pi / 60


def test_ideal_poses_of_the_script():
    poses = ideal_poses(THESIS_SIMPLE_TRAJECTORIES)
    np.testing.assert_allclose(poses[0], (0.9, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(poses[1], (0.9, 0.9, 0.0), atol=1e-12)
    np.testing.assert_allclose(poses[2], (1.5, 1.5, 0.0), atol=1e-12)
    np.testing.assert_allclose(poses[3], (1.5, 1.5, 2.4), atol=1e-12)  # rotation about C: no translation
    assert poses[4] == poses[3]


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-2, 2), st.floats(0.1, 5))
def test_ideal_pose_equals_fine_euler_integration(vx, vy, wz, duration):
    x, y, yaw = ideal_poses([Segment('s', vx, vy, wz, duration)])[-1]
    n = 20000
    dt = duration / n
    ex = ey = eyaw = 0.0
    for _ in range(n):
        mid = eyaw + 0.5 * wz * dt  # midpoint rule: second order
        ex += (vx * math.cos(mid) - vy * math.sin(mid)) * dt
        ey += (vx * math.sin(mid) + vy * math.cos(mid)) * dt
        eyaw += wz * dt
    assert (x, y, yaw) == pytest.approx((ex, ey, eyaw), abs=1e-6)


def test_total_duration():
    assert total_duration(THESIS_SIMPLE_TRAJECTORIES) == 15.0


def test_path_from_odometry_messages_and_png(tmp_path):
    msgs = []
    for k in range(50):
        o = Odometry()
        o.pose.pose.position.x = 0.02 * k
        yaw = 0.1 * k
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        msgs.append((k * 10_000_000, o))
    path = path_from_messages(msgs)
    assert path.final == pytest.approx((0.98, 0.0, 4.9))  # yaw unwrapped past pi
    assert path.length == pytest.approx(0.98)
    assert path.at(0.245)[0] == pytest.approx(0.49)
    png = plot_paths([('a', path), ('b', Path2D(path.t, path.x, path.y + 0.1, path.yaw))],
                     tmp_path / 'p.png', 'test', marks=[('start', 0.0)])
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
