"""The follower's own stop: the kinematics command core's profile, its twist and rate consistent."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_control.stopping import FollowerStop
from mecanum_kinematics.command import StopLimits

speeds = st.floats(-1.2, 1.2)
twists = st.tuples(speeds, speeds, st.floats(-2.0, 2.0))
limits = st.builds(StopLimits, st.floats(0.2, 3.0), st.floats(0.5, 6.0), st.floats(0.5, 10.0),
                   st.floats(1.0, 20.0))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(twists, limits, st.sampled_from([0.005, 0.01, 0.02, 0.05]))
def test_the_stop_never_reverses_stays_within_the_deceleration_and_its_rate_is_the_twists_change(
        start, stop_limits, dt):
    stop = FollowerStop(start, stop_limits)
    steps = []
    while not stop.done and len(steps) < 10_000:
        steps.append(stop.advance(dt))
    assert stop.done
    twist = np.array([start] + [t for t, _ in steps])
    rate = np.array([r for _, r in steps]).reshape(-1, 3)
    assert np.all(twist * np.array(start) >= 0.0) and np.all(twist[-1] == 0.0)  # never through zero
    assert np.all(np.diff(np.abs(twist), axis=0) <= 1e-12)  # each component shrinks
    np.testing.assert_allclose(twist[:-1] + rate * dt, twist[1:], atol=1e-9)  # the rate the moments get
    assert np.all(np.hypot(rate[:, 0], rate[:, 1]) <= stop_limits.linear_decel * (1 + 1e-9))
    assert np.all(np.abs(rate[:, 2]) <= stop_limits.angular_decel * (1 + 1e-9))
