"""Stopping distance, reverse travel and peak deceleration of the simulated vehicle.

kinematics_node's own command core (``mecanum_kinematics.command``) makes the wheel commands at its
50 Hz, as on the stacks: driven straight ahead at ``speed``, then stopped, by its stop profile (a
zero command, or no command for cmd_timeout) or by an e-stop, or by wheel targets stepped to zero
(what a node without the profile, or sim_node's own cmd_timeout, does). ``DrivenVehicle`` (speed
PIDs, motors, dynamics at 1 ms) follows them. ``stop_figures`` turns samples of any spacing (the
board emulator's ground truth, polled over its control socket, too) into the same figures.

Run ``python -m mecanum_dynamics_sim.stopping`` for the table in the README.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mecanum_kinematics.command import CommandCore
from mecanum_kinematics.geometry import MecanumGeometry

from .drive import DrivenVehicle
from .params import Body, VehicleParams

StopKind = Literal['profile', 'cmd_timeout', 'e_stop', 'step']
COMMAND_PERIOD = 0.02  # s: kinematics_node's publish_rate 50 Hz
DECEL_WINDOW = 0.02    # s: the deceleration is the mean over this (one command period)
# s: the jerk is the change of that mean deceleration over this; over 20 ms it is mostly the ripple
# of the 10 ms speed loop and the 50 Hz command steps (through the emulator 10-30 m/s^3), not what a
# seated person feels
JERK_WINDOW = 0.1
STILL = 1e-3           # m/s: slower is standstill


@dataclass(frozen=True)
class StopResult:
    speed: float            # m/s when the stop began
    distance: float         # m travelled forwards from then on
    reverse_travel: float   # m travelled backwards (the rule: none)
    peak_decel: float       # m/s^2, the largest mean over DECEL_WINDOW
    duration: float         # s until the speed stays below STILL
    peak_jerk: float = 0.0  # m/s^3, the largest change of that mean deceleration over JERK_WINDOW


def rider(mass: float = 100.0) -> Body:
    """A seated person at the centre, yaw inertia as a 0.45 m x 0.45 m block (m (a^2 + b^2) / 12)."""
    return Body(mass, yaw_inertia=mass * (0.45**2 + 0.45**2) / 12.0)


def measure_stop(speed: float, kind: StopKind = 'profile', payload: Body | None = None,
                 settle: float = 3.0, after: float = 5.0) -> StopResult:
    """Drive at ``speed`` (m/s) for ``settle`` s, stop as ``kind`` says, and watch ``after`` s."""
    vehicle = VehicleParams().with_payload(payload) if payload is not None else VehicleParams()
    car = DrivenVehicle(vehicle)
    core = CommandCore(MecanumGeometry())
    steps = round(COMMAND_PERIOD / car.physics_dt)
    t, samples = 0.0, []  # (x, vx) from the stop's start on, every physics step
    for _ in range(round((settle + after) / COMMAND_PERIOD)):
        stopping = t >= settle - 1e-9
        if not stopping:
            core.command((speed, 0.0, 0.0, 0.0, 0.0, 0.0), t)
        elif kind == 'cmd_timeout':
            core.judge_timeout(t)  # (the commands ended at the stop's start)
        elif kind == 'e_stop':
            core.e_stop()
        elif kind == 'step':
            core.halt()
        else:
            core.command((0.0,) * 6, t)
        car.set_speed_targets(core.step(t, COMMAND_PERIOD))
        for _ in range(steps):
            if stopping:
                samples.append((car.state.x, car.state.vx))
            car.step()
        t += COMMAND_PERIOD
    x, v = np.array(samples).T
    return stop_figures(np.arange(v.size) * car.physics_dt, x, v)


def windowed_rate(t: np.ndarray, y: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """The mean rate of change of ``y`` over every span of at least ``window`` s that starts at a
    sample (to the first sample that far on), at the span's middle; samples of any spacing."""
    ends = np.searchsorted(t, t + window - 1e-9)
    starts = np.nonzero(ends < t.size)[0]
    ends = ends[starts]
    span = t[ends] - t[starts]
    return (t[starts] + t[ends]) / 2.0, (y[ends] - y[starts]) / span


def stop_figures(t: np.ndarray, position: np.ndarray, speed: np.ndarray,
                 window: float = DECEL_WINDOW, jerk_window: float = JERK_WINDOW) -> StopResult:
    """The figures of a stop from samples taken from its start on: time (s, increasing, any
    spacing), the position along the direction of travel (m) and the speed along it (m/s).
    Sparse samples average the deceleration over longer spans (a lower peak), never shorter."""
    t, position, speed = (np.asarray(a, dtype=float) for a in (t, position, speed))
    travel = np.diff(position)
    decel_t, decel = windowed_rate(t, -speed, window)
    _, jerk = windowed_rate(decel_t, decel, jerk_window)
    moving = np.nonzero(np.abs(speed) >= STILL)[0]
    return StopResult(speed=float(speed[0]), distance=float(np.sum(np.maximum(travel, 0.0))),
                      reverse_travel=float(np.sum(np.maximum(-travel, 0.0))),
                      peak_decel=float(np.max(decel, initial=0.0)),
                      duration=float(t[moving[-1]] - t[0] if moving.size else 0.0),
                      peak_jerk=float(np.max(np.abs(jerk), initial=0.0)))

def main() -> None:
    print('| start | rider | stop | distance (m) | reverse (mm) | peak decel (m/s^2) | time (s) |')
    print('|---|---|---|---|---|---|---|')
    full = 4.0 * np.pi * MecanumGeometry().wheel_radius
    for speed, name in ((0.5, '0.5 m/s'), (full, f'full ({full:.2f} m/s)')):
        for payload, who in ((None, 'none (20 kg)'), (rider(), '100 kg')):
            for kind in ('profile', 'e_stop', 'step'):
                r = measure_stop(speed, kind, payload)
                print(f'| {name} | {who} | {kind} | {r.distance:.3f} | {abs(r.reverse_travel) * 1e3:.2f} | '
                      f'{r.peak_decel:.2f} | {r.duration:.2f} |')


if __name__ == '__main__':
    main()
