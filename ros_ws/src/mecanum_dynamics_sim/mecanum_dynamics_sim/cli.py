"""``mecanum_sim``: run the chapter-4 scenarios, print the final state like the thesis's figure boxes,
plot and export them.

    mecanum_sim list
    mecanum_sim scenario NAME [--model suggested|approximation|both] [--rho-front F --rho-rear R]
                              [--slope DEG] [--duration S] [--dt DT] [--plot out.png] [--csv out.csv]
    mecanum_sim ramp [--slope DEG] [--rider-mass KG --rider-x X --rider-y Y]
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .params import Body, Slope, VehicleParams
from .ramp import THESIS_RAMP_DEG, THESIS_RIDER, ramp_report
from .scenarios import SCENARIOS, Scenario, get_scenario
from .simulate import Trajectory, simulate, thesis_ramp

MODEL_TITLES = {'suggested': 'Suggested Model', 'approximation': 'Approximated Model'}


def run_scenario(scenario: Scenario, model: str, params: VehicleParams, duration: float | None = None,
                 dt: float = 1e-3, slope_deg: float | None = None) -> Trajectory:
    """Simulate one scenario with one model (RK4 at ``dt``); ``slope_deg`` instead of the scenario's
    (the plane rises towards +x of odom)."""
    slope = Slope.degrees(scenario.slope_deg if slope_deg is None else slope_deg)
    return simulate(params, thesis_ramp(scenario.moments, scenario.ramp_time),
                    scenario.duration if duration is None else duration, model=model, dt=dt, slope=slope)


def final_state_box(model: str, trajectory: Trajectory) -> str:
    """The final state the way Figs. 4.17/4.18 print it: Xc, Yc, psi_c (deg), M1..M4."""
    moments = np.asarray(trajectory.torques)[-1]
    lines = [MODEL_TITLES.get(model, model),
             f'Xc : {float(trajectory.x[-1]):.2f} m',
             f'Yc : {float(trajectory.y[-1]):.2f} m',
             f'psi_c : {math.degrees(float(trajectory.psi[-1])):.2f} deg']
    lines += [f'M{i + 1} : {float(m):.2f} N.m' for i, m in enumerate(moments)]
    return '\n'.join(lines)


CSV_COLUMNS = ('model', 't', 'x', 'y', 'psi', 'vx', 'vy', 'wz',
               *(f'phi{i}' for i in range(1, 5)), *(f'phid{i}' for i in range(1, 5)),
               *(f'M{i}' for i in range(1, 5)))


def write_csv(path: Path, runs: dict[str, Trajectory]) -> None:
    """One row per model and sample: pose, body twist, wheel angles/speeds, moments (SI units)."""
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for model, tr in runs.items():
            columns = np.column_stack([tr.t, tr.x, tr.y, tr.psi, tr.vx, tr.vy, tr.wz,
                                       tr.wheel_angles, tr.wheel_speeds, tr.torques])
            for row in columns:
                writer.writerow([model, *(f'{v:.9g}' for v in row)])


def _path_panel(ax, runs: dict[str, Trajectory], title: str) -> None:
    """x-y path of C with heading arrows (5 % of the path's extent long) every 1/20 of the run."""
    extent = max(max(float(np.ptp(tr.x)), float(np.ptp(tr.y))) for tr in runs.values())
    length = 0.05 * max(extent, 0.1)
    for model, tr in runs.items():
        line, color = PLOT_STYLES.get(model, ('-.', 'tab:green'))
        ax.plot(tr.x, tr.y, line, color=color, label=MODEL_TITLES.get(model, model))
        marks = np.linspace(0, len(tr.t) - 1, 21).astype(int)
        ax.quiver(tr.x[marks], tr.y[marks], np.cos(tr.psi[marks]), np.sin(tr.psi[marks]), color=color,
                  angles='xy', scale_units='xy', scale=1.0 / length, width=0.004)
        ax.plot(tr.x[-1:], tr.y[-1:], 's', color=color)
    ax.plot([0.0], [0.0], 'ko', label='start')
    ax.set(xlabel='x_C (m)', ylabel='y_C (m)', title=title)
    ax.set_aspect('equal', adjustable='datalim')


PLOT_STYLES = {'suggested': ('-', 'tab:blue'), 'approximation': ('--', 'tab:red')}


def plot_runs(path: Path, scenario: Scenario, runs: dict[str, Trajectory], params: VehicleParams) -> None:
    """x-y path with heading marks, psi(t), wheel speeds and moments; the models overlaid.

    With both models the suggested path also gets a panel of its own: the approximation often
    runs off tens of metres while the suggested vehicle spirals within a metre."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(16, 9.5))
    ax_path, ax_zoom, ax_moments = axes[0]
    ax_psi, ax_wheels, ax_speed = axes[1]
    _path_panel(ax_path, runs, 'Path of C (arrows: heading, square: end)')
    if len(runs) > 1 and 'suggested' in runs:
        _path_panel(ax_zoom, {'suggested': runs['suggested']}, 'Path of C, suggested model only')
    else:
        ax_zoom.set_visible(False)
    for model, tr in runs.items():
        line, color = PLOT_STYLES.get(model, ('-.', 'tab:green'))
        label = MODEL_TITLES.get(model, model)
        ax_psi.plot(tr.t, np.degrees(tr.psi), line, color=color, label=label)
        for i in range(4):
            ax_wheels.plot(tr.t, tr.wheel_speeds[:, i], line, color=f'C{i}', label=f'{label}: wheel {i + 1}')
        ax_speed.plot(tr.t, np.hypot(tr.vx, tr.vy), line, color=color, label=f'{label}: |v| (m/s)')
        ax_speed.plot(tr.t, tr.wz, line, color=color, alpha=0.4, label=f'{label}: wz (rad/s)')
    first = next(iter(runs.values()))
    for i in range(4):
        ax_moments.plot(first.t, first.torques[:, i], color=f'C{i}', label=f'M{i + 1}')
    ax_moments.set(xlabel='t (s)', ylabel='M (N m)', title='Driving moments (Fig. 4.1 ramp)')
    ax_psi.set(xlabel='t (s)', ylabel='psi (deg)', title='Heading psi(t)')
    ax_wheels.set(xlabel='t (s)', ylabel='phi_dot (rad/s)', title='Wheel speeds')
    ax_speed.set(xlabel='t (s)', title='Speed of C and yaw rate')
    for ax in axes.ravel():
        if ax.get_visible():
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(f'{scenario.title} ({scenario.figure}): rho_front = {params.rho_front:.3f} m, '
                 f'rho_rear = {params.rho_rear:.3f} m')
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='mecanum_sim', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('list', help='list the scenarios')
    run = sub.add_parser('scenario', help='run one scenario')
    run.add_argument('name', help='scenario name (see "mecanum_sim list")')
    run.add_argument('--model', choices=('suggested', 'approximation', 'both'), default='both')
    run.add_argument('--rho-front', type=float, default=None, help='rho2: C to the front axle (m)')
    run.add_argument('--rho-rear', type=float, default=None, help='rho1: C to the rear axle (m)')
    run.add_argument('--slope', type=float, default=None, metavar='DEG',
                     help="ground inclined by DEG degrees, rising towards +x (default: the scenario's)")
    run.add_argument('--duration', type=float, default=None,
                     help="simulated time (s); default the scenario's own: 8 s, 5.5 s for complex")
    run.add_argument('--dt', type=float, default=1e-3, help='RK4 step (s)')
    run.add_argument('--plot', type=Path, default=None, help='write a PNG plot here')
    run.add_argument('--csv', type=Path, default=None, help='write the trajectories as CSV here')
    ramp = sub.add_parser('ramp', help='the wheel moments that hold the vehicle on a slope; can it climb?')
    ramp.add_argument('--slope', type=float, default=THESIS_RAMP_DEG, metavar='DEG', help='slope (deg)')
    ramp.add_argument('--rider-mass', type=float, default=THESIS_RIDER.mass, help='rider (kg); 0: empty')
    ramp.add_argument('--rider-x', type=float, default=0.0, help="rider's centre of mass in base_link (m)")
    ramp.add_argument('--rider-y', type=float, default=0.0, help="rider's centre of mass in base_link (m)")
    return parser


def _ramp(args: argparse.Namespace) -> int:
    try:
        rider = Body(args.rider_mass, args.rider_x, args.rider_y)
        empty = ramp_report(VehicleParams(), slope_deg=args.slope)
        loaded = ramp_report(VehicleParams(payload=rider), slope_deg=args.slope) if rider.mass else None
    except ValueError as error:
        print(f'mecanum_sim: {error}', file=sys.stderr)
        return 2
    print('Table 4.2 vehicle, empty:')
    print('\n'.join(empty.lines()))
    if loaded is not None:
        print(f'with a {rider.mass:g} kg rider at ({rider.x:g}, {rider.y:g}) m:')
        print('\n'.join(loaded.lines()))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == 'list':
        for s in SCENARIOS.values():
            moments = ', '.join(f'{m:+.2f}' for m in s.moments)
            print(f'{s.name:15s} {s.title:30s} M = ({moments}) N m  {s.figure}'
                  + (f'  [{s.note}]' if s.note else ''))
        return 0
    if args.command == 'ramp':
        return _ramp(args)
    try:
        scenario = get_scenario(args.name)
        overrides = {k: v for k, v in (('rho_front', args.rho_front), ('rho_rear', args.rho_rear))
                     if v is not None}
        params = VehicleParams(**overrides)
        if args.slope is not None:
            Slope.degrees(args.slope)  # ValueError on a bad angle, before any run
        if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
            raise ValueError(f'--duration must be positive, got {args.duration}')
        if not (math.isfinite(args.dt) and 0.0 < args.dt <= 0.1):
            raise ValueError(f'--dt must lie in (0, 0.1] s, got {args.dt}')
        duration = args.duration if args.duration is not None else scenario.duration
        if abs(round(duration / args.dt) * args.dt - duration) > 1e-9 * max(duration, args.dt):
            raise ValueError(f'--duration {duration} s is not a whole number of --dt {args.dt} s steps')
    except (KeyError, ValueError, TypeError) as error:
        print(f'mecanum_sim: {error.args[0] if error.args else error}', file=sys.stderr)
        return 2
    models = ('suggested', 'approximation') if args.model == 'both' else (args.model,)
    runs = {m: run_scenario(scenario, m, params, args.duration, args.dt, args.slope) for m in models}
    slope = scenario.slope_deg if args.slope is None else args.slope
    print(f'{scenario.title} ({scenario.figure}), {float(runs[models[0]].t[-1]):.2f} s, '
          f'rho_front = {params.rho_front:.3f} m, rho_rear = {params.rho_rear:.3f} m'
          + (f', slope {slope:g} deg rising towards +x' if slope else ''))
    for model, trajectory in runs.items():
        print()
        print(final_state_box(model, trajectory))
    if args.csv is not None:
        write_csv(args.csv, runs)
        print(f'\nwrote {args.csv}')
    if args.plot is not None:
        plot_runs(args.plot, scenario, runs, params)
        print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
