"""Where motion-capture data comes from: DTrack2 over UDP, recorded DTrack streams, C3D, TRC, CSV.

Recorded DTrack stream (``.dtrack``), the format this package defines for "what arrived, when":

    # dtrack-log 1                      first line (comments start with '#', anywhere between records)
    @ <receive_time_s> <length>         one header line per datagram: receive time (s, host clock),
    <length bytes of the datagram>      the datagram's exact bytes (any bytes), then one '\\n'

A reader resynchronises on the next line starting with '@' after a damaged record and counts it;
a truncated last record is reported, never guessed. A file without the header that starts with an
``fr`` line is read as a plain capture of DTrack's ASCII output (e.g. ``nc -ul 5000 > run.txt``):
one frame per ``fr`` line, timed by its ``ts``/``ts2`` (1/60 s apart where a frame has none).
Receive times keep the host's clock so a replay can reproduce the timing and the node's
DTrack-time-to-ROS-time offset estimate.

C3D (the ``c3d`` library), TRC (OpenSim's tab-separated marker format) and CSV (``time`` then
``<marker>_x, <marker>_y, <marker>_z`` columns, metres, empty or NaN where missing) carry markers only.
"""

from __future__ import annotations

import math
import re
import socket
import struct
import sys
import time
import warnings
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap_bridge.dtrack import DTrackFrame, format_frame, parse_frames
from mocap_bridge.recording import BodyTrack, Recording

LOG_MAGIC = b'# dtrack-log 1'
MAX_DATAGRAM = 65_535
MAX_STAMP = float(2**31 - 1)  # s: a ROS Time's sec is an int32; a later receive time is garbage


class MocapFileError(ValueError):
    """A file no reader can take; the message names the file and what is wrong with it."""


# ----------------------------------------------------------------------------------------------
# UDP

# Linux's SO_TIMESTAMPNS (= its SCM_TIMESTAMPNS control message); Python's socket module has no name.
_SO_TIMESTAMPNS = 35 if sys.platform.startswith('linux') else None
_TIMESPEC = struct.Struct('@qq')  # struct timespec on 64-bit Linux: tv_sec, tv_nsec

class UdpSource:
    """A UDP socket receiving DTrack2 datagrams (unicast, or a multicast group joined on any interface)."""

    def __init__(self, bind_address: str = '0.0.0.0', port: int = 5000, multicast_group: str = '',
                 receive_buffer: int = 4 << 20) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f'port {port} out of range')
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
            self.sock.bind((multicast_group, port) if multicast_group else (bind_address, port))
            if multicast_group:
                interface = bind_address if bind_address not in ('', '0.0.0.0') else '0.0.0.0'
                membership = struct.pack('4s4s', socket.inet_aton(multicast_group),
                                         socket.inet_aton(interface))
                self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
        except OSError:
            self.sock.close()
            raise
        self.port = self.sock.getsockname()[1]
        # The kernel stamps each datagram as it arrives (wall clock, ns): the receive time then
        # includes any wait in the socket buffer, and a busy receiver does not shift it.
        self.kernel_stamps = False
        if _SO_TIMESTAMPNS is not None:
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.kernel_stamps = True
            except OSError:
                pass

    def receive(self, timeout: float | None = 0.1) -> tuple[bytes, float] | None:
        """One datagram and its receive time (s, wall clock: the kernel's arrival stamp where it
        gives one, else time.time() on return), or None after ``timeout`` seconds."""
        self.sock.settimeout(timeout)
        try:
            data, ancillary, _, _ = self.sock.recvmsg(MAX_DATAGRAM, 64)
        except (TimeoutError, BlockingIOError):
            return None
        except OSError:
            return None  # closed while waiting
        now = time.time()
        for level, kind, payload in ancillary:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(payload) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(payload)
                stamp = sec + nsec * 1e-9
                # never later than now (a clock step between arrival and return)
                return data, min(stamp, now)
        return data, now

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> UdpSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class UdpSender:
    """Unconnected UDP sender (no ICMP 'connection refused' errors while nobody listens yet)."""

    def __init__(self, host: str = '127.0.0.1', port: int = 5000, multicast_ttl: int = 1,
                 interface: str = '') -> None:
        self.address = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, multicast_ttl)
        if interface:  # outgoing interface for multicast groups (e.g. 127.0.0.1)
            self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(interface))

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.address)

    def close(self) -> None:
        self.sock.close()


