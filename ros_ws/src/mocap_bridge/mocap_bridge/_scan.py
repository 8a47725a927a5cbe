"""One-pass DTrack2 datagram scanner, compiled by numba when it is installed (``ACCELERATED``).

``scan(buf, p10)`` takes the datagram as a numpy uint8 array (p10: ``dtrack_types.P10``), tokenises the lines,
converts the numbers of the standard line types (fr, ts, ts2, 6dcal, 6d, 3d, 6di) into flat arrays in one
pass. It only accepts datagrams that :mod:`mocap_bridge.dtrack_parse`'s Python path parses without any
error and whose record lines are in the canonical layout that path converts as fixed-point
mantissas; for everything else (malformed or repeated lines, other layouts, exponents, 15+
decimals, out-of-range ids or qualities, invalid poses of tracked bodies, repeated ids, a
rotation whose orthonormality sits at the tolerance) it returns status 1 and the caller runs the
Python path, so both give identical frames. Values: mantissa / 10**decimals with |mantissa| < 2**53,
the correctly rounded value float() gives (signed zeros come out as +0.0, as on the Python fast
path). Without numba the same code runs as plain Python (slow; dtrack then skips it).
"""

from __future__ import annotations

import numpy as np

from mecanum_ros_common.jit import jit_or_python
from mocap_bridge.dtrack_types import (
    MAX_ABS_MM,
    MAX_ID,
    MAX_MANTISSA,
    MAX_MARKER_ID,
    MAX_RECORDS,
    ORTHO_TOL,
    UINT32_MAX,
)

njit, ACCELERATED = jit_or_python('MOCAP_BRIDGE_NO_NUMBA')

# numba freezes these module globals into the compiled code, and its cache is keyed on this file
# only: after changing a limit in dtrack_types, touch this file (or clear __pycache__).
_AMBIGUOUS = 1.0e-9  # orthonormality errors this close to ORTHO_TOL: let numpy decide (Python path)

# kind codes
_FR, _TS, _TS2, _CAL, _6D, _3D, _6DI = 0, 1, 2, 3, 4, 5, 6


@njit(cache=True)
def _is_ws(c):  # pragma: no cover - compiled
    return c == 32 or (c >= 9 and c <= 13)  # bytes.strip() / bytes.split() whitespace


@njit(cache=True)
def _kind(buf, s, e):  # pragma: no cover - compiled
    """Kind code of the line type buf[s:e], -1 when unknown."""
    n = e - s
    c0 = buf[s] if n > 0 else 0
    c1 = buf[s + 1] if n > 1 else 0
    if n == 2:
        if c0 == 102 and c1 == 114:  # fr
            return _FR
        if c0 == 116 and c1 == 115:  # ts
            return _TS
        if c0 == 54 and c1 == 100:  # 6d
            return _6D
        if c0 == 51 and c1 == 100:  # 3d
            return _3D
    elif n == 3:
        c2 = buf[s + 2]
        if c0 == 116 and c1 == 115 and c2 == 50:  # ts2
            return _TS2
        if c0 == 54 and c1 == 100 and c2 == 105:  # 6di
            return _6DI
    elif n == 5 and c0 == 54 and c1 == 100 and buf[s + 2] == 99 and buf[s + 3] == 97 and buf[s + 4] == 108:
        return _CAL  # 6dcal
    return -1


@njit(cache=True)
def _token(buf, i, e):  # pragma: no cover - compiled
    """(start, end) of the next whitespace-separated token at or after i (start == end: none)."""
    while i < e and _is_ws(buf[i]):
        i += 1
    j = i
    while j < e and not _is_ws(buf[j]):
        j += 1
    return i, j


@njit(cache=True)
def _count(buf, s, e):  # pragma: no cover - compiled
    """dtrack_parse._count: a 32-bit unsigned decimal of 1..10 ASCII digits -> value, else -1."""
    if e <= s or e - s > 10:
        return -1
    v = 0
    for k in range(s, e):
        c = int(buf[k])  # int: plain Python must not wrap uint8
        if c < 48 or c > 57:
            return -1
        v = v * 10 + (c - 48)
    return v if v <= UINT32_MAX else -1


