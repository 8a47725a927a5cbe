"""A synthetic wheelchair-propulsion capture with a known truth (numpy only).

A two-link arm (upper arm, forearm + hand) per side, a trunk that leans with the push, and a chair
whose wheels roll without slip. The hand grips the push rim at the contact angle, rides with the
wheel to the release angle and returns on a recovery path shaped like one of the four stroke
patterns (semicircular, single looping, double looping, arcing). The result is a
:class:`~mocap_bridge.recording.Recording` with the body names of the thesis's target set (Fig. 5.3)
and a :class:`SyntheticTruth` the analysis is tested against.

Frames (REP-103): room z up; chair frame x forward, y left, z up, origin on the floor below the
midpoint of the rear axle. All angles in the chair's x-z (sagittal) plane are measured about the
lateral axis, positive forward. Hand angles about the hub: from top dead centre, positive in the
wheel's forward rotation direction (see the README, wheelchair_propulsion).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap_bridge.recording import BodyTrack, Recording

PATTERNS = ('semicircular', 'single_looping', 'double_looping', 'arcing')
SIDES = ('left', 'right')


@dataclass
class SyntheticConfig:
    duration: float = 8.0  # s
    rate: float = 60.0  # Hz (the thesis's ARTtrack2/3 cameras)
    cadence: float = 1.0  # pushes per second and side
    mean_speed: float = 0.81  # m/s (Table 5.3, Mr. J slow)
    speed_amplitude: float = 0.23  # m/s: speed = mean - amplitude * cos(2 pi f (t - t_start_of_propulsion))
    contact_angle_deg: float = -55.0  # thetaC, from top dead centre, + forward
    release_angle_deg: float = 50.0  # thetaR
    propulsion_delay: float = 0.06  # s from hand contact to the start of propulsion (speed minimum)
    lag: float = 0.05  # s, right side behind the left
    pattern: str = 'single_looping'
    loop_size: float = 0.10  # m, radial excursion of the recovery path from the rim
    heading_deg: float = 20.0  # direction of travel in the room
    incline_deg: float = 0.0  # ramp slope, climbing (sec. 5.2.7: about 9 deg)
    wheel_radius: float = 0.30  # m
    hand_radius: float = 0.28  # m, hand target's distance from the hub while gripping the rim
    hub_x: float = 0.0  # m, hub in the chair frame (x, |y|, z=wheel_radius)
    hub_y: float = 0.30
    arm_plane_y: float = 0.26  # m, |y| of shoulder, elbow and hand (the arm moves in this plane)
    hip: tuple[float, float] = (-0.10, 0.50)  # (x, z) of the hip (waist target) in the chair frame
    trunk_length: float = 0.45  # hip to shoulder
    trunk_lean_deg: float = 8.0  # mean forward lean
    trunk_swing_deg: float = 6.0  # lean amplitude, in phase with the push
    upper_arm: float = 0.305  # m (Table 5.1, Mr. J)
    forearm: float = 0.355  # m, elbow to hand target (lower arm 0.275 + part of the hand)
    noise: float = 0.0  # m, Gaussian noise on every position
    dropout: float = 0.0  # fraction of frames (in short bursts) a hand target is not tracked
    seed: int = 0


@dataclass
class SyntheticTruth:
    config: SyntheticConfig
    t: np.ndarray
    speed: np.ndarray  # (N,) m/s chair forward speed
    contact_times: dict[str, np.ndarray] = field(default_factory=dict)
    release_times: dict[str, np.ndarray] = field(default_factory=dict)
    start_angles_tdc_deg: dict[str, np.ndarray] = field(default_factory=dict)  # at propulsion start
    shoulder_deg: dict[str, np.ndarray] = field(default_factory=dict)  # (N,) flexion vs trunk
    elbow_deg: dict[str, np.ndarray] = field(default_factory=dict)  # (N,) flexion, 0 = straight
    hand_xz: dict[str, np.ndarray] = field(default_factory=dict)  # (N, 2) relative to the hub
    shoulder_xz: dict[str, np.ndarray] = field(default_factory=dict)


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    r = np.zeros((*np.shape(a), 3, 3))
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1], r[..., 2, 2] = c, -s, s, c, 1.0
    return r


def _rot_y(a: np.ndarray) -> np.ndarray:
    """Rotation about +y by a: with x forward and z up a positive a turns z towards x (forward roll)."""
    c, s = np.cos(a), np.sin(a)
    r = np.zeros((*np.shape(a), 3, 3))
    r[..., 0, 0], r[..., 0, 2], r[..., 2, 0], r[..., 2, 2], r[..., 1, 1] = c, s, -s, c, 1.0
    return r


def _recovery_offset(pattern: str, s: np.ndarray, size: float) -> np.ndarray:
    """Radial offset (m, + away from the hub) of the recovery path at progress s in [0, 1]."""
    bump = np.sin(np.pi * s) ** 2
    if pattern == 'semicircular':
        return -size * bump  # drops below the push rim
    if pattern == 'single_looping':
        return size * bump  # rises above the push rim
    if pattern == 'double_looping':
        return 1.6 * size * np.sin(2 * np.pi * s) * np.sin(np.pi * s)  # above, crosses over, below
    if pattern == 'arcing':
        return 0.12 * size * bump  # follows the rim back
    raise ValueError(f'unknown pattern {pattern!r} (one of {PATTERNS})')


def _hermite(s: np.ndarray, p0: float, p1: float, m0: float, m1: float) -> np.ndarray:
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def _two_link(shoulder: np.ndarray, hand: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Elbow (N, 2) in the x-z plane of a planar two-link arm, the elbow bent backwards/upwards."""
    d = hand - shoulder
    r = np.linalg.norm(d, axis=1)
    if np.any(r > l1 + l2 - 1e-6) or np.any(r < abs(l1 - l2) + 1e-6):
        raise ValueError('synthetic hand path out of the arm\'s reach: change the geometry')
    a = (l1**2 - l2**2 + r**2) / (2 * r)
    h = np.sqrt(np.maximum(l1**2 - a**2, 0.0))
    u = d / r[:, None]
    n = np.stack([u[:, 1], -u[:, 0]], axis=1)  # normal to u: for a downward u it points backwards
    return shoulder + a[:, None] * u + h[:, None] * n


