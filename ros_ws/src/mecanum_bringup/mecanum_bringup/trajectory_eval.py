"""Planar trajectory evaluation: time association, SE(2) alignment, ATE and RPE (numpy only).

An estimate (e.g. wheel odometry, frame odom) is compared with a ground truth (the mocap's
``mocap/vehicle/odom`` or the simulator's ``ground_truth``). Both are planar poses (x, y, yaw).

- Association: the ground truth is interpolated (linearly; yaw unwrapped) at the estimate's stamps;
  estimate samples outside the truth's time span or in a truth gap longer than ``max_gap`` are dropped.
- Alignment: the rigid motion (rotation theta, translation t) minimising sum |R p_est + t - p_ref|^2,
  closed form (Umeyama 1991 without scale / Kabsch in 2-D): centre both sets, H = sum q_est q_ref^T,
  theta = atan2(H01 - H10, H00 + H11).
- ATE: RMSE (and mean, median, max) of the position error after alignment; the yaw error RMSE too.
- RPE (Sturm et al. 2012): for pose pairs (i, j) a fixed time or travelled (truth) distance apart,
  the error of the relative motion E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j); RMSE of |trans(E)| and of
  rot(E). Independent of the alignment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Trajectory:
    t: np.ndarray  # (N,) s, increasing
    xy: np.ndarray  # (N, 2) m
    yaw: np.ndarray  # (N,) rad

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, float).reshape(-1)
        self.xy = np.asarray(self.xy, float).reshape(-1, 2)
        self.yaw = np.asarray(self.yaw, float).reshape(-1)
        if not len(self.t) == len(self.xy) == len(self.yaw):
            raise ValueError('t, xy and yaw need the same length')

    def __len__(self) -> int:
        return len(self.t)

    def sorted(self) -> Trajectory:
        """Sorted by time, non-finite samples and repeated stamps dropped."""
        ok = np.isfinite(self.t) & np.isfinite(self.xy).all(axis=1) & np.isfinite(self.yaw)
        t, xy, yaw = self.t[ok], self.xy[ok], self.yaw[ok]
        order = np.argsort(t, kind='stable')
        t, xy, yaw = t[order], xy[order], yaw[order]
        keep = np.concatenate([[True], np.diff(t) > 0]) if len(t) else np.zeros(0, bool)
        return Trajectory(t[keep], xy[keep], yaw[keep])


def wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def associate(est: Trajectory, ref: Trajectory, max_gap: float = 0.1) -> tuple[Trajectory, Trajectory]:
    """(estimate, truth at the estimate's stamps), both restricted to the usable samples."""
    est, ref = est.sorted(), ref.sorted()
    if len(ref) < 2 or len(est) == 0:
        raise ValueError('need at least two ground-truth samples and one estimate sample')
    t = est.t
    inside = (t >= ref.t[0]) & (t <= ref.t[-1])
    k = np.clip(np.searchsorted(ref.t, t), 1, len(ref) - 1)
    gap = ref.t[k] - ref.t[k - 1]
    ok = inside & (gap <= max_gap)
    if not ok.any():
        raise ValueError('no estimate sample falls inside the ground truth (check topics and clocks)')
    yaw_u = np.unwrap(ref.yaw)
    xy = np.stack([np.interp(t[ok], ref.t, ref.xy[:, i]) for i in range(2)], axis=1)
    yaw = wrap(np.interp(t[ok], ref.t, yaw_u))
    return Trajectory(t[ok], est.xy[ok], est.yaw[ok]), Trajectory(t[ok], xy, yaw)


def align_se2(p_est: np.ndarray, p_ref: np.ndarray) -> tuple[float, np.ndarray]:
    """(theta, t) minimising sum |R(theta) p_est + t - p_ref|^2 (closed form, see module docstring)."""
    p_est, p_ref = np.asarray(p_est, float), np.asarray(p_ref, float)
    if len(p_est) == 0:
        raise ValueError('no points to align')
    me, mr = p_est.mean(axis=0), p_ref.mean(axis=0)
    qe, qr = p_est - me, p_ref - mr
    h = qe.T @ qr  # sum of q_est q_ref^T
    theta = float(np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1]))
    return theta, mr - rot2(theta) @ me