# ----------------------------------------------------------------------------------------------
# Recorded DTrack streams

@dataclass
class LogReadResult:
    datagrams: list[tuple[float, bytes]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)


class DTrackLogWriter:
    """Appends datagrams with their receive times; flushes every record (a crash loses nothing)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.handle = self.path.open('ab')
        if new:
            self.handle.write(LOG_MAGIC + b'\n')
            self.handle.flush()

    def write(self, receive_time: float, datagram: bytes) -> None:
        datagram = bytes(datagram)[:MAX_DATAGRAM]
        self.handle.write(b'@ %.6f %d\n' % (receive_time, len(datagram)) + datagram + b'\n')
        self.handle.flush()

    def close(self) -> None:
        self.handle.close()

    def __enter__(self) -> DTrackLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_dtrack_log(path: str | Path, datagrams: Iterable[tuple[float, bytes | str]]) -> None:
    with DTrackLogWriter(Path(path)) as writer:
        for receive_time, data in datagrams:
            writer.write(receive_time, data.encode() if isinstance(data, str) else data)


_FRAME_START = re.compile(rb'(?m)^(?=fr[ \t])')
_FRAME_TIME = re.compile(rb'(?m)^ts[ \t]+(\d+(?:\.\d*)?)|^ts2[ \t]+(\d+)[ \t]+(\d+)')


def parse_dtrack_capture(content: bytes) -> LogReadResult:
    """A plain capture of DTrack's ASCII output: one datagram per ``fr`` line, stamped with the
    frame's own ts/ts2 (the previous stamp + 1/60 s where a frame has none)."""
    result = LogReadResult()
    stamp = 0.0
    for chunk in _FRAME_START.split(content):
        if not chunk.strip():
            continue
        found = _FRAME_TIME.search(chunk)
        if found and found[1] is not None:
            stamp = float(found[1])
        elif found:
            stamp = int(found[2]) + int(found[3]) * 1e-6
        elif result.datagrams:
            stamp = result.datagrams[-1][0] + 1.0 / 60.0
        result.datagrams.append((stamp, chunk[:MAX_DATAGRAM]))
    return result


def parse_dtrack_log(content: bytes) -> LogReadResult:
    """Datagrams of a recorded stream (see the module docstring). Never raises on content."""
    pos = 0
    n = len(content)
    if not content.startswith(b'# dtrack-log') and content.lstrip().startswith(b'fr'):
        return parse_dtrack_capture(content.lstrip())
    result = LogReadResult()
    if not content.startswith(b'# dtrack-log'):
        result.errors.append('no "# dtrack-log" header line (read anyway)')
    while pos < n:
        end = content.find(b'\n', pos)
        line = content[pos:end if end >= 0 else n]
        next_pos = n if end < 0 else end + 1
        if not line.strip() or line.startswith(b'#'):
            pos = next_pos
            continue
        parts = line.split()
        ok = len(parts) == 3 and parts[0] == b'@'
        if ok:
            try:
                stamp = float(parts[1])
                length = int(parts[2])
                ok = 0.0 <= stamp <= MAX_STAMP and 0 <= length <= MAX_DATAGRAM
            except ValueError:
                ok = False
        if not ok:
            result.errors.append(f'damaged record header at byte {pos}')
            # resynchronise on the next line that starts with '@'
            nxt = content.find(b'\n@', pos)
            pos = n if nxt < 0 else nxt + 1
            continue
        start = next_pos
        if start + length > n:
            result.errors.append(f'truncated last record at byte {pos}')
            break
        result.datagrams.append((stamp, content[start:start + length]))
        pos = start + length
        if pos < n and content[pos:pos + 1] == b'\n':
            pos += 1
    return result


def read_dtrack_log(path: str | Path) -> LogReadResult:
    return parse_dtrack_log(Path(path).read_bytes())


