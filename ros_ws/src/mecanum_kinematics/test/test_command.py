"""The command core without DDS: rejection, timeout, staleness, the ramp, the stop profile, e-stop."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_kinematics.command import (
    CommandCore,
    CommandLimits,
    StopLimits,
    StopProfile,
    WheelStop,
    stop_parameter_specs,
)
from mecanum_kinematics.geometry import MecanumGeometry
from mecanum_kinematics.limits import PARAMETER_RANGES
from mecanum_ros_common.parameter_spec import defaults

PERIOD = 0.02
LIMITS = CommandLimits()
speeds = st.floats(-1.2, 1.2)
twists = st.tuples(speeds, speeds, st.floats(-3.0, 3.0))
STOPS = ('timeout', 'zero', 'non-finite', 'absurd', 'e_stop')


def fields(vx=0.0, vy=0.0, wz=0.0):
    return (vx, vy, 0.0, 0.0, 0.0, wz)


def drive(core, twist, seconds, t=0.0, period=PERIOD):
    """Command ``twist`` every step for ``seconds``; returns the time after."""
    for _ in range(round(seconds / period)):
        core.command(fields(*twist), t)
        core.step(t, period)
        t += period
    return t


def trigger(core, how, t):
    if how == 'zero':
        core.command(fields(), t)
    elif how == 'non-finite':
        assert core.command(fields(math.nan), t) == 'non-finite value'
    elif how == 'absurd':
        assert 'absurd' in core.command(fields(50.0), t)
    elif how == 'e_stop':
        core.e_stop()
    # 'timeout': nothing comes; the steps below judge it


def stop_trace(core, how, t, steps, period=PERIOD):
    """The twists sent from the stop's start on (the twist before first), with the step lengths;
    before a timeout the last command is still followed."""
    trace, dts = [], []
    trigger(core, how, t)
    for dt in steps:
        t += dt
        core.judge_timeout(t)
        if core.stopping and not trace:
            trace.append(core.current)
        core.step(t, period)
        if trace:
            trace.append(core.current)
            dts.append(dt)
    return np.array(trace or [core.current]), np.array(dts)


def check_stop(trace, dts, limits: StopLimits, jerk_too: bool) -> None:
    if len(dts) == 0:  # no stop ran: it was at rest
        assert np.all(trace == 0.0)
        return
    start = trace[0]
    for i in range(3):  # each component monotonically towards zero, never through it
        values = trace[:, i] * math.copysign(1.0, start[i]) if start[i] else trace[:, i]
        assert np.all(values >= -1e-12), f'component {i} reversed'
        assert np.all(np.diff(np.abs(trace[:, i])) <= 1e-12), f'component {i} grew'
    step = np.diff(trace, axis=0)  # judged as velocity change (a 1e-12 s step's rate is rounding)
    linear = np.hypot(step[:, 0], step[:, 1])
    assert np.all(linear <= limits.linear_decel * dts * (1 + 1e-9) + 1e-12)
    assert np.all(np.abs(step[:, 2]) <= limits.angular_decel * dts * (1 + 1e-9) + 1e-12)
    change = step / dts[:, None]
    if jerk_too:
        # the deceleration starts from zero and is eased back to zero at standstill
        accel = np.vstack([np.zeros(3), change, np.zeros(3)])
        jerk = np.diff(accel, axis=0) / np.append(dts, dts[-1])[:, None]
        assert np.all(np.hypot(jerk[:, 0], jerk[:, 1]) <= limits.linear_jerk * (1 + 1e-6) + 1e-9)
        assert np.all(np.abs(jerk[:, 2]) <= limits.angular_jerk * (1 + 1e-6) + 1e-9)


@settings(derandomize=True, deadline=None, max_examples=50)
@given(twists, st.sampled_from(STOPS), st.sampled_from([0.005, 0.02, 0.033]))
def test_every_stop_decelerates_within_the_limits_and_never_reverses(twist, how, period):
    core = CommandCore(MecanumGeometry())
    t = drive(core, twist, 2.0, period=period)
    trace, dts = stop_trace(core, how, t - period, [period] * round(8.0 / period), period)
    limits = LIMITS.e_stop if how == 'e_stop' else LIMITS.stop
    check_stop(trace, dts, limits, jerk_too=True)
    assert np.all(trace[-1] == 0.0)  # and it arrives
    assert not core.stopping


@settings(derandomize=True, deadline=None, max_examples=40)
@given(twists, st.sampled_from(STOPS), st.lists(st.floats(0.0, 0.05), min_size=100, max_size=100))
def test_a_stop_on_an_irregular_clock_still_never_reverses_nor_brakes_harder(twist, how, steps):
    core = CommandCore(MecanumGeometry())
    t = drive(core, twist, 2.0)
    trace, dts = stop_trace(core, how, t - PERIOD, steps + [PERIOD] * 300)  # then it must arrive
    assert np.all(trace[-1] == 0.0)
    limits = LIMITS.e_stop if how == 'e_stop' else LIMITS.stop
    # a step is at most two periods long, so the deceleration is judged over what was applied
    applied = np.minimum(dts, 2 * PERIOD)
    assert np.all(trace[1:][applied == 0.0] == trace[:-1][applied == 0.0])  # no time: no change
    check_stop(trace, np.where(applied > 0.0, applied, 1.0), limits, jerk_too=False)


@settings(derandomize=True, deadline=None, max_examples=40)
@given(twists, twists, st.sampled_from(['timeout', 'zero', 'non-finite']),
       st.integers(1, 60))
def test_a_stop_interrupted_by_a_command_then_stopped_again_stays_within_the_limits(
        first, second, how, after):
    core = CommandCore(MecanumGeometry())
    t = drive(core, first, 2.0)
    trigger(core, 'zero', t)
    for _ in range(after):  # part of the stop
        core.step(t, PERIOD)
        t += PERIOD
    t = drive(core, second, 3.0, t)  # a new command ramps from wherever the stop had got to
    trace, dts = stop_trace(core, how, t - PERIOD, [PERIOD] * 400)
    check_stop(trace, dts, LIMITS.stop, jerk_too=True)
    assert np.all(trace[-1] == 0.0)


@settings(derandomize=True, deadline=None, max_examples=30)
@given(twists, st.integers(1, 80))
def test_an_e_stop_during_a_stop_brakes_harder_and_still_never_reverses(twist, after):
    core = CommandCore(MecanumGeometry())
    t = drive(core, twist, 2.0)
    trace, dts = stop_trace(core, 'zero', t - PERIOD, [PERIOD] * after)
    core.e_stop()
    more, more_dts = stop_trace(core, 'e_stop', t + (after - 1) * PERIOD, [PERIOD] * 300)
    check_stop(np.vstack([trace, more[1:]]), np.append(dts, more_dts), LIMITS.e_stop, jerk_too=True)
    assert np.all(more[-1] == 0.0)


def test_a_stop_from_half_a_metre_per_second_takes_about_a_second():
    core = CommandCore(MecanumGeometry())
    t = drive(core, (0.5, 0.0, 0.0), 2.0)
    trace, _ = stop_trace(core, 'timeout', t - PERIOD, [PERIOD] * 200)
    assert core.counters.timeouts == 1
    moving = int(np.argmax(trace[:, 0] == 0.0))
    # (after 0.5 s without a command) jerk up to 1 m/s^2 and back: about one second
    assert 0.9 <= moving * PERIOD <= 1.4
    distance = float(np.sum(trace[:, 0]) * PERIOD)
    assert 0.2 <= distance <= 0.8


def test_the_timeout_counts_once_and_only_after_cmd_timeout():
    core = CommandCore(MecanumGeometry())
    assert core.judge_timeout(1.0) is None  # no command yet: nothing to time out
    core.command(fields(0.3), 1.0)
    assert core.judge_timeout(1.0 + LIMITS.cmd_timeout) is None
    assert core.judge_timeout(1.0 + LIMITS.cmd_timeout + 0.01) == pytest.approx(0.51)
    assert core.judge_timeout(3.0) is None
    assert core.counters.timeouts == 1 and core.timed_out


def test_a_stale_stamp_is_refused_and_stops():
    core = CommandCore(MecanumGeometry())
    drive(core, (0.4, 0.0, 0.0), 1.0)
    problem = core.command(fields(0.4), 1.0, stamp_age=0.6)
    assert problem.startswith('stale') and core.stopping
    assert core.command(fields(0.4), 1.0, stamp_age=0.1) is None and not core.stopping


def test_the_e_stop_latches_until_released():
    core = CommandCore(MecanumGeometry())
    t = drive(core, (0.4, 0.0, 0.0), 1.0)
    core.e_stop()
    t = drive(core, (0.4, 0.0, 0.0), 3.0, t)  # commands keep coming: ignored
    assert core.current == (0.0, 0.0, 0.0) and core.e_stopped
    assert core.counters.ignored_in_e_stop == 150 and core.counters.e_stops == 1
    assert core.release_e_stop() and not core.release_e_stop()
    drive(core, (0.4, 0.0, 0.0), 1.0, t)
    assert core.current[0] > 0.3


@settings(derandomize=True, deadline=None, max_examples=100)
@given(twists)
def test_the_float_wheel_map_matches_the_geometry(twist):
    geometry = MecanumGeometry()
    core = CommandCore(geometry, CommandLimits(max_linear_accel=0.0, max_angular_accel=0.0))
    wheels = core.step(0.0, PERIOD) if twist == (0.0, 0.0, 0.0) else None
    core.command(fields(*twist), 0.0)
    wheels = core.step(0.0, PERIOD)
    expected = geometry.inverse(*twist)
    peak = np.max(np.abs(expected))
    if peak > LIMITS.max_wheel_speed:
        expected *= LIMITS.max_wheel_speed / peak
    np.testing.assert_allclose(wheels, expected, atol=1e-12)
    np.testing.assert_allclose(core.current, geometry.forward(wheels), atol=1e-12)


def test_a_profile_from_rest_is_done_at_once():
    profile = StopProfile((0.0, 0.0, 0.0))
    assert profile.advance(PERIOD, StopLimits()) == (0.0, 0.0, 0.0) and profile.done


def test_stop_limits_must_be_positive():
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            StopLimits(linear_decel=bad)


@pytest.mark.parametrize(('prefix', 'limits'), [('stop', CommandLimits().stop),
                                               ('e_stop', CommandLimits().e_stop)])
def test_the_stop_parameters_default_to_the_core_s_limits(prefix, limits):
    """One definition of each stop's limits: the specs every node declares and the core's defaults."""
    specs = stop_parameter_specs(e_stop=prefix == 'e_stop')
    assert all(spec.name.startswith(f'{prefix}_') for spec in specs)
    assert StopLimits.from_parameters(defaults(specs), prefix) == limits


def limits_in_range(prefix: str = 'stop'):
    """StopLimits from anywhere in the parameters' ranges."""
    names = [spec.name.replace('stop', prefix, 1) for spec in stop_parameter_specs()]
    return st.tuples(*(st.floats(PARAMETER_RANGES[n].low, PARAMETER_RANGES[n].high) for n in names)).map(
        lambda values: StopLimits(*values))


