"""The suggested model as the thesis states it: Lagrange's equations with multipliers (3.92).

Generalised coordinates q = (x, y, psi, phi1, phi2, phi3, phi4) of base_link. Kinetic energy (3.102)
for a centre of mass at (cx, cy) in base_link, r = Rot(psi) (cx, cy) in odom:
T = 1/2 m |(xd, yd) + psid x r|^2 + 1/2 Jg psid^2 + 1/2 J1 |phid|^2 (the thesis's -2 m1 (rho1 - rho2)
coupling terms are m r_x, m r_y for cx = d/m, cy = 0); generalised forces Q = (F, r x F, M1..M4),
(3.124) plus gravity's in-plane force F at the centre of mass on a slope; four nonholonomic constraints
A(q) qd = 0: the general-delta constraints (3.78), (3.82), (3.85), (3.88) divided by sin(delta_i). Their
signs are those of the coefficients f_a^b of (3.131)-(3.137), which at 45 deg are (3.125)-(3.127) and
MINUS (3.128): (3.137) is read off -(3.128) (a sign slip in the thesis, harmless for the motion, it only
flips lambda_4).
Each evaluation solves the KKT system

    [ M(q)  -A^T ] [ qdd    ]   [ Q - h(q, qd) ]
    [ A(q)   0   ] [ lambda ] = [ -Adot qd     ]

for the accelerations and the multipliers lambda_1..4 (the thesis's lambda_b of (3.138)-(3.151):
J1 phidd_1 = M1 + R lambda_1, J1 phidd_i = M_i - R lambda_i for i = 2, 3, 4, (3.145)-(3.151)).

State: (q, qd) with world-frame velocities, 14 numbers.
"""

from __future__ import annotations

import numpy as np

from .losses import effective_moments
from .model_base import Array, Model
from .params import MassProperties, Slope, VehicleParams
from .state import VehicleState
from .suggested import body_mass_matrix


