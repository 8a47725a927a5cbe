"""``mocap_analyze``: the chapter 5 propulsion analysis of one recorded run.

    mocap_analyze RUN.npz --out DIR            # a Recording archive (npz_recording)
    mocap_analyze --synthetic single_looping --out DIR [--save-synthetic run.npz]
    mocap_analyze RUN.dtrack --names config/thesis_targets.yaml --out DIR
    mocap_analyze RUN.trc --rename RHAND=hand_right --rename LHAND=hand_left

Prints the per-push table (thetaC, thetaR, thetaP, thetaS, cycle and push times, stroke pattern),
push frequency, motion span, chair speed max/min/mean (Table 5.3), left/right lag and the run's
stroke pattern (--json: the same as JSON); writes <prefix>_paths.png, <prefix>_joint_angles.png,
<prefix>_push_angles.png and, with --csv, the push table. Other formats (recorded DTrack streams,
C3D, TRC, CSV) are read with ``mocap_bridge.sources.read_recording``; DTrack bodies are named by
--names (else ``body<id>``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from mocap_bridge.recording import Recording
from wheelchair_propulsion.npz_recording import load_npz, save_npz
from wheelchair_propulsion.propulsion import AnalysisConfig, PropulsionResult, analyze, push_table, summary
from wheelchair_propulsion.synthetic import PATTERNS, SyntheticConfig, generate


def load_recording(path: Path, fmt: str = 'auto', names: str = '') -> Recording:
    """A recorded run: an .npz archive here, any other format (recorded DTrack streams, C3D, TRC,
    CSV) through ``mocap_bridge.sources``; ``names`` as mocap_to_bag's --names (a params YAML with
    body_names, e.g. config/thesis_targets.yaml, or a comma list; index = DTrack id)."""
    from mocap_bridge.sources import MocapFileError, check_input_file, read_recording

    if fmt == 'npz' or (fmt == 'auto' and path.suffix == '.npz'):
        check_input_file(path)
        try:
            return load_npz(path)
        except Exception as exc:  # numpy's zip reader on a damaged archive: zlib.error, BadZipFile, ...
            raise MocapFileError(f'{path}: not a recording archive ({type(exc).__name__}: {exc})') from None

    ids: dict[int, str] = {}
    if names:
        from mocap_bridge.params_file import load_names

        ids = load_names(names)
    return read_recording(path, fmt, ids or None)


def format_report(result: PropulsionResult) -> str:
    lines = []
    rows = push_table(result)
    if rows:
        lines.append(f'{"side":<6}{"n":>3}{"t_contact":>10}{"thetaC":>8}{"thetaR":>8}{"thetaP":>8}'
                     f'{"thetaS":>8}{"push_s":>8}{"cycle_s":>8}  pattern')
        for r in rows:
            lines.append(f'{r["side"]:<6}{r["n"]:>3}{r["t_contact"]:>10.3f}{r["theta_C"]:>8.1f}'
                         f'{r["theta_R"]:>8.1f}{r["theta_P"]:>8.1f}{r["theta_S"]:>8.1f}'
                         f'{r["push_s"]:>8.3f}{r["cycle_s"]:>8.3f}  {r["pattern"]}')
    else:
        lines.append('no pushes detected')
    lines.append('angles in deg: thetaC, thetaR from top dead centre (+ in the rotation direction RD), '
                 'thetaP = thetaR - thetaC, thetaS from the rearward horizontal')
    for s in result.sides.values():
        lines.append(f'{s.side}: RD {s.rd:+d}, {len(s.pushes)} pushes, '
                     f'push frequency {s.push_frequency:.3f} Hz, '
                     f'hand motion span MS {s.motion_span:.3f} m, shoulder span {s.shoulder_span:.3f} m, '
                     f'pattern {s.pattern or "-"}')
    st = result.speed_stats
    lines.append(f'chair speed (m/s) over t = {st.t0:.2f}..{st.t1:.2f} s: '
                 f'max {st.max:.3f}  min {st.min:.3f}  mean {st.mean:.3f}')
    if len(result.sides) == 2:
        lines.append(f'left/right: hand-angle cross-correlation lag {result.lag * 1000:+.1f} ms '
                     f'({result.lag_phase_deg:+.1f} deg of a cycle), contact lag '
                     f'{result.contact_lag * 1000:+.1f} ms (+: right behind left)')
    lines.append(f'stroke pattern (heuristic): {result.pattern or "-"}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='mocap_analyze', description=__doc__.split('\n\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('run', nargs='?', type=Path,
                    help='recorded run (.npz, or a format mocap_bridge.sources reads)')
    ap.add_argument('--format', default='auto', choices=('auto', 'npz', 'dtrack', 'c3d', 'trc', 'csv'),
                    help='input format (auto: by suffix; DTrack logs otherwise)')
    ap.add_argument('--synthetic', choices=PATTERNS, help='analyse a synthetic run with this stroke pattern')
    ap.add_argument('--save-synthetic', type=Path, help='also write the synthetic run as .npz')
    ap.add_argument('--names', default='', help='DTrack body names: a params YAML with body_names '
                    '(config/thesis_targets.yaml) or a comma list, index = DTrack id')
    ap.add_argument('--rename', action='append', default=[], metavar='OLD=NEW', help='rename a body')
    ap.add_argument('--out', type=Path, default=Path('.'), help='directory for the PNGs (default: .)')
    ap.add_argument('--prefix', default='propulsion')
    ap.add_argument('--csv', type=Path, help='write the per-push table as CSV')
    ap.add_argument('--json', type=Path, help='write the results (speeds, lag, pattern, pushes) as JSON')
    ap.add_argument('--no-plots', action='store_true')
    ap.add_argument('--start', type=float, help='analyse from this time (s)')
    ap.add_argument('--end', type=float, help='analyse up to this time (s)')
    ap.add_argument('--wheel-radius', type=float, default=AnalysisConfig.wheel_radius,
                    help='m, used only when the wheel targets carry no rotation')
    args = ap.parse_args(argv)
    try:
        if args.synthetic:
            rec, _ = generate(SyntheticConfig(pattern=args.synthetic))
            if args.save_synthetic:
                save_npz(rec, args.save_synthetic)
        elif args.run is not None:
            rec = load_recording(args.run, args.format, args.names)
        else:
            ap.error('give a recorded run or --synthetic PATTERN')
        names = dict(r.split('=', 1) for r in args.rename)
        if names:
            rec = rec.renamed(names)
        if args.start is not None or args.end is not None:
            rec = rec.between(args.start if args.start is not None else -float('inf'),
                              args.end if args.end is not None else float('inf'))
        result = analyze(rec, AnalysisConfig(wheel_radius=args.wheel_radius))
    except (OSError, ValueError, KeyError) as exc:
        print(f'mocap_analyze: {exc}', file=sys.stderr)
        return 2
    print(format_report(result))
    if args.csv:
        rows = push_table(result)
        with args.csv.open('w', newline='') as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ['side'])
            w.writeheader()
            w.writerows(rows)
    if args.json:
        args.json.write_text(json.dumps(summary(result), indent=1) + '\n')
    if not args.no_plots:
        from wheelchair_propulsion.propulsion_plots import plot_all
        title = str(args.run.name) if args.run else f'synthetic {args.synthetic}'
        for p in plot_all(result, args.out, args.prefix, title):
            print(f'wrote {p}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
