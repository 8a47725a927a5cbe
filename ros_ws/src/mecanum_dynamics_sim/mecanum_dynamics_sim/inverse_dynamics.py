"""Inverse dynamics of the suggested model (the thesis's future work, sec. 6.2).

The suggested model in body velocities xi = (vx, vy, wz) (see ``suggested``) is affine in the
moments:  xid = A M + b(state),  A = Mt^-1 J^T / R  (3 x 4, rank 3),  b = -Mt^-1 C(xi) (+ losses).
Four moments for three degrees of freedom: every M + n with J^T n = 0 gives the same motion (n
squeezes the front wheels against the rear ones), so the wanted acceleration has a one-parameter
family of solutions and the least-norm one, M = A^+ (xid - b), has no component in that null space.

A wanted world-frame acceleration of C, (xdd, ydd, psidd), is turned into body rates first:
(xd, yd) = Rot(psi) (vx, vy) (3.77) differentiates to
(vxd, vyd) = Rot(-psi) (xdd, ydd) + wz (vy, -vx), and wzd = psidd.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import MassProperties, Slope, VehicleParams
from .state import VehicleState
from .suggested import SuggestedModel


def body_acceleration(state: VehicleState, xdd: float, ydd: float, psidd: float) -> NDArray[np.float64]:
    """(vxd, vyd, wzd) for a world-frame acceleration (xdd, ydd) of C and yaw acceleration psidd."""
    c, s = math.cos(state.psi), math.sin(state.psi)
    return np.array([c * xdd + s * ydd + state.wz * state.vy,
                     -s * xdd + c * ydd - state.wz * state.vx,
                     psidd])


class InverseDynamics:
    """Least-norm wheel moments for a wanted acceleration under the suggested model."""

    def __init__(self, params: VehicleParams | None = None, slope: Slope | None = None,
                 mass_properties: MassProperties | None = None) -> None:
        self.params = params if params is not None else VehicleParams()
        self.model = SuggestedModel(self.params, mass_properties, slope)
        self.gain = self.model.force_gain          # A: xid = A M + b
        self.gain_pinv = np.linalg.pinv(self.gain)  # A^+, least norm

    def drift(self, state: VehicleState) -> NDArray[np.float64]:
        """b(state): the body acceleration with zero moments (Euler-Poincare term, bearing losses,
        gravity on a slope)."""
        return self.model.body_acceleration(state.twist, np.zeros(4), state.psi)

    def body_moments(self, state: VehicleState, body_accel: ArrayLike) -> NDArray[np.float64]:
        """Least-norm moments (N m, FL FR RL RR) for body-frame rates (vxd, vyd, wzd) at ``state``."""
        wanted = np.asarray(body_accel, dtype=float).reshape(3)
        if not np.all(np.isfinite(wanted)):
            raise ValueError(f'the wanted acceleration must be finite, got {wanted.tolist()}')
        return self.gain_pinv @ (wanted - self.drift(state))

    def moments(self, state: VehicleState, xdd: float, ydd: float, psidd: float) -> NDArray[np.float64]:
        """Least-norm moments for a world-frame acceleration (xdd, ydd) (m/s^2) and psidd (rad/s^2)."""
        return self.body_moments(state, body_acceleration(state, xdd, ydd, psidd))


def inverse_dynamics(params: VehicleParams, state: VehicleState, xdd: float, ydd: float,
                     psidd: float) -> NDArray[np.float64]:
    """One-shot form of ``InverseDynamics(params).moments(state, xdd, ydd, psidd)``."""
    return InverseDynamics(params).moments(state, xdd, ydd, psidd)
