"""mocap_node as a real process fed by the dtrack_sender process over UDP; mocap_to_bag read back."""

from __future__ import annotations

import socket
import subprocess
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from mocap_bridge.messages import cloud_points
from mocap_bridge.recording import BodyTrack, Recording
from mocap_bridge.sources import recording_to_datagrams, write_c3d, write_dtrack_log
from mocap_bridge.transforms import matrix_to_quaternion
from mocap_bridge.udp import free_udp_port

BEST_EFFORT = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)


def diagnostics_values(messages: list) -> dict[str, str]:
    for array in reversed(messages):
        for status in array.status:
            if 'DTrack2' in status.name:
                return {kv.key: kv.value for kv in status.values}
    return {}


def send(processes, port: int, *args: str) -> None:
    sender = processes.start('dtrack_sender', '--port', str(port), *args)
    assert sender.wait(timeout=60) == 0


@pytest.mark.ros
def test_udp_60_and_300_hz_every_frame_published_gaps_and_hostile_datagrams(processes, ros_probe):
    port = free_udp_port()
    names = ','.join(f'b{i}' for i in range(20))
    processes.start('mocap_node', '--ros-args', '-p', f'port:={port}', '-p', 'bind_address:=127.0.0.1',
                    '-p', f'body_names:=[{names}]', '-p', 'vehicle_body:=b3', '-p', 'diagnostics_period:=0.2')
    bodies = ros_probe.collect(PoseArray, 'mocap/bodies', BEST_EFFORT)
    markers = ros_probe.collect(PointCloud2, 'mocap/markers', BEST_EFFORT)
    b7 = ros_probe.collect(PoseStamped, 'mocap/b7/pose', BEST_EFFORT)
    odom = ros_probe.collect(Odometry, 'mocap/vehicle/odom', BEST_EFFORT)
    diags = ros_probe.collect(DiagnosticArray, '/diagnostics')
    ros_probe.wait_for_publishers('mocap/bodies', timeout=30)
    ros_probe.wait_for(lambda: len(diags) > 0, 30, 'diagnostics')
    ros_probe.wait_for(lambda: ros_probe.node.count_subscribers('mocap/bodies') >= 1, 10, 'discovery')

    send(processes, port, '--rate', '60', '--frames', '300', '--bodies', '20', '--markers', '50',
         '--start-frame', '1', '--untracked-every', '10')
    ros_probe.wait_for(lambda: len(bodies) >= 300 and len(markers) >= 300, 30, '300 frames at 60 Hz')
    send(processes, port, '--rate', '300', '--frames', '300', '--bodies', '20', '--markers', '50',
         '--start-frame', '301')
    ros_probe.wait_for(lambda: len(bodies) >= 600 and len(markers) >= 600, 30, '300 more frames at 300 Hz')
    # hostile datagrams: counted and skipped, the node keeps going
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for junk in (b'\x00\xff' * 300, b'6d 1 [0 1.0][1e999 0 0][1 0 0 0 1 0 0 0 1]', b'hello', b''):
            s.sendto(junk, ('127.0.0.1', port))
    send(processes, port, '--rate', '300', '--frames', '100', '--bodies', '20', '--markers', '50',
         '--start-frame', '601', '--skip-every', '25')
    ros_probe.wait_for(lambda: len(bodies) >= 700, 30, '100 frames with skips')
    ros_probe.wait_for(lambda: diagnostics_values(diags).get('frames') == '700', 15, 'diagnostics after all')
    values = diagnostics_values(diags)

    assert len(bodies) == 700 and len(markers) == 700  # bounded: no duplicates either
    assert values['missed_frames'] == '3' and values['gap_events'] == '3'
    assert int(values['hostile_datagrams']) >= 3
    assert float(values['latency_ms_p99']) > 0.0
    # content: body 0 untracked every 10th frame of the first run -> 19 poses there, never a zero pose
    counts = [len(a.poses) for a in bodies]
    assert counts[:300].count(19) == 30 and set(counts) == {19, 20}
    assert all(len(cloud_points(m)[0]) == 50 for m in markers)
    assert len(b7) == 700 and len(odom) == 700
    assert all(m.header.frame_id == 'mocap' for m in b7[:10])
    stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in b7[:300]]
    assert np.all(np.diff(stamps) > 0)
    # vehicle ground truth: bodies of the sender move on a unit circle at 0.5 rad/s with their heading
    # turning at 0.5 rad/s: body-frame speed 0.5 m/s sideways (+y), yaw rate 0.5 rad/s
    twist = odom[200].twist.twist
    assert twist.angular.z == pytest.approx(0.5, abs=0.02)
    assert np.hypot(twist.linear.x, twist.linear.y) == pytest.approx(0.5, abs=0.02)