wheel_speeds = st.lists(st.floats(-15.0, 15.0), min_size=4, max_size=4)


@settings(derandomize=True, deadline=None, max_examples=120)
@given(wheel_speeds, limits_in_range(), st.sampled_from([0.005, 0.01, 0.02, 0.033]),
       st.booleans())
def test_a_wheel_stop_scales_every_wheel_by_one_factor_within_the_body_limits(start, limits, period,
                                                                              consistent):
    """From any wheel speeds (also ones no rigid twist explains), under any limits in range: no set
    point changes sign or grows, the wheels keep their ratios, the body twist they make decelerates
    within the limits (jerk too), and the stop arrives within its own duration bound."""
    geometry = MecanumGeometry()
    if consistent:  # the wheels of one twist, as a drive that follows kinematics_node has them
        start = list(geometry.inverse(*geometry.forward(start)))
    stop = WheelStop(geometry, start)
    bound = stop.profile.duration_bound(limits, period)
    wheels = [list(stop.wheels)]
    while not stop.done and len(wheels) * period <= bound + 2 * period:
        wheels.append(stop.advance(period, limits))
    wheels = np.array(wheels)
    assert stop.done and np.all(wheels[-1] == 0.0)
    sign = np.sign(start)
    assert np.all(wheels * sign >= 0.0), 'a wheel reversed'
    assert np.all(wheels[:, sign == 0.0] == 0.0)
    assert np.all(np.diff(np.abs(wheels), axis=0) <= 1e-12), 'a wheel sped up'
    moving = np.abs(np.asarray(start)) > 0.0
    if moving.any():  # one factor for all four
        ratios = wheels[:, moving] / np.asarray(start)[moving]
        np.testing.assert_allclose(ratios, ratios[:, :1] * np.ones_like(ratios), rtol=1e-9, atol=1e-12)
    twists = geometry.forward(wheels)
    dts = np.full(len(wheels) - 1, period)
    check_stop(twists, dts, limits, jerk_too=False)
    # the jerk, from the drive at speed on, up to the arrival: its last step (from a scale under
    # FINISHED, a micrometre per second at 1 m/s) ends the stop within the deceleration limit only
    accel = np.vstack([np.zeros(3), np.diff(twists, axis=0)[:-1] / period])
    jerk = np.diff(accel, axis=0) / period
    assert np.all(np.hypot(jerk[:, 0], jerk[:, 1]) <= limits.linear_jerk * (1 + 1e-6) + 1e-9)
    assert np.all(np.abs(jerk[:, 2]) <= limits.angular_jerk * (1 + 1e-6) + 1e-9)


