"""DTrack2 frames as this package hands them out, and the limits a valid frame stays within.

The limits are defined here once: the Python parser (:mod:`mocap_bridge.dtrack_parse`) and the
compiled scanner (:mod:`mocap_bridge._scan`) both import them, so the two paths reject the same.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mocap_bridge.transforms import matrix_to_quaternion

MAX_RECORDS = 10_000  # per line; more is hostile
MAX_ABS_MM = 1.0e7  # 10 km: anything farther from the room origin is garbage
MAX_ID = 1_000_000  # 6d and 6di ids
MAX_MARKER_ID = 1 << 31  # 3d ids
ORTHO_TOL = 1.0e-3  # DTrack prints 6 decimals; a real rotation is orthonormal to ~1e-6
MAX_MANTISSA = 1 << 53  # larger fixed-point mantissas would not convert exactly: reference path
UINT32_MAX = 0xFFFFFFFF  # DTrack's counters and ids are 32-bit unsigned (the frame counter wraps)
P10 = 10.0 ** np.arange(20)  # exact powers of ten: a decimal is mantissa / P10[decimals]
MAX_DATAGRAM = 65_535  # a UDP payload; a recorded datagram claiming more is garbage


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
