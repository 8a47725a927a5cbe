"""mocap_node: DTrack2 (UDP or a recorded stream) into ROS 2 poses, markers and vehicle ground truth.

Thin glue: parameters and messages only. Parsing (dtrack), timing (timing) and message building
(messages, shared with the mocap_to_bag CLI) are the pure cores.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Mapping

from rclpy._rclpy_pybind11 import RCLError
from rclpy.event_handler import PublisherEventCallbacks, QoSPublisherMatchedInfo, UnsupportedEventTypeError
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from mecanum_ros_common.diagnostics import OK, WARN, DiagnosticsPublisher
from mecanum_ros_common.parameter_spec import ParameterSpec, check_values, non_blank, one_of
from mecanum_ros_common.parameters import declare_parameters
from mecanum_ros_common.ranges import Range
from mecanum_ros_common.start import (
    IntAsFloatNode,
    construct_or_exit,
    init_or_exit,
    run_until_shutdown,
)
from mocap_bridge.dtrack import parse_frame, warm_up
from mocap_bridge.messages import MARKER_NAMES_TOPIC, TF_AVAILABLE, MessageBuilder
from mocap_bridge.sources import (
    MAX_DATAGRAM,
    DTrackLogWriter,
    LogReadResult,
    UdpSource,
    check_input_file,
    iter_log_playback,
    read_dtrack_log,
)
from mocap_bridge.timing import ClockOffset, GapCounter, RunningStats

# Every parameter of mocap_node: declared, checked at start and on update, and the README's table;
# all but stamp_source and twist_cutoff_hz are fixed at start.
MOCAP_PARAMETERS: list[ParameterSpec] = [
    ParameterSpec('source', 'udp', 'udp (live DTrack2) or file (a recorded .dtrack stream)', read_only=True,
                  check=one_of('udp', 'file')),
    ParameterSpec('bind_address', '0.0.0.0', 'address the UDP socket binds to', read_only=True),
    ParameterSpec('port', 5000, 'UDP port (DTrack2: Settings -> Output -> UDP; 0: any free port)',
                  Range(0, 65535, ''), read_only=True),
    ParameterSpec('multicast_group', '', 'join this IPv4 multicast group, on the interface of bind_address '
                  '(empty: unicast)', read_only=True),
    ParameterSpec('file', '', 'recorded DTrack stream (.dtrack) for source=file', read_only=True),
    ParameterSpec('rate', 1.0, 'playback speed for source=file (1 = as recorded, 0 = as fast as possible)',
                  Range(0.0, 1e6, ''), read_only=True),
    ParameterSpec('loop', False, 'replay the file forever', read_only=True),
    ParameterSpec('frame_id', 'mocap', 'frame of every pose (the DTrack room frame)', read_only=True,
                  check=non_blank),
    ParameterSpec('body_names', [''], "name per DTrack 6d id (index = id, from 0); '' = unnamed (only in "
                  'mocap/bodies)', read_only=True),
    ParameterSpec('hybrid_body_names', [''], 'name per DTrack 6di (inertial hybrid) id: published on '
                  'mocap/<name>/pose (and /tf, and as vehicle_body) like a 6d body, not in mocap/bodies; '
                  'names unique across both lists', read_only=True),
    ParameterSpec('vehicle_body', '', 'name of the body published as mocap/vehicle/odom', read_only=True),
    ParameterSpec('vehicle_child_frame', 'base_link', 'child_frame_id of mocap/vehicle/odom', read_only=True),
    ParameterSpec('stamp_source', 'dtrack', 'dtrack: DTrack time + estimated offset; receive: host clock',
                  check=one_of('dtrack', 'receive')),
    ParameterSpec('offset_window', 2.0, 'window (s) of the running-minimum clock offset estimate',
                  Range(0.001, 3600.0, 's'), read_only=True),
    ParameterSpec('twist_cutoff_hz', 10.0, 'low-pass cutoff of the vehicle twist (0: no filter)',
                  Range(0.0, 1000.0, 'Hz')),
    ParameterSpec('publish_markers', True, 'publish 3d markers on mocap/markers', read_only=True),
    ParameterSpec('marker_names', [''], 'label per DTrack 3d marker id (index = id - 1), published once on '
                  'the latched mocap/marker_names (empty: not published)', read_only=True),
    ParameterSpec('publish_tf', True, 'publish frame_id -> <frame_id>/<name> on /tf (needs tf2_msgs)',
                  read_only=True),
    ParameterSpec('diagnostics_period', 1.0, 'period (s) of /diagnostics', Range(0.01, 3600.0, 's'),
                  read_only=True),
    ParameterSpec('record', '', 'append every received datagram (also hostile ones) to this .dtrack file',
                  read_only=True),
]


def validate_parameter(name: str, value) -> str | None:
    """Why ``value`` is not acceptable for parameter ``name`` (None when it is)."""
    try:
        check_values(MOCAP_PARAMETERS, {name: value})
    except ValueError as error:
        return str(error)
    return None


_NAME_TOKEN = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')  # one ROS topic name token: mocap/<name>/pose


def check_body_names(names: list[str]) -> None:
    """body_names (index = DTrack id, '' = unnamed): each a topic token, none twice; ValueError."""
    named = [n for n in names if n]
    bad = [n for n in named if not _NAME_TOKEN.match(n)]
    if bad:
        raise ValueError(f'body_names must be letters, digits and _ (a topic name token), got {bad!r}')
    twice = sorted({n for n in named if named.count(n) > 1})
    if twice:
        raise ValueError(f'body_names gives {twice!r} to more than one DTrack id')


class MocapNode(IntAsFloatNode):
    def __init__(self, **node_options) -> None:
        super().__init__('mocap_node', **node_options)
        self._lock = threading.Lock()
        values = declare_parameters(self, MOCAP_PARAMETERS, self._apply_updates)
        g = values.__getitem__
        check_body_names(list(g('body_names')) + list(g('hybrid_body_names')))
        names = {i: n for i, n in enumerate(g('body_names')) if n}
        hybrid_names = {i: n for i, n in enumerate(g('hybrid_body_names')) if n}
        if g('vehicle_body') and g('vehicle_body') not in [*names.values(), *hybrid_names.values()]:
            self.get_logger().warning(f'vehicle_body {g("vehicle_body")!r} is not in body_names: '
                                      'no mocap/vehicle/odom')
        self.builder = MessageBuilder(names, g('frame_id'), g('vehicle_body'), g('vehicle_child_frame'),
                                      g('twist_cutoff_hz'), g('publish_markers'), g('publish_tf'),
                                      hybrid_names, [n for n in g('marker_names') if n], reuse_poses=True)
        if g('publish_tf') and not TF_AVAILABLE:
            self.get_logger().info('tf2_msgs is not installed: no /tf (poses are on mocap/<name>/pose)')
        self.stamp_source = g('stamp_source')
        topics = self.builder.topics()
        names_type = topics.pop(MARKER_NAMES_TOPIC, None)
        # The topics someone subscribes to, kept by the publishers' match events (asking every
        # publisher's count cost ~2.5 us each per frame); None: this rmw has no match events.
        self._wanted: frozenset[str] | None = frozenset()
        self.publishers_ = {topic: self._sensor_publisher(msg_type, topic)
                            for topic, msg_type in topics.items()}
        if names_type is not None:  # latched: a subscriber that comes later still gets the labels
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.marker_names_pub = self.create_publisher(names_type, MARKER_NAMES_TOPIC, latched)
            self.marker_names_pub.publish(self.builder.marker_names_message())
        self.diagnostics = DiagnosticsPublisher(self, 'DTrack2', 'dtrack2')
        self.offset = ClockOffset(window=g('offset_window'))
        self.gaps = GapCounter()
        self.latency = RunningStats()  # receive -> published (s)
        self.transport = RunningStats()  # receive - stamp (s): delay above the least-delayed frame
        self.parse_errors = 0
        self.hostile = 0
        self.record_errors = 0  # datagrams the recording could not take (the node keeps publishing)
        self.published_frames = 0
        self._window_frames = 0
        self._window_start = time.monotonic()
        self._stop = threading.Event()
        self.recorder = DTrackLogWriter(g('record')) if g('record') else None
        self.create_timer(g('diagnostics_period'), self._publish_diagnostics)
        self.source_name = g('source')
        self.udp = None
        self.log = None
        if self.source_name == 'udp':
            # bound before the parser's compile below: the kernel buffers what a sender sends meanwhile
            self.udp = UdpSource(g('bind_address'), g('port'), g('multicast_group'))
            target = self._run_udp
            where = f'udp {g("bind_address")}:{self.udp.port}' + (
                f' group {g("multicast_group")}' if g('multicast_group') else '')
        else:
            self.log = self._read_file(g('file'))
            target = self._run_file
            where = f'file {g("file")} at rate {g("rate")}'
        # the parser's numba compile (or cache load) now instead of on the first datagram
        warm_up()
        self._thread = threading.Thread(target=target, daemon=True, name='mocap_source')
        self._thread.start()
        self.get_logger().info(f'mocap_node: {where}, {len(names)} named bodies, '
                               f'vehicle {g("vehicle_body") or "-"}, frame {g("frame_id")}')

    def _sensor_publisher(self, msg_type: type, topic: str):
        def on_matched(info: QoSPublisherMatchedInfo) -> None:  # in the executor's thread
            with self._lock:
                if self._wanted is not None:
                    self._wanted = (self._wanted | {topic} if info.current_count > 0
                                    else self._wanted - {topic})

        try:
            return self.create_publisher(msg_type, topic, qos_profile_sensor_data,
                                         event_callbacks=PublisherEventCallbacks(matched=on_matched))
        except UnsupportedEventTypeError:
            self._wanted = None
            return self.create_publisher(msg_type, topic, qos_profile_sensor_data)

    def _wanted_topics(self) -> frozenset[str]:
        wanted = self._wanted  # one read: the executor's thread may replace it meanwhile
        if wanted is not None:
            return wanted
        return frozenset(topic for topic, publisher in self.publishers_.items()
                         if publisher.get_subscription_count())

    # ------------------------------------------------------------------ parameters
    def _apply_updates(self, updates: Mapping[str, object]) -> None:
        with self._lock:
            if 'stamp_source' in updates:
                self.stamp_source = updates['stamp_source']
            if 'twist_cutoff_hz' in updates:
                self.builder.twist.cutoff_hz = updates['twist_cutoff_hz']

    # ------------------------------------------------------------------ sources
    def _run_udp(self) -> None:
        while not self._stop.is_set():
            item = self.udp.receive(timeout=0.2)
            if item is not None:
                self.on_datagram(*item)

    def _read_file(self, path: str) -> LogReadResult:
        """The recorded stream of source=file, read at start (ValueError: the node cannot start)."""
        if not path:
            raise ValueError('source=file needs the file parameter (a recorded .dtrack stream)')
        check_input_file(path)
        try:
            log = read_dtrack_log(path)
        except OSError as exc:
            raise ValueError(f'{path}: cannot read: {exc.strerror or exc}') from None
        self.hostile += len(log.errors)
        for err in log.errors[:5]:
            self.get_logger().warning(f'{path}: {err}')
        return log

    def _run_file(self) -> None:
        path = self.get_parameter('file').value
        log = self.log
        rate = self.get_parameter('rate').value
        while not self._stop.is_set():
            for data in iter_log_playback(log.datagrams, rate,
                                          sleep=lambda s: self._stop.wait(s)):
                if self._stop.is_set():
                    return
                self.on_datagram(data, time.time())
            if not self.get_parameter('loop').value:
                self.get_logger().info(f'playback of {path} finished ({len(log.datagrams)} frames)')
                return
            self.offset = ClockOffset(window=self.get_parameter('offset_window').value)
            self.gaps.last = None

    # ------------------------------------------------------------------ one datagram
    def on_datagram(self, data: bytes, receive_time: float) -> None:
        if self.recorder is not None:
            try:
                self.recorder.write(receive_time, data)
            except (OSError, ValueError) as exc:  # disk full, file gone, closed: keep publishing
                with self._lock:
                    self.record_errors += 1
                self.get_logger().error(f'cannot write the recording: {exc} '
                                        f'[{self.record_errors} datagrams not recorded]',
                                        throttle_duration_sec=5.0)
        if len(data) > MAX_DATAGRAM:
            self._reject('oversized datagram')
            return
        frame = parse_frame(data)
        if frame.empty:
            self._reject('datagram without a DTrack frame: ' + '; '.join(frame.errors[:3]))
            return
        if frame.errors:
            with self._lock:
                self.parse_errors += 1
            self.get_logger().warning(f'malformed DTrack data (skipped parts): {"; ".join(frame.errors[:3])}',
                                      throttle_duration_sec=5.0)
        with self._lock:
            missed = self.gaps.update(frame.frame_number)
            stamp = self.offset.stamp(frame.timestamp, receive_time, self.stamp_source == 'dtrack')
        if missed:
            self.get_logger().warning(f'{missed} DTrack frame(s) missed before {frame.frame_number}',
                                      throttle_duration_sec=5.0)
        try:
            # only the messages someone receives are built and published (a publish without a matched
            # subscriber reaches nobody); the stats count every frame
            wanted = self._wanted_topics()
            with self._lock:
                messages = self.builder.build_frame(stamp, frame, wanted)
            for topic, msg in messages:
                self.publishers_[topic].publish(msg)
        except RCLError:
            if self.context.ok() and not self._stop.is_set():
                raise
            self._stop.set()  # Ctrl-C shut the context down while a frame was on its way: stop quietly
            return
        done = time.time()
        with self._lock:
            self.published_frames += 1
            self._window_frames += 1
            self.latency.add(done - receive_time)
            self.transport.add(receive_time - stamp)

    def _reject(self, why: str) -> None:
        with self._lock:
            self.hostile += 1
        self.get_logger().warning(f'datagram ignored: {why}', throttle_duration_sec=5.0)

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        with self._lock:
            rate = self._window_frames / max(now - self._window_start, 1e-9)
            self._window_frames, self._window_start = 0, now
            values = {
                'source': self.source_name,
                'frames': self.published_frames,
                'rate_hz': f'{rate:.2f}',
                'missed_frames': self.gaps.missed,
                'gap_events': self.gaps.gap_events,
                'out_of_order_frames': self.gaps.out_of_order,
                'parse_errors': self.parse_errors,
                'record_errors': self.record_errors,
                'hostile_datagrams': self.hostile,
                'latency_ms_p50': f'{self.latency.percentile(50) * 1e3:.3f}',
                'latency_ms_p99': f'{self.latency.percentile(99) * 1e3:.3f}',
                'transport_latency_ms_p50': f'{self.transport.percentile(50) * 1e3:.3f}',
                'clock_offset_s': f'{self.offset.offset:.6f}' if self.offset.offset is not None else 'nan',
                'clock_offset_resets': self.offset.resets,
                'clock_jumps_held': self.offset.held,  # frames whose DTrack time jumped (stamped on receipt)
            }
        if rate == 0.0:
            self.diagnostics.publish(WARN, 'no DTrack frames', values)
        else:
            self.diagnostics.publish(OK, f'{rate:.1f} Hz', values)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        if self.udp is not None:
            self.udp.close()
        if self.recorder is not None:
            self.recorder.close()


def main(args=None) -> None:
    init_or_exit(args, 'mocap_node')
    # a bad parameter, a port taken, a recording not writable: one line, exit 2
    node = construct_or_exit(MocapNode, 'mocap_node', also=(OSError,))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, node.close)  # Ctrl-C/SIGTERM: the recording is closed complete


if __name__ == '__main__':
    main()
