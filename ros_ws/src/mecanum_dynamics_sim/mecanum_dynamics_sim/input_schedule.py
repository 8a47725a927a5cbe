"""What drives sim_node's wheels, and whether its simulation may advance, as a pure core (no rclpy).

sim_node turns each message into one event here and hands the simulated drive over as a ``Plant``
(``DrivePlant``: ``DrivenVehicle``); every decision below is the schedule's, the node only logs:

- ``receive(kind, values, wall, stamp)``: a ``wheel_commands`` (speed set points for the PIDs),
  ``wheel_efforts`` (wheel moments) or ``wheel_duty`` (open-loop duty) message, its four values or
  the reason they were refused. A valid one rules at once: queued duties are dropped, a stop in
  progress ends, the timeout starts afresh. A duty stamped ahead in simulated time (at most
  ``MAX_LEAD_S``) waits in a queue and acts from the physics step of its stamp: an excitation run
  whose record must say when each duty acted, however the simulation is paced. A refused message
  (or a stamp too far ahead, or before a duty already queued: an unstamped duty then too) is
  counted and the stop begins.
- ``judge_timeout(wall)``: no valid message for ``cmd_timeout`` wall seconds: the stop begins. And
  a wheel moment held longer than ``effort_timeout`` after its message (much shorter: a moment is
  right only for the moment it was meant for; held on, a braking moment drives the vehicle
  backwards once it stands, an accelerating one runs away) begins the stop too, from the measured
  speeds, as a current-mode drive with its own freshness limit does. The next message rules again.
- ``close()``: shutting down: the stop begins and no message is followed any more.
- ``run_period(period)``: one publish period of simulated time, or False: hold. While a stream of
  stamped duties runs, the simulation waits for it: it starts no period once past the newest stamp
  (it may run one period past it: the next sample is stamped a period later). The commander sends
  each sample for a joint_states time plus its lead; a burst after a stall of sim_node would
  otherwise outrun the lead and the duties still in flight would act late while their stamps, which
  the record keeps, say otherwise. A stream that stops releases the simulation after cmd_timeout.

The stop is mecanum_kinematics' ``WheelStop`` in simulated time, along ``stop_limits``: from the
speed set points followed (after duty or moments: from the measured wheel speeds) down to zero by
one common factor, as driver_node does on the board. It drops the queued duties and releases the
hold (it plays at once); a stop in progress goes on; a queued duty that comes due ends it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from mecanum_kinematics.command import StopLimits, WheelStop
from mecanum_kinematics.geometry import MecanumGeometry

from .drive import DrivenVehicle

MAX_LEAD_S = 1.0  # a wheel_duty stamped further ahead in simulated time than this is refused
DEFAULT_EFFORT_TIMEOUT_S = 0.1  # wall s: five periods of a 50 Hz commander (sim_node's effort_timeout)
STAMP_TOLERANCE_S = 1e-9  # simulated s: a stamp this close to the drive's time is due now

MessageKind = Literal['wheel_commands', 'wheel_efforts', 'wheel_duty']
# 'stop': the stop profile's speed set points (the PIDs follow them as any speed set points)
InputKind = Literal['speed', 'effort', 'duty', 'stop']
INPUT_OF: dict[MessageKind, InputKind] = {
    'wheel_commands': 'speed', 'wheel_efforts': 'effort', 'wheel_duty': 'duty'}
Four = tuple[float, float, float, float]


@dataclass(frozen=True)
class DriveInput:
    """What drives the four wheels (FL FR RL RR) from now on: speed set points (rad/s) for the PIDs
    ('speed', or the stop profile's: 'stop'), wheel moments (N m, 'effort') or duty ('duty')."""

    kind: InputKind
    values: Four


AT_REST = DriveInput('speed', (0.0, 0.0, 0.0, 0.0))


class Plant(Protocol):
    """The simulated drive the schedule runs."""

    @property
    def t(self) -> float:
        """Simulated time (s) now."""
        ...

    @property
    def wheel_speeds(self) -> Sequence[float]:
        """Measured wheel speeds (rad/s, FL FR RL RR)."""
        ...

    @property
    def setpoints(self) -> Sequence[float]:
        """The speed set points the PIDs follow now (rad/s; on their ramp to the last command)."""
        ...

    def advance(self, duration: float) -> None:
        """Simulate ``duration`` s (whole physics steps; a remainder carries over)."""
        ...

    def apply(self, command: DriveInput) -> None:
        """Drive the wheels with ``command`` from now on."""
        ...


class DrivePlant:
    """``DrivenVehicle`` as the schedule's plant."""

    def __init__(self, drive: DrivenVehicle) -> None:
        self.drive = drive

    @property
    def t(self) -> float:
        return self.drive.state.t

    @property
    def wheel_speeds(self) -> Sequence[float]:
        return self.drive.state.wheel_speeds

    @property
    def setpoints(self) -> Sequence[float]:
        return self.drive.setpoints

    def advance(self, duration: float) -> None:
        self.drive.advance(duration)

    def apply(self, command: DriveInput) -> None:
        values = np.array(command.values)
        if command.kind == 'effort':
            self.drive.set_torques(values)
        elif command.kind == 'duty':
            self.drive.set_duty(values)
        elif command.kind == 'speed':
            # a stream: the set points ramp from one command to the next, as the board's firmware does
            self.drive.set_speed_targets(values, at=self.drive.state.t)
        else:  # the stop profile, stepped every period from where the set points are
            self.drive.set_speed_targets(values)


@dataclass
class Counters:
    """sim_node's diagnostics: messages taken and refused per topic, command timeouts."""

    wheel_commands: int = 0
    rejected_wheel_commands: int = 0
    wheel_efforts: int = 0
    rejected_wheel_efforts: int = 0
    wheel_duty: int = 0
    rejected_wheel_duty: int = 0
    timeouts: int = 0
    effort_timeouts: int = 0

    def count(self, name: str) -> int:
        """One more of ``name``; the count now."""
        setattr(self, name, getattr(self, name) + 1)
        return getattr(self, name)


class InputSchedule:
    """Messages, timeouts and shutdown in; what drives ``plant`` and when it may advance out. See the
    module docstring. ``wall`` times are one monotonic clock (s), stamps simulated time (s)."""

    def __init__(self, geometry: MecanumGeometry, plant: Plant, cmd_timeout: float,
                 stop_limits: StopLimits, effort_timeout: float = DEFAULT_EFFORT_TIMEOUT_S) -> None:
        self.geometry = geometry
        self.plant = plant
        self.cmd_timeout = cmd_timeout  # (s, wall) the node's parameters: changeable at run time
        self.effort_timeout = effort_timeout
        self.stop_limits = stop_limits
        self.counters = Counters()
        self.timed_out = True  # no message yet counts as timed out
        self.closing = False  # shutting down: the stop plays out, no message is followed
        self.stop: WheelStop | None = None  # the stop in progress, None otherwise
        self._queue: deque[tuple[float, DriveInput]] = deque()  # (stamp, duty) still to act
        self._newest_stamp: float | None = None  # of the last stamped duty taken: a stream runs
        self._last_valid_wall: float | None = None
        self._last_effort_wall = 0.0  # of the wheel_efforts message whose moments the plant holds
        self._followed = AT_REST  # what the plant follows (a stop starts from its set points)
        self.plant.apply(AT_REST)

    # --- events ----------------------------------------------------------------------------------
    def receive(self, kind: MessageKind, values: Sequence[float] | str, wall: float,
                stamp: float = 0.0) -> str | None:
        """A message of ``kind`` at ``wall``: its four values or why they were refused; ``stamp``
        (simulated s, 0: none) only for wheel_duty. Returns why it was refused (counted; the stop
        begins), or None (followed; ignored while closing)."""
        self.counters.count(kind)
        problem = self._stamp_problem(stamp) if kind == 'wheel_duty' else None
        if problem is None and isinstance(values, str):
            problem = values
        if problem is not None:
            self.counters.count(f'rejected_{kind}')
            self._begin_stop()
            return problem
        if self.closing:
            return None
        command = DriveInput(INPUT_OF[kind], tuple(float(v) for v in values))
        if command.kind == 'effort':
            self._last_effort_wall = wall
        if stamp == 0.0:
            self._follow_now(command)
        else:
            self._take_stamped(command, stamp)
        self._last_valid_wall = wall
        self.timed_out = False
        return None

    def judge_effort_age(self, wall: float) -> float | None:
        """The stop when the wheel moments the plant holds are older than ``effort_timeout``; returns
        their age when they were just given up, else None."""
        if self._followed.kind != 'effort':
            return None
        age = wall - self._last_effort_wall
        if age <= self.effort_timeout:
            return None
        self.counters.count('effort_timeouts')
        self._begin_stop()
        return age

    def judge_timeout(self, wall: float) -> float | None:
        """The stop when the last valid message is older than ``cmd_timeout``; returns its age when
        it just timed out, else None."""
        if self.timed_out or self._last_valid_wall is None:
            return None
        age = wall - self._last_valid_wall
        if age <= self.cmd_timeout:
            return None
        self.timed_out = True
        self.counters.count('timeouts')
        self._begin_stop()
        return age

    def close(self) -> None:
        """Shutting down: the stop, and no message is followed any more."""
        self.closing = True
        self._begin_stop()

    # --- simulated time --------------------------------------------------------------------------
    def may_advance(self) -> bool:
        """False while a stamped duty stream runs and the plant has passed its newest stamp."""
        if self._newest_stamp is None or self.timed_out:
            return True
        return self.plant.t <= self._newest_stamp + STAMP_TOLERANCE_S

    def run_period(self, period: float) -> bool:
        """Simulate one publish period of ``period`` s: the stop's set points at its start, queued
        duties from their physics steps. False: hold (nothing simulated; see ``may_advance``)."""
        if not self.may_advance():
            return False
        if self.stop is not None:
            self._apply(DriveInput('stop', tuple(self.stop.advance(period, self.stop_limits))))
            if self.stop.done:
                self.stop = None
        plant = self.plant
        if not self._queue:
            plant.advance(period)
            return True
        end = plant.t + period
        while self._queue and self._queue[0][0] < end - STAMP_TOLERANCE_S:
            plant.advance(max(0.0, self._queue[0][0] - plant.t))
            self._apply_due()
        plant.advance(max(0.0, end - plant.t))
        return True

    @property
    def stopping(self) -> bool:
        return self.stop is not None

    def stop_duration(self, period: float) -> float:
        """An upper bound (simulated s) on how long the stop in progress still takes."""
        if self.stop is None:
            return 0.0
        return self.stop.profile.duration_bound(self.stop_limits, period)

    # --- inside ----------------------------------------------------------------------------------
    def _stamp_problem(self, stamp: float) -> str | None:
        now = self.plant.t
        if stamp > now + MAX_LEAD_S or (self._queue and stamp < self._queue[-1][0]):
            return (f'stamp {stamp:.3f} s: more than {MAX_LEAD_S:g} s ahead of the simulated '
                    f'{now:.3f} s, or before a duty already queued')
        return None

    def _take_stamped(self, duty: DriveInput, stamp: float) -> None:
        """A stamped duty: a stream, which holds the simulation from now on."""
        if stamp < self.plant.t - STAMP_TOLERANCE_S:
            self._follow_now(duty)  # late: only before the stream held the simulation
        else:
            self._queue.append((stamp, duty))  # ahead or due now: from its physics step
        self._newest_stamp = stamp

    def _follow_now(self, command: DriveInput) -> None:
        """The newest message rules: the queued duties dropped, from wherever a stop had got to."""
        self._queue.clear()
        self.stop = None
        self._newest_stamp = None
        self._apply(command)

    def _apply_due(self) -> None:
        while self._queue and self._queue[0][0] <= self.plant.t + STAMP_TOLERANCE_S:
            self.stop = None
            self._apply(self._queue.popleft()[1])

    def _begin_stop(self) -> None:
        """Stop from the speed set points followed (after duty or moments: the measured wheel
        speeds); a stop in progress goes on; the queued duties are dropped and their stream no
        longer holds the simulation (the stop plays in simulated time at once)."""
        self._queue.clear()
        self._newest_stamp = None
        if self.stop is None:
            followed = self._followed
            start = self.plant.setpoints if followed.kind in ('speed', 'stop') else self.plant.wheel_speeds
            self.stop = WheelStop(self.geometry, start)
            self._apply(DriveInput('stop', tuple(self.stop.wheels)))

    def _apply(self, command: DriveInput) -> None:
        self._followed = command
        self.plant.apply(command)
