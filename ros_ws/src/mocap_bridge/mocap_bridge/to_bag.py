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
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from rclpy.serialization import serialize_message

from mecanum_ros_common.params_file import fully_qualified
from mocap_bridge.dtrack import parse_frames
from mocap_bridge.messages import MARKER_NAMES_TOPIC, MessageBuilder, stamp_ns
from mocap_bridge.node import MOCAP_PARAMETERS, validate_parameter
from mocap_bridge.params_file import NODE, is_params_file, load_names, params_of
from mocap_bridge.recording import Recording
from mocap_bridge.sources import (
    MAX_STAMP,
    MocapFileError,
    check_input_file,
    detect_format,
    read_dtrack_log,
    read_recording,
)
from mocap_bridge.timing import ClockOffset

# The node's parameters that shape its messages, with the node's defaults (from its spec list; the
# node's [''] is its empty name list: ROS cannot type an empty list).
SHAPING = ('hybrid_body_names', 'vehicle_body', 'vehicle_child_frame', 'frame_id', 'stamp_source',
           'offset_window', 'twist_cutoff_hz', 'publish_markers', 'publish_tf', 'marker_names')
NODE_DEFAULTS = {spec.name: [] if spec.default == [''] else spec.default
                 for spec in MOCAP_PARAMETERS if spec.name in SHAPING}


def node_parameters(spec: str, node: str = NODE) -> dict:
    """NODE_DEFAULTS with the values a params YAML gives the node ``node`` (``spec`` a path; a name
    list gives none)."""
    path = Path(spec) if spec else None
    given = params_of(path, node) if path and is_params_file(path) else {}
    out = {name: given.get(name, default) for name, default in NODE_DEFAULTS.items()}
    for name, value in out.items():
        # the types the node declares them with (a YAML 5 for a float is refused by the node too)
        default = NODE_DEFAULTS[name]
        wrong = type(value) is not type(default) or (
            isinstance(value, list) and not all(isinstance(v, str) for v in value))
        problem = f'invalid value {value!r} for {name}' if wrong else validate_parameter(name, value)
        if problem:
            raise MocapFileError(f'{spec}: {problem}')
    return out


def message_stream(path: str, fmt: str, builder: MessageBuilder, stamp_source: str = 'dtrack',
                   start_time: float = 0.0, offset_window: float = 2.0, rec: Recording | None = None):
    """(stamp_ns, topic, msg) for every message the node would publish for this input
    (``rec``: the C3D/TRC/CSV file already read, so it is not read again); the latched
    mocap/marker_names, where the builder knows marker labels, first, at the first frame's stamp."""
    names = builder.marker_names_message()
    for k, item in enumerate(_frame_messages(path, fmt, builder, stamp_source, start_time, offset_window,
                                             rec)):
        if k == 0 and names is not None:
            yield item[0], MARKER_NAMES_TOPIC, names
        yield item


def _frame_messages(path: str, fmt: str, builder: MessageBuilder, stamp_source: str, start_time: float,
                    offset_window: float, rec: Recording | None):
    fmt = detect_format(path) if fmt == 'auto' else fmt
    if fmt == 'dtrack':
        check_input_file(path)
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
                    help="namespace of the node the bag stands for (topics become /<ns>/mocap/...; "
                    "the entries of the --names file for <ns>/mocap_node apply)")
    ap.add_argument('--no-markers', action='store_true')
    ap.add_argument('--no-tf', action='store_true',
                    help='leave out /tf (written only where tf2_msgs imports, as the node does)')
    args = ap.parse_args(argv)
    try:
        return convert(args)
    except FileExistsError:
        print(f'mocap_to_bag: {args.output} exists', file=sys.stderr)
        return 1
    except MocapFileError as exc:
        print(f'mocap_to_bag: {exc}', file=sys.stderr)
        return 2


def convert(args: argparse.Namespace) -> int:
    """The conversion main() asked for; MocapFileError (one line: the file, what is wrong) when the
    input gives no bag. The bag appears whole or not at all."""
    if not (math.isfinite(args.start_time) and 0.0 <= args.start_time <= MAX_STAMP):
        raise MocapFileError(f'--start-time {args.start_time} is not a stamp (0 .. {MAX_STAMP:.0f} s)')
    fmt = detect_format(args.input) if args.format == 'auto' else args.format
    node = fully_qualified('mocap_node', args.namespace)  # the node the bag stands for
    names = load_names(args.names, node)
    given = node_parameters(args.names, node)
    rec = None
    if fmt != 'dtrack':
        rec = read_recording(args.input, fmt)
        for err in rec.meta.get('log_errors', []):
            print(f'mocap_to_bag: {args.input}: {err}', file=sys.stderr)
        if args.start_time + rec.duration > MAX_STAMP:
            raise MocapFileError(f'{args.input}: --start-time {args.start_time} + the recording '
                                 f'runs past {MAX_STAMP:.0f} s')
        names = {(t.id if t.id is not None else k): n for k, (n, t) in enumerate(rec.bodies.items())} | names
        given['marker_names'] = list(rec.markers)
    for option, name in (('vehicle', 'vehicle_body'), ('vehicle_child_frame', 'vehicle_child_frame'),
                         ('frame_id', 'frame_id'), ('stamp_source', 'stamp_source')):
        if getattr(args, option) is not None:
            given[name] = getattr(args, option)
    builder = MessageBuilder(names, given['frame_id'], given['vehicle_body'], given['vehicle_child_frame'],
                             float(given['twist_cutoff_hz']),
                             publish_markers=given['publish_markers'] and not args.no_markers,
                             publish_tf=given['publish_tf'] and not args.no_tf,
                             hybrid_names={i: n for i, n in enumerate(given['hybrid_body_names']) if n},
                             marker_names=given['marker_names'])
    topics = builder.topics()
    messages = message_stream(args.input, fmt, builder, given['stamp_source'], args.start_time,
                              float(given['offset_window']), rec=rec)
    count = write_whole_bag(args.output,
                            lambda path: write_bag(path, messages, topics, args.storage, args.namespace))
    if count == 0:
        raise MocapFileError(f'{args.input}: no frames to convert (no bag written)')
    print(f'mocap_to_bag: wrote {count} messages on {len(topics)} topics to {args.output}')
    return 0


def write_whole_bag(output: str, write: Callable[[str], int]) -> int:
    """``write(path)`` into a hidden folder beside ``output``, renamed to ``output`` only when it
    returned a message count > 0: a failing or empty input leaves no half-written bag behind (a bag
    folder without its metadata.yaml is unreadable). FileExistsError when ``output`` exists."""
    out = Path(output)
    if out.exists() or out.is_symlink():
        raise FileExistsError(output)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f'.{out.name}.', dir=out.parent))
    except OSError as exc:
        raise MocapFileError(f'{output}: cannot create the bag ({exc.strerror or exc})') from None
    try:
        count = write(str(staging / out.name))
        if count > 0:
            os.rename(staging / out.name, out)
        return count
    except OSError as exc:
        raise MocapFileError(f'{output}: cannot write the bag ({exc.strerror or exc})') from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
