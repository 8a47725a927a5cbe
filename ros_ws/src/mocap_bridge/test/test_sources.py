"""Sources and timing cores: recorded streams, C3D/TRC/CSV round trips, UDP, clock offset, gaps, twist."""

from __future__ import annotations

import math
import socket
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocap_bridge.dtrack import parse_frame
from mocap_bridge.recording import BodyTrack, Recording
from mocap_bridge.sources import (
    UdpSource,
    frames_to_recording,
    parse_dtrack_log,
    read_c3d,
    read_csv,
    read_dtrack_log,
    read_recording,
    read_trc,
    recording_to_datagrams,
    write_c3d,
    write_csv,
    write_dtrack_log,
    write_trc,
)
from mocap_bridge.timing import ClockOffset, GapCounter, TwistFilter


def marker_recording(n: int = 120, rate: float = 60.0) -> Recording:
    t = np.arange(n) / rate
    markers = {
        'RSHO': np.stack([0.2 * np.cos(t), 0.1 * np.sin(t), 1.2 + 0.01 * t], axis=1),
        'RELB': np.stack([0.3 + t * 0.0, -0.25 + 0.05 * t, 0.9 - 0.1 * np.sin(2 * t)], axis=1),
        'RWRA': np.stack([-1.5 + 0.5 * t, 0.75 * np.ones(n), 0.7 * np.ones(n)], axis=1),
    }
    markers['RELB'][10:15] = np.nan  # occluded
    return Recording(t, {}, markers, np.arange(1, n + 1))


def body_recording(n: int = 90) -> Recording:
    t = np.arange(n) / 60.0
    yaw = 0.8 * t
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = (
        np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw), 1.0)
    pos = np.stack([np.cos(t), np.sin(t), 0.3 + 0 * t], axis=1)
    tracked = np.ones(n, bool)
    tracked[20:25] = False
    quality = np.where(tracked, 1.0, -1.0)
    bodies = {'chair': BodyTrack(pos, rot, tracked, quality, 18),
              'hand_right': BodyTrack(pos + 0.5, rot, np.ones(n, bool), np.ones(n), 9)}
    return Recording(t, bodies, {}, np.arange(100, 100 + n))


def test_dtrack_log_round_trip_with_hostile_bytes(tmp_path):
    datagrams = [(1000.0 + k / 60, f'fr {k}\nts {k / 60:.6f}\n'.encode()) for k in range(10)]
    datagrams.append((1001.0, b'\x00\xff\n@ 1 2\n@@@ binary \n'))  # looks like headers inside the data
    path = tmp_path / 'run.dtrack'
    write_dtrack_log(path, datagrams)
    result = read_dtrack_log(path)
    assert result.errors == []
    assert result.datagrams == [(pytest.approx(rt, abs=1e-6), d) for rt, d in datagrams]


def test_dtrack_log_damage_is_reported_and_skipped():
    good = b'@ 1.0 5\nfr 1\n\n'
    content = (b'# dtrack-log 1\n' + good + b'@ garbage header\nxx\n' + b'@ 2.0 5\nfr 2\n\n'
               + b'@ 3.0 500\nfr 3\n')
    result = parse_dtrack_log(content)
    assert [d for _, d in result.datagrams] == [b'fr 1\n', b'fr 2\n']
    assert len(result.errors) == 2  # the damaged header and the truncated last record


def test_a_plain_capture_of_dtrack_output_is_read_frame_by_frame(tmp_path):
    rec = body_recording()
    datagrams = recording_to_datagrams(rec, {'chair': 18, 'hand_right': 9})
    capture = tmp_path / 'nc_capture.txt'  # what `nc -ul 5000 > nc_capture.txt` keeps: the bytes only
    capture.write_text(''.join(d if d.endswith('\n') else d + '\n' for d in datagrams))
    log = read_dtrack_log(capture)
    assert log.errors == [] and len(log.datagrams) == len(datagrams)
    stamps = [t for t, _ in log.datagrams]
    assert np.all(np.diff(stamps) > 0)  # from each frame's own ts
    again = read_recording(capture, 'dtrack', {18: 'chair', 9: 'hand_right'})
    np.testing.assert_allclose(again.body('chair').position, rec.body('chair').position, atol=1e-6)
    bare = parse_dtrack_log(b'fr 1\n6d 0\nfr 2\nts 10.5\nfr 3\n')  # ts missing: 1/60 s on
    assert [d for _, d in bare.datagrams] == [b'fr 1\n6d 0\n', b'fr 2\nts 10.5\n', b'fr 3\n']
    assert [t for t, _ in bare.datagrams] == [0.0, 10.5, pytest.approx(10.5 + 1 / 60)]


