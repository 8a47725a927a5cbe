"""Rotation matrix <-> quaternion (x, y, z, w), vectorised over leading axes (numpy only)."""

from __future__ import annotations

import numpy as np


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as (x, y, z, w), w >= 0, of rotation matrices (..., 3, 3).

    Shepperd's method: pick the numerically largest of 4w^2, 4x^2, 4y^2, 4z^2 per matrix, so the
    result is accurate for every rotation (also near 180 degrees). NaN matrices give NaN quaternions.
    """
    r = np.asarray(rotation, dtype=float)
    shape = r.shape[:-2]
    r = r.reshape(-1, 3, 3)
    m00, m01, m02 = r[:, 0, 0], r[:, 0, 1], r[:, 0, 2]
    m10, m11, m12 = r[:, 1, 0], r[:, 1, 1], r[:, 1, 2]
    m20, m21, m22 = r[:, 2, 0], r[:, 2, 1], r[:, 2, 2]
    trace = m00 + m11 + m22
    # 4 * (w^2, x^2, y^2, z^2) - 1 + ... : the diagonal candidates
    cand = np.stack([trace, m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11], axis=-1)
    with np.errstate(invalid='ignore'):
        pick = np.argmax(np.nan_to_num(cand, nan=-np.inf), axis=-1)
    q = np.empty((r.shape[0], 4))
    with np.errstate(invalid='ignore', divide='ignore'):
        s = np.sqrt(np.maximum(1.0 + cand[np.arange(len(pick)), pick], 0.0)) * 2.0  # 4 * |component|
        w_case = pick == 0
        x_case = pick == 1
        y_case = pick == 2
        z_case = pick == 3
        q[w_case] = np.stack([(m21 - m12)[w_case] / s[w_case], (m02 - m20)[w_case] / s[w_case],
                              (m10 - m01)[w_case] / s[w_case], 0.25 * s[w_case]], axis=-1)
        q[x_case] = np.stack([0.25 * s[x_case], (m01 + m10)[x_case] / s[x_case],
                              (m02 + m20)[x_case] / s[x_case], (m21 - m12)[x_case] / s[x_case]], axis=-1)
        q[y_case] = np.stack([(m01 + m10)[y_case] / s[y_case], 0.25 * s[y_case],
                              (m12 + m21)[y_case] / s[y_case], (m02 - m20)[y_case] / s[y_case]], axis=-1)
        q[z_case] = np.stack([(m02 + m20)[z_case] / s[z_case], (m12 + m21)[z_case] / s[z_case],
                              0.25 * s[z_case], (m10 - m01)[z_case] / s[z_case]], axis=-1)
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
