"""Recorded DTrack streams (``.dtrack``), the format this package defines for "what arrived, when":

    # dtrack-log 1                      first line (comments start with '#', anywhere between records)
    @ <receive_time_s> <length>         one header line per datagram: receive time (s, host clock),
    <length bytes of the datagram>      the datagram's exact bytes (any bytes), then one '\\n'

A reader resynchronises on the next line starting with '@' after a damaged record and counts it;
a truncated last record is reported, never guessed. A file without the header that starts with an
``fr`` line is read as a plain capture of DTrack's ASCII output (e.g. ``nc -ul 5000 > run.txt``):
one frame per ``fr`` line, timed by its ``ts``/``ts2`` (1/60 s apart where a frame has none).
Receive times keep the host's clock so a replay can reproduce the timing and the node's
DTrack-time-to-ROS-time offset estimate.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap_bridge.dtrack_format import format_frame
from mocap_bridge.dtrack_parse import parse_frames
from mocap_bridge.dtrack_types import MAX_DATAGRAM, DTrackFrame
from mocap_bridge.recording import BodyTrack, Recording

LOG_MAGIC = b'# dtrack-log 1'
MAX_STAMP = float(2**31 - 1)  # s: a ROS Time's sec is an int32; a later receive time is garbage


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
