"""A motion-capture recording in memory: the common currency of every source, the node and the analysis.

Conventions (all sources convert to these):
- times ``t`` in seconds (DTrack timestamps for DTrack streams, ``frame / rate`` for C3D/TRC/CSV),
- positions in metres in the room (mocap) frame, rotations as 3x3 body-to-room matrices
  (a column is a body axis expressed in room coordinates: ``p_room = R @ p_body + position``),
- a body sample whose ``tracked`` flag is False has NaN position and rotation: it is never a pose,
- markers are (N, 3) arrays with NaN rows where the marker was not seen.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from mocap_bridge.transforms import matrix_to_quaternion, quaternion_to_matrix


class MocapFileError(ValueError):
    """A file no reader can take; the message names the file and what is wrong with it."""


UNIT_SCALE = {'mm': 1e-3, 'cm': 1e-2, 'm': 1.0, 'meters': 1.0, 'millimeters': 1e-3,
               'centimeters': 1e-2, 'metres': 1.0, 'millimetres': 1e-3, 'centimetres': 1e-2}


def unit_scale(units: str, where: str) -> float:
    """Metres per unit of a length unit name; MocapFileError for a unit it does not know (guessing
    mm would silently scale a file in cm or m by 10 or 1000)."""
    scale = UNIT_SCALE.get(units.strip().lower())
    if scale is None:
        raise MocapFileError(f'{where}: unknown length unit {units.strip()!r} '
                             f'(known: {", ".join(sorted(UNIT_SCALE))})')
    return scale


@dataclass
class BodyTrack:
    """One 6DOF body over N frames."""

    position: np.ndarray  # (N, 3) m, NaN where not tracked
    rotation: np.ndarray  # (N, 3, 3) body-to-room, NaN where not tracked
    tracked: np.ndarray  # (N,) bool
    quality: np.ndarray  # (N,) DTrack quality 0..1 (-1 where not tracked)
    id: int | None = None  # DTrack body id (0-based), if known

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=float).reshape(-1, 3)
        n = len(self.position)
        self.rotation = np.asarray(self.rotation, dtype=float).reshape(n, 3, 3)
        self.tracked = np.asarray(self.tracked, dtype=bool).reshape(n)
        self.quality = np.asarray(self.quality, dtype=float).reshape(n)
        # Enforce the invariant: no pose where not tracked, and never track a non-finite pose.
        finite = np.isfinite(self.position).all(axis=1) & np.isfinite(self.rotation).all(axis=(1, 2))
        self.tracked = self.tracked & finite
        if not self.tracked.all():
            self.position = self.position.copy()
            self.rotation = self.rotation.copy()
            self.position[~self.tracked] = np.nan
            self.rotation[~self.tracked] = np.nan

    def __len__(self) -> int:
        return len(self.position)

    @property
    def quaternion(self) -> np.ndarray:
        """(N, 4) unit quaternions (x, y, z, w), NaN where not tracked."""
        return matrix_to_quaternion(self.rotation)

    @classmethod
    def from_quaternions(cls, position: np.ndarray, quaternion: np.ndarray,
                         tracked: np.ndarray | None = None, quality: np.ndarray | None = None,
                         id: int | None = None) -> BodyTrack:
        position = np.asarray(position, dtype=float).reshape(-1, 3)
        n = len(position)
        tracked = np.ones(n, bool) if tracked is None else tracked
        quality = np.where(tracked, 1.0, -1.0) if quality is None else quality
        return cls(position, quaternion_to_matrix(np.asarray(quaternion).reshape(n, 4)), tracked,
                   quality, id)

    @classmethod
    def empty(cls, n: int, id: int | None = None) -> BodyTrack:
        """N frames, never tracked."""
        return cls(np.full((n, 3), np.nan), np.full((n, 3, 3), np.nan), np.zeros(n, bool),
                   np.full(n, -1.0), id)

    def take(self, index: np.ndarray | slice) -> BodyTrack:
        return BodyTrack(self.position[index], self.rotation[index], self.tracked[index],
                         self.quality[index], self.id)


@dataclass
class Recording:
    """N frames of bodies and markers.

    ``bodies`` maps a body name (e.g. ``'hand_right'``; ``'body<id>'`` when no name is known) to its
    track, ``markers`` a marker name (e.g. ``'RSHO'``; ``'marker<id>'`` for DTrack 3d ids) to (N, 3).
    """

    t: np.ndarray  # (N,) s, increasing
    bodies: dict[str, BodyTrack] = field(default_factory=dict)
    markers: dict[str, np.ndarray] = field(default_factory=dict)
    frame_numbers: np.ndarray | None = None  # (N,) int; 0..N-1 when not given
    meta: dict = field(default_factory=dict)  # free-form (source file, rate, units, ...)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        n = len(self.t)
        if self.frame_numbers is None:
            self.frame_numbers = np.arange(n, dtype=np.int64)
        self.frame_numbers = np.asarray(self.frame_numbers, dtype=np.int64).reshape(n)
        self.markers = {k: np.asarray(v, dtype=float).reshape(n, 3) for k, v in self.markers.items()}
        for name, track in self.bodies.items():
            if len(track) != n:
                raise ValueError(f'body {name!r} has {len(track)} frames, the recording {n}')

    def __len__(self) -> int:
        return len(self.t)

    @property
    def rate(self) -> float:
        """Frame rate (Hz) from the median frame interval (NaN with fewer than two frames)."""
        if len(self.t) < 2:
            return float('nan')
        dt = float(np.median(np.diff(self.t)))
        return 1.0 / dt if dt > 0 else float('nan')

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def body(self, name: str) -> BodyTrack:
        """The track of body ``name`` (KeyError naming the bodies present)."""
        try:
            return self.bodies[name]
        except KeyError:
            raise KeyError(f'no body {name!r} in the recording (bodies: {sorted(self.bodies)})') from None

    def marker(self, name: str) -> np.ndarray:
        """The (N, 3) positions of marker ``name`` (KeyError naming the markers present)."""
        try:
            return self.markers[name]
        except KeyError:
            raise KeyError(f'no marker {name!r} in the recording (markers: {sorted(self.markers)})') from None

    def body_by_id(self, body_id: int) -> tuple[str, BodyTrack]:
        for name, track in self.bodies.items():
            if track.id == body_id:
                return name, track
        raise KeyError(f'no body with DTrack id {body_id}')

    def take(self, index: np.ndarray | slice) -> Recording:
        """The frames selected by ``index`` (a slice, boolean mask or integer array)."""
        return Recording(self.t[index], {k: b.take(index) for k, b in self.bodies.items()},
                         {k: m[index] for k, m in self.markers.items()}, self.frame_numbers[index],
                         dict(self.meta))

    def between(self, t0: float, t1: float) -> Recording:
        """Frames with t0 <= t <= t1."""
        return self.take((self.t >= t0) & (self.t <= t1))

    def renamed(self, names: dict[str, str]) -> Recording:
        """A copy with bodies and markers renamed (``{'body3': 'hand_right', ...}``); others kept."""
        return Recording(self.t, {names.get(k, k): b for k, b in self.bodies.items()},
                         {names.get(k, k): m for k, m in self.markers.items()}, self.frame_numbers,
                         dict(self.meta))

    @staticmethod
    def concatenate(parts: Iterable[Recording]) -> Recording:
        """Frames of several recordings one after another (bodies/markers missing in a part: untracked)."""
        parts = list(parts)
        if not parts:
            return Recording(np.zeros(0))
        body_names = sorted({k for p in parts for k in p.bodies})
        marker_names = sorted({k for p in parts for k in p.markers})
        bodies = {}
        for name in body_names:
            tracks = [p.bodies.get(name) or BodyTrack.empty(len(p)) for p in parts]
            ident = next((tr.id for tr in tracks if tr.id is not None), None)
            bodies[name] = BodyTrack(np.concatenate([tr.position for tr in tracks]),
                                     np.concatenate([tr.rotation for tr in tracks]),
                                     np.concatenate([tr.tracked for tr in tracks]),
                                     np.concatenate([tr.quality for tr in tracks]), ident)
        markers = {name: np.concatenate([p.markers.get(name, np.full((len(p), 3), np.nan)) for p in parts])
                   for name in marker_names}
        return Recording(np.concatenate([p.t for p in parts]), bodies, markers,
                         np.concatenate([p.frame_numbers for p in parts]), dict(parts[0].meta))