@njit(cache=True)
def _timestamp(buf, s, e, p10):  # pragma: no cover - compiled
    """(ok, value) of a plain 'digits[.digits]' token (what DTrack sends); anything else: not ok."""
    m = 0
    nd = 0
    nfrac = 0
    dot = False
    for k in range(s, e):
        c = int(buf[k])  # int: plain Python must not wrap uint8
        if c >= 48 and c <= 57:
            if nd >= 17:
                return False, 0.0
            m = m * 10 + (c - 48)
            nd += 1
            nfrac += dot
        elif c == 46 and nd > 0 and not dot:
            dot = True
        else:
            return False, 0.0
    if nd == 0 or nfrac >= 15 or m >= MAX_MANTISSA:
        return False, 0.0
    return True, float(m) / p10[nfrac]


def _template(blocks: list[tuple[int, int]], drop: tuple[int, ...] = ()) -> np.ndarray:
    """Token template of one record: rows (dotted, terminator, opens a block, destination column).

    blocks: (integers, dotted numbers) per block; drop: token indices parsed but not stored.
    """
    rows = []
    for ints, dotted in blocks:
        count = ints + dotted
        for k in range(count):
            rows.append([int(k >= ints), 93 if k == count - 1 else 32, int(k == 0), 0])
    column = 0
    for t, row in enumerate(rows):
        row[3] = -1 if t in drop else column
        column += t not in drop
    return np.array(rows, np.int64)


_T6D = _template([(1, 1), (0, 3), (0, 9)])
_T6D_OLD = _template([(1, 1), (0, 6), (0, 9)], drop=(5, 6, 7))  # sx sy sz eta theta phi
_T3D = _template([(1, 1), (0, 3)])
_T6DI = _template([(2, 1), (0, 3), (0, 9)])


@njit(cache=True)
def _records(buf, i, e, tpl, n, p10, vals):  # pragma: no cover - compiled
    """n canonical records (one template, one separator: a space or nothing) in buf[i:e] into vals.

    Numbers: '-'? digits with exactly one '.' (dotted) or none; the digit before the dot may be
    missing only after a '-' ('-.5'), as on dtrack's fast path; 15+ decimals and |mantissa| >= 2**53
    are refused. Value mantissa / 10**decimals: the correctly rounded value float() gives.
    """
    sep = -1
    for r in range(n):
        if r > 0:
            s = 1 if i < e and buf[i] == 32 else 0
            if sep == -1:
                sep = s
            elif s != sep:
                return False
            i += s
        for t in range(len(tpl)):
            if tpl[t, 2]:
                if i >= e or buf[i] != 91:
                    return False
                i += 1
            dotted = tpl[t, 0] == 1
            neg = False
            if i < e and buf[i] == 45:
                neg = True
                i += 1
            m = 0
            nd = 0
            nfrac = 0
            dot = False
            while i < e:
                c = int(buf[i])  # int: plain Python must not wrap uint8
                if c >= 48 and c <= 57:
                    if nd >= 17:
                        return False
                    m = m * 10 + (c - 48)
                    nd += 1
                    if dot:
                        nfrac += 1
                elif c == 46 and dotted and not dot:
                    if nd == 0 and not neg:
                        return False
                    dot = True
                else:
                    break
                i += 1
            if nd == 0 or dot != dotted or nfrac >= 15 or m >= MAX_MANTISSA:
                return False
            if i >= e or buf[i] != tpl[t, 1]:
                return False
            i += 1
            d = tpl[t, 3]
            if d >= 0:
                vals[r, d] = float(-m if neg else m) / p10[nfrac]
    return i == e


