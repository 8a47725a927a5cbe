"""The suggested model in Maggi form: the thesis's future work of sec. 6.2, multipliers eliminated once.

Derivation (checked against the multiplier form of ``suggested_kkt`` in the tests). Write the
admissible velocities as qd = S(psi) xi with the body twist xi = (vx, vy, wz) of base_link:
(xd, yd, psid) = Rot(psi) xi (3.77) and phid = J xi / R, J the 4x3 matrix of the exact roller
constraints (3.78)-(3.91). S spans the null space of the constraint matrix of (3.125)-(3.128), so
projecting Lagrange's equations with multipliers (3.92) onto it, S^T (d/dt dT/dqd - dT/dq - Q) = 0,
removes the multipliers. With the centre of mass at (cx, cy) in base_link, v_C = v + wz x r_c and

    T = 1/2 m |v_C|^2 + 1/2 Jg wz^2 + 1/2 J1 |phid|^2
      = 1/2 m (vx^2 + vy^2) + 1/2 Jc wz^2 + wz (dx vy - dy vx) + 1/2 J1 |phid|^2,
    dx = m cx, dy = m cy,  Jc = Jg + m (cx^2 + cy^2) (about base_link's origin),

which for the thesis's vehicle (chassis centre at the origin, wheels' masses at the contact points)
is (3.102): m = m0 + 4 m1, Jc = J0 + 4 J2 + 2 m1 (rho1^2 + rho2^2 + 2 l^2) (3.171), dx = d =
2 m1 (rho2 - rho1), dy = 0. The projection gives the constant-matrix form

    Mt xid + C(xi) = J^T M / R + G(psi),   Mt = Mb + (J1 / R^2) J^T J,
    Mb = [[m, 0, -dy], [0, m, dx], [-dy, dx, Jc]],
    C(xi) = (-wz py, wz px, vx py - vy px),  (px, py) = (m vx - dy wz, m vy + dx wz),

where C is the Euler-Poincare term of SE(2) for the chassis momentum Mb xi (the wheel-spin inertia
adds no such term: phid = J xi / R with a constant J), and G is gravity on a slope: the in-plane
force F at the centre of mass in body axes and its moment r_c x F. Expanded in world coordinates
this is exactly (3.168)-(3.170); for rho1 = rho2 it is (3.172)-(3.174).

The state keeps the WORLD-frame velocity of C, (x, y, psi, xd, yd, wz, phi1..phi4), and turns it
into the body twist at each evaluation: a spinning vehicle's body velocity oscillates at the spin
rate while its world velocity does not, and RK4 at 1 ms is about 1e4 times more accurate this way
(measured on the curve scenario). Nothing else changes: the equations are the body-frame ones above.
"""

from __future__ import annotations

import math

import numpy as np

from . import _kernels
from .losses import effective_moments
from .model_base import Array, Model
from .params import MassProperties, Slope, VehicleParams
from .state import VehicleState


def body_mass_matrix(params: VehicleParams, mass_properties: MassProperties | None = None) -> Array:
    """Mt = Mb + J1/R^2 J^T J: the kinetic energy (3.102) is 1/2 xi^T Mt xi on the constraints."""
    mp = params.mass_properties if mass_properties is None else mass_properties
    m, jc = mp.mass, mp.yaw_inertia_at_origin
    dx, dy = mp.first_moment
    mb = np.array([[m, 0.0, -dy], [0.0, m, dx], [-dy, dx, jc]])
    jac = params.geometry.jacobian
    return mb + mp.wheel_inertia / params.wheel_radius**2 * jac.T @ jac