def _frame_times(frames: list[tuple[float, DTrackFrame]], use_dtrack_time: bool) -> np.ndarray:
    """One time axis for the frames: DTrack time where every frame, or a frame without one, can be
    put on it; a frame without a DTrack time gets its receive time minus the median (receive - DTrack)
    offset of the others (the receive and DTrack clocks differ by hours: mixing them would stretch
    the recording over the whole difference). Receive times where no frame carries a DTrack time."""
    receive = np.array([rt for rt, _ in frames], float)
    dtrack = np.array([np.nan if f.timestamp is None else f.timestamp for _, f in frames], float)
    has = np.isfinite(dtrack)
    if not use_dtrack_time or not has.any():
        return receive
    if has.all():
        return dtrack
    return np.where(has, dtrack, receive - float(np.median(receive[has] - dtrack[has])))


def frames_to_recording(frames: Iterable[tuple[float, DTrackFrame]], names: Mapping[int, str] | None = None,
                        use_dtrack_time: bool = True) -> Recording:
    """A Recording from parsed frames (times: DTrack timestamps, else receive times)."""
    frames = list(frames)
    names = dict(names or {})
    n = len(frames)
    t = _frame_times(frames, use_dtrack_time)
    frame_numbers = np.array([f.frame_number if f.frame_number is not None else i
                              for i, (_, f) in enumerate(frames)], np.int64)
    body_ids = sorted({int(i) for _, f in frames for i in f.body_ids} | set(names))
    bodies: dict[str, BodyTrack] = {}
    for body_id in body_ids:
        pos = np.full((n, 3), np.nan)
        rot = np.full((n, 3, 3), np.nan)
        tracked = np.zeros(n, bool)
        quality = np.full(n, -1.0)
        for k, (_, f) in enumerate(frames):
            hit = np.flatnonzero(f.body_ids == body_id)
            if hit.size:
                j = hit[0]
                quality[k] = f.body_quality[j]
                if f.body_tracked[j]:
                    tracked[k] = True
                    pos[k] = f.body_positions[j]
                    rot[k] = f.body_rotations[j]
        bodies[names.get(body_id, f'body{body_id}')] = BodyTrack(pos, rot, tracked, quality, body_id)
    marker_ids = sorted({int(i) for _, f in frames for i in f.marker_ids})
    markers = {f'marker{m}': np.full((n, 3), np.nan) for m in marker_ids}
    for k, (_, f) in enumerate(frames):
        for m, p in zip(f.marker_ids.tolist(), f.marker_positions, strict=True):
            markers[f'marker{m}'][k] = p
    return Recording(t, bodies, markers, frame_numbers, {'source': 'dtrack'})


def recording_from_dtrack_log(path: str | Path, names: Mapping[int, str] | None = None) -> Recording:
    log = read_dtrack_log(path)
    parsed = parse_frames([d for _, d in log.datagrams])
    rec = frames_to_recording([(rt, f) for (rt, _), f in zip(log.datagrams, parsed, strict=True)], names)
    rec.meta.update(path=str(path), log_errors=log.errors)
    return rec


def recording_to_datagrams(recording: Recording, ids: Mapping[str, int] | None = None) -> list[str]:
    """DTrack2 text per frame of a Recording (bodies by ``ids`` or their own ``id``; markers numbered)."""
    ids = dict(ids or {})
    body_items = []
    for k, (name, track) in enumerate(recording.bodies.items()):
        body_items.append((ids.get(name, track.id if track.id is not None else k), track))
    marker_items = list(enumerate(recording.markers.values(), start=1))
    out = []
    for i in range(len(recording)):
        bodies = [(bid, float(tr.quality[i]) if tr.tracked[i] else -1.0,
                   tr.position[i] if tr.tracked[i] else None, tr.rotation[i] if tr.tracked[i] else None)
                  for bid, tr in body_items]
        markers = [(mid, 1.0, m[i]) for mid, m in marker_items if np.isfinite(m[i]).all()]
        out.append(format_frame(int(recording.frame_numbers[i]), float(recording.t[i]), bodies=bodies,
                                markers=markers, calibrated_bodies=len(bodies) if bodies else None))
    return out


# ----------------------------------------------------------------------------------------------
# C3D

_UNIT_SCALE = {'mm': 1e-3, 'cm': 1e-2, 'm': 1.0, 'meters': 1.0, 'millimeters': 1e-3,
               'centimeters': 1e-2, 'metres': 1.0, 'millimetres': 1e-3, 'centimetres': 1e-2}


