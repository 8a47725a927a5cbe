"""``mecanum_identify``: the vehicle's model parameters from a recorded run.

    mecanum_identify BAG -o calibrated.yaml [--mass KG | --stall-torque NM] [--wheel-inertia KGM2]
                     [--motor-damping NMS] [--max-torque 0.9] [--input auto|duty|effort]
                     [--holdout 0.25] [--validate OTHER_BAG ...] [--cutoff HZ] [--min-speed 0.1]
                     [--tolerance-factor 1] [--plot PNG]

Fits the suggested model to the first part of the run, simulates the fitted and the uncalibrated
(sim_node's default) model on the held-out rest and on every ``--validate`` bag, prints both
errors, plots them (PNG next to the YAML) and writes the determined parameters as a sim_node params
file. A duty run needs one known quantity for the scale (``--mass``, or ``--stall-torque``).
``wheel_inertia`` is taken as known (``--wheel-inertia``, default the thesis's m1 R^2 / 2): with
45 degree rollers it enters the translation as m + 4 J1 / R^2 together with the mass, and the fit
cannot tell the two apart (measured: a free J1 shifts the whole scale by tens of percent).
Exit status: 0 written, every parameter determined; 3 written without the parameters listed as not
determined; 2 bad input (one ``cannot start: <reason>`` line).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import yaml

from mecanum_dynamics_sim import VehicleParams
from mecanum_kinematics import MecanumGeometry

from .bag_input import BagError, Recording, read_recording
from .calibration import Estimate, estimates, sim_parameters
from .identify import Fit, IdentificationError, Options, identify
from .pipeline import Prepared, RunError, prepare
from .validate import ModelParams, plot, simulate

EXIT_OK, EXIT_BAD_INPUT, EXIT_PARTIAL = 0, 2, 3
UNITS = {'mass': 'kg', 'com_x': 'm', 'com_y': 'm', 'yaw_inertia': 'kg m^2', 'wheel_inertia': 'kg m^2',
         'viscous_friction': 'N m s/rad', 'dry_friction': 'N m', 'motor_stall_torque': 'N m',
         'motor_damping': 'N m s/rad'}
NODE_KEY = '/**'  # rcl's wildcard: the file applies to sim_node under any name and namespace
KNOWN_AS = {'mass': 'mass', 'wheel_inertia': 'wheel_inertia', 'motor_stall_torque': 'motor_gain'}


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite positive number, got {text}')
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number >= 0, got {text}')
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value < 0.9:
        raise argparse.ArgumentTypeError(f'must lie in (0, 0.9), got {text}')
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='mecanum_identify', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='rosbag2 bag with joint_states and wheel_duty or wheel_efforts')
    p.add_argument('-o', '--output', required=True, help='the sim_node params file to write (YAML)')
    p.add_argument('--mass', type=_positive, help='the weighed total mass (kg): fixes the scale')
    p.add_argument('--stall-torque', type=_positive, help='known motor gain G_u (N m at full duty)')
    p.add_argument('--wheel-inertia', type=_non_negative, default=float(VehicleParams().J1),
                   help='one wheel about its axle, rotor reflected included (kg m^2)')
    p.add_argument('--motor-damping', type=_non_negative,
                   help='known back-EMF damping G_e (N m s/rad): separates it from viscous friction')
    p.add_argument('--max-torque', type=_positive, default=Options.max_torque,
                   help='the driver current limit as a wheel moment (N m)')
    p.add_argument('--input', choices=('auto', 'duty', 'effort'), default='auto')
    p.add_argument('--holdout', type=_fraction, default=0.25, help='end fraction kept for validation')
    p.add_argument('--validate', action='append', default=[], metavar='BAG',
                   help='another recorded run to validate on (repeatable)')
    p.add_argument('--cutoff', type=_positive, help='low-pass cut-off (Hz); default from the excitation band')
    p.add_argument('--min-speed', type=_non_negative, default=Options.min_speed,
                   help='samples with a slower wheel are left out (rad/s)')
    p.add_argument('--tolerance-factor', type=_positive, default=1.0,
                   help='scales the largest standard error a determined parameter may have '
                        '(2 %% for mass properties and motor gains, 3 mm for the centre of mass, ...)')
    p.add_argument('--plot', help='validation plot (PNG); default: next to the output')
    return p


def _known(args: argparse.Namespace, recording: Recording) -> dict[str, float]:
    known = {'wheel_inertia': args.wheel_inertia}
    if args.mass is not None:
        known['mass'] = args.mass
    if args.stall_torque is not None:
        if recording.kind != 'duty':
            raise IdentificationError('--stall-torque needs a duty run; this run commands moments')
        known['motor_gain'] = args.stall_torque
    if recording.kind == 'duty' and args.mass is None and args.stall_torque is None:
        raise IdentificationError('a duty run determines the parameters only up to one common scale: '
                                  'give one known quantity, --mass KG (the vehicle weighed) '
                                  'or --stall-torque NM')
    return known


def _report(fit: Fit, found: list[Estimate], prepared: Prepared) -> list[str]:
    s = prepared.signals
    lines = [f'{prepared.recording.kind} run: {len(prepared.t)} samples at {s.rate:.0f} Hz, '
             f'low-pass {s.cutoff:.2f} Hz; fitted {fit.samples_used} of {fit.samples_total} samples '
             f'({fit.excluded_at_limit} at the current limit, {fit.excluded_slow} with a wheel below the '
             f'minimum speed, {fit.excluded_edges} filter edges left out)']
    if prepared.bridged:
        lines.append(f'{prepared.bridged} missing joint_states samples bridged by interpolation')
    for (topic, reason), count in sorted(prepared.recording.rejected.items()):
        lines.append(f'{count} {topic} messages left out: {reason}')
    lines.append('known: ' + ', '.join(f'{k} = {v:g}' for k, v in fit.known.items())
                 + ' (the standard errors below are statistical: an error in these is not in them)')
    for e in found:
        base = e.name.split('[')[0]
        if not e.determined:  # no number for what the run cannot tell
            lines.append(f'  {e.name:22s} NOT DETERMINED: {e.reason}')
            continue
        remark = f'   ({e.reason})' if e.reason else ''
        if KNOWN_AS.get(base) in fit.known:
            remark = '   (known, not fitted)'
        lines.append(f'  {e.name:22s} {e.value:12.6g} +- {e.std_error:.2g} {UNITS[base]}{remark}')
    return lines


def params_file(params: dict, header: list[str]) -> str:
    body = yaml.safe_dump({NODE_KEY: {'ros__parameters': params}}, sort_keys=False)
    return ''.join(f'# {line}\n' for line in header) + body


def _validate(prepared_runs: list[tuple[str, Prepared, int, int]], params: dict,
              geometry: MecanumGeometry, max_torque: float, plot_path: Path) -> list[str]:
    uncalibrated = ModelParams.defaults(geometry, max_torque)
    calibrated = uncalibrated.with_values(params)
    lines = []
    for i, (label, prepared, start, stop) in enumerate(prepared_runs):
        segment = prepared.segment(start, stop)
        before, after = simulate(uncalibrated, geometry, segment), simulate(calibrated, geometry, segment)
        ratio = before.speed_rms / max(after.speed_rms, 1e-12)
        line = (f'validation on {label}: wheel speed error {before.speed_rms:.4g} rad/s rms uncalibrated, '
                f'{after.speed_rms:.4g} calibrated ({ratio:.1f} times better)')
        if before.position_rms is not None and after.position_rms is not None:
            line += (f'; position error {before.position_rms:.4g} m rms uncalibrated, '
                     f'{after.position_rms:.4g} m calibrated')
        lines.append(line)
        target = plot_path if i == 0 else plot_path.with_name(f'{plot_path.stem}_{i}{plot_path.suffix}')
        plot(str(target), segment, before, after, f'mecanum_identify: {label}')
        lines.append(f'plot: {target}')
    return lines


def run(args: argparse.Namespace) -> int:
    geometry = MecanumGeometry()
    recording = read_recording(args.bag, args.input)
    known = _known(args, recording)
    prepared = prepare(recording, args.cutoff)
    split = int(len(prepared.t) * (1.0 - args.holdout))
    options = Options(max_torque=args.max_torque, min_speed=args.min_speed,
                      motor_damping=args.motor_damping)
    fit = identify(prepared.signals_between(0, split), geometry, known, options)
    found = estimates(fit, args.motor_damping, args.tolerance_factor)
    params = sim_parameters(found)
    missing = [e for e in found if not e.determined]
    lines = _report(fit, found, prepared)
    runs = [(f'the held-out last {args.holdout:.0%} of {args.bag}', prepared, split, len(prepared.t))]
    for other in args.validate:
        other_run = prepare(read_recording(other, args.input), prepared.signals.cutoff)
        runs.append((other, other_run, 0, len(other_run.t)))
    output = Path(args.output)
    plot_path = Path(args.plot) if args.plot else output.with_suffix('.png')
    lines += _validate(runs, params, geometry, args.max_torque, plot_path)
    header = [f'sim_node parameters identified by mecanum_identify from {args.bag}',
              'load with: sim_node --ros-args --params-file THIS_FILE (the key /** matches any node '
              'name and namespace, e.g. -r __ns:=/vehicle)',
              *lines]
    if missing:
        header.append('not determined (omitted, sim_node keeps its defaults): '
                      + '; '.join(f'{e.name}: {e.reason}' for e in missing))
    if recording.kind == 'duty' and args.motor_damping is None:
        header.append('motor_damping and viscous_friction: a duty run determines only their sum per wheel; '
                      'give --motor-damping or record a moment-mode run (wheel_efforts) to separate them')
    output.write_text(params_file(params, header))
    for line in header[2:]:
        print(line)
    print(f'wrote {output}')
    return EXIT_PARTIAL if missing else EXIT_OK


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run(args)
    except (BagError, RunError, IdentificationError, OSError) as error:
        print(f'cannot start: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == '__main__':
    sys.exit(main())
