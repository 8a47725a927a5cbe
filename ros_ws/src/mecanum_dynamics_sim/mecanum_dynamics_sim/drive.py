"""The vehicle with its four drives: speed PIDs (10 ms) -> DC motors -> wheel moments -> dynamics (1 ms).

Three ways to drive it, as the Nexus board can be driven:
- ``set_speed_targets``: wheel speeds (rad/s); the per-wheel PID (``control.SpeedPID``) turns them
  into PWM duties every ``control_period``; the motors (``motor.MotorParams``) turn duty and wheel
  speed into moments every physics step. Given the time a command arrived (``at``), the PID's set
  points ramp to it as the board's firmware ramps them (``mecanum_kinematics.setpoint``: commands
  that arrive unevenly are no staircase); without, they step to it (a profile stepped every period).
- ``set_duty``: open-loop PWM duties in [-1, 1] straight to the motors (PWM diagnostics).
- ``set_torques``: wheel moments (N m) straight to the dynamics, the motors bypassed (the thesis's
  chapter-4 input).

The moment of each physics step is computed from the wheel speeds at its start and held over the
step (zero-order hold; the motor's back-EMF time constant, about 40 ms for this vehicle, is far
above the 1 ms step).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_kinematics.setpoint import SetpointRamp

from .control import PidGains, SpeedPID, payload_gains
from .motor import MotorParams
from .params import Slope, VehicleParams
from .state import VehicleState
from .stepper import VehicleSimulator

DriveMode = Literal['speed', 'duty', 'torque']


def _four_finite(name: str, values: ArrayLike) -> NDArray[np.float64]:
    array = np.array(values, dtype=float).reshape(-1)
    if array.shape != (4,):
        raise ValueError(f'{name} must hold 4 values [FL, FR, RL, RR], got shape {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {array.tolist()}')
    return array


def with_rotor_inertia(vehicle: VehicleParams, motor: MotorParams) -> VehicleParams:
    """The vehicle whose wheel spin inertia J1 also holds the motors' reflected rotor inertia N^2 J_r.

    The rotor turns with the wheel about the same axis (through the gear), so its kinetic energy
    1/2 N^2 J_r phid^2 adds to the wheel's 1/2 J1 phid^2 in (3.102). No change when J_r = 0."""
    if motor.reflected_inertia == 0.0:
        return vehicle
    return dataclasses.replace(vehicle, J1=vehicle.J1 + motor.reflected_inertia)


def default_gains(vehicle: VehicleParams) -> PidGains:
    """The speed PIDs' gains by default: the vendor's, scheduled by the payload aboard."""
    mass = vehicle.payload.mass if vehicle.payload is not None else 0.0
    return payload_gains(PidGains.from_vendor(), mass)


