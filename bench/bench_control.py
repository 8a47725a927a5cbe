"""Benchmark of the trajectory controllers (not a test: prints a table, writes one PNG per trajectory).

Both controllers of mecanum_control (kinematic: twist -> wheel speed targets -> the vehicle's speed
PIDs and motors; computed torque: suggested-model inverse dynamics + PD -> wheel moments) drive the
offline DrivenVehicle (suggested model, 1 kHz) along every built-in trajectory, empty (20 kg) and
with a 100 kg rider 0.1 m ahead and 0.08 m left of base_link, the controller given the true model.
ATE and RPE (pairs 0.5 m apart) against the reference, no alignment. The ratio column is
ATE computed torque / ATE kinematic (below 1: the model-based controller follows more closely).
With --plots, one PNG per trajectory (reference and both controllers with the rider) into
mecanum_control/docs/ (or the folder given). About a minute; with the plots two.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mecanum_bringup.pathplot import Path2D, plot_paths
from mecanum_control.evaluation import CONTROLLERS, OFF_CENTRE_RIDER, follow, format_table, table
from mecanum_control.trajectories import BUILTIN, builtin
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--speed', type=float, default=1.0, help='speed factor of the built-in set')
    parser.add_argument('--plots', type=Path, nargs='?', const=DOCS, default=None,
                        help=f'write the PNGs into this folder (default {DOCS})')
    args = parser.parse_args()
    start = time.perf_counter()
    print(format_table(table(BUILTIN, args.speed)))
    print('\nfast turns (1.3x: the curve near its moment limit with the rider):')
    print(format_table(table(('curve', 'lateral_arc'), 1.3)))
    if args.plots is not None:
        for name in BUILTIN:
            print('wrote', plot(name, args.speed, args.plots))
    print(f'({time.perf_counter() - start:.0f} s)')


if __name__ == '__main__':
    main()
