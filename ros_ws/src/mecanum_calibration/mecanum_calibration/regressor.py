"""The suggested model (Maggi form) written as a regressor that is linear in the parameters.

In the body twist xi = (vx, vy, wz) of base_link the suggested model reads (see
mecanum_dynamics_sim.suggested)

    Mb xid + C(xi) + (J1 / R^2) J^T J xid = J^T M / R,
    Mb = [[m, 0, -dy], [0, m, dx], [-dy, dx, Jo]],   (dx, dy) = m (com_x, com_y),
    C  = (-wz py, wz px, vx py - vy px),             (px, py) = (m vx - dy wz, m vy + dx wz),

with Jo the yaw inertia about base_link's origin, J the 4x3 roller-constraint matrix
(R phid = J xi) and M the four wheel moments. The wheel moment of the motor model with the bearing
losses of (3.200)-(3.202) is M_i = G_u u_i - (G_e + D_i) phid_i - fc_i sgn(phid_i) for a duty u_i,
or M_i = tau_i - D_i phid_i - fc_i sgn(phid_i) for a commanded moment tau_i. Every term is a
parameter times a known signal, so each sample gives three equations Phi theta = rhs (x, y and yaw
rows). No heading appears on flat ground: the body-frame equations need wheel data only, the twist
coming from the wheel speeds through the kinematics (no slip).

Back-EMF damping G_e and viscous friction D_i multiply the same wheel speed: a duty run determines
their sum b_i = G_e + D_i per wheel (``damping_*``), a moment run D_i alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mecanum_kinematics import MecanumGeometry

from .signals import lowpass

InputKind = Literal['duty', 'effort']
WHEELS = ('FL', 'FR', 'RL', 'RR')
BODY = ('mass', 'first_moment_x', 'first_moment_y', 'yaw_inertia_origin', 'wheel_inertia')
MOTOR_GAIN = 'motor_gain'


def parameter_names(kind: InputKind) -> tuple[str, ...]:
    """theta's names: body terms, per-wheel speed damping and dry friction, then the motor gain."""
    wheels = tuple(f'damping_{w}' for w in WHEELS) + tuple(f'dry_friction_{w}' for w in WHEELS)
    return BODY + wheels + ((MOTOR_GAIN,) if kind == 'duty' else ())


@dataclass(frozen=True)
class Signals:
    """A run's filtered signals on a uniform grid (samples N, wheels 4)."""

    rate: float                      # Hz
    cutoff: float                    # Hz, the low-pass of angles, input and sign columns
    speeds: NDArray[np.float64]      # wheel speeds, rad/s
    accels: NDArray[np.float64]      # wheel accelerations, rad/s^2
    inputs: NDArray[np.float64]      # duty or moments (N m), low-passed as the angles
    kind: InputKind


def regressor(signals: Signals, geometry: MecanumGeometry) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(Phi, rhs) of shapes (N, 3, P) and (N, 3): Phi[k] @ theta = rhs[k] at every sample k."""
    jac, radius = geometry.jacobian, geometry.wheel_radius
    twist = signals.speeds @ np.linalg.pinv(jac).T * radius   # no slip: xi = R J^+ phid
    rate = signals.accels @ np.linalg.pinv(jac).T * radius
    vx, vy, wz = twist.T
    ax, ay, az = rate.T
    zero = np.zeros_like(vx)
    body = [
        np.stack([ax - wz * vy, ay + wz * vx, zero], axis=-1),        # m
        np.stack([-wz * wz, az, ay + vx * wz], axis=-1),              # m com_x
        np.stack([-az, -wz * wz, -ax + vy * wz], axis=-1),            # m com_y
        np.stack([zero, zero, az], axis=-1),                          # Jo
        rate @ (jac.T @ jac).T / radius**2,                           # J1
    ]
    # a sign column is a step at each reversal: low-pass it like the angles (parallel filtering)
    signs = lowpass(np.sign(signals.speeds), signals.cutoff, signals.rate)
    damping = [signals.speeds[:, i, None] * jac[i] / radius for i in range(4)]
    dry = [signs[:, i, None] * jac[i] / radius for i in range(4)]
    drive = signals.inputs @ jac / radius                              # J^T u / R
    columns = body + damping + dry
    if signals.kind == 'duty':
        columns.append(-drive)
        rhs = np.zeros_like(drive)
    else:
        rhs = drive
    return np.stack(columns, axis=-1), rhs
