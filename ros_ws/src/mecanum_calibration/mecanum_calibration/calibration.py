"""From the fitted regressor parameters to sim_node's parameters, with standard errors.

sim_node's names: ``mass``, ``com_x``, ``com_y``, ``yaw_inertia`` (about the centre of mass),
``wheel_inertia``, ``viscous_friction`` and ``dry_friction`` (4 values each, FL FR RL RR),
``motor_stall_torque`` (G_u) and ``motor_damping`` (G_e). Standard errors of the derived ones
(com = first moment / mass, yaw inertia moved to the centre of mass) by the delta method.

A duty run determines b_i = G_e + D_i per wheel, not the split. Given the motor damping (a
data-sheet or a moment-mode value), D_i = b_i - G_e; otherwise the part common to the four wheels
is put into the motor (G_e = min b_i, the smallest D_i becomes 0) and the output says that the
split is assumed, not measured. Any split simulates a duty or speed run the same way.

A value is "determined" when no near-dependence of the regressor touches it and its standard
error is within ``factor * max(REL_TOL |value|, ABS_TOL)``, and it is physical (inertias and mass positive,
frictions not negative). Only determined values are written; the others are listed with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .identify import Fit
from .regressor import MOTOR_GAIN, WHEELS

# Largest standard error a determined value may have: max(REL_TOL |value|, ABS_TOL), both times
# the caller's factor. Mass properties and motor gains to 2 % (so 3 sigma stays within a few
# percent), the centre of mass to 3 mm (3 sigma within a centimetre), frictions to 25 % or 5 mN m.
REL_TOL = {'mass': 0.02, 'yaw_inertia': 0.02, 'motor_stall_torque': 0.02, 'motor_damping': 0.02,
           'wheel_inertia': 0.25, 'viscous_friction': 0.25, 'dry_friction': 0.25}
ABS_TOL = {'com_x': 0.003, 'com_y': 0.003, 'viscous_friction': 0.005, 'dry_friction': 0.005}
MUST_BE_POSITIVE = ('mass', 'yaw_inertia', 'motor_stall_torque')
MUST_NOT_BE_NEGATIVE = ('wheel_inertia', 'viscous_friction', 'dry_friction', 'motor_damping')


@dataclass(frozen=True)
class Estimate:
    name: str                 # sim_node's parameter, with [i] for a wheel of a 4-list
    value: float
    std_error: float
    determined: bool
    reason: str = ''          # why not determined; or a remark (assumed split)


def _base(name: str) -> str:
    return name.split('[')[0]


def _outputs(kind: str, motor_damping: float | None) -> dict[str, Callable[[dict[str, float]], float]]:
    """sim_node parameter -> function of the fitted parameters."""
    out: dict[str, Callable[[dict[str, float]], float]] = {
        'mass': lambda p: p['mass'],
        'com_x': lambda p: p['first_moment_x'] / p['mass'],
        'com_y': lambda p: p['first_moment_y'] / p['mass'],
        'yaw_inertia': lambda p: p['yaw_inertia_origin']
        - (p['first_moment_x'] ** 2 + p['first_moment_y'] ** 2) / p['mass'],
        'wheel_inertia': lambda p: p['wheel_inertia'],
    }

    def emf(p: dict[str, float]) -> float:
        if kind != 'duty':
            return 0.0
        return motor_damping if motor_damping is not None else min(p[f'damping_{w}'] for w in WHEELS)

    for i, wheel in enumerate(WHEELS):
        out[f'viscous_friction[{i}]'] = lambda p, w=wheel: p[f'damping_{w}'] - emf(p)
    for i, wheel in enumerate(WHEELS):
        out[f'dry_friction[{i}]'] = lambda p, w=wheel: p[f'dry_friction_{w}']
    if kind == 'duty':
        out['motor_stall_torque'] = lambda p: p[MOTOR_GAIN]
        out['motor_damping'] = emf
    return out


def _jacobian(function: Callable[[dict[str, float]], float], names: tuple[str, ...],
              point: dict[str, float]) -> NDArray[np.float64]:
    gradient = np.zeros(len(names))
    for i, name in enumerate(names):
        step = 1e-6 * max(abs(point[name]), 1e-3)
        up, down = dict(point), dict(point)
        up[name] += step
        down[name] -= step
        gradient[i] = (function(up) - function(down)) / (2.0 * step)
    return gradient


def estimates(fit: Fit, motor_damping: float | None = None, factor: float = 1.0) -> list[Estimate]:
    """sim_node's parameters from ``fit`` (see the module docstring)."""
    kind = 'duty' if MOTOR_GAIN in fit.names or MOTOR_GAIN in fit.known else 'effort'
    point = {n: float(v) for n, v in zip(fit.names, fit.values, strict=True)} | fit.known
    result = []
    for name, function in _outputs(kind, motor_damping).items():
        value = function(point)
        gradient = _jacobian(function, fit.names, point)
        std_error = float(math.sqrt(max(gradient @ fit.covariance @ gradient, 0.0)))
        touched = [n for n, g in zip(fit.names, gradient, strict=True) if g != 0.0 and n in fit.undetermined]
        base = _base(name)
        reason = ''
        if touched:
            reason = f'{touched[0]}: {fit.undetermined[touched[0]]}'
        elif not math.isfinite(value) or std_error > factor * max(REL_TOL.get(base, 0.0) * abs(value),
                                                                  ABS_TOL.get(base, 0.0)):
            reason = (f'standard error {std_error:.3g} too large for the value {value:.4g}: '
                      'too little excitation')
        elif ((base in MUST_BE_POSITIVE and value <= 0.0)
              or (base in MUST_NOT_BE_NEGATIVE and value < -2.0 * std_error)):
            reason = f'identified value {value:.4g} is not physical'
        remark = ''
        if kind == 'duty' and motor_damping is None and base in ('motor_damping', 'viscous_friction'):
            remark = 'split of G_e + D_i assumed (G_e = the smallest per-wheel sum), not measured'
        result.append(Estimate(name, value, std_error, not reason, reason or remark))
    return result


def sim_parameters(found: list[Estimate]) -> dict[str, float | list[float]]:
    """The determined values as sim_node parameters; a 4-list only when all four are determined."""
    params: dict[str, float | list[float]] = {}
    groups: dict[str, list[Estimate]] = {}
    for estimate in found:
        groups.setdefault(_base(estimate.name), []).append(estimate)
    for base, members in groups.items():
        if not all(e.determined for e in members):
            continue
        values = [max(0.0, e.value) if base in MUST_NOT_BE_NEGATIVE else e.value for e in members]
        params[base] = [float(v) for v in values] if len(members) == 4 else float(values[0])
    return params