def _down_angle(v: np.ndarray) -> np.ndarray:
    """Angle of (x, z) vectors from the downward vertical, positive forward (rad)."""
    return np.arctan2(v[..., 0], -v[..., 1])


def generate(config: SyntheticConfig | None = None) -> tuple[Recording, SyntheticTruth]:
    """Build the recording and its truth."""
    c = config or SyntheticConfig()
    if c.pattern not in PATTERNS:
        raise ValueError(f'unknown pattern {c.pattern!r} (one of {PATTERNS})')
    rng = np.random.default_rng(c.seed)
    n = round(c.duration * c.rate)
    t = np.arange(n) / c.rate
    period = 1.0 / c.cadence
    theta_c, theta_r = np.radians(c.contact_angle_deg), np.radians(c.release_angle_deg)
    heading = np.radians(c.heading_deg)

    # fine grid for the kinematics, so event times do not snap to frames
    fine = 20
    tf = np.arange(n * fine) / (c.rate * fine)
    t0 = 0.3  # first left contact
    phase_f = 2 * np.pi * c.cadence * (tf - t0 - c.propulsion_delay)
    speed_f = c.mean_speed - c.speed_amplitude * np.cos(phase_f)
    dist_f = np.concatenate([[0.0], np.cumsum(0.5 * (speed_f[1:] + speed_f[:-1]) * np.diff(tf))])
    wheel_f = dist_f / c.wheel_radius  # wheel angle (rad), forward roll positive
    omega_f = speed_f / c.wheel_radius

    truth = SyntheticTruth(c, t, np.interp(t, tf, speed_f))
    bodies: dict[str, BodyTrack] = {}
    slope = np.radians(c.incline_deg)
    chair_rot = _rot_z(np.full(n, heading)) @ _rot_y(np.full(n, -slope))  # nose up on the ramp
    direction = chair_rot[0, :, 0]
    chair_origin = np.array([1.0, -2.0, 0.0]) + np.interp(t, tf, dist_f)[:, None] * direction

    def to_room(p_chair: np.ndarray) -> np.ndarray:
        return np.einsum('nij,nj->ni', chair_rot, p_chair) + chair_origin

    def add(name: str, p_chair: np.ndarray, r_chair: np.ndarray | None = None,
            hide: np.ndarray | None = None) -> None:
        r_chair = np.broadcast_to(np.eye(3), (n, 3, 3)) if r_chair is None else r_chair
        pos = to_room(p_chair) + (rng.normal(0.0, c.noise, (n, 3)) if c.noise > 0 else 0.0)
        tracked = np.ones(n, bool) if hide is None else ~hide
        bodies[name] = BodyTrack(pos, chair_rot @ r_chair, tracked, np.where(tracked, 1.0, -1.0))

    def xz_to_chair(xz: np.ndarray, y: float) -> np.ndarray:
        return np.stack([xz[:, 0], np.full(len(xz), y), xz[:, 1]], axis=1)

    add('chair', np.tile([-0.25, 0.0, 0.55], (n, 1)))
    hub_xz = np.array([c.hub_x, c.wheel_radius])
    for side_i, side in enumerate(SIDES):
        sign = 1.0 if side == 'left' else -1.0
        shift = c.lag if side == 'right' else 0.0
        # push events on the fine grid: contact at t0 + shift + k T, release once the wheel turned thetaP
        contacts, releases, starts = [], [], []
        theta_f = np.full(len(tf), np.nan)  # hand angle from TDC
        radius_f = np.full(len(tf), c.hand_radius)
        k = 0
        while True:
            tc = t0 + shift + k * period
            ic = int(np.searchsorted(tf, tc))
            if ic >= len(tf):
                break
            ir = ic + int(np.searchsorted(wheel_f[ic:] - wheel_f[ic], theta_r - theta_c))
            if ir >= len(tf):
                break
            contacts.append(tf[ic])
            releases.append(tf[ir])
            # start of propulsion: the chair-speed minimum (locked to the left pushes), inside the contact
            t_min = t0 + c.propulsion_delay + round((tc - t0 - c.propulsion_delay) * c.cadence) * period
            t_min = min(max(t_min, tc), 0.5 * (tc + tf[ir]))
            i_s = int(np.searchsorted(tf, t_min))
            starts.append(np.degrees(theta_c + wheel_f[i_s] - wheel_f[ic]))
            theta_f[ic:ir + 1] = theta_c + wheel_f[ic:ir + 1] - wheel_f[ic]
            k += 1
        contacts_a, releases_a = np.array(contacts), np.array(releases)
        # recovery: from each release to the next contact (and before the first contact), Hermite in angle
        for j in range(len(contacts_a) + 1):
            i0 = int(np.searchsorted(tf, releases_a[j - 1])) if j > 0 else None
            i1 = int(np.searchsorted(tf, contacts_a[j])) if j < len(contacts_a) else len(tf) - 1
            if i0 is None:  # before the first push: pretend the previous release was one period earlier
                i0_time = contacts_a[0] - period + (releases_a[0] - contacts_a[0])
                seg = np.arange(0, i1)
                span = contacts_a[0] - i0_time
                s = (tf[seg] - i0_time) / span
            else:
                seg = np.arange(i0, i1 + 1)
                # after the last push the recovery runs on as if the next contact came one period on
                end = tf[i1] if j < len(contacts_a) else max(contacts_a[-1] + period, tf[i1])
                span = end - tf[i0]
                s = (tf[seg] - tf[i0]) / span
            w0 = float(omega_f[i0 if i0 is not None else 0])
            w1 = float(omega_f[i1])
            theta_f[seg] = _hermite(s, theta_r, theta_c, w0 * span, w1 * span)
            radius_f[seg] = c.hand_radius + _recovery_offset(c.pattern, s, c.loop_size)
        hand_rel_f = radius_f[:, None] * np.stack([np.sin(theta_f), np.cos(theta_f)], axis=1)
        hand_rel = np.stack([np.interp(t, tf, hand_rel_f[:, i]) for i in range(2)], axis=1)
        hand = hand_rel + hub_xz
        # trunk leans forward with the push: most forward half a period after the start of propulsion
        phase = 2 * np.pi * c.cadence * (t - t0 - shift - c.propulsion_delay)
        lean = np.radians(c.trunk_lean_deg) - np.radians(c.trunk_swing_deg) * np.cos(phase)
        hip = np.tile(np.asarray(c.hip, float), (n, 1))
        trunk_up = np.stack([np.sin(lean), np.cos(lean)], axis=1)
        shoulder = hip + c.trunk_length * trunk_up
        elbow = _two_link(shoulder, hand, c.upper_arm, c.forearm)
        ua, fa = elbow - shoulder, hand - elbow
        truth.shoulder_deg[side] = np.degrees(_down_angle(ua) - _down_angle(-trunk_up))
        truth.elbow_deg[side] = np.degrees(_down_angle(fa) - _down_angle(ua))
        truth.hand_xz[side] = hand_rel
        truth.shoulder_xz[side] = shoulder - hub_xz
        truth.contact_times[side] = contacts_a
        truth.release_times[side] = releases_a
        truth.start_angles_tdc_deg[side] = np.array(starts)

        y = sign * c.arm_plane_y
        seg_rot = _rot_y(_down_angle(ua))  # body axes turned with the segment (any fixed mounting works)
        add(f'shoulder_{side}', xz_to_chair(shoulder, y), _rot_y(lean))
        add(f'upper_arm_{side}', xz_to_chair(shoulder + 0.5 * ua, y), seg_rot)
        add(f'forearm_{side}', xz_to_chair(elbow + 0.5 * fa, y), _rot_y(_down_angle(fa)))
        hide = None
        if c.dropout > 0:
            hide = np.zeros(n, bool)
            for start in rng.choice(n - 4, size=max(1, int(c.dropout * n / 3)), replace=False):
                hide[start:start + 3] = True
        add(f'hand_{side}', xz_to_chair(hand, y), _rot_y(_down_angle(fa)), hide)
        wheel_angle = np.interp(t, tf, wheel_f)
        add(f'wheel_{side}', np.tile([c.hub_x, sign * c.hub_y, c.wheel_radius], (n, 1)), _rot_y(wheel_angle))
        if side_i == 0:
            add('waist', xz_to_chair(hip, 0.0), _rot_y(lean))
            add('dorsal', xz_to_chair(hip + 0.3 * trunk_up + np.array([-0.08, 0.0]), 0.0), _rot_y(lean))
            add('glasses', xz_to_chair(shoulder + np.array([0.05, 0.25]), 0.0), _rot_y(lean))
    meta = {'source': 'synthetic', 'rate': c.rate, 'pattern': c.pattern}
    return Recording(t, bodies, {}, np.arange(n), meta), truth
