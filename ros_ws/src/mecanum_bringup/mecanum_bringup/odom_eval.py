"""``odom_eval``: odometry against ground truth from a rosbag2 bag.

    odom_eval BAG [--odom odom] [--gt auto|mocap/vehicle/odom|ground_truth|TOPIC]
              [--align se2|first|none] [--delta 1.0 --unit m|s] [--max-gap 0.1] [--plot paths.png]

Reads nav_msgs/Odometry on both topics (mecanum_ros_common.bagio, rclpy deserialisation), stamps from the
message headers (the bag's receive time where a header stamp is zero), interpolates the truth at the
odometry stamps, aligns the odometry to the truth in SE(2) and prints ATE and RPE
(see mecanum_bringup.trajectory_eval). Topic names match with or without a leading slash, and a
namespaced topic (``/robot1/odom``) matches ``odom`` when it is the only one that does.
Exit status: 0 ok, 2 bad input (missing bag or topic, no overlap).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mecanum_ros_common.bagio import bag_topics, read_bag

from .pathplot import Path2D, plot_paths, pose_of, stamp_of, yaw_of
from .trajectory_eval import Evaluation, Trajectory, evaluate

GT_CANDIDATES = ('mocap/vehicle/odom', 'ground_truth')


def _match(topics: list[str], name: str) -> str | None:
    want = name if name.startswith('/') else '/' + name
    norm = {t if t.startswith('/') else '/' + t: t for t in topics}
    if want in norm:
        return norm[want]
    hits = [t for n, t in norm.items() if n.endswith(want)]
    return hits[0] if len(hits) == 1 else None


def read_odometry(bag: Path, topics: list[str]) -> dict[str, Trajectory]:
    """Trajectories of the named Odometry topics (names as given; KeyError if one is missing)."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    types = bag_topics(bag)
    present = sorted(types)
    resolved = {}
    for name in topics:
        topic = _match(present, name)
        if topic is None:
            raise KeyError(f'topic {name!r} not in the bag (topics: {present})')
        resolved[topic] = name
    for topic in resolved:
        if types[topic] != 'nav_msgs/msg/Odometry':
            raise ValueError(f'{topic} carries {types[topic]}, not nav_msgs/msg/Odometry')
    out: dict[str, list[tuple[float, float, float, float]]] = {}
    bad = 0
    for message in read_bag(bag, resolved):
        try:
            msg = deserialize_message(message.data, Odometry)
        except Exception:  # a corrupt record: count it, keep the rest
            bad += 1
            continue
        p = pose_of(msg)
        row = (stamp_of(msg, message.stamp_ns), p.position.x, p.position.y, yaw_of(p.orientation))
        out.setdefault(resolved[message.topic], []).append(row)
    if bad:
        print(f'odom_eval: skipped {bad} undecodable messages', file=sys.stderr)
    result = {}
    for name in topics:
        rows = np.array(out.get(name, []), float).reshape(-1, 4)
        result[name] = Trajectory(rows[:, 0], rows[:, 1:3], rows[:, 3])
    return result


def resolve_gt(bag: Path, gt: str) -> str:
    if gt != 'auto':
        return gt
    present = sorted(bag_topics(bag))
    for cand in GT_CANDIDATES:
        if _match(present, cand):
            return cand
    raise KeyError(f'no ground truth topic ({", ".join(GT_CANDIDATES)}) in the bag (topics: {present})')


def format_report(ev: Evaluation, odom: str, gt: str) -> str:
    a, r = ev.ate, ev.rpe
    tx, ty = ev.translation
    lines = [f'{odom} against {gt}: {a.n} associated poses over {ev.ref.t[-1] - ev.ref.t[0]:.2f} s, '
             f'{ev.path_length:.3f} m of ground-truth path',
             f'alignment: rotation {np.degrees(ev.theta):+.3f} deg, translation ({tx:+.4f}, {ty:+.4f}) m',
             f'ATE (m): rmse {a.rmse:.4f}  mean {a.mean:.4f}  median {a.median:.4f}  max {a.max:.4f}; '
             f'yaw rmse {a.yaw_rmse_deg:.3f} deg',
             f'RPE over {r.delta:g} {r.unit} ({r.n} pairs): translation rmse {r.trans_rmse:.4f} m, '
             f'rotation rmse {r.rot_rmse_deg:.3f} deg'
             + (f', drift {r.drift_percent:.2f} %' if r.unit == 'm' else '')]
    return '\n'.join(lines)


def plot(ev: Evaluation, path: Path, odom: str, gt: str) -> Path:
    def path2d(tr: Trajectory) -> Path2D:
        return Path2D(tr.t, tr.xy[:, 0], tr.xy[:, 1], np.unwrap(tr.yaw))

    paths = [(f'{gt} (ground truth)', path2d(ev.ref)), (f'{odom} (aligned)', path2d(ev.est))]
    title = f'ATE rmse {ev.ate.rmse:.3f} m, RPE/{ev.rpe.delta:g}{ev.rpe.unit} {ev.rpe.trans_rmse:.3f} m'
    return plot_paths(paths, path, title, marks=[('start', 0.0)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='odom_eval', description=__doc__.split('\n\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bag', type=Path)
    ap.add_argument('--odom', default='odom', help='estimate topic (default: odom)')
    ap.add_argument('--gt', default='auto', help='ground truth topic: auto (mocap/vehicle/odom, else '
                    'ground_truth) or a topic name')
    ap.add_argument('--align', choices=('se2', 'first', 'none'), default='se2')
    ap.add_argument('--delta', type=float, default=1.0, help='RPE pair spacing (default 1.0)')
    ap.add_argument('--unit', choices=('m', 's'), default='m', help='RPE spacing in metres or seconds')
    ap.add_argument('--max-gap', type=float, default=0.1, help='s, longest ground-truth gap to interpolate')
    ap.add_argument('--plot', type=Path, help='write both paths to this PNG')
    args = ap.parse_args(argv)
    try:
        if not args.bag.exists():
            raise OSError(f'no bag at {args.bag}')
        gt = resolve_gt(args.bag, args.gt)
        tr = read_odometry(args.bag, [args.odom, gt])
        ev = evaluate(tr[args.odom], tr[gt], args.align, args.delta, args.unit, args.max_gap)
    except (OSError, ValueError, KeyError) as exc:
        print(f'odom_eval: {exc}', file=sys.stderr)
        return 2
    print(format_report(ev, args.odom, gt))
    if args.plot:
        print(f'wrote {plot(ev, args.plot, args.odom, gt)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