@njit(cache=True)
def _valid(vals, kind):  # pragma: no cover - compiled
    """Whether dtrack's Python path takes every record without a report: ids and qualities in
    range, no tracked body with an invalid pose (orthonormality, location bound, det > 0), no id
    repeated; False also where floating-point order could tip its orthonormality decision."""
    n = len(vals)
    head = 3 if kind == _6DI else 2
    for r in range(n):
        ident = vals[r, 0]
        if ident < 0 or ident >= (MAX_MARKER_ID if kind == _3D else MAX_ID):
            return False
        q = vals[r, 1]
        if kind == _3D:
            for k in range(2, 5):
                if abs(vals[r, k]) > MAX_ABS_MM:
                    return False
            continue
        if kind == _6D:
            if q > 1.0 or q < -1.0:
                return False
            on = q >= 0.0
        else:
            if q < 0.0 or q >= 65536.0:
                return False
            on = q > 0.0
        b = head + 3
        worst = 0.0
        for a in range(3):
            for c in range(3):
                g = (vals[r, b + 3 * a] * vals[r, b + 3 * c] + vals[r, b + 3 * a + 1] * vals[r, b + 3 * c + 1]
                     + vals[r, b + 3 * a + 2] * vals[r, b + 3 * c + 2])
                if a == c:
                    g -= 1.0
                worst = max(worst, abs(g))
        if abs(worst - ORTHO_TOL) <= _AMBIGUOUS:
            return False
        if not on:
            continue  # not tracked: no report whatever the pose
        if worst > ORTHO_TOL:
            return False  # tracked and not a rotation: reported
        for k in range(3):
            if abs(vals[r, head + k]) > MAX_ABS_MM:
                return False
        x = vals[r]
        det = (x[b] * (x[b + 4] * x[b + 8] - x[b + 5] * x[b + 7])
               - x[b + 1] * (x[b + 3] * x[b + 8] - x[b + 5] * x[b + 6])
               + x[b + 2] * (x[b + 3] * x[b + 7] - x[b + 4] * x[b + 6]))
        if det < 0.5:  # an orthonormal matrix has det +-1: mirrored (reported) or let numpy decide
            return False
    if n > 1:
        ids = np.sort(vals[:, 0])
        for k in range(1, n):
            if ids[k] == ids[k - 1]:
                return False
    return True


@njit(cache=True)
def _poses(vals, head, on):  # pragma: no cover - compiled
    """Positions (m) and body-to-room rotations (rows of the column-wise b0..b8), NaN where off."""
    n = len(vals)
    pos = np.empty((n, 3))
    rot = np.empty((n, 3, 3))
    for r in range(n):
        for k in range(3):
            pos[r, k] = vals[r, head + k] * 1e-3 if on[r] else np.nan
        for a in range(3):
            for c in range(3):
                rot[r, a, c] = vals[r, head + 3 + 3 * c + a] if on[r] else np.nan
    return pos, rot


