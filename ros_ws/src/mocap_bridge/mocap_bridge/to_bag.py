"""mocap_to_bag: a recorded DTrack stream, C3D, TRC or CSV file into a rosbag2 bag (rosbags).

The bag holds exactly the data topics mocap_node publishes for the same input (the messages come
from the same MessageBuilder, serialised with rclpy.serialization.serialize_message):
mocap/<name>/pose, mocap/bodies, mocap/markers and, with --vehicle, mocap/vehicle/odom.
/diagnostics is not written (it describes a live connection, not the data).

Stamps: DTrack streams map the DTrack time onto the recorded receive times with the node's offset
estimator (--stamp-source dtrack, the default) or use the receive times; C3D/TRC/CSV frames are
stamped --start-time + t. The bag's receive timestamps equal the header stamps.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml
from rclpy.serialization import serialize_message

from mocap_bridge.dtrack import parse_frames
from mocap_bridge.messages import MessageBuilder, stamp_ns
from mocap_bridge.recording import Recording
from mocap_bridge.sources import detect_format, read_dtrack_log, read_recording
from mocap_bridge.timing import ClockOffset


def _yaml_params(path: Path) -> dict:
    """The parameters of a params YAML (``node: ros__parameters: {...}``) or a flat mapping."""
    data = yaml.safe_load(path.read_text())
    return next(iter(data.values()))['ros__parameters'] if 'body_names' not in data else data


def load_names(spec: str) -> dict[int, str]:
    """Body names from a params YAML (body_names list, as the node takes it) or 'name0,name1,...'."""
    if not spec:
        return {}
    path = Path(spec)
    names = _yaml_params(path).get('body_names', []) if path.exists() else spec.split(',')
    return {i: n.strip() for i, n in enumerate(names) if n and n.strip()}


# The node's parameters that shape its messages, with the node's defaults.
NODE_DEFAULTS = {'hybrid_body_names': [], 'vehicle_body': '', 'vehicle_child_frame': 'base_link',
                 'frame_id': 'mocap',
                 'stamp_source': 'dtrack', 'offset_window': 2.0, 'twist_cutoff_hz': 10.0,
                 'publish_markers': True, 'publish_tf': True}


def node_parameters(spec: str) -> dict:
    """NODE_DEFAULTS with the values of a params YAML (``spec`` a path; a name list gives none)."""
    path = Path(spec) if spec else None
    given = _yaml_params(path) if path and path.exists() else {}
    return {name: given.get(name, default) for name, default in NODE_DEFAULTS.items()}


def message_stream(path: str, fmt: str, builder: MessageBuilder, stamp_source: str = 'dtrack',
                   start_time: float = 0.0, offset_window: float = 2.0, rec: Recording | None = None):
    """(stamp_ns, topic, msg) for every message the node would publish for this input
    (``rec``: the C3D/TRC/CSV file already read, so it is not read again)."""
    fmt = detect_format(path) if fmt == 'auto' else fmt
    if fmt == 'dtrack':
        log = read_dtrack_log(path)
        for err in log.errors:
            print(f'mocap_to_bag: {path}: {err}', file=sys.stderr)
        offset = ClockOffset(window=offset_window)
        frames = parse_frames([data for _, data in log.datagrams])
        for (receive_time, _), frame in zip(log.datagrams, frames, strict=True):
            if frame.empty:
                continue  # the node skips these too
            stamp = offset.stamp(frame.timestamp, receive_time, stamp_source == 'dtrack')
            for topic, msg in builder.build_frame(stamp, frame):
                yield stamp_ns(msg.header.stamp), topic, msg
        return
    rec = read_recording(path, fmt) if rec is None else rec
    ids = {name: (track.id if track.id is not None else k)
           for k, (name, track) in enumerate(rec.bodies.items())}
    for i in range(len(rec)):
        for topic, msg in builder.build_recording_frame(start_time + float(rec.t[i]), rec, i, ids):
            yield stamp_ns(msg.header.stamp), topic, msg


def write_bag(output: str, stream, topics: dict[str, type], storage: str = 'mcap',
              namespace: str = '/') -> int:
    """Write the stream into a rosbag2 bag; relative topics get ``namespace`` in front, so the bag
    names them as a recording of the live node in that namespace would (``/mocap/markers``)."""
    from mecanum_ros_common.bagio import BagWriter  # Jazzy's bag layout, as bag_record writes it

    count = 0
    prefix = '/' + namespace.strip('/') + '/' if namespace.strip('/') else '/'
    names = {topic: topic if topic.startswith('/') else prefix + topic for topic in topics}
    with BagWriter(output, storage) as writer:
        for topic, msg_type in topics.items():
            writer.add_topic(names[topic], f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}')
        for t_ns, topic, msg in stream:
            writer.write(names[topic], t_ns, serialize_message(msg))
            count += 1
    return count


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='mocap_to_bag', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('input', help='.dtrack log, .c3d, .trc or .csv')
    ap.add_argument('-o', '--output', required=True, help='bag directory to create')
    ap.add_argument('--format', default='auto', choices=['auto', 'dtrack', 'c3d', 'trc', 'csv'])
    ap.add_argument('--storage', default='mcap', choices=['mcap', 'sqlite3'])
    ap.add_argument('--names', default='', help='the node\'s params YAML (e.g. thesis_targets.yaml: '
                    'body_names, vehicle_body, frame ids, stamp source, ... as the node takes them) or a '
                    'comma list of names; index = DTrack id. Recordings with named bodies keep their names. '
                    'The options below override the YAML')
    ap.add_argument('--vehicle', default=None, help='body published as mocap/vehicle/odom')
    ap.add_argument('--vehicle-child-frame', default=None, help='default base_link')
    ap.add_argument('--frame-id', default=None, help='default mocap')
    ap.add_argument('--stamp-source', default=None, choices=['dtrack', 'receive'], help='default dtrack')
    ap.add_argument('--start-time', type=float, default=0.0, help='stamp of t = 0 for c3d/trc/csv (s)')
    ap.add_argument('--namespace', default='/',
                    help="namespace of the node the bag stands for (topics become /<ns>/mocap/...)")
    ap.add_argument('--no-markers', action='store_true')
    ap.add_argument('--no-tf', action='store_true',
                    help='leave out /tf (written only where tf2_msgs imports, as the node does)')
    args = ap.parse_args(argv)

    fmt = detect_format(args.input) if args.format == 'auto' else args.format
    names = load_names(args.names)
    rec = None
    if fmt != 'dtrack':
        rec = read_recording(args.input, fmt)
        names = {(t.id if t.id is not None else k): n for k, (n, t) in enumerate(rec.bodies.items())} | names
    given = node_parameters(args.names)
    for option, name in (('vehicle', 'vehicle_body'), ('vehicle_child_frame', 'vehicle_child_frame'),
                         ('frame_id', 'frame_id'), ('stamp_source', 'stamp_source')):
        if getattr(args, option) is not None:
            given[name] = getattr(args, option)
    builder = MessageBuilder(names, given['frame_id'], given['vehicle_body'], given['vehicle_child_frame'],
                             float(given['twist_cutoff_hz']),
                             publish_markers=given['publish_markers'] and not args.no_markers,
                             publish_tf=given['publish_tf'] and not args.no_tf,
                             hybrid_names={i: n for i, n in enumerate(given['hybrid_body_names']) if n})
    topics = builder.topics()
    try:
        messages = message_stream(args.input, fmt, builder, given['stamp_source'], args.start_time,
                                  float(given['offset_window']), rec=rec)
        count = write_bag(args.output, messages, topics, args.storage, args.namespace)
    except FileExistsError:
        print(f'mocap_to_bag: {args.output} exists', file=sys.stderr)
        return 1
    print(f'mocap_to_bag: wrote {count} messages on {len(topics)} topics to {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
