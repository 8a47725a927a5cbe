"""Reference trajectories: analytic derivatives, rest at both ends, timed paths."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_control.trajectories import BUILTIN, SplineTrajectory, builtin

names = st.sampled_from(BUILTIN)
speeds = st.floats(0.5, 2.0)
fractions = st.floats(0.02, 0.98)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(names, speeds, fractions)
def test_velocity_and_acceleration_are_the_derivatives(name, speed, fraction):
    trajectory = builtin(name, speed)
    t, h = fraction * trajectory.duration, 1e-5
    around = trajectory.sample([t - h, t, t + h])
    np.testing.assert_allclose(around.velocity[1], (around.pose[2] - around.pose[0]) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(around.acceleration[1], (around.velocity[2] - around.velocity[0]) / (2 * h),
                               atol=1e-4)


@pytest.mark.parametrize('name', BUILTIN)
def test_every_builtin_starts_at_the_origin_and_at_rest_and_ends_at_rest(name):
    trajectory = builtin(name)
    ends = trajectory.sample([0.0, trajectory.duration])
    np.testing.assert_allclose(ends.pose[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ends.velocity, 0.0, atol=1e-9)
    np.testing.assert_allclose(ends.acceleration, 0.0, atol=1e-9)


def test_square_turns_the_heading_90_degrees_per_side():
    square = builtin('square')
    corners = square.sample(np.arange(5) * square.segment_time).pose
    np.testing.assert_allclose(corners[:, :2], [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], atol=1e-12)
    np.testing.assert_allclose(np.diff(corners[:, 2]), np.pi / 2)


def test_unknown_name_lists_the_choices():
    with pytest.raises(KeyError, match='figure_eight'):
        builtin('spiral')


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.1, 3.1)), min_size=2, max_size=8),
       st.floats(0.5, 3.0))
def test_a_timed_path_passes_its_poses_and_rests_at_its_ends(poses, step):
    t = 10.0 + step * np.arange(len(poses))
    path = SplineTrajectory(t, poses)
    ref = path.sample(t - t[0])
    np.testing.assert_allclose(ref.pose[:, :2], np.asarray(poses)[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.cos(ref.pose[:, 2]), np.cos(np.asarray(poses)[:, 2]), atol=1e-9)
    np.testing.assert_allclose(ref.velocity[[0, -1]], 0.0, atol=1e-9)
    after = path.sample([path.duration + 1.0])
    np.testing.assert_allclose(after.velocity, 0.0)
    np.testing.assert_allclose(after.pose[0], ref.pose[-1], atol=1e-9)


@pytest.mark.parametrize(('t', 'poses', 'match'), [
    ([0.0], [(0, 0, 0)], 'at least 2'),
    ([0.0, 0.0], [(0, 0, 0), (1, 0, 0)], 'increase'),
    ([0.0, 1.0], [(0, 0, 0), (float('nan'), 0, 0)], 'finite'),
])
def test_a_bad_path_is_refused(t, poses, match):
    with pytest.raises(ValueError, match=match):
        SplineTrajectory(t, poses)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(names, st.floats(-5, 5), st.floats(-5, 5), st.floats(-4, 4), fractions)
def test_an_anchored_trajectory_starts_at_its_pose_and_keeps_its_body_motion(name, x0, y0, psi0, fraction):
    from mecanum_control.trajectories import Anchored

    trajectory = builtin(name)
    moved = Anchored(trajectory, (x0, y0, psi0))
    np.testing.assert_allclose(moved.sample([0.0]).pose[0], (x0, y0, psi0), atol=1e-12)
    t = fraction * trajectory.duration
    # a rigid motion of the whole trajectory leaves the body twist (and so the wheel speeds) alone
    np.testing.assert_allclose(moved.sample([t]).body_twist(), trajectory.sample([t]).body_twist(), atol=1e-9)