def test_recording_to_dtrack_and_back(tmp_path):
    rec = body_recording()
    datagrams = recording_to_datagrams(rec, {'chair': 18, 'hand_right': 9})
    write_dtrack_log(tmp_path / 'a.dtrack', [(50.0 + t, d) for t, d in zip(rec.t, datagrams, strict=True)])
    back = read_recording(tmp_path / 'a.dtrack', names={18: 'chair', 9: 'hand_right'})
    np.testing.assert_array_equal(back.frame_numbers, rec.frame_numbers)
    np.testing.assert_allclose(back.t, rec.t, atol=1e-6)
    for name in ('chair', 'hand_right'):
        a, b = rec.body(name), back.body(name)
        np.testing.assert_array_equal(a.tracked, b.tracked)
        np.testing.assert_allclose(b.position[b.tracked], a.position[a.tracked], atol=1e-6)
        np.testing.assert_allclose(b.rotation[b.tracked], a.rotation[a.tracked], atol=1e-6)
        assert b.id == a.id


def test_c3d_round_trip(tmp_path):
    rec = marker_recording()
    write_c3d(tmp_path / 'm.c3d', rec)
    back = read_c3d(tmp_path / 'm.c3d')
    assert list(back.markers) == list(rec.markers)
    assert back.rate == pytest.approx(60.0)
    for name, xyz in rec.markers.items():
        np.testing.assert_array_equal(np.isnan(back.marker(name)), np.isnan(xyz))
        np.testing.assert_allclose(back.marker(name), xyz, atol=1e-6, equal_nan=True)  # float32 mm


@pytest.mark.parametrize('units', ['mm', 'm'])
def test_trc_round_trip(tmp_path, units):
    rec = marker_recording()
    write_trc(tmp_path / 'm.trc', rec, units=units)
    back = read_trc(tmp_path / 'm.trc')
    assert list(back.markers) == list(rec.markers)
    np.testing.assert_allclose(back.t, rec.t, atol=1e-6)
    np.testing.assert_array_equal(back.frame_numbers, rec.frame_numbers)
    for name, xyz in rec.markers.items():
        np.testing.assert_allclose(back.marker(name), xyz, atol=1e-8, equal_nan=True)


def test_csv_round_trip(tmp_path):
    rec = marker_recording()
    write_csv(tmp_path / 'm.csv', rec)
    back = read_csv(tmp_path / 'm.csv')
    for name, xyz in rec.markers.items():
        np.testing.assert_array_equal(back.marker(name), xyz)
    np.testing.assert_array_equal(back.t, rec.t)


