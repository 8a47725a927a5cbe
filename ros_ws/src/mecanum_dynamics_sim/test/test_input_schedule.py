"""sim_node's input schedule as a pure core: events and times are arguments, the plant a stand-in
that keeps time in whole physics steps as ``DrivenVehicle`` does (one test runs the real one)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim.drive import DrivenVehicle
from mecanum_dynamics_sim.input_schedule import (
    MAX_LEAD_S,
    DriveInput,
    DrivePlant,
    InputSchedule,
)
from mecanum_kinematics import MecanumGeometry
from mecanum_kinematics.command import StopLimits

GEOMETRY = MecanumGeometry()
LIMITS = StopLimits()
PHYSICS_DT = 1e-3
PERIOD = 0.02  # s: sim_node's default publish period, and the stream's sample spacing
TIMEOUT = 0.5
TOLERANCE = 1e-9


@dataclass
class FakePlant:
    """Whole physics steps (a remainder carries over); wheels that approach their set points (or
    12 rad/s per unit of duty), or accelerate under moments; every input kept with its time."""

    steps: int = 0
    debt: float = 0.0
    speeds: np.ndarray = field(default_factory=lambda: np.zeros(4))
    following: DriveInput | None = None
    applied: list[tuple[float, DriveInput]] = field(default_factory=list)

    @property
    def t(self) -> float:
        return self.steps * PHYSICS_DT

    @property
    def wheel_speeds(self) -> np.ndarray:
        return self.speeds.copy()

    @property
    def setpoints(self) -> tuple[float, ...]:
        """No ramp here: the set points are the speeds last applied."""
        return self.following.values if self.following is not None else (0.0,) * 4

    def apply(self, command: DriveInput) -> None:
        self.following = command
        self.applied.append((self.t, command))

    def advance(self, duration: float) -> None:
        assert math.isfinite(duration) and duration >= 0.0
        self.debt += duration
        steps = math.floor(self.debt / PHYSICS_DT + 1e-9)
        self.debt = max(0.0, self.debt - steps * PHYSICS_DT)
        values = np.array(self.following.values)
        goal = {'speed': values, 'stop': values, 'duty': 12.0 * values}.get(self.following.kind)
        for _ in range(steps):
            if goal is None:  # moments accelerate the wheels
                self.speeds = self.speeds + 20.0 * values * PHYSICS_DT
            else:
                self.speeds = self.speeds + 0.05 * (goal - self.speeds)
            self.steps += 1


def schedule(plant: FakePlant | None = None, limits: StopLimits = LIMITS) -> InputSchedule:
    return InputSchedule(GEOMETRY, plant if plant is not None else FakePlant(), TIMEOUT, limits)


def run_periods(s: InputSchedule, n: int) -> list[bool]:
    return [s.run_period(PERIOD) for _ in range(n)]


def last(s: InputSchedule) -> DriveInput:
    return s.plant.applied[-1][1]


# --- the priority rules, one by one ---------------------------------------------------------------
def test_a_stamped_stream_holds_the_simulation_and_an_unstamped_duty_does_not():
    s = schedule()
    assert s.receive('wheel_duty', [0.3] * 4, 0.0, stamp=0.04) is None
    # runs until past the newest stamp (0.04 s, a period past it at most), then waits
    assert run_periods(s, 5) == [True, True, True, False, False]
    assert s.plant.t == pytest.approx(0.06)
    assert s.plant.applied[-1] == (pytest.approx(0.04), DriveInput('duty', (0.3,) * 4))
    assert s.receive('wheel_duty', [0.2] * 4, 0.0, stamp=0.08) is None  # the next sample: on again
    assert run_periods(s, 3) == [True, True, False]
    s.receive('wheel_duty', [0.1] * 4, 0.0)  # unstamped: now, and the stream no longer holds
    assert last(s) == DriveInput('duty', (0.1,) * 4)
    assert all(run_periods(s, 10))


def test_a_stop_ends_a_duty_stream_drops_its_queue_and_releases_the_hold():
    s = schedule()
    s.receive('wheel_duty', [0.5] * 4, 0.0)
    run_periods(s, 10)  # the wheels turn
    for k in range(1, 5):
        s.receive('wheel_duty', [-0.5] * 4, 0.0, stamp=s.plant.t + k * PERIOD)
    measured, count = s.plant.wheel_speeds, len(s.plant.applied)
    assert s.receive('wheel_commands', 'joint x appears twice', 0.01) == 'joint x appears twice'
    assert last(s) == DriveInput('stop', tuple(measured))  # from the measured speeds, no step
    assert s.counters.rejected_wheel_commands == 1 and s.stopping
    assert all(run_periods(s, 200))  # never held: the stop plays at once
    assert not s.stopping and last(s) == DriveInput('stop', (0.0,) * 4)
    assert {c.kind for _, c in s.plant.applied[count:]} == {'stop'}  # the queued duties never act


def test_fresh_commands_after_a_timeout_resume():
    s = schedule()
    s.receive('wheel_commands', [3.0] * 4, 10.0)
    assert s.judge_timeout(10.0 + TIMEOUT) is None  # not older than cmd_timeout yet
    assert s.judge_timeout(10.6) == pytest.approx(0.6)
    assert s.timed_out and s.stopping and s.counters.timeouts == 1
    assert last(s) == DriveInput('stop', (3.0,) * 4)  # from the set points followed
    assert s.judge_timeout(20.0) is None and s.counters.timeouts == 1  # judged once
    run_periods(s, 5)
    assert 0.0 < last(s).values[0] < 3.0
    s.receive('wheel_commands', [1.0] * 4, 10.7)
    assert not s.timed_out and not s.stopping and last(s) == DriveInput('speed', (1.0,) * 4)
    run_periods(s, 5)
    assert last(s) == DriveInput('speed', (1.0,) * 4)  # followed, no stop set points any more


def test_a_stop_starts_from_the_set_points_followed_or_after_moments_from_the_measured_speeds():
    s = schedule()
    s.receive('wheel_efforts', [0.1, 0.2, 0.1, 0.2], 0.0)
    run_periods(s, 5)
    measured = s.plant.wheel_speeds
    assert measured[1] > measured[0] > 0.0
    s.receive('wheel_efforts', 'missing joints', 0.0)
    assert last(s) == DriveInput('stop', tuple(measured))
    stop = s.stop
    s.receive('wheel_duty', 'bad', 0.0)  # a stop in progress goes on
    assert s.stop is stop and s.counters.rejected_wheel_duty == 1


def test_moments_held_beyond_effort_timeout_stop_from_the_measured_speeds_until_the_next_message():
    """A moment is right for the moment it was meant for: held on (its commander starved or gone), a
    braking one drives the vehicle backwards once it stands. After effort_timeout (much shorter
    than cmd_timeout) the stop begins from the measured speeds; the next message rules again."""
    s = schedule()
    assert s.effort_timeout < s.cmd_timeout
    s.receive('wheel_efforts', [0.3] * 4, 1.0)
    run_periods(s, 5)
    assert s.judge_effort_age(1.0 + 0.9 * s.effort_timeout) is None and last(s).kind == 'effort'
    measured = s.plant.wheel_speeds
    assert s.judge_effort_age(1.0 + s.effort_timeout + 0.01) == pytest.approx(s.effort_timeout + 0.01)
    assert last(s) == DriveInput('stop', tuple(measured)) and s.counters.effort_timeouts == 1
    assert not s.timed_out  # not a command timeout: the commander may be merely late
    assert s.judge_effort_age(5.0) is None and s.counters.effort_timeouts == 1  # judged once
    s.receive('wheel_efforts', [-0.1] * 4, 1.2)
    assert not s.stopping and last(s) == DriveInput('effort', (-0.1,) * 4)
    s.receive('wheel_commands', [2.0] * 4, 1.3)
    assert s.judge_effort_age(9.0) is None and last(s).kind == 'speed'  # set points are not moments


def test_a_duty_too_far_ahead_before_a_queued_one_or_unstamped_during_a_stream_is_refused():
    s = schedule()
    assert 'more than 1 s ahead' in s.receive('wheel_duty', [0.1] * 4, 0.0, stamp=MAX_LEAD_S + 0.01)
    s.receive('wheel_commands', [2.0] * 4, 0.0)  # (the refusal's stop ended)
    assert s.receive('wheel_duty', [0.1] * 4, 0.0, stamp=0.1) is None
    assert 'before a duty already queued' in s.receive('wheel_duty', [0.1] * 4, 0.0, stamp=0.05)
    s.receive('wheel_commands', [2.0] * 4, 0.0)
    s.receive('wheel_duty', [0.1] * 4, 0.0, stamp=0.1)
    assert s.receive('wheel_duty', [0.1] * 4, 0.0) is not None  # unstamped: before the queued one
    assert s.counters.wheel_duty == 5 and s.counters.rejected_wheel_duty == 3
    assert [c.kind for _, c in s.plant.applied].count('duty') == 0  # none acted


def test_a_late_stamped_duty_acts_at_once_and_the_stream_holds_from_then_on():
    s = schedule()
    run_periods(s, 5)
    s.receive('wheel_duty', [0.2] * 4, 0.0, stamp=0.05)
    assert s.plant.applied[-1] == (pytest.approx(0.1), DriveInput('duty', (0.2,) * 4))
    assert not s.run_period(PERIOD)  # past the stream's newest stamp: wait for the next sample
    assert s.judge_timeout(TIMEOUT + 0.1) is not None and s.run_period(PERIOD)  # released


def test_a_queued_duty_that_comes_due_ends_a_stop_in_progress():
    s = schedule()
    s.receive('wheel_commands', [5.0] * 4, 0.0)
    s.judge_timeout(1.0)  # the stop begins ...
    s.receive('wheel_duty', [0.3] * 4, 1.0, stamp=0.1)  # ... and a stream starts ahead
    run_periods(s, 6)  # (the sixth period starts at its stamp, 0.1 s)
    assert s.plant.applied[-1] == (pytest.approx(0.1), DriveInput('duty', (0.3,) * 4))
    assert [c.kind for _, c in s.plant.applied[-7:-1]] == ['stop'] * 6  # the stop until then
    assert not s.stopping and not s.timed_out


def test_while_closing_no_message_is_followed_but_refusals_are_counted():
    s = schedule()
    s.receive('wheel_commands', [4.0] * 4, 0.0)
    s.close()
    assert s.stopping and s.stop_duration(PERIOD) > 0.5
    s.receive('wheel_commands', [4.0] * 4, 0.1)
    s.receive('wheel_duty', [0.4] * 4, 0.1, stamp=0.05)
    assert s.receive('wheel_efforts', 'bad', 0.1) == 'bad'
    assert s.counters.wheel_commands == 2 and s.counters.rejected_wheel_efforts == 1
    while s.stopping:
        s.run_period(PERIOD)
    assert {c.kind for _, c in s.plant.applied[2:]} == {'stop'} and s.stop_duration(PERIOD) == 0.0


def test_on_the_real_drive_a_duty_stamped_ahead_acts_from_the_physics_step_of_its_stamp():
    """Between two physics steps (30.5 ms): from the 31st step on, as a drive stepped by hand."""
    drive, by_hand = DrivenVehicle(physics_dt=PHYSICS_DT), DrivenVehicle(physics_dt=PHYSICS_DT)
    s = InputSchedule(GEOMETRY, DrivePlant(drive), TIMEOUT, LIMITS)
    s.receive('wheel_duty', [0.4] * 4, 0.0, stamp=0.0305)
    assert run_periods(s, 3) == [True, True, False]  # to 40 ms: past the stamp, waiting for the next
    for _ in range(31):
        by_hand.step()
    by_hand.set_duty([0.4] * 4)
    for _ in range(9):
        by_hand.step()
    assert drive.mode == 'duty' and drive.state.t == pytest.approx(0.04)
    assert drive.state.wheel_speeds[0] > 0.0
    np.testing.assert_array_equal(drive.state.wheel_speeds, by_hand.state.wheel_speeds)
    np.testing.assert_array_equal(drive.motor_torques, by_hand.motor_torques)


# --- the rules over random event sequences ------------------------------------------------------
speeds = st.lists(st.floats(-12.0, 12.0), min_size=4, max_size=4)
duties = st.lists(st.floats(-0.9, 0.9), min_size=4, max_size=4)
efforts = st.lists(st.floats(-0.5, 0.5), min_size=4, max_size=4)
EVENT = st.one_of(
    st.tuples(st.just('wheel_commands'), speeds),
    st.tuples(st.just('wheel_efforts'), efforts),
    st.tuples(st.just('wheel_duty'), duties),
    st.tuples(st.sampled_from(['wheel_commands', 'wheel_efforts', 'wheel_duty']), st.just('refused')),
    # stamped samples one period apart from ``lead`` periods ahead of the plant (negative: late),
    # on the publish periods or between them (and between physics steps)
    *[st.tuples(st.just('stream'), duties, st.integers(1, 25), st.integers(-3, 15),
                st.sampled_from([0.0, 0.0031, 0.0105, 0.0175]))] * 3,
    st.tuples(st.just('far'), duties),  # stamped beyond MAX_LEAD_S: refused
    st.tuples(st.just('wait'), st.floats(0.0, 1.5)),  # wall time passes, the timeouts are judged
    st.tuples(st.just('wait'), st.floats(0.0, 0.15)),  # ... around effort_timeout
    st.tuples(st.just('periods'), st.integers(1, 40)),
)
SEQUENCES = st.tuples(st.lists(EVENT, max_size=30), st.booleans()).map(
    lambda drawn: drawn[0] + ([('close',)] if drawn[1] else []) + [('periods', 60)])
MESSAGES = ('wheel_commands', 'wheel_efforts', 'wheel_duty', 'stream', 'far')


@dataclass
class Record:
    """What one message, judgement or period did."""

    what: str  # the event's first field
    speeds_before: np.ndarray  # the plant's measured wheel speeds before it
    t_before: float
    applied: list[tuple[float, DriveInput]]  # (plant time, input)
    result: object  # what the schedule returned
    taken: bool = False  # a message followed (not refused, not while closing)
    stamp: float = 0.0  # of a stamped duty
    duty: DriveInput | None = None  # a stamped duty's values (unique in a run)
    wall: float = 0.0  # wall time after it
    following: DriveInput | None = None  # what the plant follows after it


def play(events: list[tuple], limits: StopLimits = LIMITS) -> list[Record]:
    """Run ``events`` through a schedule on a FakePlant; one Record per message (a stream gives one
    per sample), judgement and period."""
    plant = FakePlant()
    s = schedule(plant, limits)
    wall, records = 0.0, []

    def judge(now: float) -> float | None:  # as sim_node's tick: the command timeout, the moments' age
        age = s.judge_timeout(now)
        s.judge_effort_age(now)
        return age

    def record(what: str, act, *args, **extra) -> None:
        before, closing, count = plant.t, s.closing, len(plant.applied)
        speeds = plant.wheel_speeds
        result = act(*args)
        taken = what in MESSAGES and result is None and not closing
        records.append(Record(what, speeds, before, plant.applied[count:], result, taken, wall=wall,
                              following=plant.following, **extra))

    def stamped(what: str, values: list[float], stamp: float) -> None:
        # unique values, so that the test knows which sample acted
        duty = DriveInput('duty', (round(values[0], 3) + 1e-7 * len(records), *values[1:]))
        record(what, s.receive, 'wheel_duty', duty.values, wall, stamp, stamp=stamp, duty=duty)

    for event in events:
        what = event[0]
        if what == 'stream':
            first = round(plant.t / PERIOD) + event[3]
            for k in range(first, first + event[2]):
                stamped(what, event[1], k * PERIOD + event[4] or PHYSICS_DT)  # (0 is "no stamp")
        elif what == 'far':
            stamped(what, event[1], plant.t + MAX_LEAD_S + 0.5)
        elif what == 'wait':
            wall += event[1]
            record(what, judge, wall)
        elif what == 'periods':
            for _ in range(event[1]):
                record(what, s.run_period, PERIOD)
        elif what == 'close':
            record(what, s.close)
        else:
            record(what, s.receive, what, event[1], wall)
    return records


def ends_a_stream(r: Record) -> bool:
    """A followed unstamped message, a refusal, a timeout or the close."""
    return ((r.taken and r.duty is None) or isinstance(r.result, str) or r.what == 'close'
            or (r.what == 'wait' and r.result is not None))


@settings(max_examples=400)
@given(SEQUENCES)
def test_never_advances_past_the_newest_sample_of_a_running_stream_and_holds_only_then(events):
    """A stream runs from a followed stamped sample until something ends it (``ends_a_stream``);
    meanwhile no period starts past its newest stamp (the samples not yet received), and only then
    does the simulation hold. Every queued sample acts at the first physics step at or after its
    stamp."""
    newest: float | None = None
    stamps: dict[DriveInput, float] = {}
    for r in play(events):
        if r.what == 'periods':
            past = newest is not None and r.t_before > newest + TOLERANCE
            assert r.result is (not past), (r.t_before, newest)
            for t, command in r.applied:
                if command.kind == 'duty':  # inside a period only queued samples act
                    stamp = stamps[command]
                    assert stamp - TOLERANCE <= t < stamp + PHYSICS_DT + TOLERANCE, (t, stamp)
        elif r.taken and r.duty is not None:
            newest = r.stamp
            stamps[r.duty] = r.stamp
        elif ends_a_stream(r):
            newest = None


def at_rest(wheels: np.ndarray) -> bool:
    return float(np.max(np.abs(wheels))) * GEOMETRY.wheel_radius <= 1e-9


@settings(max_examples=400)
@given(SEQUENCES, st.sampled_from([LIMITS, StopLimits(0.6, 1.0, 1.5, 3.0)]))
def test_a_stop_never_steps_the_wheel_set_points(events, limits):
    """A stop starts at the set points followed (after duty or moments: at the measured speeds) and
    scales them down by one common factor, never up, never through zero, within the deceleration
    limit per period: no step, whatever came before."""
    previous = DriveInput('speed', (0.0,) * 4)
    for r in play(events, limits):
        for _, command in r.applied:
            now, before = np.array(command.values), np.array(previous.values)
            if command.kind == 'stop' and previous.kind not in ('speed', 'stop'):
                assert r.what != 'periods'  # begun by an event: from the measured speeds
                np.testing.assert_array_equal(now, 0.0 if at_rest(r.speeds_before) else r.speeds_before)
            elif command.kind == 'stop':
                assert np.all(np.abs(now) <= np.abs(before)) and np.all(now * before >= 0.0)
                moving = np.abs(before) > 1e-6
                ratios = now[moving] / before[moving]
                assert ratios.size == 0 or np.ptp(ratios) <= 1e-9  # one common factor
                change = GEOMETRY.forward(before - now)
                period, slack = (PERIOD, 1e-6) if r.what == 'periods' else (0.0, 1e-8)
                assert math.hypot(change[0], change[1]) <= limits.linear_decel * period + slack
                assert abs(change[2]) <= limits.angular_decel * period + slack
            previous = command


@settings(max_examples=400)
@given(SEQUENCES)
def test_a_refused_message_never_moves_a_wheel(events):
    """A refused message applies nothing but the stop's first set points; until the next message
    followed nothing but the stop drives the wheels (queued duties are dropped); the values of a
    duty refused for its stamp never reach the plant."""
    refused_since = False
    refused: set[DriveInput] = set()
    for r in play(events):
        if isinstance(r.result, str) and r.what in MESSAGES:
            refused_since = True
            if r.duty is not None:
                refused.add(r.duty)
            assert [c.kind for _, c in r.applied] in ([], ['stop'])
            continue
        refused_since = refused_since and not r.taken
        if refused_since:
            assert all(c.kind == 'stop' for _, c in r.applied), r
        assert not refused & {c for _, c in r.applied}


@settings(max_examples=400)
@given(SEQUENCES)
def test_a_moment_is_never_applied_longer_than_effort_timeout_after_its_message(events):
    """Whatever came before: at every judgement (sim_node's tick) the plant holds wheel moments only
    if their message is at most effort_timeout old (wall clock); else the stop has begun."""
    effort_wall = None
    for r in play(events):
        if r.taken and r.what == 'wheel_efforts':
            effort_wall = r.wall
        if r.what == 'wait' and r.following.kind == 'effort':
            assert r.wall - effort_wall <= schedule().effort_timeout, (r.wall, effort_wall)