class SuggestedKKTModel(Model):
    """Multiplier form of the suggested model: an 11x11 linear solve per right-hand-side evaluation."""

    name = 'suggested_kkt'
    size = 14
    has_multipliers = True

    def __init__(self, params: VehicleParams, mass_properties: MassProperties | None = None,
                 slope: Slope | None = None) -> None:
        super().__init__(params, mass_properties, slope)
        mp = self.mass_properties
        self.m = mp.mass
        self.d, self.e = mp.first_moment  # m cx, m cy
        self.jc = mp.yaw_inertia_at_origin
        self.j1 = mp.wheel_inertia
        # Row i of the constraints: sigma_i (R phid_i - J_i . Rot(psi)^T (xd, yd, psid)) = 0, with
        # sigma = (+1, -1, -1, -1) reproducing the thesis's f_a^b of (3.131)-(3.137).
        self.sigma = np.array([1.0, -1.0, -1.0, -1.0])
        self.inverse_body_mass = np.linalg.inv(body_mass_matrix(params, mp))
        # the psi-independent part of the KKT matrix, for the single-state fast path of _solve
        template = np.zeros((11, 11))
        template[:7, :7] = self.mass_matrix(0.0)
        template[:3, :3] = np.diag([self.m, self.m, self.jc])
        template[7:, 3:7] = np.diag(self.sigma * self.radius)
        template[3:7, 7:] = -template[7:, 3:7].T
        self._template = template
        self._signed_jacobian = self.sigma[:, None] * self.jacobian

    def pack(self, state: VehicleState) -> Array:
        c, s = np.cos(state.psi), np.sin(state.psi)
        xd = c * state.vx - s * state.vy
        yd = s * state.vx + c * state.vy
        phid = self.jacobian @ state.twist / self.radius
        return np.concatenate([[state.x, state.y, state.psi], state.wheel_angles,
                               [xd, yd, state.wz], phid])

    def first_moment(self, psi: Array) -> tuple[Array, Array]:
        """m r = m Rot(psi) (cx, cy): the centre of mass's offset from base_link in odom, times m."""
        c, s = np.cos(psi), np.sin(psi)
        return c * self.d - s * self.e, s * self.d + c * self.e

    def generalized_gravity(self, psi: Array) -> Array:
        """Q of gravity on (x, y, psi): (Fx, Fy, r x F), shape (..., 3); zero on flat ground."""
        fx, fy = self.downhill_force
        mrx, mry = self.first_moment(np.asarray(psi, dtype=float))
        return np.stack(np.broadcast_arrays(fx, fy, (mrx * fy - mry * fx) / self.m), axis=-1)

    def mass_matrix(self, psi: Array) -> Array:
        """M(q) of (3.102): (..., 7, 7)."""
        psi = np.asarray(psi, dtype=float)
        mrx, mry = self.first_moment(psi)
        out = np.zeros((*psi.shape, 7, 7))
        out[..., 0, 0] = out[..., 1, 1] = self.m
        out[..., 2, 2] = self.jc
        out[..., 0, 2] = out[..., 2, 0] = -mry  # (3.103): 2 m1 (rho1 - rho2) sin(psi)
        out[..., 1, 2] = out[..., 2, 1] = mrx   # (3.106): 2 m1 (rho2 - rho1) cos(psi)
        idx = np.arange(3, 7)
        out[..., idx, idx] = self.j1
        return out

    def constraint_matrix(self, psi: Array) -> Array:
        """A(q) (..., 4, 7) of (3.125)-(3.128), general delta."""
        psi = np.asarray(psi, dtype=float)
        c, s = np.cos(psi), np.sin(psi)
        rot_t = np.zeros((*psi.shape, 3, 3))  # world (xd, yd, psid) -> body (vx, vy, wz), (3.77)
        rot_t[..., 0, 0] = c
        rot_t[..., 0, 1] = s
        rot_t[..., 1, 0] = -s
        rot_t[..., 1, 1] = c
        rot_t[..., 2, 2] = 1.0
        out = np.zeros((*psi.shape, 4, 7))
        out[..., :, :3] = -self.sigma[:, None] * (self.jacobian @ rot_t)
        idx = np.arange(4)
        out[..., idx, 3 + idx] = self.sigma * self.radius
        return out

    def _solve_one(self, y: Array, moments: Array) -> tuple[Array, Array]:
        """_solve for one state: the same KKT system, filled into a preassembled 11x11 matrix."""
        psi, xd, yd, psid = float(y[2]), float(y[7]), float(y[8]), float(y[9])
        c, s = np.cos(psi), np.sin(psi)
        vx, vy = c * xd + s * yd, c * yd - s * xd
        kkt = self._template.copy()
        mrx, mry = self.first_moment(psi)
        kkt[0, 2] = kkt[2, 0] = -mry
        kkt[1, 2] = kkt[2, 1] = mrx
        rot_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        a_xyz = -self._signed_jacobian @ rot_t
        kkt[7:, :3] = a_xyz
        kkt[:3, 7:] = -a_xyz.T
        rhs = np.empty(11)
        fx, fy = self.downhill_force
        rhs[0] = mrx * psid**2 + fx
        rhs[1] = mry * psid**2 + fy
        rhs[2] = (mrx * fy - mry * fx) / self.m
        rhs[3:7] = effective_moments(self.params, np.asarray(moments, dtype=float), y[10:14])
        rhs[7:] = self._signed_jacobian @ np.array([psid * vy, -psid * vx, 0.0])
        sol = np.linalg.solve(kkt, rhs)
        return sol[:7], sol[7:]

    def _solve(self, y: Array, moments: Array) -> tuple[Array, Array]:
        if y.ndim == 1:
            return self._solve_one(y, moments)
        psi = y[..., 2]
        qd = y[..., 7:14]
        xd, yd, psid = qd[..., 0], qd[..., 1], qd[..., 2]
        c, s = np.cos(psi), np.sin(psi)
        vx = c * xd + s * yd
        vy = -s * xd + c * yd
        mass = self.mass_matrix(psi)
        a = self.constraint_matrix(psi)
        # h(q, qd) = d/dt(dT/dqd) - dT/dq - M qdd, from (3.104), (3.107), (3.110)-(3.111)
        mrx, mry = self.first_moment(psi)
        h = np.zeros((*psi.shape, 7))
        h[..., 0] = -mrx * psid**2
        h[..., 1] = -mry * psid**2
        q_force = np.zeros((*psi.shape, 7))
        q_force[..., :3] = self.generalized_gravity(psi)
        q_force[..., 3:] = effective_moments(self.params, np.asarray(moments, dtype=float), qd[..., 3:])
        # Adot qd = -sigma * J (d/dt Rot^T) (xd, yd, psid) = -sigma * J (psid vy, -psid vx, 0)
        body_rate = np.stack([psid * vy, -psid * vx, np.zeros_like(psid)], axis=-1)
        adot_qd = -self.sigma * (body_rate @ self.jacobian.T)
        kkt = np.zeros((*psi.shape, 11, 11))
        kkt[..., :7, :7] = mass
        kkt[..., :7, 7:] = -np.swapaxes(a, -1, -2)
        kkt[..., 7:, :7] = a
        rhs = np.concatenate([q_force - h, -adot_qd], axis=-1)
        sol = np.linalg.solve(kkt, rhs[..., None])[..., 0]
        return sol[..., :7], sol[..., 7:]

    def derivative(self, y: Array, moments: Array) -> Array:
        qdd, _ = self._solve(y, moments)
        return np.concatenate([y[..., 7:14], qdd], axis=-1)

    def multipliers(self, y: Array, moments: Array) -> Array:
        return self._solve(y, moments)[1]

    def outputs(self, y: Array) -> dict[str, Array]:
        psi = y[..., 2]
        c, s = np.cos(psi), np.sin(psi)
        xd, yd = y[..., 7], y[..., 8]
        return {'x': y[..., 0], 'y': y[..., 1], 'psi': psi, 'vx': c * xd + s * yd,
                'vy': -s * xd + c * yd, 'wz': y[..., 9], 'wheel_angles': y[..., 3:7],
                'wheel_speeds': y[..., 10:14]}

    def kinetic_energy(self, y: Array) -> Array:
        """(3.102) in q coordinates."""
        qd = y[..., 7:14]
        return 0.5 * np.einsum('...i,...ij,...j->...', qd, self.mass_matrix(y[..., 2]), qd)

    def admissible_basis(self, psi: Array) -> Array:
        """S(q) (..., 7, 3) with qd = S xi for every twist xi: the null space of A(q)."""
        psi = np.asarray(psi, dtype=float)
        c, s = np.cos(psi), np.sin(psi)
        out = np.zeros((*psi.shape, 7, 3))
        out[..., 0, 0] = c
        out[..., 0, 1] = -s
        out[..., 1, 0] = s
        out[..., 1, 1] = c
        out[..., 2, 2] = 1.0
        out[..., 3:, :] = self.jacobian / self.radius
        return out

    def project(self, y: Array) -> Array:
        """Velocities projected onto the constraints in the kinetic-energy metric.

        qd <- S (S^T M S)^-1 S^T M qd, with S^T M S the constant body mass matrix. RK4 keeps the
        constraints only to O(dt^5) per step (they enter at acceleration level); this removes the
        drift so the residual stays at round-off. Positions need nothing (no holonomic constraint).
        """
        psi = y[..., 2]
        basis = self.admissible_basis(psi)
        momentum = np.einsum('...ij,...j->...i', self.mass_matrix(psi), y[..., 7:14])
        twist = np.einsum('ij,...kj,...k->...i', self.inverse_body_mass, basis, momentum)
        out = np.array(y, dtype=float, copy=True)
        out[..., 7:14] = np.einsum('...ij,...j->...i', basis, twist)
        return out

    def finish_step(self, y: Array) -> Array:
        return self.project(y)

    def constraint_residual(self, y: Array) -> Array:
        """A(q) qd (..., 4), zero on the constraint manifold (m/s)."""
        return np.einsum('...ij,...j->...i', self.constraint_matrix(y[..., 2]), y[..., 7:14])