class SuggestedModel(Model):
    """The suggested (exact nonholonomic) model, Maggi's equations in the body twist."""

    name = 'suggested'
    size = 10

    def __init__(self, params: VehicleParams, mass_properties: MassProperties | None = None,
                 slope: Slope | None = None) -> None:
        super().__init__(params, mass_properties, slope)
        self.mass_matrix = body_mass_matrix(params, self.mass_properties)
        self.inverse_mass = np.linalg.inv(self.mass_matrix)
        # xid = force_gain @ M - inverse_mass @ C(xi)
        self.force_gain = self.inverse_mass @ self.jacobian.T / self.radius
        self.wheel_rates = self.jacobian / self.radius  # phid = wheel_rates @ xi
        mp = self.mass_properties
        self.m = mp.mass
        self.d, self.e = mp.first_moment  # dx, dy
        self.constants = np.concatenate([self.force_gain.ravel(), self.inverse_mass.ravel(),
                                         self.wheel_rates.ravel(), [self.m, self.d, self.e],
                                         self.downhill_force, [mp.com_x, mp.com_y]])

    def pack(self, state: VehicleState) -> Array:
        c, s = np.cos(state.psi), np.sin(state.psi)
        return np.concatenate([[state.x, state.y, state.psi, c * state.vx - s * state.vy,
                                s * state.vx + c * state.vy, state.wz], state.wheel_angles])

    @staticmethod
    def body_twist(y: Array) -> Array:
        c, s = np.cos(y[..., 2]), np.sin(y[..., 2])
        xd, yd = y[..., 3], y[..., 4]
        return np.stack([c * xd + s * yd, -s * xd + c * yd, y[..., 5]], axis=-1)

    def body_acceleration(self, xi: Array, moments: Array, psi: Array | None = None) -> Array:
        """xid = Mt^-1 (J^T M / R - C(xi) + G(psi)), shapes (..., 3), (..., 4); G needs the heading
        psi (None: no gravity term, as on flat ground)."""
        vx, vy, wz = xi[..., 0], xi[..., 1], xi[..., 2]
        moments = effective_moments(self.params, np.asarray(moments, dtype=float),
                                    xi @ self.wheel_rates.T)
        m, d, e = self.m, self.d, self.e
        coriolis = np.stack([-wz * (m * vy + d * wz), m * wz * vx - e * wz * wz,
                             d * wz * vx + e * wz * vy], axis=-1)
        if psi is not None:
            coriolis = coriolis - self.gravity_body_force(psi)
        return moments @ self.force_gain.T - coriolis @ self.inverse_mass.T

    def derivative(self, y: Array, moments: Array) -> Array:
        xi = self.body_twist(y)
        xid = self.body_acceleration(xi, moments, y[..., 2])
        vx, vy, wz = xi[..., 0], xi[..., 1], xi[..., 2]
        bx = xid[..., 0] - wz * vy
        by = xid[..., 1] + wz * vx
        c, s = np.cos(y[..., 2]), np.sin(y[..., 2])
        accel = np.stack([c * bx - s * by, s * bx + c * by, xid[..., 2]], axis=-1)
        return np.concatenate([y[..., 3:6], accel, xi @ self.wheel_rates.T], axis=-1)

    def outputs(self, y: Array) -> dict[str, Array]:
        xi = self.body_twist(y)
        return {'x': y[..., 0], 'y': y[..., 1], 'psi': y[..., 2], 'vx': xi[..., 0], 'vy': xi[..., 1],
                'wz': xi[..., 2], 'wheel_angles': y[..., 6:10], 'wheel_speeds': xi @ self.wheel_rates.T}

    def to_state(self, t: float, y: Array) -> VehicleState:
        psi, xd, yd, wz = float(y[2]), float(y[3]), float(y[4]), float(y[5])
        c, s = math.cos(psi), math.sin(psi)
        vx, vy = c * xd + s * yd, c * yd - s * xd
        return VehicleState.trusted(float(t), float(y[0]), float(y[1]), psi, vx, vy, wz, y[6:10].copy(),
                                    self.wheel_rates @ np.array([vx, vy, wz]))

    def kinetic_energy(self, y: Array) -> Array:
        xi = self.body_twist(y)
        return 0.5 * np.einsum('...i,ij,...j->...', xi, self.mass_matrix, xi)

    def rk4_step(self, y: Array, moments: Array, dt: float) -> Array:
        if y.ndim != 1 or self.params.has_losses:
            return super().rk4_step(y, moments, dt)
        held = np.asarray(moments, dtype=float)
        return _kernels.rk4_step(self.constants, y, held, held, held, dt)[0]
