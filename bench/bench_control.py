"""Benchmark of the trajectory controllers (not a test: prints a table, writes one PNG per trajectory).

The three controllers of mecanum_control drive the offline DrivenVehicle (suggested model, 1 kHz,
the vendor speed PIDs at 10 ms) along every built-in trajectory, empty (20 kg) and with a 100 kg
rider 0.1 m ahead and 0.08 m left of base_link, the controller given the true model:
kinematic (twist -> wheel speed targets -> the speed PIDs and motors), computed torque on moments
(suggested-model inverse dynamics + PD -> wheel moments, the speed loops bypassed) and computed
torque on speeds (the kinematic wheel speeds + the model's moment feed-forward as speed offsets for
the same PIDs: the model's own share, the output path and the feedback being the kinematic one's).
ATE and RPE (pairs 0.5 m apart) against the reference, no alignment. The ratio columns are
ATE model-based / ATE kinematic (below 1: the model-based controller follows more closely).
With --plots, one PNG per trajectory (reference and the three controllers with the rider) into
mecanum_control/docs/ (or the folder given). About a minute; with the plots two.
``./dev bench`` runs it with the other benchmarks; ``./dev exec python bench/bench_control.py --plots``
alone regenerates the README's table and plots.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mecanum_bringup.pathplot import Path2D, plot_paths
from mecanum_control.evaluation import (
    CONTROLLERS,
    LOADS,
    OFF_CENTRE_RIDER,
    follow,
    format_table,
    make_controller,
    table,
)
from mecanum_control.feasibility import Limits
from mecanum_control.trajectories import BUILTIN, builtin
from mecanum_dynamics_sim.drive import with_rotor_inertia
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.params import VehicleParams

DOCS = Path(__file__).resolve().parents[1] / 'ros_ws' / 'src' / 'mecanum_control' / 'docs'


def path2d(poses) -> Path2D:
    return Path2D(poses.t, poses.xy[:, 0], poses.xy[:, 1], poses.yaw)


def plot(name: str, speed: float, out: Path) -> Path:
    heavy = VehicleParams(payload=OFF_CENTRE_RIDER)
    trajectory = builtin(name, speed)
    runs = {kind: follow(trajectory, kind, heavy) for kind in CONTROLLERS}
    paths = [('reference', path2d(runs['kinematic'].reference))]
    paths += [(f'{kind} (ATE {run.evaluation().ate.rmse * 1000:.1f} mm)', path2d(run.actual))
              for kind, run in runs.items()]
    png = plot_paths(paths, out / f'{name}.png', f'{name}, 100 kg off-centre rider')
    from PIL import Image  # matplotlib's own dependency: a 64-colour palette keeps the PNG small

    Image.open(png).convert('RGB').quantize(64).save(png, optimize=True)
    return png


class MotorOnly:
    """An inverse dynamics without the vehicle's mass: no moment (the ablation of the model)."""

    def moments(self, state, xdd: float, ydd: float, psidd: float) -> np.ndarray:
        return np.zeros(4)


def model_share(cases: tuple[tuple[str, float], ...]) -> str:
    """Computed torque on speed set points with the motor's feed-forward alone (the drive's back-EMF
    duty, no moment from the model) against the motor and the mass model: ATE (mm)."""
    lines = ['| trajectory | load | ATE kinematic | ATE feed-forward motor only | ATE motor + mass model |',
             '|---|---|---|---|---|']
    motor, limits = MotorParams(), Limits.of_motor()
    for name, speed in cases:
        trajectory = builtin(name, speed)
        for load, payload in LOADS.items():
            vehicle = VehicleParams(payload=payload)
            ablated = make_controller('computed_torque_speed', with_rotor_inertia(vehicle, motor), limits)
            ablated.dynamics = MotorOnly()
            ate = [follow(trajectory, kind, vehicle, controller=c).evaluation().ate.rmse * 1000 for kind, c in
                   (('kinematic', None), ('computed_torque_speed', ablated), ('computed_torque_speed', None))]
            lines.append(f'| {name}{f", {speed:g}x" if speed != 1.0 else ""} | {load} | '
                         + ' | '.join(f'{a:.2f}' for a in ate) + ' |')
    return '\n'.join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--speed', type=float, default=1.0, help='speed factor of the built-in set')
    parser.add_argument('--plots', type=Path, nargs='?', const=DOCS, default=None,
                        help=f'write the PNGs into this folder (default {DOCS})')
    args = parser.parse_args()
    start = time.perf_counter()
    # and the fast turns (1.3x: the curve near its moment limit with the rider)
    fast = [replace(r, trajectory=f'{r.trajectory}, 1.3x') for r in table(('curve', 'lateral_arc'), 1.3)]
    print(format_table(table(BUILTIN, args.speed) + fast))
    print("\nthe model's share on speed set points (ATE, mm):")
    print(model_share((('figure_eight', 1.0), ('curve', 1.3), ('lateral_arc', 1.3))))
    if args.plots is not None:
        for name in BUILTIN:
            print('wrote', plot(name, args.speed, args.plots))
    print(f'({time.perf_counter() - start:.0f} s)')


if __name__ == '__main__':
    main()