@njit(cache=True)
def scan(buf, p10):  # pragma: no cover - compiled
    """Scan one datagram. Returns (status, ints, floats, skipped, six, three, hybrid): status 0 when
    the whole datagram is canonical and clean, else 1 (nothing else is meaningful then).

    ints: [seen bitmask by kind code, frame_number, calibrated_bodies, has_latency];
    floats: [timestamp, latency]; skipped: (k, 2) start/end of the unknown line types (16 bytes max);
    six: (ids, quality, tracked, positions m, rotations), three: (ids, quality, positions m) of the
    kept markers, hybrid: (ids, state, error, tracked, positions, rotations).
    """
    ints = np.zeros(4, np.int64)
    floats = np.zeros(2)
    skipped = np.zeros((8, 2), np.int64)
    nskip = 0
    b_ids = np.zeros(0, np.int64)
    b_q = np.zeros(0)
    b_t = np.zeros(0, np.bool_)
    b_p = np.zeros((0, 3))
    b_r = np.zeros((0, 3, 3))
    m_ids = np.zeros(0, np.int64)
    m_q = np.zeros(0)
    m_p = np.zeros((0, 3))
    h_ids = np.zeros(0, np.int64)
    h_e = np.zeros(0)
    h_st = np.zeros(0, np.int64)
    h_t = np.zeros(0, np.bool_)
    h_p = np.zeros((0, 3))
    h_r = np.zeros((0, 3, 3))
    status = 1  # every 'break' below: the Python path decides
    size = len(buf)
    seen = 0
    start = 0
    while True:
        if start > size:
            status = 0
            break
        end = start
        while end < size and buf[end] != 10:
            end += 1
        nxt = end + 1
        while start < end and _is_ws(buf[start]):
            start += 1
        while end > start and _is_ws(buf[end - 1]):
            end -= 1
        if start == end:
            start = nxt
            continue
        sp = start
        while sp < end and buf[sp] != 32:
            sp += 1
        kind = _kind(buf, start, sp)
        if kind < 0:
            if nskip == len(skipped):
                grown = np.zeros((2 * nskip, 2), np.int64)
                grown[:nskip] = skipped
                skipped = grown
            skipped[nskip, 0] = start
            skipped[nskip, 1] = min(sp, start + 16)
            nskip += 1
            start = nxt
            continue
        bit = 1 << kind
        if seen & bit:
            break
        seen |= bit
        rest = min(sp + 1, end)
        if kind <= _CAL:
            t0, t1 = _token(buf, rest, end)
            if kind in (_FR, _CAL):
                v = _count(buf, t0, t1)
                if v < 0:
                    break
                ints[1 if kind == _FR else 2] = v
            elif kind == _TS:
                ok, ts = _timestamp(buf, t0, t1, p10)
                if not ok:
                    break
                floats[0] = ts
            else:  # ts2 <sec> <usec> [<latency_usec>]
                sec = _count(buf, t0, t1)
                u0, u1 = _token(buf, t1, end)
                usec = _count(buf, u0, u1)
                if sec < 0 or usec < 0 or usec >= 1_000_000:
                    break
                floats[0] = float(sec) + float(usec) * 1e-6
                l0, l1 = _token(buf, u1, end)
                if l1 > l0:
                    lat = _count(buf, l0, l1)
                    if lat < 0:
                        break
                    floats[1] = float(lat) * 1e-6
                    ints[3] = 1
            start = nxt
            continue
        c0 = rest
        while c0 < end and _is_ws(buf[c0]):
            c0 += 1
        c1 = c0
        while c1 < end and buf[c1] != 32:
            c1 += 1
        n = _count(buf, c0, c1)
        if n < 0 or n > MAX_RECORDS:
            break
        body = min(c1 + 1, end)
        while body < end and _is_ws(buf[body]):
            body += 1
        width = 5 if kind == _3D else (15 if kind == _6DI else 14)
        vals = np.empty((n, width))
        if n > 0:
            tpl = _T3D if kind == _3D else (_T6DI if kind == _6DI else _T6D)
            ok = _records(buf, body, end, tpl, n, p10, vals)
            if not ok and kind == _6D:
                ok = _records(buf, body, end, _T6D_OLD, n, p10, vals)
            if not ok or not _valid(vals, kind):
                break
        if kind == _6D:
            b_ids = vals[:, 0].astype(np.int64)
            b_q = vals[:, 1].copy()
            b_t = b_q >= 0.0
            b_p, b_r = _poses(vals, 2, b_t)
        elif kind == _3D:  # quality < 0: not a measurement, dropped (no error)
            keep = vals[:, 1] >= 0.0
            vals = vals[keep] if not keep.all() else vals
            m_ids = vals[:, 0].astype(np.int64)
            m_q = vals[:, 1].copy()
            m_p = vals[:, 2:5] * 1e-3
        else:
            h_ids = vals[:, 0].astype(np.int64)
            h_st = vals[:, 1].astype(np.int64)
            h_e = vals[:, 2].copy()
            h_t = vals[:, 1] > 0.0
            h_p, h_r = _poses(vals, 3, h_t)
        start = nxt
    ints[0] = seen
    return status, ints, floats, skipped[:nskip], (b_ids, b_q, b_t, b_p, b_r), (m_ids, m_q, m_p), \
        (h_ids, h_st, h_e, h_t, h_p, h_r)