def thesis_like_recording(n: int = 60) -> Recording:
    t = np.arange(n) / 60.0
    yaw = 0.4 * t
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = (
        np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw), 1.0)
    chair = np.stack([0.8 * t, 0.1 * t, 0.25 + 0 * t], axis=1)
    tracked = np.ones(n, bool)
    tracked[30:33] = False
    hand = chair + np.array([0.3, -0.2, 0.6])
    bodies = {'hand_right': BodyTrack(hand, rot, np.ones(n, bool), np.ones(n), 9),
              'chair': BodyTrack(chair, rot, tracked, np.where(tracked, 1.0, -1.0), 18)}
    markers = {'m1': chair + np.array([0.0, 0.0, 1.0])}
    return Recording(t + 1000.0, bodies, markers, np.arange(1, n + 1))


def read_bag(path) -> dict[str, list]:
    """topic → [(stamp_ns, message)] for every topic of the bag, also those without messages."""
    from mecanum_ros_common.bagio import bag_topics, deserialize_all

    return {topic: [] for topic in bag_topics(path)} | deserialize_all(path)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_mocap_to_bag_from_a_dtrack_log_equals_the_source(tmp_path, storage, console_script):
    rec = thesis_like_recording()
    ids = {'hand_right': 9, 'chair': 18}
    datagrams = recording_to_datagrams(rec, ids)
    log = tmp_path / 'run.dtrack'
    write_dtrack_log(log, [(1_700_000_000.0 + k / 60 + 0.003, d) for k, d in enumerate(datagrams)])
    names = ','.join('chair' if i == 18 else 'hand_right' if i == 9 else '' for i in range(19))
    bag = tmp_path / 'bag'
    out = subprocess.run([console_script('mocap_to_bag'), str(log), '-o', str(bag), '--names', names,
                          '--vehicle', 'chair', '--storage', storage],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    topics = read_bag(bag)
    assert set(topics) == {'/mocap/hand_right/pose', '/mocap/chair/pose', '/mocap/bodies', '/mocap/markers',
                           '/mocap/vehicle/odom'}
    chair = rec.body('chair')
    poses = topics['/mocap/chair/pose']
    assert len(poses) == int(chair.tracked.sum()) == 57
    got = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in poses])
    np.testing.assert_allclose(got, chair.position[chair.tracked], atol=1e-6)
    q = np.array([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w]
                  for _, m in poses])
    np.testing.assert_allclose(q, matrix_to_quaternion(chair.rotation[chair.tracked]), atol=1e-6)
    # stamps: DTrack time + the least-delayed offset; bag time = header stamp
    t_ns, first = poses[0]
    assert t_ns == first.header.stamp.sec * 10**9 + first.header.stamp.nanosec
    assert len(topics['/mocap/bodies']) == 60 and len(topics['/mocap/vehicle/odom']) == 57
    _, xyz = cloud_points(topics['/mocap/markers'][5][1])
    np.testing.assert_allclose(xyz[0], rec.marker('m1')[5], atol=1e-6)


