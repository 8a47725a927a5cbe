"""Stopping distance, reverse travel and peak deceleration of the simulated vehicle.

kinematics_node's own command core (``mecanum_kinematics.command``) makes the wheel commands at its
50 Hz, as on the stacks: driven straight ahead at ``speed``, then stopped, by its stop profile or by
an e-stop, or by wheel targets stepped to zero (what a node without the profile, or sim_node's own
cmd_timeout, does). ``DrivenVehicle`` (speed PIDs, motors, dynamics at 1 ms) follows them.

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

StopKind = Literal['profile', 'e_stop', 'step']
COMMAND_PERIOD = 0.02  # s: kinematics_node's publish_rate 50 Hz
DECEL_WINDOW = 0.02    # s: the deceleration is the mean over this (one command period)


@dataclass(frozen=True)
class StopResult:
    speed: float            # m/s when the stop began
    distance: float         # m travelled forwards from then on
    reverse_travel: float   # m travelled backwards (the rule: none)
    peak_decel: float       # m/s^2, the largest mean over DECEL_WINDOW
    duration: float         # s until the speed stays below 1 mm/s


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
    t, speeds = 0.0, []
    for _ in range(round((settle + after) / COMMAND_PERIOD)):
        stopping = t >= settle
        if not stopping:
            core.command((speed, 0.0, 0.0, 0.0, 0.0, 0.0), t)
        elif kind == 'e_stop':
            core.e_stop()
        elif kind == 'step':
            core.halt()
        else:
            core.command((0.0,) * 6, t)
        car.set_speed_targets(core.step(t, COMMAND_PERIOD))
        for _ in range(steps):
            car.step()
            if stopping:
                speeds.append(car.state.vx)
        t += COMMAND_PERIOD
    v = np.array(speeds)
    dt = car.physics_dt
    window = round(DECEL_WINDOW / dt)
    decel = -(v[window:] - v[:-window]) / DECEL_WINDOW
    moving = np.nonzero(np.abs(v) >= 1e-3)[0]
    return StopResult(speed=float(v[0]), distance=float(np.sum(np.maximum(v, 0.0)) * dt),
                      reverse_travel=float(-np.sum(np.minimum(v, 0.0)) * dt),
                      peak_decel=float(np.max(decel)),
                      duration=float((moving[-1] + 1) * dt if moving.size else 0.0))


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
