"""Scalar RK4 kernels of the Maggi-form suggested model, compiled by numba when it is installed.

Pure Python runs the same code (tens of times slower: about 10-40x real time for simulate()
instead of 600-1800x); ``ACCELERATED`` tells which one is in use. The kernels take the model's
constants as one flat float array ``k``:
    k[0:12]  force gain  Mt^-1 J^T / R  (3x4, row-major)
    k[12:21] Mt^-1 (3x3)
    k[21:33] J / R (4x3): phid = (J / R) xi
    k[33] m, k[34] dx = m cx, k[35] dy = m cy (first moment of the mass about base_link)
    k[36], k[37] gravity's in-plane force on the centre of mass (odom frame, N), k[38], k[39] cx, cy
State (10): x, y, psi, xd, yd, wz (world-frame velocity of C and yaw rate), phi1..phi4.
"""

from __future__ import annotations

import math

import numpy as np

from mecanum_ros_common.jit import jit_or_python

njit, ACCELERATED = jit_or_python('MECANUM_SIM_NO_NUMBA')


@njit(cache=True, fastmath=False)
def _rates(k, fx, fy, fw, p, u, v, w):  # pragma: no cover - compiled
    """Maggi right-hand side at one stage: world pose rate, world acceleration and body twist."""
    c = math.cos(p)
    s = math.sin(p)
    vx = c * u + s * v
    vy = -s * u + c * v
    m = k[33]
    d = k[34]
    e = k[35]
    # Euler-Poincare term minus gravity's generalised force (body axes; moment r_c x F)
    gx = c * k[36] + s * k[37]
    gy = c * k[37] - s * k[36]
    cx = -w * (m * vy + d * w) - gx
    cy = m * w * vx - e * w * w - gy
    cw = d * w * vx + e * w * vy - (k[38] * gy - k[39] * gx)
    ax = fx - k[12] * cx - k[13] * cy - k[14] * cw
    ay = fy - k[15] * cx - k[16] * cy - k[17] * cw
    aw = fw - k[18] * cx - k[19] * cy - k[20] * cw
    # world acceleration of C from the body-frame rates: Rot (xid_lin + wz x xi_lin)
    bx = ax - w * vy
    by = ay + w * vx
    return c * bx - s * by, s * bx + c * by, aw, vx, vy


@njit(cache=True, fastmath=False)
def rk4_step(k, y, ma, mb, mc, dt):  # pragma: no cover - compiled
    """One RK4 step; moments ma at t, mb at t + dt/2, mc at t + dt. Returns (new state, work).

    The work of the wheel moments, sum M_i phid_i, is integrated by the same RK4 stages.
    """
    h = 0.5 * dt
    x, yy, p, u, v, w = y[0], y[1], y[2], y[3], y[4], y[5]
    fxa = k[0] * ma[0] + k[1] * ma[1] + k[2] * ma[2] + k[3] * ma[3]
    fya = k[4] * ma[0] + k[5] * ma[1] + k[6] * ma[2] + k[7] * ma[3]
    fwa = k[8] * ma[0] + k[9] * ma[1] + k[10] * ma[2] + k[11] * ma[3]
    fxb = k[0] * mb[0] + k[1] * mb[1] + k[2] * mb[2] + k[3] * mb[3]
    fyb = k[4] * mb[0] + k[5] * mb[1] + k[6] * mb[2] + k[7] * mb[3]
    fwb = k[8] * mb[0] + k[9] * mb[1] + k[10] * mb[2] + k[11] * mb[3]
    fxc = k[0] * mc[0] + k[1] * mc[1] + k[2] * mc[2] + k[3] * mc[3]
    fyc = k[4] * mc[0] + k[5] * mc[1] + k[6] * mc[2] + k[7] * mc[3]
    fwc = k[8] * mc[0] + k[9] * mc[1] + k[10] * mc[2] + k[11] * mc[3]
    u1, v1, w1, bx1, by1 = _rates(k, fxa, fya, fwa, p, u, v, w)
    p2, u2, v2, w2 = p + h * w, u + h * u1, v + h * v1, w + h * w1
    u2d, v2d, w2d, bx2, by2 = _rates(k, fxb, fyb, fwb, p2, u2, v2, w2)
    p3, u3, v3, w3 = p + h * w2, u + h * u2d, v + h * v2d, w + h * w2d
    u3d, v3d, w3d, bx3, by3 = _rates(k, fxb, fyb, fwb, p3, u3, v3, w3)
    p4, u4, v4, w4 = p + dt * w3, u + dt * u3d, v + dt * v3d, w + dt * w3d
    u4d, v4d, w4d, bx4, by4 = _rates(k, fxc, fyc, fwc, p4, u4, v4, w4)
    q = dt / 6.0
    out = np.empty(10)
    out[0] = x + q * (u + 2.0 * u2 + 2.0 * u3 + u4)
    out[1] = yy + q * (v + 2.0 * v2 + 2.0 * v3 + v4)
    out[2] = p + q * (w + 2.0 * w2 + 2.0 * w3 + w4)
    out[3] = u + q * (u1 + 2.0 * u2d + 2.0 * u3d + u4d)
    out[4] = v + q * (v1 + 2.0 * v2d + 2.0 * v3d + v4d)
    out[5] = w + q * (w1 + 2.0 * w2d + 2.0 * w3d + w4d)
    work = 0.0
    for i in range(4):
        r0, r1, r2 = k[21 + 3 * i], k[22 + 3 * i], k[23 + 3 * i]
        s1 = r0 * bx1 + r1 * by1 + r2 * w
        s2 = r0 * bx2 + r1 * by2 + r2 * w2
        s3 = r0 * bx3 + r1 * by3 + r2 * w3
        s4 = r0 * bx4 + r1 * by4 + r2 * w4
        out[6 + i] = y[6 + i] + q * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
        work += q * (ma[i] * s1 + 2.0 * mb[i] * (s2 + s3) + mc[i] * s4)
    return out, work


@njit(cache=True, fastmath=False)
def rk4_run(k, y0, moments, dt, steps):  # pragma: no cover - compiled
    """``steps`` RK4 steps; moments (steps, 3, 4) at each step's stage times. States (steps+1, 10)."""
    states = np.empty((steps + 1, 10))
    work = np.zeros(steps + 1)
    states[0] = y0
    y = states[0]
    total = 0.0
    for n in range(steps):
        row = moments[n]
        y, dw = rk4_step(k, y, row[0], row[1], row[2], dt)
        states[n + 1] = y
        total += dw
        work[n + 1] = total
    return states, work

