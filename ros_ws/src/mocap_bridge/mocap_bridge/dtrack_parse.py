"""A.R.T. DTrack2 ASCII output: a fast parser that never raises, and a formatter.

One UDP datagram per frame, one line per record type, values in ``[...]`` blocks. What this module
relies on, checked against A.R.T.'s public DTrackSDK (``DTrackParser.cpp``, ``DTrackDataTypes.hpp``):

- ``fr <n>`` frame counter; ``ts <t>`` timestamp (s since midnight, DTrack's clock);
  ``6dcal <n>`` number of calibrated bodies;
- ``6d <n> [id qu][sx sy sz][b0 .. b8]`` x n: id from 0, quality 0..1 or -1 (not tracked), location
  in mm, rotation matrix b0..b8 stored COLUMN-wise (``DTrack_Body_Type_d::rot``, "rotation matrix
  (column-wise)"); it is the body-to-room rotation, ``p_room = R p_body + loc``. Older DTrack versions
  send six values in the location block (``sx sy sz eta theta phi``): the parser takes the first three;
- ``3d <n> [id qu][x y z]`` x n: single markers, ids from 1, mm;
- ``6di <n> [id st err][sx sy sz][b0 .. b8]`` x n: hybrid (optical-inertial) bodies; ``st`` 0 means not
  tracked, 1 inertial only, 2 optical and inertial (DTrackSDK ``DTrack_Inertial_Type_d::st``);
- ``ts2 <sec> <usec> [<latency_usec>]`` (newer DTrack): timestamp as seconds and microseconds; the
  third value (latency) is taken as documented in docs/design.md#dtrack2-output but could NOT be
  confirmed in the SDK sources searched, so it is optional here;
- unknown line types are skipped (DTrackParser::parseLine returns true for them), extra values inside
  a block are ignored (``string_get_block``: "ignore additional data inside the block").

Deviations from the SDK, on purpose: a malformed record is reported in ``DTrackFrame.errors`` and
skipped while the rest of the frame is kept (the SDK drops the whole frame); a tracked body whose
rotation is not a rotation (not orthonormal within 1e-3, or det < 0) or whose values are not finite
is reported and treated as not tracked. Nothing here ever raises on input.

Speed: where numba is installed, :mod:`mocap_bridge._scan` parses a whole datagram in one compiled
pass when it is canonical (the layout DTrack and :func:`format_frame` send) and clean (nothing to
report); it declines everything else. Then, and without numba, the Python path runs: canonical record
lines are recognised with a byte "skeleton" comparison and converted with one ``numpy.fromstring``
call per line; anything else goes through a per-block reference path. All give identical results
(tests compare them).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from mocap_bridge import _scan
from mocap_bridge.transforms import matrix_to_quaternion

MAX_RECORDS = 10_000  # per line; more is hostile
MAX_ABS_MM = 1.0e7  # 10 km: anything farther from the room origin is garbage
MAX_ID = 1_000_000
ORTHO_TOL = 1.0e-3  # DTrack prints 6 decimals; a real rotation is orthonormal to ~1e-6
_EYE = np.eye(3)

# numpy warns (DeprecationWarning) when fromstring stops early; the count check below handles that.
warnings.filterwarnings('ignore', message='string or file could not be read to its end',
                        category=DeprecationWarning)


class DTrackBody(NamedTuple):
    id: int
    quality: float
    position: np.ndarray | None  # (3,) m; None when not tracked
    rotation: np.ndarray | None  # (3, 3) body-to-room; None when not tracked
    quaternion: np.ndarray | None  # (4,) x, y, z, w; None when not tracked

    @property
    def tracked(self) -> bool:
        return self.position is not None


class DTrackMarker(NamedTuple):
    id: int
    quality: float
    position: np.ndarray  # (3,) m


class DTrackHybridBody(NamedTuple):
    id: int
    state: int  # 0 not tracked, 1 inertial, 2 optical + inertial
    error: float  # drift error estimate (deg)
    position: np.ndarray | None
    rotation: np.ndarray | None
    quaternion: np.ndarray | None

    @property
    def tracked(self) -> bool:
        return self.position is not None


def _empty(k: int) -> np.ndarray:
    return np.zeros((0, k))


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


# Shared read-only empties: a frame without bodies/markers allocates nothing.
_NO_INTS = _frozen(np.zeros(0, np.int64))
_NO_FLOATS = _frozen(np.zeros(0))
_NO_BOOLS = _frozen(np.zeros(0, bool))
_NO_POSITIONS = _frozen(np.zeros((0, 3)))
_NO_ROTATIONS = _frozen(np.zeros((0, 3, 3)))


class DTrackFrame:
    """One parsed frame. Array fields hold every well-formed record; poses are NaN where not tracked.

    frame_number, timestamp (s, DTrack clock), latency (s, ts2's third value), calibrated_bodies;
    body_ids/quality/tracked/positions (n, 3) m/rotations (n, 3, 3); marker_ids/quality/positions;
    hybrid_ids/state/error/tracked/positions/rotations; errors (what was malformed) and skipped
    (unknown line types, not errors).
    """

    __slots__ = ('_hquat', '_quat', 'body_ids', 'body_positions', 'body_quality', 'body_rotations',
                 'body_tracked', 'calibrated_bodies', 'errors', 'frame_number', 'hybrid_error',
                 'hybrid_ids', 'hybrid_positions', 'hybrid_rotations', 'hybrid_state', 'hybrid_tracked',
                 'latency', 'marker_ids', 'marker_positions', 'marker_quality', 'skipped', 'timestamp')

    def __init__(self) -> None:
        self.frame_number: int | None = None
        self.timestamp: float | None = None
        self.latency: float | None = None
        self.calibrated_bodies: int | None = None
        self.body_ids = self.marker_ids = self.hybrid_ids = self.hybrid_state = _NO_INTS
        self.body_quality = self.marker_quality = self.hybrid_error = _NO_FLOATS
        self.body_tracked = self.hybrid_tracked = _NO_BOOLS
        self.body_positions = self.marker_positions = self.hybrid_positions = _NO_POSITIONS
        self.body_rotations = self.hybrid_rotations = _NO_ROTATIONS
        self.errors: list[str] = []
        self.skipped: list[str] = []
        self._quat: np.ndarray | None = None
        self._hquat: np.ndarray | None = None

    def __repr__(self) -> str:
        return (f'DTrackFrame(frame_number={self.frame_number}, timestamp={self.timestamp}, '
                f'bodies={len(self.body_ids)} ({int(self.body_tracked.sum())} tracked), '
                f'markers={len(self.marker_ids)}, hybrids={len(self.hybrid_ids)}, errors={self.errors})')

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def empty(self) -> bool:
        """Not a DTrack frame at all: no frame number, no body and no marker (published by nobody)."""
        return self.frame_number is None and not (len(self.body_ids) or len(self.marker_ids))

    @property
    def body_quaternions(self) -> np.ndarray:
        """(n, 4) x, y, z, w (NaN where not tracked), computed once."""
        if self._quat is None:
            self._quat = matrix_to_quaternion(self.body_rotations) if len(self.body_ids) else _empty(4)
        return self._quat

    @property
    def bodies(self) -> list[DTrackBody]:
        q = self.body_quaternions
        return [DTrackBody(int(i), float(qu), p, r, qq) if t
                else DTrackBody(int(i), float(qu), None, None, None)
                for i, qu, t, p, r, qq in zip(self.body_ids, self.body_quality, self.body_tracked,
                                              self.body_positions, self.body_rotations, q, strict=True)]

    @property
    def tracked_bodies(self) -> list[DTrackBody]:
        return [b for b in self.bodies if b.tracked]

    def body(self, body_id: int) -> DTrackBody | None:
        for b in self.bodies:
            if b.id == body_id:
                return b
        return None

    @property
    def markers(self) -> list[DTrackMarker]:
        return [DTrackMarker(int(i), float(qu), p)
                for i, qu, p in zip(self.marker_ids, self.marker_quality, self.marker_positions, strict=True)]

    @property
    def hybrid_bodies(self) -> list[DTrackHybridBody]:
        if self._hquat is None:
            self._hquat = matrix_to_quaternion(self.hybrid_rotations) if len(self.hybrid_ids) else _empty(4)
        return [DTrackHybridBody(int(i), int(s), float(e), *((p, r, q) if t else (None, None, None)))
                for i, s, e, t, p, r, q in zip(self.hybrid_ids, self.hybrid_state, self.hybrid_error,
                                               self.hybrid_tracked, self.hybrid_positions,
                                               self.hybrid_rotations, self._hquat, strict=True)]


# ----------------------------------------------------------------------------------------------
# Parsing

# Block layouts: (minimum values per block, ...). The fast path accepts these exact layouts.
_LAYOUT = {b'6d': (2, 3, 9), b'3d': (2, 3), b'6di': (3, 3, 9)}
# Canonical per-record skeletons (digits and '-' deleted, dots kept): ids/states are integers.
_FAST = {
    b'6d': [(b'[ .][. . .][. . . . . . . . .]', 14, (0, 1, 2, 3, 4, *range(5, 14))),
            (b'[ .][. . . . . .][. . . . . . . . .]', 17, (0, 1, 2, 3, 4, *range(8, 17)))],
    b'3d': [(b'[ .][. . .]', 5, (0, 1, 2, 3, 4))],
    b'6di': [(b'[  .][. . .][. . . . . . . . .]', 15, tuple(range(15)))],
}
_SKELETON_DELETE = b'0123456789-'
_TO_INTS = bytes.maketrans(b'[]', b'  ')  # with the dots deleted: fixed-point mantissas
_EXACT = 1 << 53  # larger mantissas would not convert exactly: reference path
_TOKEN_OK = frozenset(b'0123456789.-+eE')
_P10 = 10.0 ** np.arange(20)
_AFTER_DOT = np.arange(1, 17)
_PAD = b' ' * 17
_skeleton_cache: dict[tuple[bytes, int, int], tuple[tuple[bytes, bytes], np.ndarray]] = {}


def _canonical(kind: bytes, n: int, variant: int) -> tuple[tuple[bytes, bytes], np.ndarray]:
    """Accepted skeletons of n records (separated by one space or nothing) and the flat indices of
    the dotted tokens (a token is dotted when its skeleton is '.'; ids and states are integers)."""
    key = (kind, n, variant)
    found = _skeleton_cache.get(key)
    if found is None:
        record, width, _ = _FAST[kind][variant]
        flat = [tok for blk in record[1:-1].split(b'][') for tok in blk.split(b' ')]
        dotted = np.array([i for i, tok in enumerate(flat) if tok == b'.'], np.intp)
        flat_dotted = (np.arange(n, dtype=np.intp)[:, None] * width + dotted).ravel()
        found = ((b' '.join([record] * n), record * n), flat_dotted)
        if len(_skeleton_cache) > 4096:
            _skeleton_cache.clear()
        _skeleton_cache[key] = found
    return found


def _canonical_variant(kind: bytes, n: int, body: bytes) -> int | None:
    """Which canonical layout a record line has (None: not canonical, the reference path decides).

    Canonical: with digits and '-' deleted, the line is exactly n records of the expected blocks
    (dots kept: a dotted column has exactly one '.', an integer column none). :func:`_convert`
    checks the rest (where the '-' signs are, digitless tokens) on the numbers themselves.
    """
    skeleton = body.translate(None, _SKELETON_DELETE)
    for variant in range(len(_FAST[kind])):
        if skeleton in _canonical(kind, n, variant)[0]:
            return variant
    return None


def _convert(kind: bytes, variant: int, n: int, body: bytes) -> np.ndarray | None:
    """(n, sum(layout)) values of n canonical records (one line, or several joined by spaces).

    The numbers convert as integers with the dots deleted (fixed-point mantissas, ~4x faster than
    float parsing), divided by 10**(digits after the dot): the correctly rounded value, as float()
    gives. Every token must then be one number: a '-' followed by a space ('- 5' would merge two
    tokens), a digitless token ('.', '-'), a sign inside a token ('1-2' splits it, caught by the
    count), 16+ digit mantissas or 7+ decimals all give None (the reference path decides).
    """
    _, width, columns = _FAST[kind][variant]
    flat_dotted = _canonical(kind, n, variant)[1]
    text = body.translate(_TO_INTS, b'.')
    if b'- ' in text or text.endswith(b'-'):
        return None
    try:
        ints = np.fromstring(text, dtype=np.int64, sep=' ')
    except ValueError:  # numpy 2 raises where older numpy stopped with a warning
        return None
    if ints.size != n * width or ints.size == 0 or max(ints.max(), -ints.min()) >= _EXACT:
        return None
    chars = np.frombuffer(b' ' + body + _PAD, np.uint8)
    dots = (chars == 46).nonzero()[0]
    if dots.size != flat_dotted.size:
        return None
    before = chars[dots - 1]
    if not ((before - 48 < 10) | (before == 45)).all():
        return None  # a '.' that does not follow a digit or a sign: a digitless token
    after = (chars[dots[:, None] + _AFTER_DOT] - 48) >= 10  # non-digits in the 16 after each dot
    after[:, -1] = True
    nfrac = after.argmax(axis=1)  # digits after the dot (first non-digit)
    if nfrac.max() >= 15:
        return None  # 15+ decimals: the reference path handles them
    divisor = np.ones(ints.size)
    divisor[flat_dotted] = _P10[nfrac]
    values = (ints / divisor).reshape(n, width)
    return values if width == len(columns) else values[:, columns]


def _fast_values(kind: bytes, n: int, body: bytes) -> np.ndarray | None:
    """Values of a canonical line, or None (then the reference path decides)."""
    variant = _canonical_variant(kind, n, body)
    return None if variant is None else _convert(kind, variant, n, body)


def _token_value(token: bytes) -> float:
    if not token or not _TOKEN_OK.issuperset(token):
        return math.nan
    try:
        return float(token)
    except ValueError:
        return math.nan


def _reference_values(kind: bytes, n: int, body: bytes, errors: list[str]) -> np.ndarray:
    """Per-block parse (the SDK's rules): the first k values of each block, NaN rows when malformed."""
    layout = _LAYOUT[kind]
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
        return np.zeros((0, sum(_LAYOUT[kind]))), True
    values = _fast_values(kind, n, body) if fast else None
    if values is not None:
        return values, True
    return _reference_values(kind, n, body, errors), False


class _Rows:
    """Records of one line type from one frame (``seg`` None) or from many (``seg``: frame index per
    row, ascending): errors go to the right frame, results are sliced back per frame."""

    def __init__(self, frames: list[DTrackFrame], seg: np.ndarray | None) -> None:
        self.frames = frames
        self.seg = seg

    def report(self, bad: np.ndarray, message: str) -> None:
        if not bad.any():
            return
        if self.seg is None:
            self.frames[0].errors.append(message.format(int(bad.sum())))
            return
        counts = np.bincount(self.seg[bad], minlength=len(self.frames))
        for i in np.flatnonzero(counts).tolist():
            self.frames[i].errors.append(message.format(int(counts[i])))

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
    v = _select(rows, v, clean, 1 << 31, '3d', np.abs(v[:, 2:5]).max(axis=1) <= MAX_ABS_MM)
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


def _parse_record_line(frame: DTrackFrame, kind: bytes, n: int, body: bytes, fast: bool = True) -> None:
    try:
        v, clean = _line_values(kind, n, body, frame.errors, fast)
        _FINISH[kind](_Rows([frame], None), v, clean)
    except Exception as exc:  # defensive: hostile input must never escape as an exception
        frame.errors.append(f'{kind.decode()}: unparsable ({type(exc).__name__})')




UINT32_MAX = 0xFFFFFFFF  # DTrack's counters and ids are 32-bit unsigned (the frame counter wraps)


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
        status, ints, floats, skipped, six, three, hybrid = _scan.scan(buf, _scan.P10)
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
    line type instead of one per frame); anything else takes the per-frame path.
    """
    frames: list[DTrackFrame] = []
    groups: dict[tuple[bytes, int], tuple[list[int], list[int], list[bytes]]] = {}

    def defer(frame: DTrackFrame, kind: bytes, n: int, body: bytes) -> None:
        variant = _canonical_variant(kind, n, body) if n else None
        if variant is None:
            _parse_record_line(frame, kind, n, body)
            return
        index, counts, bodies = groups.setdefault((kind, variant), ([], [], []))
        index.append(len(frames) - 1)
        counts.append(n)
        bodies.append(body)

    for data in datagrams:
        frame = DTrackFrame()
        frames.append(frame)
        raw = _as_bytes(frame, data)
        if raw is not None and not (USE_COMPILED and _compiled_into(frame, raw)):
            _parse_lines(frame, raw, defer)
    for (kind, variant), (index, counts, bodies) in groups.items():
        total = sum(counts)
        values = _convert(kind, variant, total, b' '.join(bodies)) if total <= 1 << 22 else None
        if values is not None:
            try:
                _FINISH[kind](_Rows(frames, np.repeat(np.array(index), counts)), values, True)
                continue
            except Exception:  # defensive: redo these lines one by one
                pass
        for i, n, body in zip(index, counts, bodies, strict=True):
            _parse_record_line(frames[i], kind, n, body)
    return frames


# ----------------------------------------------------------------------------------------------
# Formatting (tests, the sender, recorded files)

def _fmt(values: Iterable[float], digits: int) -> str:
    return ' '.join(f'{v:.{digits}f}' for v in values)


def _pose_blocks(position_m: np.ndarray | None, rotation: np.ndarray | None) -> str:
    if position_m is None or rotation is None or not np.isfinite(position_m).all():
        return '[0.000 0.000 0.000][' + _fmt([0.0] * 9, 6) + ']'
    cols = np.asarray(rotation, float).T.reshape(9)  # column-wise b0..b8
    return f'[{_fmt(np.asarray(position_m, float) * 1e3, 3)}][{_fmt(cols, 6)}]'


def format_frame(frame_number: int, timestamp: float | None = None, *,
                 bodies: Iterable[tuple[int, float, np.ndarray | None, np.ndarray | None]] = (),
                 markers: Iterable[tuple[int, float, np.ndarray]] = (),
                 hybrids: Iterable[tuple[int, int, float, np.ndarray | None, np.ndarray | None]] = (),
                 calibrated_bodies: int | None = None, latency: float | None = None,
                 use_ts2: bool = False) -> str:
    """DTrack2 text of one frame (positions in m in, mm out; rotations body-to-room, written column-wise).

    ``bodies``: (id, quality, position (3,) m, rotation (3, 3)); quality -1 (or a None pose) writes a
    not-tracked body with zeros, as DTrack does.
    """
    lines = [f'fr {int(frame_number)}']
    if timestamp is not None:
        if use_ts2:
            sec = int(timestamp)
            usec = round((timestamp - sec) * 1e6)
            if usec >= 1_000_000:
                sec, usec = sec + 1, usec - 1_000_000
            lat = '' if latency is None else f' {round(latency * 1e6)}'
            lines.append(f'ts2 {sec} {usec}{lat}')
        else:
            lines.append(f'ts {timestamp:.6f}')
    bodies = list(bodies)
    if calibrated_bodies is not None:
        lines.append(f'6dcal {int(calibrated_bodies)}')
    if bodies:
        recs = []
        for body_id, quality, position, rotation in bodies:
            tracked = quality >= 0 and position is not None
            recs.append(f'[{int(body_id)} {quality:.3f}]'
                        + _pose_blocks(position if tracked else None, rotation if tracked else None))
        lines.append(f'6d {len(recs)} ' + ' '.join(recs))
    hybrids = list(hybrids)
    if hybrids:
        recs = [f'[{int(i)} {int(st)} {err:.3f}]' + _pose_blocks(p if st > 0 else None, r if st > 0 else None)
                for i, st, err, p, r in hybrids]
        lines.append(f'6di {len(recs)} ' + ' '.join(recs))
    markers = list(markers)
    if markers:
        recs = [f'[{int(i)} {qu:.3f}][{_fmt(np.asarray(p, float) * 1e3, 3)}]' for i, qu, p in markers]
        lines.append(f'3d {len(recs)} ' + ' '.join(recs))
    return '\r\n'.join(lines) + '\r\n'


def format_parsed(frame: DTrackFrame) -> str:
    """The DTrack2 text of a parsed frame (round trip: parse_frame(format_parsed(f)) equals f)."""
    return format_frame(
        frame.frame_number or 0, frame.timestamp,
        bodies=[(b.id, b.quality, b.position, b.rotation) for b in frame.bodies],
        markers=[(m.id, m.quality, m.position) for m in frame.markers],
        hybrids=[(h.id, h.state, h.error, h.position, h.rotation) for h in frame.hybrid_bodies],
        calibrated_bodies=frame.calibrated_bodies, latency=frame.latency,
        use_ts2=frame.latency is not None)
