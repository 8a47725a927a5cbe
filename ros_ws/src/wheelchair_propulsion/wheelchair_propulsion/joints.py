"""Chair frame, hub-relative paths and sagittal joint angles of a wheelchair capture (numpy only).

Thesis sec. 5.2.4 / Fig. 5.8: the shoulder (J_Shoulder, trunk to upper arm) and elbow (J_Elbow,
upper arm to forearm) angles are rotations about the joint's lateral axis (the thesis's x of Fig. 5.8;
y in the REP-103 chair frame used here: x forward, y left, z up), and hand and shoulder positions are
analysed in the plane parallel to the side of the chair (the chair's x-z plane).

Segment vectors from the target positions (targets of Fig. 5.3, names as the bridge's params file):
- upper arm: ``shoulder_<side>`` -> ``upper_arm_<side>`` (shoulder target on the acromion, upper-arm
  target on the segment),
- forearm: ``forearm_<side>`` -> ``hand_<side>``,
- trunk (downwards): ``shoulder_<side>`` -> ``waist``; without a waist target, the chair's downward
  vertical.
Each vector is projected on the chair's x-z plane; its angle alpha is measured from the downward
vertical, positive forward. Shoulder angle = alpha(upper arm) - alpha(trunk) (flexion +, extension -),
elbow angle = alpha(forearm) - alpha(upper arm) (0 = straight arm, flexion +). Targets sit on the skin,
not on the joint axes, so these are target-line angles, not anatomical joint angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap_bridge.recording import BodyTrack, Recording

SIDES = ('left', 'right')


def fill_gaps(values: np.ndarray, valid: np.ndarray, t: np.ndarray, max_gap: float) -> np.ndarray:
    """Linear interpolation over invalid samples in gaps up to ``max_gap`` seconds; longer gaps stay NaN."""
    out = np.array(values, dtype=float, copy=True)
    flat = out.reshape(len(out), -1)
    valid = np.asarray(valid, bool) & np.isfinite(flat).all(axis=1)
    if valid.sum() < 2:
        flat[~valid] = np.nan
        return out
    tv = t[valid]
    for j in range(flat.shape[1]):
        flat[:, j] = np.interp(t, tv, flat[valid, j])
    # gap length (s) of every invalid sample: from the valid sample before to the one after
    idx = np.arange(len(t))
    prev = np.maximum.accumulate(np.where(valid, idx, -1))
    nxt = np.minimum.accumulate(np.where(valid, idx, len(t))[::-1])[::-1]
    inside = (prev >= 0) & (nxt < len(t))
    gap = np.where(inside, t[np.clip(nxt, 0, len(t) - 1)] - t[np.clip(prev, 0, len(t) - 1)], np.inf)
    flat[~valid & (gap > max_gap)] = np.nan
    flat[~valid & ~inside] = np.nan
    return out


def uniform(rec: Recording) -> Recording:
    """The recording on a uniform time grid at its median frame interval.

    Frames the capture dropped (gaps in ``t``) become untracked frames, which the analysis bridges
    like occlusions; a frame whose stamp is off the grid by up to a quarter interval is kept as it is;
    unsorted, repeated or non-finite stamps are dropped first. Returns ``rec`` itself when it already
    is uniform.
    """
    t = rec.t
    ok = np.isfinite(t)
    if ok.all() and len(t) > 1 and np.all(np.diff(t) > 0):
        dt = float(np.median(np.diff(t)))
        if np.allclose(np.diff(t), dt, rtol=0.0, atol=0.25 * dt):
            return rec
    order = np.flatnonzero(ok)[np.argsort(t[ok], kind='stable')]
    ts = t[order]
    keep = np.concatenate([[True], np.diff(ts) > 0]) if len(ts) else np.zeros(0, bool)
    order = order[keep]
    rec = rec.take(order)
    t = rec.t
    if len(t) < 2:
        return rec
    dt = float(np.median(np.diff(t)))
    grid = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 0.5)) + 1)
    near = np.clip(np.searchsorted(t, grid), 1, len(t) - 1)
    near = np.where(np.abs(t[near - 1] - grid) <= np.abs(t[near] - grid), near - 1, near)
    hit = np.abs(t[near] - grid) <= 0.25 * dt
    out = rec.take(near)
    for b in out.bodies.values():
        b.tracked = b.tracked & hit
        b.position[~hit] = np.nan
        b.rotation[~hit] = np.nan
        b.quality[~hit] = -1.0
    for m in out.markers.values():
        m[~hit] = np.nan
    return Recording(grid, out.bodies, out.markers, out.frame_numbers, out.meta)


def _orthonormalise(r: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(np.nan_to_num(r))
    out = u @ vt
    out[np.linalg.det(out) < 0] *= -1.0
    out[~np.isfinite(r).all(axis=(1, 2))] = np.nan
    return out


@dataclass
class ChairFrame:
    """Per-frame chair pose in the room: p_room = rotation @ p_chair + origin."""

    origin: np.ndarray  # (N, 3)
    rotation: np.ndarray  # (N, 3, 3) chair-to-room

    def to_chair(self, p_room: np.ndarray) -> np.ndarray:
        return np.einsum('nji,nj->ni', self.rotation, p_room - self.origin)

    def rotation_in_chair(self, r_room: np.ndarray) -> np.ndarray:
        return np.einsum('nji,njk->nik', self.rotation, r_room)


def body_filled(rec: Recording, name: str, max_gap: float) -> BodyTrack | None:
    """The body with short gaps interpolated (rotation re-orthonormalised), or None if absent."""
    if name not in rec.bodies or rec.bodies[name].tracked.sum() < 2:
        return None
    b = rec.bodies[name]
    pos = fill_gaps(b.position, b.tracked, rec.t, max_gap)
    rot = _orthonormalise(fill_gaps(b.rotation, b.tracked, rec.t, max_gap))
    ok = np.isfinite(pos).all(axis=1) & np.isfinite(rot).all(axis=(1, 2))
    return BodyTrack(pos, rot, ok, np.where(ok, np.maximum(b.quality, 0.0), -1.0), b.id)


def position_filled(rec: Recording, name: str, max_gap: float) -> np.ndarray | None:
    """(N, 3) room positions of body ``name`` or, without such a body, of the marker of that name
    (marker-only files: TRC, C3D, CSV), short gaps interpolated; None if neither is there."""
    if name in rec.bodies:
        b = rec.bodies[name]
        return fill_gaps(b.position, b.tracked, rec.t, max_gap) if b.tracked.sum() >= 2 else None
    if name in rec.markers:
        m = rec.markers[name]
        ok = np.isfinite(m).all(axis=1)
        return fill_gaps(m, ok, rec.t, max_gap) if ok.sum() >= 2 else None
    return None


def hub_from_track(track_xz: np.ndarray, spread: float = 0.01) -> np.ndarray:
    """Hub (x, z) from a wheel target's path in the chair frame: the target itself when it sits on
    the axle (path within ``spread``), else the least-squares circle centre (Kasa fit)."""
    p = track_xz[np.isfinite(track_xz).all(axis=1)]
    if len(p) == 0:
        return np.full(2, np.nan)
    centre = np.median(p, axis=0)
    if len(p) < 3 or np.max(np.linalg.norm(p - centre, axis=1)) <= spread:
        return centre
    a = np.column_stack([2 * p, np.ones(len(p))])
    sol, *_ = np.linalg.lstsq(a, (p**2).sum(axis=1), rcond=None)
    return sol[:2]


def chair_frame(rec: Recording, chair: str = 'chair', wheels: tuple[str, str] = ('wheel_left', 'wheel_right'),
                max_gap: float = 0.5) -> ChairFrame:
    """The chair frame from the chassis target (its body axes: x forward, y left, z up), else from the
    two wheel hubs (origin between them, y from right to left hub, z the room's up)."""
    body = body_filled(rec, chair, max_gap)
    if body is not None:
        return ChairFrame(body.position, body.rotation)
    left, right = (position_filled(rec, w, max_gap) for w in wheels)
    if left is None or right is None:
        raise ValueError(f'need a {chair!r} body or both wheel targets {wheels} for the chair frame')
    y = left - right
    y[:, 2] = 0.0
    with np.errstate(invalid='ignore', divide='ignore'):
        y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.tile([0.0, 0.0, 1.0], (len(y), 1))
    x = np.cross(y, z)
    return ChairFrame(0.5 * (left + right), np.stack([x, y, z], axis=2))


def down_angle(v_xz: np.ndarray) -> np.ndarray:
    """Angle (rad) of x-z vectors from the downward vertical, positive forward (towards +x)."""
    return np.arctan2(v_xz[..., 0], -v_xz[..., 1])


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


@dataclass
class ArmKinematics:
    """One side, in the chair frame's x-z plane; angles in degrees, NaN where a target is missing."""

    hand_xz: np.ndarray  # (N, 2) hand relative to the hub
    shoulder_xz: np.ndarray  # (N, 2) shoulder relative to the hub
    hub: np.ndarray  # (3,) hub in the chair frame (median over the run)
    shoulder_deg: np.ndarray  # (N,)
    elbow_deg: np.ndarray  # (N,)
    wheel_angle: np.ndarray | None  # (N,) rad about the chair's y axis (forward roll +), unwrapped


def _in_chair(rec: Recording, frame: ChairFrame, name: str, max_gap: float) -> np.ndarray:
    p = position_filled(rec, name, max_gap)
    return np.full((len(rec), 3), np.nan) if p is None else frame.to_chair(p)


def wheel_angle_of(rec: Recording, frame: ChairFrame, name: str, max_gap: float) -> np.ndarray | None:
    """Unwrapped wheel angle (rad) about the chair's y axis, forward roll positive, 0 at the first
    tracked frame, from the wheel body's rotation relative to the chair. The target may be mounted in
    any orientation: R_rel(t) R_rel(t0)^T = R_y(phi(t) - phi(t0)) whatever the fixed mounting."""
    wheel = body_filled(rec, name, max_gap)
    if wheel is None:
        return None
    rel = frame.rotation_in_chair(wheel.rotation)
    good = np.isfinite(rel).all(axis=(1, 2))
    if good.sum() < 2:
        return None
    q = rel @ rel[np.argmax(good)].T
    phi = np.arctan2(q[:, 0, 2], q[:, 2, 2])  # R_y = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    good &= np.isfinite(phi)
    return np.interp(rec.t, rec.t[good], np.unwrap(phi[good]))


def arm_kinematics(rec: Recording, frame: ChairFrame, side: str, max_gap: float = 0.2,
                   hub_chair: np.ndarray | None = None) -> ArmKinematics:
    """Hand/shoulder paths relative to the hub and the sagittal shoulder and elbow angles of ``side``.

    The hub is ``hub_chair`` (chair frame, m) if given, else found from the ``wheel_<side>`` target
    (:func:`hub_from_track`)."""
    wheel_angle = wheel_angle_of(rec, frame, f'wheel_{side}', max_gap)
    if hub_chair is not None:
        hub = np.asarray(hub_chair, float)
    else:
        track = _in_chair(rec, frame, f'wheel_{side}', max_gap)
        if not np.isfinite(track).any():
            raise ValueError(f'no wheel_{side} target: give the hub position in the chair frame')
        xz = hub_from_track(track[:, [0, 2]])
        hub = np.array([xz[0], np.nanmedian(track[:, 1]), xz[1]])
    shoulder = _in_chair(rec, frame, f'shoulder_{side}', max_gap)
    upper = _in_chair(rec, frame, f'upper_arm_{side}', max_gap)
    fore = _in_chair(rec, frame, f'forearm_{side}', max_gap)
    hand = _in_chair(rec, frame, f'hand_{side}', max_gap)
    waist = _in_chair(rec, frame, 'waist', max_gap)
    xz = [0, 2]
    ua = (upper - shoulder)[:, xz]
    fa = (hand - fore)[:, xz]
    trunk = (waist - shoulder)[:, xz]
    if not np.isfinite(trunk).any():
        trunk = np.tile([0.0, -1.0], (len(rec), 1))
    return ArmKinematics(
        hand_xz=(hand - hub)[:, xz], shoulder_xz=(shoulder - hub)[:, xz], hub=hub,
        shoulder_deg=np.degrees(wrap(down_angle(ua) - down_angle(trunk))),
        elbow_deg=np.degrees(wrap(down_angle(fa) - down_angle(ua))), wheel_angle=wheel_angle)


def motion_span(path_xz: np.ndarray) -> tuple[float, np.ndarray]:
    """Motion span MS (Fig. 5.20): the distance between the two farthest-apart points of the path
    (its diameter) and those two points (2, 2). NaN rows are ignored."""
    p = path_xz[np.isfinite(path_xz).all(axis=1)]
    if len(p) < 2:
        return float('nan'), np.full((2, 2), np.nan)
    try:
        from scipy.spatial import ConvexHull
        p = p[ConvexHull(p).vertices]
    except Exception:  # degenerate (collinear) paths: use every point
        p = p[:: max(1, len(p) // 2000)]
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return float(d[i, j]), np.stack([p[i], p[j]])
