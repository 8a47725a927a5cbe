"""The follower's own stop: the kinematics command core's profile, stepped as the node steps it."""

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
@given(twists, limits, st.lists(st.sampled_from([0.0, 0.001, 0.005, 0.01, 0.02, 0.05]), min_size=1,
                                max_size=8).filter(any))
def test_the_stop_never_reverses_and_stays_within_the_deceleration(start, stop_limits, dts):
    """Steps of any length (a late timer, an e-stop taking over at once: 0 s) shrink each component
    of the twist towards zero, never through it, within the deceleration limit over the step."""
    stop = FollowerStop(start, stop_limits)
    twist, steps = [np.array(start)], []
    while not stop.done and len(steps) < 20_000:
        dt = dts[len(steps) % len(dts)]
        steps.append(dt)
        twist.append(stop.advance(dt))
    assert stop.done
    twist = np.array(twist)
    assert np.all(twist * np.array(start) >= 0.0) and np.all(twist[-1] == 0.0)  # never through zero
    assert np.all(np.diff(np.abs(twist), axis=0) <= 1e-12)  # each component shrinks
    change = -np.diff(twist, axis=0)
    dt = np.array(steps)
    assert np.all(np.hypot(change[:, 0], change[:, 1]) <= stop_limits.linear_decel * dt * (1 + 1e-9) + 1e-12)
    assert np.all(np.abs(change[:, 2]) <= stop_limits.angular_decel * dt * (1 + 1e-9) + 1e-12)