class DrivenVehicle:
    """A simulated vehicle with four motors and speed loops; see the module docstring."""

    def __init__(self, vehicle: VehicleParams | None = None, motor: MotorParams | None = None,
                 model: str = 'suggested', physics_dt: float = 1e-3, control_period: float = 0.01,
                 gains: PidGains | None = None, initial_state: VehicleState | None = None, *,
                 slope: Slope | None = None) -> None:
        if not (math.isfinite(physics_dt) and physics_dt > 0.0):
            raise ValueError(f'physics_dt must be finite and positive, got {physics_dt!r}')
        if not (math.isfinite(control_period) and control_period > 0.0):
            raise ValueError(f'control_period must be finite and positive, got {control_period!r}')
        ratio = round(control_period / physics_dt)
        if ratio < 1 or abs(ratio * physics_dt - control_period) > 1e-9 * control_period:
            raise ValueError(f'control_period ({control_period}) must be a whole multiple of '
                             f'physics_dt ({physics_dt})')
        self.vehicle = vehicle if vehicle is not None else VehicleParams()
        self.motor = motor if motor is not None else MotorParams()
        self.model = model
        self.physics_dt = float(physics_dt)
        self.control_period = float(control_period)
        self._steps_per_control = int(ratio)
        self.simulator = VehicleSimulator(with_rotor_inertia(self.vehicle, self.motor), model=model,
                                          dt=physics_dt, initial_state=initial_state, slope=slope)
        self.pid = SpeedPID(gains if gains is not None else default_gains(self.vehicle),
                            period=control_period, speed_limit=self.motor.no_load_speed,
                            current_limit=self.motor.current_limit)
        self._mode: DriveMode = 'speed'
        self._ramp = SetpointRamp()  # the speed targets and the PID's set points (ramped to them)
        self._duty = np.zeros(4)
        self._torques = np.zeros(4)
        self._motor_torques = np.zeros(4)
        self._step_count = 0
        self._time_debt = 0.0
        self._state = self.simulator.state
        self.pid.reset(self._state.wheel_speeds)

    # ---- inputs -------------------------------------------------------------------------------
    @property
    def mode(self) -> DriveMode:
        return self._mode

    def set_speed_targets(self, rad_s: ArrayLike, at: float | None = None) -> None:
        """Wheel speed targets (rad/s, [FL, FR, RL, RR]) for the PIDs; raises ValueError on bad input.
        ``at``: the simulated time (s) this command arrived: the set points ramp to it (a command
        stream); None: they are the targets at once."""
        targets = _four_finite('speed targets', rad_s)
        if self._mode != 'speed':  # the loop takes over from the duty in force, bumpless; after
            # moments from the duty that gives them (from none the motor would brake at once)
            held = self._duty if self._mode == 'duty' else self.motor.duty_for(self._torques,
                                                                                self.state.wheel_speeds)
            self.pid.reset(self.state.wheel_speeds, held)
            self._step_count = 0  # the next physics step runs the PID at once
            self._ramp.start(self.state.wheel_speeds, self.state.t if at is None else at)
        self._mode = 'speed'
        if at is None:
            self._ramp.hold(targets)
        else:
            self._ramp.command(targets, at)

    def set_duty(self, duty: ArrayLike) -> None:
        """Open-loop PWM duties in [-1, 1] (clipped) for the four motors."""
        self._duty = np.clip(_four_finite('duty', duty), -1.0, 1.0)
        self._mode = 'duty'

    def set_torques(self, torques: ArrayLike) -> None:
        """Wheel moments (N m) applied directly, the motors bypassed (no saturation)."""
        self._torques = _four_finite('torques', torques)
        self._mode = 'torque'

    def set_pid_gains(self, kp: float, ki: float, kd: float) -> None:
        """PID gains in SI (see ``control``): duty per rad/s, per rad, and s per rad."""
        self.pid.set_gains(PidGains(kp, ki, kd))

    def stop(self) -> None:
        """Speed targets zero: the PIDs brake the wheels to standstill."""
        self.set_speed_targets(np.zeros(4))

    def reset(self, state: VehicleState | None = None) -> None:
        """Back to ``state`` (or the initial state) with the drives at rest."""
        self._state = self.simulator.reset(state)
        self._mode = 'speed'
        self._ramp.hold(np.zeros(4))
        self._duty = np.zeros(4)
        self._motor_torques = np.zeros(4)
        self._step_count = 0
        self._time_debt = 0.0
        self.pid.reset(self.state.wheel_speeds)

    # ---- outputs ------------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        """The current state (the simulator's last result; do not modify it)."""
        return self._state

    @property
    def motor_torques(self) -> NDArray[np.float64]:
        """Wheel moments (N m) applied over the last physics step."""
        return self._motor_torques.copy()

    @property
    def duty(self) -> NDArray[np.float64]:
        """PWM duties applied over the last physics step (zero in torque mode)."""
        return self._duty.copy() if self._mode != 'torque' else np.zeros(4)

    @property
    def speed_targets(self) -> NDArray[np.float64]:
        return self._ramp.target.copy()

    @property
    def setpoints(self) -> NDArray[np.float64]:
        """The speed set points the PIDs follow (the targets, or on their ramp to them)."""
        return self._ramp.setpoint.copy()

    # ---- time ---------------------------------------------------------------------------------
    def step(self) -> VehicleState:
        """One physics step (the PID runs first when a control period starts)."""
        wheel_speeds = self._state.wheel_speeds
        if self._mode == 'torque':
            self._motor_torques = self._torques.copy()
        else:
            if self._mode == 'speed' and self._step_count % self._steps_per_control == 0:
                self._duty = self.pid.update(self._ramp.step(self.control_period), wheel_speeds)
            self._motor_torques = np.array(self.motor.torque_floats(self._duty.tolist(),
                                                                    wheel_speeds.tolist()))
        self._step_count += 1
        self._state = self.simulator.step(self._motor_torques)
        return self._state

    def advance(self, duration_s: float) -> VehicleState:
        """Run for ``duration_s`` seconds of simulated time in whole physics steps.

        A remainder shorter than one step is carried over to the next call, so many short calls
        (a node following the wall clock) add up to the right simulated time."""
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f'duration must be finite and non-negative, got {duration_s!r}')
        self._time_debt += duration_s
        steps = math.floor(self._time_debt / self.physics_dt + 1e-9)
        self._time_debt = max(0.0, self._time_debt - steps * self.physics_dt)
        for _ in range(steps):
            self.step()
        return self.state