def rot2(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def transform(traj: Trajectory, theta: float, t: np.ndarray) -> Trajectory:
    """The trajectory moved by the rigid motion (theta, t): p' = R p + t, yaw' = yaw + theta."""
    return Trajectory(traj.t, traj.xy @ rot2(theta).T + np.asarray(t, float), wrap(traj.yaw + theta))


@dataclass
class AteResult:
    rmse: float
    mean: float
    median: float
    max: float
    yaw_rmse_deg: float
    n: int


def ate(est: Trajectory, ref: Trajectory) -> AteResult:
    """Absolute trajectory error of already associated (and aligned) trajectories."""
    e = np.linalg.norm(est.xy - ref.xy, axis=1)
    dyaw = wrap(est.yaw - ref.yaw)
    return AteResult(float(np.sqrt(np.mean(e**2))), float(e.mean()), float(np.median(e)), float(e.max()),
                     float(np.degrees(np.sqrt(np.mean(dyaw**2)))), len(e))


@dataclass
class RpeResult:
    trans_rmse: float  # m
    rot_rmse_deg: float
    trans_mean: float
    delta: float
    unit: str  # 'm' or 's'
    n: int

    @property
    def drift_percent(self) -> float:
        """Translational RMSE per travelled distance (only for unit 'm')."""
        return 100.0 * self.trans_rmse / self.delta if self.unit == 'm' else float('nan')


def _relative(xy: np.ndarray, yaw: np.ndarray, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Motion from pose i to pose j expressed in frame i: (dxy (M, 2), dyaw (M,))."""
    d = xy[j] - xy[i]
    c, s = np.cos(yaw[i]), np.sin(yaw[i])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1), wrap(yaw[j] - yaw[i])


def rpe(est: Trajectory, ref: Trajectory, delta: float, unit: str = 'm') -> RpeResult:
    """Relative pose error for pairs ``delta`` metres of truth path ('m') or seconds ('s') apart."""
    if unit not in ('m', 's'):
        raise ValueError("unit is 'm' or 's'")
    if delta <= 0:
        raise ValueError('delta must be positive')
    if unit == 's':
        key = ref.t
    else:
        key = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ref.xy, axis=0), axis=1))])
    i = np.arange(len(key))
    j = np.searchsorted(key, key + delta * (1.0 - 1e-9))  # first pose at least delta on (round-off kept)
    ok = j < len(key)
    i, j = i[ok], j[ok]
    if len(i) == 0:
        return RpeResult(float('nan'), float('nan'), float('nan'), delta, unit, 0)
    de, ye = _relative(est.xy, est.yaw, i, j)
    dr, yr = _relative(ref.xy, ref.yaw, i, j)
    # E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j): translation R(-yr) (de - dr), rotation ye - yr
    c, s = np.cos(yr), np.sin(yr)
    diff = de - dr
    et = np.stack([c * diff[:, 0] + s * diff[:, 1], -s * diff[:, 0] + c * diff[:, 1]], axis=1)
    en = np.linalg.norm(et, axis=1)
    er = wrap(ye - yr)
    return RpeResult(float(np.sqrt(np.mean(en**2))), float(np.degrees(np.sqrt(np.mean(er**2)))),
                     float(en.mean()), delta, unit, len(i))


@dataclass
class Evaluation:
    est: Trajectory  # aligned estimate at the associated stamps
    ref: Trajectory
    theta: float  # alignment applied to the estimate: p' = R(theta) p + translation
    translation: np.ndarray
    ate: AteResult
    rpe: RpeResult
    path_length: float  # m of truth path


def evaluate(est: Trajectory, ref: Trajectory, align: str = 'se2', delta: float = 1.0, unit: str = 'm',
             max_gap: float = 0.1) -> Evaluation:
    """Associate, align ('se2': best rigid motion, 'first': first poses coincide, 'none'), ATE and RPE."""
    e, r = associate(est, ref, max_gap)
    if align == 'se2':
        theta, t = align_se2(e.xy, r.xy)
    elif align == 'first':
        theta = float(wrap(r.yaw[0] - e.yaw[0]))
        t = r.xy[0] - rot2(theta) @ e.xy[0]
    elif align == 'none':
        theta, t = 0.0, np.zeros(2)
    else:
        raise ValueError("align is 'se2', 'first' or 'none'")
    ea = transform(e, theta, t)
    length = float(np.sum(np.linalg.norm(np.diff(r.xy, axis=0), axis=1)))
    return Evaluation(ea, r, theta, np.asarray(t), ate(ea, r), rpe(ea, r, delta, unit), length)
