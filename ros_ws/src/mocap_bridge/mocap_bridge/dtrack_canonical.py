"""The canonical fast path of the Python parser: record lines in the layout DTrack sends.

Canonical record lines are recognised with a byte "skeleton" comparison and converted with one
``numpy.fromstring`` call per line (fixed-point mantissas); anything else returns None and the
per-block reference path of :mod:`mocap_bridge.dtrack_parse` decides.
"""

from __future__ import annotations

import warnings

import numpy as np

from mocap_bridge.dtrack_types import MAX_MANTISSA, P10

# numpy warns (DeprecationWarning) when fromstring stops early; the count check below handles that.
warnings.filterwarnings('ignore', message='string or file could not be read to its end',
                        category=DeprecationWarning)


# Block layouts: (minimum values per block, ...). The fast path accepts these exact layouts.
LAYOUT = {b'6d': (2, 3, 9), b'3d': (2, 3), b'6di': (3, 3, 9)}
# Canonical per-record skeletons (digits and '-' deleted, dots kept): ids/states are integers.
_FAST = {
    b'6d': [(b'[ .][. . .][. . . . . . . . .]', 14, (0, 1, 2, 3, 4, *range(5, 14))),
            (b'[ .][. . . . . .][. . . . . . . . .]', 17, (0, 1, 2, 3, 4, *range(8, 17)))],
    b'3d': [(b'[ .][. . .]', 5, (0, 1, 2, 3, 4))],
    b'6di': [(b'[  .][. . .][. . . . . . . . .]', 15, tuple(range(15)))],
}
_SKELETON_DELETE = b'0123456789-'
_TO_INTS = bytes.maketrans(b'[]', b'  ')  # with the dots deleted: fixed-point mantissas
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


def canonical_variant(kind: bytes, n: int, body: bytes) -> int | None:
    """Which canonical layout a record line has (None: not canonical, the reference path decides).

    Canonical: with digits and '-' deleted, the line is exactly n records of the expected blocks
    (dots kept: a dotted column has exactly one '.', an integer column none). :func:`convert`
    checks the rest (where the '-' signs are, digitless tokens) on the numbers themselves.
    """
    skeleton = body.translate(None, _SKELETON_DELETE)
    for variant in range(len(_FAST[kind])):
        if skeleton in _canonical(kind, n, variant)[0]:
            return variant
    return None


def convert(kind: bytes, variant: int, n: int, body: bytes) -> np.ndarray | None:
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
    if ints.size != n * width or ints.size == 0 or max(ints.max(), -ints.min()) >= MAX_MANTISSA:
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
    divisor[flat_dotted] = P10[nfrac]
    values = (ints / divisor).reshape(n, width)
    return values if width == len(columns) else values[:, columns]


def fast_values(kind: bytes, n: int, body: bytes) -> np.ndarray | None:
    """Values of a canonical line, or None (then the reference path decides)."""
    variant = canonical_variant(kind, n, body)
    return None if variant is None else convert(kind, variant, n, body)