def test_a_wheel_stop_from_rest_is_done_at_once_and_bad_speeds_are_refused():
    stop = WheelStop(MecanumGeometry(), [0.0] * 4)
    assert stop.done and stop.advance(PERIOD, StopLimits()) == [0.0] * 4
    for bad in ([math.nan, 0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [math.inf] * 4):
        with pytest.raises(ValueError):
            WheelStop(MecanumGeometry(), bad)


def test_wheels_that_fight_each_other_are_ramped_down_too():
    """Wheel speeds with no rigid twist (a lifted vehicle run open loop): not stepped to zero."""
    geometry = MecanumGeometry()
    null = geometry.residual([1.0, 0.0, 0.0, 0.0])  # wheel speeds no twist explains
    fighting = list(5.0 * null / np.max(np.abs(null)))
    assert np.allclose(geometry.forward(fighting), 0.0, atol=1e-9)
    stop = WheelStop(geometry, fighting)
    first = stop.advance(PERIOD, StopLimits())
    assert 4.9 < abs(first[0]) < 5.0 and not stop.done


# --- the approach to a command (from rest or between speeds) ------------------------------------
def reachable(core, twist):
    """``twist`` scaled into the wheel limit, where an approach to it ends."""
    _, factor = core.wheel_map.wheels(twist, core.limits.max_wheel_speed)
    return np.array(twist) * factor


def approach_trace(core, target, t, steps, period=PERIOD):
    """The twists sent while ``target`` is commanded every step (the twist before first)."""
    trace = [core.current]
    for dt in steps:
        t += dt
        core.command(fields(*target), t)
        core.step(t, period)
        trace.append(core.current)
    return np.array(trace)


def check_approach(trace, dts, goal, limits: CommandLimits, jerk_too: bool) -> None:
    """Within the acceleration (and jerk) limits, each component monotonically towards ``goal`` and
    never beyond it, and there at the end."""
    start = trace[0]
    for i in range(3):
        toward = math.copysign(1.0, goal[i] - start[i]) if goal[i] != start[i] else 0.0
        assert np.all(np.diff(trace[:, i]) * toward >= -1e-12), f'component {i} turned back'
        if toward:
            assert np.all((trace[:, i] - goal[i]) * toward <= 1e-12), f'component {i} passed the goal'
        else:
            assert np.all(np.abs(trace[:, i] - goal[i]) <= 1e-12), f'component {i} moved'
    np.testing.assert_allclose(trace[-1], goal, atol=1e-12)
    step = np.diff(trace, axis=0)
    assert np.all(np.hypot(step[:, 0], step[:, 1]) <= limits.max_linear_accel * dts * (1 + 1e-9) + 1e-12)
    assert np.all(np.abs(step[:, 2]) <= limits.max_angular_accel * dts * (1 + 1e-9) + 1e-12)
    if jerk_too:  # the acceleration builds up from zero and is eased back to zero at the goal
        accel = np.vstack([np.zeros(3), step / dts[:, None], np.zeros(3)])
        jerk = np.diff(accel, axis=0) / np.append(dts, dts[-1])[:, None]
        assert np.all(np.hypot(jerk[:, 0], jerk[:, 1]) <= limits.max_linear_jerk * (1 + 1e-6) + 1e-9)
        assert np.all(np.abs(jerk[:, 2]) <= limits.max_angular_jerk * (1 + 1e-6) + 1e-9)


@settings(derandomize=True, deadline=None, max_examples=60)
@given(twists, twists, st.sampled_from([0.005, 0.02, 0.033]))
def test_every_approach_to_a_command_stays_within_the_acceleration_and_jerk_limits_and_never_passes_it(
        first, second, period):
    """From rest or a settled speed to any other (the wheel limit scales it into reach): before the
    jerk limit the ramp stepped its acceleration from 0 to the limit and back in one step."""
    core = CommandCore(MecanumGeometry())
    t = drive(core, first, 5.0, period=period)
    assert core.approach is None  # settled
    steps = [period] * round(6.0 / period)
    trace = approach_trace(core, second, t - period, steps, period)
    check_approach(trace, np.array(steps), reachable(core, second), LIMITS, jerk_too=True)


@settings(derandomize=True, deadline=None, max_examples=40)
@given(twists, twists, st.lists(st.floats(0.0, 0.05), min_size=100, max_size=100))
def test_an_approach_on_an_irregular_clock_still_keeps_the_acceleration_limit_and_the_goal(
        first, second, steps):
    core = CommandCore(MecanumGeometry())
    t = drive(core, first, 5.0)
    trace = approach_trace(core, second, t - PERIOD, steps + [PERIOD] * 300)
    applied = np.minimum(np.array(steps + [PERIOD] * 300), 2 * PERIOD)  # at most two periods a step
    check_approach(trace, np.where(applied > 0.0, applied, 1.0), reachable(core, second), LIMITS,
                   jerk_too=False)


def test_a_joystick_that_changes_its_target_every_message_is_followed_promptly():
    """Each new target keeps the acceleration along the way (a restart from zero acceleration at
    every message would have crawled: 2 m/s^3 for 20 ms is 0.8 mm/s)."""
    core = CommandCore(MecanumGeometry())
    t, trace = 0.0, [core.current]
    for k in range(100):  # the stick pushed from 0 to 0.5 m/s over a second, then held
        core.command(fields(0.5 * min(1.0, k / 50.0), 0.1 * min(1.0, k / 50.0)), t)
        core.step(t, PERIOD)
        trace.append(core.current)
        t += PERIOD
    trace = np.array(trace)
    step = np.diff(trace, axis=0)
    assert np.all(np.hypot(step[:, 0], step[:, 1]) <= LIMITS.max_linear_accel * PERIOD * (1 + 1e-9))
    assert np.all(trace[:, 0] <= 0.5 + 1e-12) and np.all(np.diff(trace[:, 0]) >= -1e-12)
    assert trace[75, 0] >= 0.45  # half a second after the stick stopped


def test_without_a_jerk_limit_the_approach_is_the_linear_ramp():
    core = CommandCore(MecanumGeometry(), CommandLimits(max_linear_jerk=0.0, max_angular_jerk=0.0))
    trace = approach_trace(core, (0.4, 0.0, 0.0), 0.0, [PERIOD] * 30)
    np.testing.assert_allclose(trace[1:21, 0], LIMITS.max_linear_accel * PERIOD * np.arange(1, 21))
    assert np.all(trace[21:, 0] == 0.4)


def test_a_command_beyond_the_wheel_limit_is_approached_to_where_the_wheels_can_follow():
    core = CommandCore(MecanumGeometry())
    trace = approach_trace(core, (2.0, 0.0, 0.0), 0.0, [PERIOD] * 200)
    full = LIMITS.max_wheel_speed * MecanumGeometry().wheel_radius
    check_approach(trace, np.full(200, PERIOD), np.array([full, 0.0, 0.0]), LIMITS, jerk_too=True)