def unit_scale(units: str, where: str) -> float:
    """Metres per unit of a length unit name; MocapFileError for a unit it does not know (guessing
    mm would silently scale a file in cm or m by 10 or 1000)."""
    scale = _UNIT_SCALE.get(units.strip().lower())
    if scale is None:
        raise MocapFileError(f'{where}: unknown length unit {units.strip()!r} '
                             f'(known: {", ".join(sorted(_UNIT_SCALE))})')
    return scale


def _c3d_units(reader, count: int, where: str) -> np.ndarray:
    """Metres per unit of each of the ``count`` points: POINT:UNITS is one string, or an array of
    strings, one per point (Optotrak writes 'mm' per marker); absent: mm, as the C3D spec's default."""
    param = reader.get('POINT:UNITS')
    if param is None:
        return np.full(count, 1e-3)
    names = [str(u) for u in np.ravel(param.string_array)] if len(param.dimensions) == 2 \
        else [param.string_value]
    scales = np.array([unit_scale(u, where) for u in names])
    if len(set(scales.tolist())) <= 1:
        return np.full(count, scales[0] if len(scales) else 1e-3)
    if len(scales) < count:
        raise MocapFileError(f'{where}: POINT:UNITS gives {len(scales)} different units for {count} points')
    return scales[:count]


def _c3d_reader(handle):
    """A c3d.Reader that also takes float files whose header scale and POINT:SCALE differ in size
    but not in sign (ezc3d writes the header's -1.0 beside a POINT:SCALE of -0.01): for float data
    only the sign matters, the library's consistency check asserts equality."""
    import c3d

    class Reader(c3d.Reader):
        def _check_metadata(self) -> None:
            header_scale, scale = float(self._header.scale_factor), float(self.point_scale)
            if header_scale < 0 and scale < 0:
                self._header.scale_factor = self.point_scale
            super()._check_metadata()

    return Reader(handle)


def _c3d_labels(reader) -> list[str]:
    """One unique label per stored point (POINT:LABELS; ``marker<i>`` where missing or blank)."""
    param = reader.get('POINT:LABELS')
    given = [str(label).strip() for label in np.ravel(param.string_array)] if param is not None else []
    labels: list[str] = []
    for i in range(reader.point_used):
        label = (given[i] if i < len(given) else '') or f'marker{i + 1}'
        labels.append(label if label not in labels else f'{label}_{i + 1}')
    return labels


def read_c3d(path: str | Path) -> Recording:
    """Markers of a C3D file in metres (POINT:UNITS honoured; residual < 0 means missing).

    A file whose data ends early gives the frames up to there (meta ``log_errors`` says so)."""
    with Path(path).open('rb') as handle, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        reader = _c3d_reader(handle)
        caught.clear()  # the library's notes on the header ('No analog data found in file.')
        labels = _c3d_labels(reader)
        scale = _c3d_units(reader, len(labels), str(path))[:, None]
        rate = float(reader.point_rate)
        if not (math.isfinite(rate) and rate > 0):
            raise MocapFileError(f'{path}: POINT:RATE {rate} is not a frame rate')
        first = int(reader.first_frame)
        frames = []
        for _, points, _ in reader.read_frames(copy=True):
            xyz = points[:, :3].astype(float) * scale
            xyz[points[:, 3] < 0] = np.nan
            frames.append(xyz)
    errors = [' '.join(str(w.message).split()) for w in caught]
    data = np.stack(frames) if frames else np.zeros((0, len(labels), 3))
    n = len(data)
    markers = {label: data[:, j] for j, label in enumerate(labels)}
    return Recording(np.arange(n) / rate, {}, markers, np.arange(first, first + n),
                     {'source': 'c3d', 'path': str(path), 'rate': rate, 'log_errors': errors})


def write_c3d(path: str | Path, recording: Recording, rate: float | None = None) -> None:
    """Markers of a Recording as a C3D file (mm, float; missing samples get residual -1)."""
    import c3d

    rate = rate or recording.rate
    labels = list(recording.markers)
    writer = c3d.Writer(point_rate=float(rate), point_units='mm  ')
    writer.set_point_labels(labels)
    frames = []
    for i in range(len(recording)):
        points = np.zeros((len(labels), 5), np.float32)
        for j, label in enumerate(labels):
            p = recording.markers[label][i]
            if np.isfinite(p).all():
                points[j, :3] = p * 1e3
            else:
                points[j, 3] = -1.0
        frames.append((points, np.zeros((0, 0), np.float32)))
    writer.add_frames(frames)
    with Path(path).open('wb') as handle:
        writer.write(handle)


