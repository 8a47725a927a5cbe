"""Rotation matrix <-> quaternion (x, y, z, w), vectorised over leading axes (numpy only)."""

from __future__ import annotations

import numpy as np

# Shepperd's cases (w, x, y, z largest): which of the six sums/differences below is each component
# (the case's own component, a placeholder 0 here, is s / 4)
_CASE_TERMS = np.array([[0, 1, 2, 0], [0, 3, 4, 0], [3, 0, 5, 1], [4, 5, 0, 2]])
_CASE_COMPONENT = np.array([3, 0, 1, 2])  # the case's own component: w, x, y, z in (x, y, z, w)


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as (x, y, z, w), w >= 0, of rotation matrices (..., 3, 3).

    Shepperd's method: pick the numerically largest of 4w^2, 4x^2, 4y^2, 4z^2 per matrix, so the
    result is accurate for every rotation (also near 180 degrees). NaN matrices give NaN quaternions.
    """
    r = np.asarray(rotation, dtype=float)
    shape = r.shape[:-2]
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = r.reshape(-1, 9).T
    trace = m00 + m11 + m22
    # 4 * (w^2, x^2, y^2, z^2) - 1 + ... : the diagonal candidates
    cand = np.stack([trace, m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11], axis=-1)
    with np.errstate(invalid='ignore'):
        pick = np.argmax(np.nan_to_num(cand, nan=-np.inf), axis=-1)
    rows = np.arange(len(pick))
    with np.errstate(invalid='ignore', divide='ignore'):
        s = np.sqrt(np.maximum(1.0 + cand[rows, pick], 0.0)) * 2.0  # 4 * |component|
        # each case's numerators in one gather (one pass, not one masked pass per case); the picked
        # component itself is s / 4, written after the division
        terms = np.stack([m21 - m12, m02 - m20, m10 - m01, m01 + m10, m02 + m20, m12 + m21], axis=-1)
        q = terms[rows[:, None], _CASE_TERMS[pick]] / s[:, None]
        q[rows, _CASE_COMPONENT[pick]] = 0.25 * s
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q.reshape(*shape, 4)


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) given as (x, y, z, w) (normalised here)."""
    q = np.asarray(quaternion, dtype=float)
    with np.errstate(invalid='ignore', divide='ignore'):
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def yaw_of(rotation: np.ndarray) -> np.ndarray:
    """Heading (rad) about the room's z axis of body-to-room matrices (..., 3, 3): atan2(R10, R00)."""
    r = np.asarray(rotation, dtype=float)
    return np.arctan2(r[..., 1, 0], r[..., 0, 0])