def test_mocap_to_bag_takes_the_node_params_file(tmp_path, console_script):
    """--names thesis_targets.yaml: names, vehicle body and its child frame as the node would use them."""
    from pathlib import Path

    rec = thesis_like_recording()
    log = tmp_path / 'run.dtrack'
    datagrams = recording_to_datagrams(rec, {'hand_right': 9, 'chair': 18})
    write_dtrack_log(log, [(1_700_000_000.0 + k / 60, d) for k, d in enumerate(datagrams)])
    params = Path(__file__).resolve().parents[1] / 'config' / 'thesis_targets.yaml'
    bag = tmp_path / 'bag'
    out = subprocess.run([console_script('mocap_to_bag'), str(log), '-o', str(bag), '--names', str(params)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    topics = read_bag(bag)
    assert {'/mocap/hand_right/pose', '/mocap/chair/pose', '/mocap/vehicle/odom'} <= set(topics)
    _, odom = topics['/mocap/vehicle/odom'][0]
    assert (odom.header.frame_id, odom.child_frame_id) == ('mocap', 'chair')  # the YAML's, not base_link


def test_mocap_to_bag_from_c3d(tmp_path, console_script):
    rec = thesis_like_recording()
    markers = {'RSHO': rec.marker('m1'), 'RWRA': rec.marker('m1') * 2}
    rec = Recording(rec.t - rec.t[0], {}, markers, rec.frame_numbers)
    write_c3d(tmp_path / 'm.c3d', rec)
    bag = tmp_path / 'bag'
    out = subprocess.run([console_script('mocap_to_bag'), str(tmp_path / 'm.c3d'), '-o', str(bag),
                          '--start-time', '100'], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    topics = read_bag(bag)
    assert set(topics) == {'/mocap/bodies', '/mocap/markers', '/mocap/marker_names'}
    assert [m.data for _, m in topics['/mocap/marker_names']] == ['RSHO\nRWRA']  # the labels, once
    clouds = topics['/mocap/markers']
    assert len(clouds) == 60
    ids_, xyz = cloud_points(clouds[10][1])
    np.testing.assert_array_equal(ids_, [1, 2])
    np.testing.assert_allclose(xyz, [rec.marker('RSHO')[10], rec.marker('RWRA')[10]], atol=1e-5)
    assert clouds[0][0] == 100 * 10**9


@pytest.mark.ros
def test_file_source_plays_a_recording(processes, ros_probe, tmp_path):
    rec = thesis_like_recording()
    log = tmp_path / 'run.dtrack'
    write_dtrack_log(log, [(5000.0 + k / 60, d) for k, d in enumerate(recording_to_datagrams(
        rec, {'hand_right': 9, 'chair': 18}))])
    listed = ['chair' if i == 18 else 'hand_right' if i == 9 else '' for i in range(19)]
    names = ','.join(f"'{n}'" for n in listed)
    chair = ros_probe.collect(PoseStamped, 'mocap/chair/pose', BEST_EFFORT)
    bodies = ros_probe.collect(PoseArray, 'mocap/bodies', BEST_EFFORT)
    # The node plays as soon as it starts, maybe before discovery has matched the probe on a loaded
    # machine: loop the 60-frame recording, so 30 frames arrive whenever the match happens.
    processes.start('mocap_node', '--ros-args', '-p', 'source:=file', '-p', f'file:={log}',
                    '-p', 'rate:=0.25', '-p', 'loop:=true', '-p', f'body_names:=[{names}]',
                    '-p', 'stamp_source:=receive')
    ros_probe.wait_for(lambda: len(bodies) >= 30, 30, 'playback')
    assert all(len(a.poses) in (1, 2) for a in bodies)
    positions = np.array([[m.pose.position.x, m.pose.position.y] for m in chair])
    # the chair drives forward, frames in order: x falls back only where a pass starts again
    steps = np.diff(positions[:, 0])
    assert np.count_nonzero(steps <= 0) <= len(positions) // 60 + 1
    assert np.count_nonzero(steps > 0) >= 25


@pytest.mark.ros
def test_a_recording_that_fails_is_counted_and_publishing_goes_on():
    import rclpy
    from rclpy.parameter import Parameter

    from mocap_bridge.dtrack import format_frame
    from mocap_bridge.node import MocapNode

    class FullDisk:
        def write(self, receive_time: float, datagram: bytes) -> None:
            raise OSError(28, 'No space left on device')

        def close(self) -> None:
            pass

    context = rclpy.Context()
    rclpy.init(context=context)
    node = MocapNode(context=context, parameter_overrides=[
        Parameter('port', value=free_udp_port()), Parameter('bind_address', value='127.0.0.1'),
        Parameter('body_names', value=['chair'])])
    try:
        node.recorder = FullDisk()
        frame = format_frame(1, 10.0, bodies=[(0, 1.0, np.array([0.1, 0.2, 0.3]), np.eye(3))])
        node.on_datagram(frame.encode(), time.time())
        node.on_datagram(frame.replace('fr 1', 'fr 2').encode(), time.time())
        assert node.record_errors == 2 and node.published_frames == 2
    finally:
        node.close()
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.ros
@pytest.mark.parametrize(('parameter', 'named'), [
    ('body_names:=[chair, chair]', 'more than one'), ('body_names:=["left hand"]', 'topic name token'),
    ('record:=/nonexistent/dir/run.dtrack', 'run.dtrack'), ('rate:=-1.0', 'rate')])
def test_a_bad_start_parameter_is_refused_with_a_clear_message(processes, parameter, named):
    process = processes.start('mocap_node', '--ros-args', '-p', f'port:={free_udp_port()}',
                              '-p', 'bind_address:=127.0.0.1', '-p', parameter)
    assert process.wait(60) == 2
    log = processes.started[-1][1].read_text()
    assert 'cannot start' in log and named in log and 'Traceback' not in log


@pytest.mark.ros
@pytest.mark.parametrize('file', ['/nonexistent/run.dtrack', '/tmp', ''],
                         ids=['missing', 'directory', 'none'])
def test_file_mode_without_a_readable_file_refuses_to_start(processes, file):
    given = ['-p', f'file:={file}'] if file else []
    process = processes.start('mocap_node', '--ros-args', '-p', 'source:=file', *given)
    assert process.wait(60) == 2
    log = processes.started[-1][1].read_text()
    lines = [line for line in log.splitlines() if 'cannot start' in line]
    assert len(lines) == 1 and (file or 'file parameter') in lines[0] and 'Traceback' not in log


@pytest.mark.ros
def test_ctrl_c_while_frames_flow_stops_quietly(processes, ros_probe):
    """SIGINT shuts the context down while the source thread publishes: it used to print
    'RCLError: publisher's context is invalid' from that thread (5 of 5 runs)."""
    for run in range(2):
        port = free_udp_port()
        node = processes.start('mocap_node', '--ros-args', '-p', f'port:={port}',
                               '-p', 'bind_address:=127.0.0.1')
        bodies = ros_probe.collect(PoseArray, 'mocap/bodies', BEST_EFFORT)
        ros_probe.wait_for_publishers('mocap/bodies', timeout=30)
        processes.start('dtrack_sender', '--port', str(port), '--rate', '1000', '--frames', '100000',
                        '--bodies', '20', '--markers', '20')
        ros_probe.wait_for(lambda: len(bodies) >= 50, 30, 'frames flowing')  # noqa: B023
        assert processes.stop(node) == 0
        log = next(path for process, path in processes.started if process is node).read_text()
        assert 'RCLError' not in log and 'Traceback' not in log and 'Exception' not in log, (run, log)


@pytest.mark.ros
def test_datagrams_sent_while_the_parser_compiles_are_not_lost(monkeypatch):
    """The first start compiled the parser for ~15 s before the socket existed: a sender started
    first lost every datagram. The socket is bound first; the kernel keeps what arrives meanwhile."""
    import rclpy
    from rclpy.parameter import Parameter

    from mocap_bridge import node as node_module
    from mocap_bridge.dtrack import format_frame

    port = free_udp_port()
    frame = format_frame(1, 10.0, bodies=[(0, 1.0, np.array([0.1, 0.2, 0.3]), np.eye(3))]).encode()
    compiled = node_module.warm_up

    def compile_while_a_sender_sends() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(frame, ('127.0.0.1', port))
        compiled()

    monkeypatch.setattr(node_module, 'warm_up', compile_while_a_sender_sends)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = node_module.MocapNode(context=context, parameter_overrides=[
        Parameter('port', value=port), Parameter('bind_address', value='127.0.0.1')])
    try:
        deadline = time.monotonic() + 30
        while node.published_frames == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert node.published_frames == 1
    finally:
        node.close()
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.ros
def test_marker_names_are_latched_for_a_subscriber_that_comes_later(processes, ros_probe):
    from rclpy.qos import DurabilityPolicy

    processes.start('mocap_node', '--ros-args', '-p', f'port:={free_udp_port()}',
                    '-p', 'bind_address:=127.0.0.1', '-p', "marker_names:=['LHAND', 'RHAND']")
    ros_probe.wait_for_publishers('mocap/marker_names', timeout=30)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    names = ros_probe.collect(String, 'mocap/marker_names', latched)
    ros_probe.wait_for(lambda: len(names) >= 1, 30, 'the latched marker names')
    assert names[0].data == 'LHAND\nRHAND'


@pytest.mark.ros
@pytest.mark.parametrize('signals', [('SIGINT',), ('SIGTERM',), ('SIGINT', 'SIGTERM'), ('SIGINT', 'SIGINT')],
                         ids='-'.join)
def test_signals_while_recording_end_with_exit_0_and_a_whole_recording(processes, ros_probe, tmp_path,
                                                                       signals):
    """Ctrl-C and SIGTERM take the shared stop path: the recording is closed complete, also when a
    second signal comes while the node closes (it raised KeyboardInterrupt inside the close)."""
    import signal

    from mocap_bridge.sources import read_dtrack_log

    port, record = free_udp_port(), tmp_path / 'live.dtrack'
    node = processes.start('mocap_node', '--ros-args', '-p', f'port:={port}', '-p', 'bind_address:=127.0.0.1',
                           '-p', f'record:={record}')
    bodies = ros_probe.collect(PoseArray, 'mocap/bodies', BEST_EFFORT)
    ros_probe.wait_for_publishers('mocap/bodies', timeout=30)
    processes.start('dtrack_sender', '--port', str(port), '--rate', '500', '--frames', '100000')
    ros_probe.wait_for(lambda: len(bodies) >= 50, 30, 'frames flowing')
    for name in signals:
        if node.poll() is None:
            node.send_signal(getattr(signal, name))
        time.sleep(0.02)
    assert node.wait(60) == 0
    log = processes.started[0][1].read_text()
    assert 'Traceback' not in log and 'KeyboardInterrupt' not in log, log
    recording = read_dtrack_log(record)
    assert not recording.errors and len(recording.datagrams) >= 50


@pytest.mark.ros
def test_a_body_topic_subscribed_later_is_published_from_then_on(processes, ros_probe, tmp_path):
    """The node builds only the topics someone subscribes to, kept by match events: a subscriber
    that comes while frames flow gets the body's poses, again after it left and came back."""
    log = tmp_path / 'run.dtrack'
    write_dtrack_log(log, [(5000.0 + k / 60, d) for k, d in enumerate(recording_to_datagrams(
        thesis_like_recording(), {'hand_right': 9, 'chair': 18}))])
    names = ','.join("'chair'" if i == 18 else "''" for i in range(19))
    bodies = ros_probe.collect(PoseArray, 'mocap/bodies', BEST_EFFORT)
    processes.start('mocap_node', '--ros-args', '-p', 'source:=file', '-p', f'file:={log}',
                    '-p', 'loop:=true', '-p', f'body_names:=[{names}]', '-p', 'stamp_source:=receive')
    ros_probe.wait_for(lambda: len(bodies) >= 10, 30, 'frames flowing to mocap/bodies')
    for visit in range(2):
        chair: list = []
        subscription = ros_probe.node.create_subscription(
            PoseStamped, 'mocap/chair/pose', chair.append, BEST_EFFORT)
        ros_probe.wait_for(lambda: len(chair) >= 5, 30, f'chair poses (visit {visit})')  # noqa: B023
        ros_probe.node.destroy_subscription(subscription)


@pytest.mark.ros
def test_the_wanted_topics_follow_subscribers_that_come_and_go():
    import rclpy
    from rclpy.parameter import Parameter

    from mocap_bridge.node import MocapNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = MocapNode(context=context, parameter_overrides=[
        Parameter('port', value=free_udp_port()), Parameter('bind_address', value='127.0.0.1'),
        Parameter('body_names', value=['chair'])])
    other = rclpy.create_node('subscriber', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(other)

    def spin_until(condition, what: str) -> None:
        deadline = time.monotonic() + 30
        while not condition():
            assert time.monotonic() < deadline, what
            executor.spin_once(timeout_sec=0.05)

    try:
        assert 'mocap/chair/pose' not in node._wanted_topics()
        for visit in range(2):
            subscription = other.create_subscription(PoseStamped, 'mocap/chair/pose', lambda m: None,
                                                     BEST_EFFORT)
            spin_until(lambda: 'mocap/chair/pose' in node._wanted_topics(), f'matched (visit {visit})')
            assert 'mocap/bodies' not in node._wanted_topics()
            other.destroy_subscription(subscription)
            spin_until(lambda: 'mocap/chair/pose' not in node._wanted_topics(), f'unmatched (visit {visit})')
    finally:
        executor.shutdown()
        other.destroy_node()
        node.close()
        node.destroy_node()
        rclpy.shutdown(context=context)