# ----------------------------------------------------------------------------------------------
# TRC (OpenSim)

def read_trc(path: str | Path) -> Recording:
    """An OpenSim .trc marker file (tab separated; units from the header; empty cells = missing)."""
    lines = Path(path).read_text(errors='replace').splitlines()
    if len(lines) < 5:
        raise MocapFileError(f'{path}: not a TRC file (fewer than 5 lines)')
    keys = lines[1].split('\t')
    values = lines[2].split('\t')
    header = dict(zip([k.strip() for k in keys], [v.strip() for v in values], strict=False))
    scale = unit_scale(header.get('Units', 'mm'), str(path))
    names_row = lines[3].split('\t')
    labels = [name.strip() for name in names_row[2::3] if name.strip()]
    if not labels:
        raise MocapFileError(f'{path}: not a TRC file (no marker names in line 4)')
    try:
        rate = float(header.get('DataRate', 'nan'))
    except ValueError:
        raise MocapFileError(f'{path}: DataRate {header["DataRate"]!r} is not a number') from None
    rows = []
    for line in lines[5:]:
        if not line.strip():
            continue
        cells = line.split('\t')
        row = np.full(2 + 3 * len(labels), np.nan)
        for j, cell in enumerate(cells[:len(row)]):
            try:
                row[j] = float(cell) if cell.strip() else np.nan
            except ValueError:
                row[j] = np.nan
        rows.append(row)
    data = np.array(rows).reshape(-1, 2 + 3 * len(labels))
    markers = {label: data[:, 2 + 3 * j:5 + 3 * j] * scale for j, label in enumerate(labels)}
    frames = np.nan_to_num(data[:, 0], nan=-1).astype(np.int64)
    return Recording(data[:, 1], {}, markers, frames, {'source': 'trc', 'path': str(path), 'rate': rate})


def write_trc(path: str | Path, recording: Recording, units: str = 'mm') -> None:
    scale = 1.0 / _UNIT_SCALE[units]
    digits = max(3, 9 + round(math.log10(_UNIT_SCALE[units])))  # 1 nm in any unit
    labels = list(recording.markers)
    n = len(recording)
    rate = recording.rate
    out = [f'PathFileType\t4\t(X/Y/Z)\t{Path(path).name}',
           'DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames',
           f'{rate:.6f}\t{rate:.6f}\t{n}\t{len(labels)}\t{units}\t{rate:.6f}\t1\t{n}',
           'Frame#\tTime\t' + '\t'.join(f'{label}\t\t' for label in labels).rstrip('\t'),
           '\t\t' + '\t'.join(f'X{j + 1}\tY{j + 1}\tZ{j + 1}' for j in range(len(labels)))]
    for i in range(n):
        cells = [str(int(recording.frame_numbers[i])), f'{recording.t[i]:.6f}']
        for label in labels:
            p = recording.markers[label][i]
            cells += [f'{v * scale:.{digits}f}' if np.isfinite(v) else '' for v in p]
        out.append('\t'.join(cells))
    Path(path).write_text('\n'.join(out[:5]) + '\n\n' + '\n'.join(out[5:]) + '\n')


# ----------------------------------------------------------------------------------------------
# CSV

def read_csv(path: str | Path) -> Recording:
    """``time,<m>_x,<m>_y,<m>_z,...`` (metres; optional ``frame`` column; empty/NaN = missing)."""
    lines = [line for line in Path(path).read_text(errors='replace').splitlines() if line.strip()]
    if not lines:
        raise MocapFileError(f'{path}: empty CSV file (a "time" column header is required)')
    header = [h.strip() for h in lines[0].split(',')]
    if 'time' not in header:
        raise MocapFileError(f'{path}: a "time" column is required')
    data = np.full((len(lines) - 1, len(header)), np.nan)
    for i, line in enumerate(lines[1:]):
        for j, cell in enumerate(line.split(',')[:len(header)]):
            try:
                data[i, j] = float(cell) if cell.strip() else np.nan
            except ValueError:
                data[i, j] = np.nan
    col = {h: j for j, h in enumerate(header)}
    labels = [h[:-2] for h in header if h.endswith('_x') and f'{h[:-2]}_y' in col and f'{h[:-2]}_z' in col]
    markers = {label: data[:, [col[f'{label}_x'], col[f'{label}_y'], col[f'{label}_z']]] for label in labels}
    frames = data[:, col['frame']] if 'frame' in col else None
    if frames is not None and not np.isfinite(frames).all():
        raise MocapFileError(f'{path}: line {2 + int(np.flatnonzero(~np.isfinite(frames))[0])}: '
                             'no frame number')
    return Recording(data[:, col['time']], {}, markers, frames, {'source': 'csv', 'path': str(path)})


