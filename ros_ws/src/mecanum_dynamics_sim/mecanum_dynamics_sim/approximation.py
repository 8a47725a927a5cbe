"""The commonly used approximation model of sec. 3.4: pseudo-inverse kinematics and N phidd = M (3.222).

The wheels are taken as the generalised coordinates of a holonomic system (sec. 3.4.2): the body
twist is the least-squares fit of the wheel speeds, xi = R J^+ phid (3.196), and the kinetic energy
(3.203) T = 1/2 m (vx^2 + vy^2) + 1/2 Jc wz^2 + 1/2 J1 |phid|^2 becomes 1/2 phid^T N phid with the
constant matrix N = R^2 J^+T diag(m, m, Jc) J^+ + J1 I. For 45 deg rollers and rho1 = rho2 = rho this
is exactly the thesis's N of (3.222) with H1 = m R^2/8, H2 = Jc R^2 / (16 (l + rho)^2), and
R J^+ phid is (3.199) with l + rho where (3.199) prints 1 + rho (a typo: (3.223) has l + rho).
Jc is (3.171) (for rho1 = rho2 and the thesis's inertias it equals (3.204)); the kinetic coupling of
an off-centre mass is absent from (3.203), so rho1 != rho2 only enters through J.

J is the exact constraint matrix of ``mecanum_kinematics`` ((3.195) prints the same matrix with tan
of the roller angle measured from the wheel plane; at 45 deg both are identical).

Two ways to turn the twist into a path, both offered:
- ``approximation`` (the thesis's, Fig. 4.2 and the "Aprox." curves of ch. 4): the body-frame
  velocities (3.199) integrated straight into x and y, xd = vx, yd = vy, psid = wz.
- ``approximation_rotated``: the body twist rotated into the world frame first,
  xd = vx cos psi - vy sin psi, yd = vx sin psi + vy cos psi (what (3.77) asks for).
They agree whenever psi stays 0 (pure translation).

State: (x, y, psi, phi1..phi4, phid1..phid4).
"""

from __future__ import annotations

import numpy as np

from .losses import effective_moments
from .model_base import Array, Model
from .params import MassProperties, Slope, VehicleParams
from .state import VehicleState


def approximation_inertia(params: VehicleParams, mass_properties: MassProperties | None = None) -> Array:
    """N of (3.222), generalised to any roller angles and rho1 != rho2 as described above (the
    centre of mass's offset from base_link has no kinetic coupling here, as in (3.203))."""
    mp = params.mass_properties if mass_properties is None else mass_properties
    pinv = np.linalg.pinv(params.geometry.jacobian)
    body = np.diag([mp.mass, mp.mass, mp.yaw_inertia_at_origin])
    return params.wheel_radius**2 * pinv.T @ body @ pinv + mp.wheel_inertia * np.eye(4)


class ApproximationModel(Model):
    """N phidd = M (3.222) with the thesis's integration of body velocities straight into x, y."""

    name = 'approximation'
    size = 11
    rotate_twist = False

    def __init__(self, params: VehicleParams, mass_properties: MassProperties | None = None,
                 slope: Slope | None = None) -> None:
        super().__init__(params, mass_properties, slope)
        self.inertia = approximation_inertia(params, self.mass_properties)
        self.inverse_inertia = np.linalg.inv(self.inertia)
        self.twist_from_wheels = params.wheel_radius * np.linalg.pinv(self.jacobian)  # (3.196)

    def pack(self, state: VehicleState) -> Array:
        phid = self.jacobian @ state.twist / self.radius
        return np.concatenate([[state.x, state.y, state.psi], state.wheel_angles, phid])

    def twist(self, y: Array) -> Array:
        return y[..., 7:11] @ self.twist_from_wheels.T

    def derivative(self, y: Array, moments: Array) -> Array:
        phid = y[..., 7:11]
        moments = effective_moments(self.params, np.asarray(moments, dtype=float), phid)
        if self.slope.angle:  # gravity's body force as wheel moments: Q_phi = (R J^+)^T G
            moments = moments + self.gravity_body_force(y[..., 2]) @ self.twist_from_wheels
        phidd = moments @ self.inverse_inertia.T
        xi = phid @ self.twist_from_wheels.T
        vx, vy, wz = xi[..., 0], xi[..., 1], xi[..., 2]
        if self.rotate_twist:
            c, s = np.cos(y[..., 2]), np.sin(y[..., 2])
            pose_rate = np.stack([c * vx - s * vy, s * vx + c * vy, wz], axis=-1)
        else:
            pose_rate = xi
        return np.concatenate([pose_rate, phid, phidd], axis=-1)

    def outputs(self, y: Array) -> dict[str, Array]:
        xi = self.twist(y)
        return {'x': y[..., 0], 'y': y[..., 1], 'psi': y[..., 2], 'vx': xi[..., 0], 'vy': xi[..., 1],
                'wz': xi[..., 2], 'wheel_angles': y[..., 3:7], 'wheel_speeds': y[..., 7:11]}

    def kinetic_energy(self, y: Array) -> Array:
        """(3.205): 1/2 phid^T N phid."""
        phid = y[..., 7:11]
        return 0.5 * np.einsum('...i,ij,...j->...', phid, self.inertia, phid)


class RotatedApproximationModel(ApproximationModel):
    """The same N phidd = M with the body twist rotated into the world frame before integrating."""

    name = 'approximation_rotated'
    rotate_twist = True