def test_udp_from_the_sender_process_with_gaps(console_script):
    with UdpSource('127.0.0.1', 0) as source:
        sender = subprocess.Popen([console_script('dtrack_sender'), '--port', str(source.port),
                                   '--rate', '300', '--frames', '60', '--bodies', '20', '--markers', '50',
                                   '--skip-every', '20', '--delay', '0.3'],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        frames = []
        while len(frames) < 60:
            item = source.receive(timeout=20.0)
            assert item is not None, 'sender went silent'
            frames.append(parse_frame(item[0]))
        sender.wait(timeout=20)
    gaps = GapCounter()
    for f in frames:
        assert f.errors == [] and len(f.tracked_bodies) == 20 and len(f.markers) == 50
        gaps.update(f.frame_number)
    assert (gaps.frames, gaps.missed, gaps.gap_events) == (60, 2, 2)


def test_udp_receive_time_is_the_arrival_not_the_read():
    import time

    with UdpSource('127.0.0.1', 0) as source, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        assert source.kernel_stamps  # Linux
        before = time.time()
        out.sendto(b'fr 1\n', ('127.0.0.1', source.port))  # loopback: queued inside sendto
        after = time.time()
        time.sleep(0.3)  # the datagram waits in the socket buffer
        data, stamp = source.receive(timeout=5.0)
    assert data == b'fr 1\n'
    # the kernel's arrival time (taken as loopback queues the datagram), not the read 0.3 s later
    assert before <= stamp < after + 0.15


def test_udp_multicast_group_on_loopback(console_script):
    try:
        source = UdpSource('127.0.0.1', 0, multicast_group='239.255.42.98')
    except OSError as exc:  # no multicast route in this sandbox
        pytest.skip(f'multicast unavailable: {exc}')
    with source:
        sender = subprocess.run([console_script('dtrack_sender'), '--host', '239.255.42.98',
                                 '--interface', '127.0.0.1', '--port', str(source.port), '--rate', '0',
                                 '--frames', '5', '--bodies', '1', '--markers', '0'],
                                capture_output=True, timeout=60)
        assert sender.returncode == 0
        item = source.receive(timeout=10.0)
    assert item is not None and parse_frame(item[0]).frame_number == 1


def test_clock_offset_is_the_least_delayed_sample_and_follows_a_restart():
    rng = np.random.default_rng(3)
    offset = ClockOffset(window=2.0)
    true_offset = 1_700_000_000.0
    stamps = []
    for k in range(600):
        t = 100.0 + k / 60
        delay = 0.0005 + rng.exponential(0.002)
        stamps.append(offset.update(t, t + true_offset + delay) - (t + true_offset))
    assert min(stamps[120:]) >= 0.0 and max(stamps[120:]) < 0.0015  # within the minimum delay's spread
    # DTrack restarts (its clock jumps back): the jumped frames are stamped with their receive
    # time until the following frames confirm the jump, then the estimate restarts from them
    now = 100.0 + 600 / 60 + true_offset
    held = [offset.update(5.0 + k / 60, now + k / 60) for k in range(3)]
    assert held[:2] == [now, now + 1 / 60] and offset.resets == 1
    assert offset.update(5.0 + 3 / 60, now + 3 / 60) == pytest.approx(now + 3 / 60)


@given(jump=st.one_of(st.floats(-1e5, -0.06), st.floats(0.06, 1e5)), at=st.integers(130, 400),
       seed=st.integers(0, 2**16))
@settings(max_examples=80)
def test_clock_offset_is_not_moved_by_one_datagram_whose_ts_jumps(jump, at, seed):
    """One hostile datagram (``fr N`` + ``ts <true + jump>``) in a steady 60 Hz stream: no valid
    frame after it is stamped off by more than the network delay (the bug: 0.9 s early for ~3 s)."""
    rng = np.random.default_rng(seed)
    offset = ClockOffset(window=2.0)
    true_offset = 1_700_000_000.0
    for k in range(600):
        t = 100.0 + k / 60
        receive = t + true_offset + 0.0005 + rng.exponential(0.002)
        if k == at:
            assert offset.update(t + jump, receive) <= receive  # never a stamp after its arrival
            continue
        error = offset.update(t, receive) - (t + true_offset)
        if k > 120:
            assert -0.001 <= error < 0.02, f'frame {k}: {error:+.4f} s'
    assert offset.resets == 0 and offset.held == 1


def test_clock_offset_stamp_uses_the_receive_time_without_a_dtrack_time_or_when_told_to():
    offset = ClockOffset(window=2.0)
    assert offset.stamp(None, 50.0) == 50.0 and offset.offset is None  # no sample from a frame without ts
    assert offset.stamp(10.0, 50.0, use_dtrack=False) == 50.0 and offset.offset is None
    assert offset.stamp(10.0, 50.0) == 50.0 and offset.offset == 40.0
    assert offset.stamp(11.0, 51.5) == 51.0  # the least-delayed offset, not this frame's


def test_gap_counter():
    g = GapCounter()
    for n in [1, 2, 3, 6, 7, 7, 5, 8]:
        g.update(n)
    assert (g.missed, g.gap_events, g.out_of_order, g.last) == (2, 1, 2, 8)
    wrapped = GapCounter()
    for n in [4294967294, 4294967295, 1, 2]:  # the 32-bit counter wraps, skipping frame 0
        wrapped.update(n)
    assert (wrapped.missed, wrapped.gap_events, wrapped.out_of_order, wrapped.last) == (1, 1, 0, 2)


def test_twist_filter_recovers_a_constant_body_frame_twist():
    # circle of radius 1 at 0.5 rad/s, heading tangent: body frame v = (0.5, 0, 0), w = (0, 0, 0.5)
    f = TwistFilter(cutoff_hz=5.0)
    for k in range(240):
        t = k / 120
        a = 0.5 * t
        rot = np.array([[-math.sin(a), -math.cos(a), 0], [math.cos(a), -math.sin(a), 0], [0, 0, 1.0]])
        lin, ang = f.update(t, np.array([math.cos(a), math.sin(a), 0.0]), rot)
    np.testing.assert_allclose(lin, [0.5, 0.0, 0.0], atol=2e-3)
    np.testing.assert_allclose(ang, [0.0, 0.0, 0.5], atol=1e-6)


def test_frames_to_recording_keeps_untracked_as_nan():
    frames = [(0.0, parse_frame('fr 1\nts 1.0\n6d 1 [2 1.0][1000 0 0][1 0 0 0 1 0 0 0 1]')),
              (0.1, parse_frame('fr 2\nts 1.1\n6d 1 [2 -1.0][0 0 0][0 0 0 0 0 0 0 0 0]'))]
    rec = frames_to_recording(frames, {2: 'x'})
    assert rec.body('x').tracked.tolist() == [True, False]
    assert np.isnan(rec.body('x').position[1]).all()
    np.testing.assert_allclose(rec.body('x').position[0], [1.0, 0.0, 0.0])


def test_cli_help_runs(console_script):
    for name in ('mocap_to_bag', 'dtrack_sender'):
        out = subprocess.run([console_script(name), '--help'], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
    assert sys.executable