def write_csv(path: str | Path, recording: Recording) -> None:
    labels = list(recording.markers)
    out = ['frame,time,' + ','.join(f'{m}_x,{m}_y,{m}_z' for m in labels)]
    for i in range(len(recording)):
        cells = [str(int(recording.frame_numbers[i])), repr(float(recording.t[i]))]
        for label in labels:
            cells += ['' if not np.isfinite(v) else repr(float(v)) for v in recording.markers[label][i]]
        out.append(','.join(cells))
    Path(path).write_text('\n'.join(out) + '\n')


# ----------------------------------------------------------------------------------------------

def detect_format(path: str | Path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix in ('.c3d', '.trc', '.csv'):
        return suffix[1:]
    return 'dtrack'


_READER_ERRORS = (ValueError, IndexError, KeyError, struct.error, AssertionError, UnicodeError,
                  EOFError, OverflowError, TypeError)


def read_recording(path: str | Path, fmt: str = 'auto', names: Mapping[int, str] | None = None) -> Recording:
    """Any supported file as a Recording (``fmt``: auto, dtrack, c3d, trc, csv).

    MocapFileError (naming the file and what is wrong) for a path that is not a readable file, a
    file its reader cannot take, or frames without a finite time; never another exception."""
    fmt = detect_format(path) if fmt == 'auto' else fmt
    readers = {'dtrack': lambda p: recording_from_dtrack_log(p, names), 'c3d': read_c3d, 'trc': read_trc,
               'csv': read_csv}
    if fmt not in readers:
        raise MocapFileError(f'unknown format {fmt!r} (auto, dtrack, c3d, trc, csv)')
    check_input_file(path)
    try:
        rec = readers[fmt](path)
    except MocapFileError:
        raise
    except OSError as exc:
        raise MocapFileError(f'{path}: cannot read: {exc.strerror or exc}') from None
    except Exception as exc:
        # the c3d library on a corrupt file raises whatever its code meets (struct.error,
        # AssertionError, UnboundLocalError, ...): all "not a C3D file"; our own readers' bugs stay bugs
        if fmt != 'c3d' and not isinstance(exc, _READER_ERRORS):
            raise
        kind = 'struct.error: truncated or corrupt' if isinstance(exc, struct.error) else type(exc).__name__
        raise MocapFileError(f'{path}: not a valid {fmt} file ({kind}: {exc})') from None
    bad = np.flatnonzero(~np.isfinite(rec.t))
    if bad.size:
        raise MocapFileError(f'{path}: frame {int(bad[0])} has no finite time')
    return rec


def check_input_file(path: str | Path) -> None:
    """MocapFileError unless ``path`` is an existing regular file (a directory, a missing path)."""
    p = Path(path)
    if p.is_dir():
        raise MocapFileError(f'{path}: is a directory, not a file')
    if not p.is_file():
        raise MocapFileError(f'{path}: no such file')


def iter_log_playback(datagrams: list[tuple[float, bytes]], rate: float = 1.0,
                      sleep=time.sleep, clock=time.monotonic) -> Iterator[bytes]:
    """Yield recorded datagrams with their recorded spacing divided by ``rate`` (rate <= 0: no waiting)."""
    if not datagrams:
        return
    t0_rec = datagrams[0][0]
    t0 = clock()
    for stamp, data in datagrams:
        if rate > 0:
            due = t0 + max(0.0, stamp - t0_rec) / rate
            wait = due - clock()
            if wait > 0:
                sleep(min(wait, 1.0))
                while clock() < due:
                    sleep(min(due - clock(), 0.05))
        yield data
