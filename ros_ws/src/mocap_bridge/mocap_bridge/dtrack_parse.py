"""The DTrack2 ASCII parser: never raises, reports what is malformed, keeps the rest of the frame.

Deviations from the SDK, on purpose: a malformed record is reported in ``DTrackFrame.errors`` and
skipped while the rest of the frame is kept (the SDK drops the whole frame); a tracked body whose
rotation is not a rotation (not orthonormal within 1e-3, or det < 0) or whose values are not finite
is reported and treated as not tracked. Nothing here ever raises on input.

Speed: where numba is installed, :mod:`mocap_bridge._scan` parses a whole datagram in one compiled
pass when it is canonical (the layout DTrack and :func:`~mocap_bridge.dtrack_format.format_frame`
send) and clean (nothing to report); it declines everything else. Then, and without numba, the Python
path runs: canonical record lines go through :mod:`mocap_bridge.dtrack_canonical`, anything else
through the per-block reference path here. All give identical results (tests compare them).
:func:`parse_frames` (a recorded stream) validates the canonical lines of all frames together.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from mocap_bridge import _scan
from mocap_bridge.dtrack_canonical import LAYOUT, canonical_variant, convert, fast_values
from mocap_bridge.dtrack_types import (
    MAX_ABS_MM,
    MAX_ID,
    MAX_MARKER_ID,
    MAX_RECORDS,
    ORTHO_TOL,
    P10,
    UINT32_MAX,
    DTrackFrame,
)

_EYE = np.eye(3)
_TOKEN_OK = frozenset(b'0123456789.-+eE')


def _token_value(token: bytes) -> float:
    if not token or not _TOKEN_OK.issuperset(token):
        return math.nan
    try:
        return float(token)
    except ValueError:
        return math.nan


def _reference_values(kind: bytes, n: int, body: bytes, errors: list[str]) -> np.ndarray:
    """Per-block parse (the SDK's rules): the first k values of each block, NaN rows when malformed."""
    layout = LAYOUT[kind]
    per = len(layout)
    blocks: list[bytes] = []
    for part in body.split(b']')[:-1]:
        _, sep, content = part.partition(b'[')
        if not sep or b'[' in content:
            errors.append(f'{kind.decode()}: malformed block structure')
            break
        blocks.append(content)
    available = len(blocks) // per
    if available < n:
        errors.append(f'{kind.decode()}: {n} records declared, {available} complete')
    rows = np.full((min(n, available), sum(layout)), np.nan)
    for r in range(rows.shape[0]):
        col = 0
        for b, k in enumerate(layout):
            tokens = blocks[r * per + b].split()
            if len(tokens) < k:
                rows[r] = np.nan
                errors.append(f'{kind.decode()}: record {r} has too few values')
                break
            for j in range(k):
                rows[r, col + j] = _token_value(tokens[j])
            col += k
    return rows


def _line_values(kind: bytes, n: int, body: bytes, errors: list[str],
                 fast: bool = True) -> tuple[np.ndarray, bool]:
    """Values of a record line and whether they came from the canonical (all finite, integral ids) path
    (``fast=False``: always the reference path)."""
    if n == 0:
        return np.zeros((0, sum(LAYOUT[kind]))), True
    values = fast_values(kind, n, body) if fast else None
    if values is not None:
        return values, True
    return _reference_values(kind, n, body, errors), False


class _Rows:
    """Records of one line type from one frame (``seg`` None) or from many (``seg``: frame index per
    row, ascending): errors go to the right frame (``errors``: frame index -> the list its errors of
    this line go to; default each frame's own), results are sliced back per frame."""

    def __init__(self, frames: list[DTrackFrame], seg: np.ndarray | None,
                 errors: Mapping[int, list[str]] | None = None) -> None:
        self.frames = frames
        self.seg = seg
        self.errors = errors

    def _errors(self, i: int) -> list[str]:
        return self.frames[i].errors if self.errors is None else self.errors[i]

    def report(self, bad: np.ndarray, message: str) -> None:
        if not bad.any():
            return
        if self.seg is None:
            self._errors(0).append(message.format(int(bad.sum())))
            return
        counts = np.bincount(self.seg[bad], minlength=len(self.frames))
        for i in np.flatnonzero(counts).tolist():
            self._errors(i).append(message.format(int(counts[i])))

    def repeated(self, ids: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Rows repeating an earlier id of the same frame."""
        if self.seg is None:
            listed = ids[keep].tolist()
            if len(set(listed)) == len(listed):
                return np.zeros(len(ids), bool)
            key = ids
        else:
            key = self.seg * float(1 << 32) + ids
        key = np.where(keep, key, -1.0 - np.arange(len(ids)))  # dropped rows never collide
        order = np.argsort(key, kind='stable')
        dup = np.zeros(len(ids), bool)
        dup[order[1:][key[order][1:] == key[order][:-1]]] = True
        return dup

    def keep(self, keep: np.ndarray) -> None:
        if self.seg is not None:
            self.seg = self.seg[keep]

    def assign(self, **arrays: np.ndarray) -> None:
        if self.seg is None:
            for name, value in arrays.items():
                setattr(self.frames[0], name, value)
            return
        bounds = np.searchsorted(self.seg, np.arange(len(self.frames) + 1)).tolist()
        for i, frame in enumerate(self.frames):
            lo, hi = bounds[i], bounds[i + 1]
            if hi > lo:
                for name, value in arrays.items():
                    setattr(frame, name, value[lo:hi])


def _select(rows: _Rows, values: np.ndarray, clean: bool, id_limit: int, kind: str,
            extra_keep: np.ndarray | None = None) -> np.ndarray:
    """Records with a usable id (integral, in range, not repeated in the frame) and finite values."""
    ids = values[:, 0]
    keep = (ids >= 0) & (ids < id_limit)
    if not clean:
        keep &= np.isfinite(values).all(axis=1) & (ids == np.floor(ids))
    if extra_keep is not None:
        keep &= extra_keep
    rows.report(~keep, kind + ': {} malformed record(s) ignored')
    dup = rows.repeated(ids, keep)
    if dup.any():
        rows.report(dup, kind + ': {} repeated id(s) ignored')
        keep &= ~dup
    if keep.all():
        return values
    rows.keep(keep)
    return values[keep]


def _poses(rows: _Rows, values: np.ndarray, tracked: np.ndarray, kind: str
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (m) and body-to-room rotations from mm and column-wise b0..b8; invalid -> untracked."""
    n = len(values)
    if n == 0:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0, bool)
    # b0..b8 column-wise: the rows of the row-major reshape are the columns of R
    columns = values[:, -9:].reshape(n, 3, 3)
    if np.abs(values).max() < 1e100:
        gram = np.matmul(columns, columns.transpose(0, 2, 1))
    else:  # hostile magnitudes: overflow to inf/nan is fine (invalid), just not the warnings
        with np.errstate(over='ignore', invalid='ignore'):
            gram = np.matmul(columns, columns.transpose(0, 2, 1))
    gram -= _EYE
    position = values[:, -12:-9]
    valid = ((np.abs(gram, out=gram).reshape(n, 9).max(axis=1) <= ORTHO_TOL)
             & (np.abs(position).max(axis=1) <= MAX_ABS_MM) & (np.linalg.det(columns) > 0))
    if not valid.all():
        bad = tracked & ~valid
        rows.report(bad, kind + ': {} tracked record(s) with an invalid pose ignored')
        tracked = tracked & valid
    position = position * 1e-3
    rotation = columns.transpose(0, 2, 1).copy()
    if not tracked.all():
        position[~tracked] = np.nan
        rotation[~tracked] = np.nan
    return position, rotation, tracked


def _finish_6d(rows: _Rows, v: np.ndarray, clean: bool) -> None:
    q = v[:, 1]
    v = _select(rows, v, clean, MAX_ID, '6d', (q <= 1.0) & (q >= -1.0))
    position, rotation, tracked = _poses(rows, v, v[:, 1] >= 0.0, '6d')
    rows.assign(body_positions=position, body_rotations=rotation, body_tracked=tracked,
                body_ids=v[:, 0].astype(np.int64), body_quality=v[:, 1].copy())


def _finish_3d(rows: _Rows, v: np.ndarray, clean: bool) -> None:
    v = _select(rows, v, clean, MAX_MARKER_ID, '3d', np.abs(v[:, 2:5]).max(axis=1) <= MAX_ABS_MM)
    measured = v[:, 1] >= 0.0  # quality -1: not a measurement
    if not measured.all():
        rows.keep(measured)
        v = v[measured]
    rows.assign(marker_ids=v[:, 0].astype(np.int64), marker_quality=v[:, 1].copy(),
                marker_positions=v[:, 2:5] * 1e-3)


def _finish_6di(rows: _Rows, v: np.ndarray, clean: bool) -> None:
    st = v[:, 1]
    v = _select(rows, v, clean, MAX_ID, '6di', (st >= 0) & (st < 1 << 16) & (st == np.floor(st)))
    position, rotation, tracked = _poses(rows, v, v[:, 1] > 0, '6di')
    rows.assign(hybrid_positions=position, hybrid_rotations=rotation, hybrid_tracked=tracked,
                hybrid_ids=v[:, 0].astype(np.int64), hybrid_state=v[:, 1].astype(np.int64),
                hybrid_error=v[:, 2].copy())


_FINISH = {b'6d': _finish_6d, b'3d': _finish_3d, b'6di': _finish_6di}


def _parse_record_line(frame: DTrackFrame, kind: bytes, n: int, body: bytes, fast: bool = True,
                       errors: list[str] | None = None) -> None:
    """One record line into ``frame``; its errors appended to ``errors`` (default: the frame's)."""
    errors = frame.errors if errors is None else errors
    try:
        v, clean = _line_values(kind, n, body, errors, fast)
        _FINISH[kind](_Rows([frame], None, {0: errors}), v, clean)
    except Exception as exc:  # defensive: hostile input must never escape as an exception
        errors.append(f'{kind.decode()}: unparsable ({type(exc).__name__})')




def _count(text: bytes) -> int | None:
    """A 32-bit unsigned decimal (1..10 ASCII digits), else None."""
    if not text.isdigit() or len(text) > 10:
        return None
    value = int(text)
    return value if value <= UINT32_MAX else None


def _scalar(frame: DTrackFrame, kind: bytes, rest: bytes) -> None:
    tokens = rest.split()
    errors = frame.errors
    if kind == b'fr':
        value = _count(tokens[0]) if tokens else None
        if value is None:
            errors.append('fr: malformed frame counter')
        else:
            frame.frame_number = value
    elif kind == b'ts':
        value = _token_value(tokens[0]) if tokens else math.nan
        if not (math.isfinite(value) and value >= 0.0):
            errors.append('ts: malformed timestamp')
        else:
            frame.timestamp = value
    elif kind == b'ts2':
        sec = _count(tokens[0]) if len(tokens) >= 2 else None
        usec = _count(tokens[1]) if len(tokens) >= 2 else None
        if sec is None or usec is None or usec >= 1_000_000:
            errors.append('ts2: malformed timestamp')
            return
        frame.timestamp = sec + usec * 1e-6
        if len(tokens) >= 3:
            lat = _count(tokens[2])
            if lat is None:
                errors.append('ts2: malformed latency')
            else:
                frame.latency = lat * 1e-6
    elif kind == b'6dcal':
        value = _count(tokens[0]) if tokens else None
        if value is None:
            errors.append('6dcal: malformed count')
        else:
            frame.calibrated_bodies = value


_SCALARS = frozenset((b'fr', b'ts', b'ts2', b'6dcal'))


def _as_bytes(frame: DTrackFrame, data) -> bytes | None:
    try:
        if isinstance(data, str):
            return data.encode('utf-8', errors='replace')
        return data if isinstance(data, bytes) else bytes(data)
    except (TypeError, ValueError):
        frame.errors.append(f'not text: {type(data).__name__}')
        return None


def _parse_lines(frame: DTrackFrame, data: bytes, on_record) -> None:
    seen: set[bytes] = set()
    for raw in data.split(b'\n'):
        line = raw.strip()
        if not line:
            continue
        kind, _, rest = line.partition(b' ')
        if kind in _SCALARS or kind in _FINISH:
            if kind in seen:
                frame.errors.append(f'repeated {kind.decode()} line ignored')
                continue
            seen.add(kind)
        if kind in _FINISH:
            count, _, body = rest.lstrip().partition(b' ')
            n = _count(count)
            if n is None or n > MAX_RECORDS:
                frame.errors.append(f'{kind.decode()}: malformed record count')
                continue
            on_record(frame, kind, n, body.strip())
        elif kind in _SCALARS:
            _scalar(frame, kind, rest)
        else:
            frame.skipped.append(kind[:16].decode('ascii', errors='replace'))


def _compiled_into(frame: DTrackFrame, raw: bytes) -> bool:
    """Parse raw with the one-pass scanner (:mod:`mocap_bridge._scan`) into an empty frame.

    False (frame untouched) when the datagram is not canonical and clean: the Python path decides.
    """
    try:
        buf = np.frombuffer(raw, np.uint8)
        status, ints, floats, skipped, six, three, hybrid = _scan.scan(buf, P10)
    except Exception:  # defensive: the Python path decides
        return False
    if status:
        return False
    seen = int(ints[0])
    if seen & 1:
        frame.frame_number = int(ints[1])
    if seen & 6:
        frame.timestamp = float(floats[0])
        if ints[3]:
            frame.latency = float(floats[1])
    if seen & 8:
        frame.calibrated_bodies = int(ints[2])
    if seen & 16:
        (frame.body_ids, frame.body_quality, frame.body_tracked, frame.body_positions,
         frame.body_rotations) = six
    if seen & 32:
        frame.marker_ids, frame.marker_quality, frame.marker_positions = three
    if seen & 64:
        (frame.hybrid_ids, frame.hybrid_state, frame.hybrid_error, frame.hybrid_tracked,
         frame.hybrid_positions, frame.hybrid_rotations) = hybrid
    if len(skipped):
        frame.skipped = [raw[a:b].decode('ascii', errors='replace') for a, b in skipped.tolist()]
    return True


# The compiled scanner is used where numba compiles it; as plain Python it would be slower than
# the Python path (tests still run it against the reference).
USE_COMPILED = _scan.ACCELERATED


def warm_up() -> None:
    """Compile (or load from numba's cache) the scanner now instead of on the first datagram."""
    if USE_COMPILED:
        _compiled_into(DTrackFrame(), b'fr 1\nts 0.5\nts2 1 2 3\n6dcal 1\nx\n'
                       b'6d 1 [0 1.000][1.0 2.0 3.0][1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0]\n'
                       b'3d 1 [1 1.000][1.0 2.0 3.0]\n'
                       b'6di 1 [0 2 0.100][1.0 2.0 3.0][1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0]\n')


def parse_frame(data: bytes | bytearray | memoryview | str) -> DTrackFrame:
    """Parse one DTrack2 datagram (or one recorded frame). Never raises; problems go to ``.errors``."""
    frame = DTrackFrame()
    raw = _as_bytes(frame, data)
    if raw is not None and not (USE_COMPILED and _compiled_into(frame, raw)):
        _parse_lines(frame, raw, _parse_record_line)
    return frame


def parse_frame_python(data: bytes | bytearray | memoryview | str) -> DTrackFrame:
    """:func:`parse_frame` without the compiled scanner: the Python path (what runs without numba)."""
    frame = DTrackFrame()
    raw = _as_bytes(frame, data)
    if raw is not None:
        _parse_lines(frame, raw, _parse_record_line)
    return frame


def parse_frame_reference(data: bytes | bytearray | memoryview | str) -> DTrackFrame:
    """:func:`parse_frame` by the reference (per-block, float()) path alone: neither the compiled
    scanner nor the canonical fast path (the oracle of the tests, a baseline of the benchmark)."""
    frame = DTrackFrame()
    raw = _as_bytes(frame, data)
    if raw is not None:
        _parse_lines(frame, raw, lambda f, kind, n, body: _parse_record_line(f, kind, n, body, fast=False))
    return frame


def parse_frames(datagrams: Iterable[bytes | bytearray | memoryview | str]) -> list[DTrackFrame]:
    """Parse many datagrams (a recorded stream): the same results as parse_frame on each, faster.

    Canonical record lines of all frames are converted and validated together (one numpy pass per
    line type instead of one per frame); anything else takes the per-frame path. A deferred line's
    errors are put where the frame parser reports them: at the line's place among the frame's.
    """
    frames: list[DTrackFrame] = []
    groups: dict[tuple[bytes, int], tuple[list[int], list[int], list[bytes], list[list[str]]]] = {}
    # frame index -> (where in its errors, that deferred line's errors), in line order
    places: dict[int, list[tuple[int, list[str]]]] = {}

    def defer(frame: DTrackFrame, kind: bytes, n: int, body: bytes) -> None:
        variant = canonical_variant(kind, n, body) if n else None
        if variant is None:
            _parse_record_line(frame, kind, n, body)
            return
        index, counts, bodies, errors = groups.setdefault((kind, variant), ([], [], [], []))
        index.append(len(frames) - 1)
        counts.append(n)
        bodies.append(body)
        errors.append([])
        places.setdefault(len(frames) - 1, []).append((len(frame.errors), errors[-1]))

    for data in datagrams:
        frame = DTrackFrame()
        frames.append(frame)
        raw = _as_bytes(frame, data)
        if raw is not None and not (USE_COMPILED and _compiled_into(frame, raw)):
            _parse_lines(frame, raw, defer)
    for (kind, variant), (index, counts, bodies, errors) in groups.items():
        total = sum(counts)
        values = convert(kind, variant, total, b' '.join(bodies)) if total <= 1 << 22 else None
        if values is not None:
            try:
                rows = _Rows(frames, np.repeat(np.array(index), counts),
                             dict(zip(index, errors, strict=True)))
                _FINISH[kind](rows, values, True)
                continue
            except Exception:  # defensive: redo these lines one by one
                pass
        for i, n, body, line_errors in zip(index, counts, bodies, errors, strict=True):
            line_errors.clear()
            _parse_record_line(frames[i], kind, n, body, errors=line_errors)
    for i, deferred in places.items():
        for at, line_errors in reversed(deferred):  # from the last: earlier places stay where they are
            frames[i].errors[at:at] = line_errors
    return frames
