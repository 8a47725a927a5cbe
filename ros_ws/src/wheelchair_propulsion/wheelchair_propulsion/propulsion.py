"""Wheelchair-propulsion analysis of a capture (thesis ch. 5; numpy/scipy only).

Conventions (Fig. 5.9 terms; the figure itself is not in the text, so this is our reading):
- The hand angle theta about the hub is measured in the chair's x-z plane from top dead centre
  (TDC, straight above the hub), positive in the wheel's forward rotation direction RD. RD = +1 when
  the wheel rolls forward (the top of the rim moves towards +x), -1 when it rolls backwards; with
  RD = -1 angles are positive towards the back of the chair, so a push always runs from a smaller
  to a larger angle.
- A push (contact phase) is where the hand rides with the rim: it co-rotates with the wheel about the
  hub (|theta_dot - omega_wheel| small) at a steady radius.
- thetaC, contact angle: hand angle at the first frame of contact; thetaR, release angle: at the last;
  thetaP = thetaR - thetaC, propulsion angle (the arc of the effective push).
- thetaS, start angle: "the angle between the horizontal line and the start of propulsion". The start
  of propulsion is taken as the chair-speed minimum inside the contact phase (the chair stops
  decelerating: the hand begins to drive the wheel), and thetaS is that hand position measured from
  the rearward horizontal through the hub: thetaS = 90 deg + theta(start of propulsion).
- Push frequency = (pushes - 1) / (last contact - first contact) of a side; chair speed = forward
  speed of the hub midpoint (or the chair target) from smoothed finite differences; Table 5.3
  statistics over the complete push cycles (first to last contact), or the whole run with fewer than
  two pushes.
- Left/right synchronisation: the lag that maximises the normalised cross-correlation of the left
  and right hand angles (positive: the right hand is behind the left), also as a phase in degrees.
- Stroke pattern (heuristic, after the literature's classes cited in sec. 5.2.9, MASON [79]): the
  recovery path's radial offset d from the push radius (middle 80 % of the recovery): |d| < tol
  throughout: arcing; above (d > tol) only: single looping; below (d < -tol) only: semicircular;
  above then below (the path crosses the push arc): double looping.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from mocap_bridge.recording import Recording
from wheelchair_propulsion.joints import (
    SIDES,
    ArmKinematics,
    arm_kinematics,
    chair_frame,
    motion_span,
    position_filled,
    uniform,
)


@dataclass
class AnalysisConfig:
    smooth_window: float = 0.15  # s, Savitzky-Golay window for velocities
    corotation_tol: float = 0.25  # relative |theta_dot - omega| / |omega| tolerance for contact
    corotation_abs: float = 0.6  # rad/s, absolute floor of that tolerance
    radial_speed_tol: float = 0.12  # m/s, |d rho / dt| during contact
    min_contact: float = 0.08  # s
    merge_gap: float = 0.05  # s, contact phases closer than this are one push
    min_wheel_speed: float = 0.5  # rad/s, slower wheels are not pushed (no contact detected)
    wheel_radius: float = 0.30  # m, only used when no wheel rotation is tracked
    arc_tol: float = 0.035  # m, stroke-pattern radial tolerance
    max_gap: float = 0.2  # s, gaps of a target interpolated up to this long
    grip_tol_deg: float = 1.0  # contact bounds: hand angle minus rim angle within this of the push's
    grip_tol_radius: float = 0.01  # m, and the hand radius within this
    min_speed_dip: float = 0.01  # m/s: flatter chair speed in a push: propulsion starts at contact


@dataclass
class Push:
    side: str
    t_contact: float
    t_release: float
    t_start: float  # start of propulsion
    contact_deg: float  # thetaC
    release_deg: float  # thetaR
    propulsion_deg: float  # thetaP
    start_deg: float  # thetaS (from the rearward horizontal)
    radius: float  # m, median hand radius during contact
    pattern: str | None = None  # of the recovery that follows this push


@dataclass
class SpeedStats:
    max: float
    min: float
    mean: float
    t0: float
    t1: float


@dataclass
class SideResult:
    side: str
    arm: ArmKinematics
    theta_deg: np.ndarray  # (N,) hand angle about the hub from TDC, RD sign
    rd: int
    pushes: list[Push]
    push_frequency: float  # Hz
    motion_span: float  # m
    span_points: np.ndarray
    shoulder_span: float
    pattern: str | None


@dataclass
class PropulsionResult:
    t: np.ndarray
    speed: np.ndarray  # (N,) m/s forward
    speed_stats: SpeedStats
    sides: dict[str, SideResult] = field(default_factory=dict)
    lag: float = float('nan')  # s, right behind left
    lag_phase_deg: float = float('nan')
    contact_lag: float = float('nan')  # s, median right contact minus the nearest left contact
    pattern: str | None = None


def _window(rate: float, seconds: float, n: int) -> int:
    w = max(5, round(seconds * rate) | 1)
    return min(w, n if n % 2 else n - 1)


def derivative(x: np.ndarray, rate: float, seconds: float) -> np.ndarray:
    """Savitzky-Golay first derivative along axis 0 (NaN-free input)."""
    w = _window(rate, seconds, len(x))
    if w < 5:
        return np.gradient(x, 1.0 / rate, axis=0)
    return savgol_filter(x, w, 3, deriv=1, delta=1.0 / rate, axis=0)


def chair_speed(rec: Recording, cfg: AnalysisConfig) -> np.ndarray:
    """Forward speed (m/s) of the hub midpoint (or the chair target) along the chair's x axis."""
    frame = chair_frame(rec, max_gap=0.5)
    wheels = [position_filled(rec, f'wheel_{s}', 0.5) for s in SIDES]
    p = 0.5 * (wheels[0] + wheels[1]) if all(w is not None for w in wheels) else frame.origin
    p = _nan_interp(p, rec.t)
    v = derivative(p, rec.rate, cfg.smooth_window * 2)
    x_axis = frame.rotation[:, :, 0]
    return np.einsum('ni,ni->n', v, np.nan_to_num(x_axis))


