"""Peak acceleration, overshoot and rise time of the simulated vehicle when a command changes.

kinematics_node's command core (``mecanum_kinematics.command``) makes the wheel commands at its
50 Hz, as on the stacks: held at ``start`` (the vehicle settles there), then a step of cmd_vel to
``target``, from rest or between speeds. ``DrivenVehicle`` (speed PIDs, motors, dynamics at 1 ms)
follows them. The acceleration is that of the body twist (the twist the core limits), the mean over
one command period, as the stop's deceleration in ``stopping``.

Run ``python -m mecanum_dynamics_sim.starting`` for the table in the README.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_kinematics.command import CommandCore, CommandLimits, Twist3
from mecanum_kinematics.geometry import MecanumGeometry

from .control import PidGains
from .drive import DrivenVehicle
from .params import Body, VehicleParams
from .stopping import COMMAND_PERIOD, DECEL_WINDOW, rider

SETTLED = 0.02  # of the change: within this (and the floors below) the twist has risen
SETTLED_FLOOR = (1e-3, 5e-3)  # m/s, rad/s: what a component that hardly changes may be off by


@dataclass(frozen=True)
class StartResult:
    peak_linear_accel: float   # m/s^2: the largest norm of d(vx, vy)/dt, mean over DECEL_WINDOW
    peak_angular_accel: float  # rad/s^2: likewise of d(wz)/dt
    overshoot_linear: float    # m/s: the furthest (vx, vy) went beyond the target along the change
    overshoot_angular: float   # rad/s: likewise wz
    rise_time: float           # s from the step until the twist stays within SETTLED of the target
    peak_drive_torque: float   # N m: the most a duty asked of a motor along its wheel's motion (or
    #                            from rest) before the driver's clamp: G_u duty - G_e omega


def _beyond(values: np.ndarray, start: float, target: float) -> float:
    """How far ``values`` went past ``target`` seen from ``start`` (0 if never)."""
    if target == start:
        return 0.0
    return max(0.0, float(np.max((values - target) * np.sign(target - start))))


def measure_start(target: Twist3, start: Twist3 = (0.0, 0.0, 0.0), payload: Body | None = None,
                  limits: CommandLimits | None = None, settle: float = 3.0,
                  after: float = 3.0, gains: PidGains | None = None) -> StartResult:
    """Hold ``start`` for ``settle`` s (none from rest), step to ``target`` and watch ``after`` s;
    ``gains``: the speed PIDs' (the vendor's by default)."""
    vehicle = VehicleParams().with_payload(payload) if payload is not None else VehicleParams()
    car = DrivenVehicle(vehicle, gains=gains)
    motor = car.motor
    core = CommandCore(MecanumGeometry(), limits)
    steps = round(COMMAND_PERIOD / car.physics_dt)
    hold = 0.0 if start == (0.0, 0.0, 0.0) else settle
    t, twists, drive = 0.0, [], 0.0
    for _ in range(round((hold + after) / COMMAND_PERIOD)):
        changed = t >= hold
        vx, vy, wz = target if changed else start
        core.command((vx, vy, 0.0, 0.0, 0.0, wz), t)
        car.set_speed_targets(core.step(t, COMMAND_PERIOD))
        for _ in range(steps):
            before = car.state.wheel_speeds
            car.step()
            asked = motor.stall_torque * car.duty - motor.damping * before
            sense = np.where(before != 0.0, np.sign(before), np.sign(asked))
            drive = max(drive, float(np.max(asked * sense)))
            if changed:
                twists.append((car.state.vx, car.state.vy, car.state.wz))
        t += COMMAND_PERIOD
    v = np.array(twists)
    window = round(DECEL_WINDOW / car.physics_dt)
    accel = (v[window:] - v[:-window]) / DECEL_WINDOW
    begin = v[0] if hold else np.zeros(3)
    change = np.array(target) - begin
    linear_change = float(np.hypot(change[0], change[1]))
    # Linear overshoot: beyond the target along the change's direction.
    linear_beyond = 0.0 if linear_change == 0.0 else max(0.0, float(np.max(
        (v[:, :2] - np.array(target[:2])) @ (change[:2] / linear_change))))
    error = v - np.array(target)
    outside = np.nonzero((np.hypot(error[:, 0], error[:, 1]) > SETTLED * linear_change + SETTLED_FLOOR[0])
                         | (np.abs(error[:, 2]) > SETTLED * abs(change[2]) + SETTLED_FLOOR[1]))[0]
    dt = car.physics_dt
    return StartResult(
        peak_linear_accel=float(np.max(np.hypot(accel[:, 0], accel[:, 1]))),
        peak_angular_accel=float(np.max(np.abs(accel[:, 2]))),
        overshoot_linear=linear_beyond,
        overshoot_angular=_beyond(v[:, 2], float(begin[2]), target[2]),
        rise_time=float((outside[-1] + 1) * dt if outside.size else 0.0),
        peak_drive_torque=drive)


CASES: tuple[tuple[str, Twist3, Twist3], ...] = (
    ('rest -> 0.5 m/s forward', (0.0, 0.0, 0.0), (0.5, 0.0, 0.0)),
    ('rest -> 0.5 m/s strafe', (0.0, 0.0, 0.0), (0.0, 0.5, 0.0)),
    ('rest -> 0.25, 0.25 diagonal', (0.0, 0.0, 0.0), (0.25, 0.25, 0.0)),
    ('rest -> 0.2 m/s + 0.8 rad/s', (0.0, 0.0, 0.0), (0.2, 0.0, 0.8)),
    ('rest -> 1.5 rad/s', (0.0, 0.0, 0.0), (0.0, 0.0, 1.5)),
    ('0.5 forward -> 0.5 strafe', (0.5, 0.0, 0.0), (0.0, 0.5, 0.0)),
    ('0.2 -> 0.55 m/s forward', (0.2, 0.0, 0.0), (0.55, 0.0, 0.0)),
)


def main() -> None:
    print('| step | rider | peak accel (m/s^2) | peak yaw accel (rad/s^2) | overshoot (mm/s) | rise (s) |')
    print('|---|---|---|---|---|---|')
    for name, start, target in CASES:
        for payload, who in ((None, 'none (20 kg)'), (rider(), '100 kg')):
            r = measure_start(target, start, payload)
            print(f'| {name} | {who} | {r.peak_linear_accel:.2f} | {r.peak_angular_accel:.2f} | '
                  f'{r.overshoot_linear * 1e3:.1f} | {r.rise_time:.2f} |')


if __name__ == '__main__':
    main()
