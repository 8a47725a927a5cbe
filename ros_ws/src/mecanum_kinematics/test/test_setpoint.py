"""The set-point ramp between speed commands (mecanum_kinematics.setpoint), over random command
timings: bursts, even streams, pauses longer than the board's watchdog, reversals."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_kinematics.setpoint import CATCH_UP, MAX_PERIOD, MIN_PERIOD, SetpointRamp

TICK = 0.01  # s: the board's control period
speeds = st.floats(-15.0, 15.0)
commands = st.lists(st.tuples(st.floats(0.0, 0.3), st.tuples(speeds, speeds)), min_size=1, max_size=40)


def _run(start: tuple[float, float], plan: list[tuple[float, tuple[float, float]]], after: float):
    """The ramp from ``start`` with the commands of ``plan`` (wait before each, targets), ticked
    every 10 ms, and ``after`` s of ticks past the last command. Yields, per tick: the set point
    before and after, the target, the bound on its move (the last change's step over the period,
    or what was left over CATCH_UP) and the time since the target last changed."""
    ramp = SetpointRamp(2)
    ramp.start(start, 0.0)
    t, tick, changed = 0.0, TICK, 0.0
    bound = np.zeros(2)
    times = [t := t + wait for wait, _ in plan]
    queue = list(zip(times, [np.array(targets) for _, targets in plan], strict=True))
    while tick <= times[-1] + after:
        while queue and queue[0][0] <= tick:
            now, targets = queue.pop(0)
            step = np.abs(targets - ramp.target)
            left = np.abs(targets - ramp.setpoint)
            ramp.command(targets, now)
            assert MIN_PERIOD <= ramp.period <= MAX_PERIOD
            bound = np.where(step > 0.0, np.maximum(step / ramp.period, left / CATCH_UP), bound)
            changed = now if np.any(step > 0.0) else changed
        before = ramp.setpoint.copy()
        yield before, ramp.step(TICK), ramp.target.copy(), bound.copy(), tick - changed
        tick += TICK


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.tuples(speeds, speeds), commands)
def test_the_set_point_never_passes_the_target_nor_outruns_its_step_and_reaches_it(start, plan) -> None:
    """Any command timing: each tick the set point moves towards the target and never past it, no
    faster than its last change over the period estimate (or than what was left over CATCH_UP), and
    within CATCH_UP of the target's last change it is exactly the target (a stop's 0 is 0)."""
    for before, after, target, bound, since in _run(start, plan, CATCH_UP + 2 * TICK):
        low, high = np.minimum(before, target), np.maximum(before, target)
        assert np.all((after >= low) & (after <= high))
        assert np.all(np.abs(after - before) <= bound * TICK * (1 + 1e-9) + 1e-12)
        if since >= CATCH_UP + TICK:
            assert np.all(after == target)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(2.0, 40.0), st.sampled_from(['samples', 'delivery']),
       st.lists(st.floats(0.0, 1.0), min_size=80, max_size=80))
def test_a_ramp_commanded_unevenly_stays_a_ramp_of_its_slope(slope, how, jitter) -> None:
    """A stop ramp (``slope`` rad/s^2 from 12 rad/s) commanded at 50 Hz either way a loaded host
    sends it: each command the ramp at its own instant 5-35 ms after the last ('samples', as
    kinematics_node's late ticks), or sent every 20 ms and delivered 0-30 ms late in order
    ('delivery'). The set point's slope over any 20 ms stays within 30 % of the ramp's (a command
    bunched onto the one before while the set point catches up adds a period's step over CATCH_UP,
    25 %; taken as steps, two commands in one 10 ms period are twice the slope), and it ends at 0."""
    plan, sent, last = [], 0.0, 0.0
    for k in range(round(12.0 / slope / 0.005) + 5):  # to 0 and on, at the shortest intervals
        u = jitter[k % len(jitter)]
        if how == 'samples':
            sent += 0.005 + 0.03 * u
            arrival = sent
        else:
            sent = 0.02 * (k + 1)
            arrival = max(last, sent + 0.03 * u)
        plan.append((arrival - last, (max(0.0, 12.0 - slope * sent),) * 2))
        last = arrival
    points = [after[0] for _, after, _, _, _ in _run((12.0, 12.0), plan, 1.0)]
    mean = -(np.array(points[2:]) - np.array(points[:-2])) / (2 * TICK)
    assert np.max(mean) <= 1.3 * slope
    assert points[-1] == 0.0