def _nan_interp(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    x = np.array(x, float)
    flat = x.reshape(len(x), -1)
    ok = np.isfinite(flat).all(axis=1)
    if ok.sum() < 2:
        raise ValueError('not enough tracked frames')
    for j in range(flat.shape[1]):
        flat[:, j] = np.interp(t, t[ok], flat[ok, j])
    return x


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) inclusive index ranges of True runs."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def detect_pushes(t: np.ndarray, hand_xz: np.ndarray, omega: np.ndarray, speed: np.ndarray, side: str,
                  cfg: AnalysisConfig) -> tuple[np.ndarray, int, list[Push]]:
    """Hand angle (deg, TDC, RD sign), RD and the pushes of one side (see the module docstring)."""
    rate = 1.0 / float(np.median(np.diff(t)))
    rd = 1 if np.nanmedian(omega) >= 0 else -1
    ok = np.isfinite(hand_xz).all(axis=1)
    hand = _nan_interp(hand_xz, t)
    raw = np.unwrap(np.arctan2(hand[:, 0], hand[:, 1]))  # from TDC, + towards +x
    theta = rd * raw
    w = rd * omega
    rho = np.linalg.norm(hand, axis=1)
    theta_dot = derivative(theta, rate, cfg.smooth_window)
    rho_dot = derivative(rho, rate, cfg.smooth_window)
    tol = np.maximum(cfg.corotation_tol * np.abs(w), cfg.corotation_abs)
    contact = (ok & (np.abs(theta_dot - w) < tol) & (np.abs(rho_dot) < cfg.radial_speed_tol)
               & (w > cfg.min_wheel_speed))
    segs = _segments(contact)
    merged: list[list[int]] = []
    for a, b in segs:
        if merged and t[a] - t[merged[-1][1]] <= cfg.merge_gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    # rim angle the hand would have if gripping: the integral of the wheel rate
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    edge = _window(rate, cfg.smooth_window, len(t)) // 2
    pushes = []
    for a, b in merged:
        if t[b] - t[a] < cfg.min_contact or a <= edge or b >= len(t) - 1 - edge:
            continue  # too short, or cut by the start or the end of the recording
        a, b = _refine_contact(theta - phi, rho, ok, a, b, cfg)
        mid = a + max(1, (b - a) // 2)
        window = rd * speed[a:mid + 1]
        i_s = a + int(np.argmin(window)) if np.ptp(window) > cfg.min_speed_dip else a
        thc, thr = np.degrees(theta[a]), np.degrees(theta[b])
        pushes.append(Push(side, float(t[a]), float(t[b]), float(t[i_s]), _wrap_deg(thc),
                           _wrap_deg(thc) + thr - thc, thr - thc, 90.0 + _wrap_deg(np.degrees(theta[i_s])),
                           float(np.median(rho[a:b + 1]))))
    return np.degrees(theta), rd, pushes


def _refine_contact(offset: np.ndarray, rho: np.ndarray, ok: np.ndarray, a: int, b: int,
                    cfg: AnalysisConfig) -> tuple[int, int]:
    """Move the contact bounds to where the hand stops riding rigidly with the rim: the hand angle
    minus the rim angle stays within ``grip_tol_deg`` of its median over the core of the push and
    the radius within ``grip_tol_radius`` (velocity tests blur by the smoothing window)."""
    core = slice(a + (b - a) // 4, b - (b - a) // 4 + 1)
    c, r = np.median(offset[core]), np.median(rho[core])
    grip = ok & (np.abs(offset - c) < np.radians(cfg.grip_tol_deg)) & (np.abs(rho - r) < cfg.grip_tol_radius)
    mid = (a + b) // 2
    if not grip[mid]:
        return a, b
    lo = mid
    while lo > 0 and grip[lo - 1]:
        lo -= 1
    hi = mid
    while hi < len(grip) - 1 and grip[hi + 1]:
        hi += 1
    return lo, hi


def _wrap_deg(a: float) -> float:
    return float((a + 180.0) % 360.0 - 180.0)


def classify_recovery(rho: np.ndarray, push_radius: float, tol: float) -> str:
    """Heuristic stroke class of one recovery (radial distances from the hub, in time order)."""
    n = len(rho)
    core = rho[int(0.1 * n):max(int(0.1 * n) + 1, int(0.9 * n))] - push_radius
    core = core[np.isfinite(core)]
    if len(core) == 0:
        return 'unknown'
    above, below = core > tol, core < -tol
    fa, fb = above.mean(), below.mean()
    if fa < 0.05 and fb < 0.05:
        return 'arcing'
    if fa >= 0.05 and fb >= 0.05:
        return 'double_looping' if np.argmax(above) < np.argmax(below) else 'double_looping_reversed'
    return 'single_looping' if fa > fb else 'semicircular'


def lag_by_xcorr(a: np.ndarray, b: np.ndarray, rate: float, max_lag: float) -> float:
    """Lag (s) of b behind a maximising the normalised cross-correlation, parabola-refined."""
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 10:
        return float('nan')
    a = np.where(ok, a - np.mean(a[ok]), 0.0)
    b = np.where(ok, b - np.mean(b[ok]), 0.0)
    k = max(1, int(max_lag * rate))
    lags = np.arange(-k, k + 1)
    n = len(a)
    c = np.array([np.dot(a[max(0, -m):n - max(0, m)], b[max(0, m):n - max(0, -m)])
                  / np.sqrt(np.dot(a[max(0, -m):n - max(0, m)], a[max(0, -m):n - max(0, m)])
                            * np.dot(b[max(0, m):n - max(0, -m)], b[max(0, m):n - max(0, -m)]) + 1e-300)
                  for m in lags])
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < len(c) - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        frac = 0.5 * (c[i - 1] - c[i + 1]) / den if den != 0 else 0.0
    return float((lags[i] + frac) / rate)


def analyze(rec: Recording, cfg: AnalysisConfig | None = None) -> PropulsionResult:
    """The whole ch. 5 analysis of one run."""
    cfg = cfg or AnalysisConfig()
    rec = uniform(rec)
    if len(rec) < 10:
        raise ValueError('the recording is too short to analyse')
    frame = chair_frame(rec)
    speed = chair_speed(rec, cfg)
    rate = rec.rate
    sides: dict[str, SideResult] = {}
    for side in SIDES:
        if position_filled(rec, f'hand_{side}', cfg.max_gap) is None:
            continue
        arm = arm_kinematics(rec, frame, side, cfg.max_gap)
        if arm.wheel_angle is not None:
            omega = derivative(arm.wheel_angle, rate, cfg.smooth_window)
        else:
            omega = speed / cfg.wheel_radius
        theta, rd, pushes = detect_pushes(rec.t, arm.hand_xz, omega, speed, side, cfg)
        rho = np.linalg.norm(arm.hand_xz, axis=1)
        for p, nxt in itertools.pairwise(pushes):
            seg = (rec.t > p.t_release) & (rec.t < nxt.t_contact)
            p.pattern = classify_recovery(rho[seg], p.radius, cfg.arc_tol)
        contacts = np.array([p.t_contact for p in pushes])
        # mean period over the run (first to last contact): not quantised to frames like single cycles
        freq = (len(contacts) - 1) / float(contacts[-1] - contacts[0]) if len(contacts) >= 2 else float('nan')
        ms, pts = motion_span(arm.hand_xz)
        sms, _ = motion_span(arm.shoulder_xz)
        votes = Counter(p.pattern for p in pushes if p.pattern)
        sides[side] = SideResult(side, arm, theta, rd, pushes, freq, ms, pts, sms,
                                 votes.most_common(1)[0][0] if votes else None)
    all_contacts = sorted(p.t_contact for s in sides.values() for p in s.pushes)
    if len(all_contacts) >= 2:
        t0, t1 = all_contacts[0], all_contacts[-1]
    else:
        t0, t1 = float(rec.t[0]), float(rec.t[-1])
    span = (rec.t >= t0) & (rec.t <= t1)
    stats = SpeedStats(float(np.max(speed[span])), float(np.min(speed[span])), float(np.mean(speed[span])),
                       t0, t1)
    result = PropulsionResult(rec.t, speed, stats, sides)
    if len(sides) == 2:
        freqs = [s.push_frequency for s in sides.values() if np.isfinite(s.push_frequency)]
        f = float(np.mean(freqs)) if freqs else float('nan')
        max_lag = 0.5 / f if np.isfinite(f) and f > 0 else 1.0
        left, right = sides['left'].theta_deg[span], sides['right'].theta_deg[span]
        result.lag = lag_by_xcorr(left - _trend(left), right - _trend(right), rate, max_lag)
        result.lag_phase_deg = float(360.0 * result.lag * f) if np.isfinite(f) else float('nan')
        lc = np.array([p.t_contact for p in sides['left'].pushes])
        rc = np.array([p.t_contact for p in sides['right'].pushes])
        if len(lc) and len(rc):
            nearest = lc[np.argmin(np.abs(rc[:, None] - lc[None, :]), axis=1)]
            result.contact_lag = float(np.median(rc - nearest))
    votes = Counter(s.pattern for s in sides.values() if s.pattern)
    result.pattern = votes.most_common(1)[0][0] if votes else None
    return result


def _trend(x: np.ndarray) -> np.ndarray:
    """Least-squares line through x (the hand angle drifts when a grip is lost, unwrap adds steps)."""
    n = np.arange(len(x))
    ok = np.isfinite(x)
    if ok.sum() < 2:
        return np.zeros_like(x)
    return np.polyval(np.polyfit(n[ok], x[ok], 1), n)


def push_table(result: PropulsionResult) -> list[dict]:
    """One row per push, for printing or CSV."""
    rows = []
    for side in result.sides.values():
        for k, p in enumerate(side.pushes):
            nxt = side.pushes[k + 1].t_contact if k + 1 < len(side.pushes) else float('nan')
            rows.append({'side': p.side, 'n': k + 1, 't_contact': p.t_contact, 't_release': p.t_release,
                         'theta_C': p.contact_deg, 'theta_R': p.release_deg, 'theta_P': p.propulsion_deg,
                         'theta_S': p.start_deg, 'cycle_s': nxt - p.t_contact,
                         'push_s': p.t_release - p.t_contact, 'pattern': p.pattern or '-'})
    return rows


def summary(result: PropulsionResult) -> dict:
    """The run's numbers as plain JSON-able values (NaN becomes None)."""

    def num(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    st = result.speed_stats
    return {
        'speed': {'max': num(st.max), 'min': num(st.min), 'mean': num(st.mean), 't0': st.t0, 't1': st.t1},
        'lag_s': num(result.lag), 'lag_phase_deg': num(result.lag_phase_deg),
        'contact_lag_s': num(result.contact_lag), 'pattern': result.pattern,
        'sides': {name: {'rd': s.rd, 'pushes': len(s.pushes), 'push_frequency_hz': num(s.push_frequency),
                         'motion_span_m': num(s.motion_span), 'shoulder_span_m': num(s.shoulder_span),
                         'pattern': s.pattern} for name, s in result.sides.items()},
        'push_table': [{k: (num(v) if isinstance(v, float) else v) for k, v in row.items()}
                       for row in push_table(result)],
    }
