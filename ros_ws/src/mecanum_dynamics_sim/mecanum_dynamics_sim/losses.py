"""Bearing losses the thesis names and then drops: viscous (3.201) and dry (3.202) friction.

(3.200) subtracts dD/dphid_i + F_R from the driving moment of wheel i. (3.201) prints the
dissipation function D = 1/2 D_phi sum(phid_i^2) itself where its derivative belongs; its
derivative, D_phi * phid_i, is what is subtracted here. Dry friction is fc_i sgn(phid_i) (3.202),
with sgn(0) = 0 (a wheel at rest feels no dry friction: no stiction model).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .params import VehicleParams


def effective_moments(params: VehicleParams, moments: NDArray[np.float64],
                      wheel_speeds: NDArray[np.float64]) -> NDArray[np.float64]:
    """Driving moments minus the bearing losses, (3.200)-(3.202); shapes (..., 4)."""
    if not params.has_losses:
        return moments
    return (moments - np.asarray(params.viscous_friction) * wheel_speeds
            - np.asarray(params.dry_friction) * np.sign(wheel_speeds))
