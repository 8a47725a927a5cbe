"""The two-wheeled wheelchair of sec. 3.2: (3.52)-(3.54) with the rolling constraints (3.16)/(3.17).

Coordinates: the axle midpoint O = (x0, y0), heading psi, wheel angles phi1 (left, at +l) and phi2
(right, at -l); the centre of mass C sits rho ahead of O on the centre line (3.12). The dynamics

    Jyy_bar phidd1 + Jyy_bar (l / R) psidd - m0 rho R psid^2 = M1 + M2               (3.52)
    J_bar psidd + m0 rho psid (l psid + R phid1) = (l / R) (M2 - M1)                 (3.53)
    phidd2 = phidd1 + (2 l / R) psidd                                                  (3.54)

with Jyy_bar = 2 Jyy + m_t R^2, J_bar = Jzz + 2 Jzz_wheel + m0 rho^2 + 2 m1 l^2 + 2 Jyy l^2 / R^2
(the thesis's Jzz_bar + 2 Jyy l^2/R^2) and m_t = m0 + 2 m1. The pose follows (3.16):
x0d = (l psid + R phid1) cos psi, y0d = (l psid + R phid1) sin psi, phid2 = phid1 + 2 l psid / R.

Written in the forward speed v = R phid1 + l psid of O these are (m_t + 2 Jyy/R^2) vd - m0 rho w^2 =
(M1 + M2)/R and J_bar wd + m0 rho v w = l (M2 - M1)/R, which conserve the kinetic energy
T = 1/2 (m_t + 2 Jyy/R^2) v^2 + 1/2 J_bar w^2 up to the work of M1, M2 (checked in the tests).

On a slope gravity's in-plane force F acts at the centre of mass of the whole chair, r_g = (m0 rho /
m_t) ahead of O: its generalised forces are F . e (e the heading) on v and r_g x F on w, i.e. R F . e
more on M1 + M2 and r_g x F more on l (M2 - M1)/R; the wheels take the lateral part.

State: (x0, y0, psi, phi1, phi2, phid1, psid).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from .params import FLAT, Slope, WheelchairParams

Array = NDArray[np.float64]


class WheelchairModel:
    """Right-hand side and energy of (3.52)-(3.54)."""

    size = 7

    def __init__(self, params: WheelchairParams, slope: Slope | None = None) -> None:
        if not isinstance(params, WheelchairParams):
            raise TypeError(f'params must be a WheelchairParams, got {type(params).__name__}')
        self.params = params
        self.slope = FLAT if slope is None else slope
        p = params
        self.downhill_force = self.slope.downhill_force(p.total_mass)
        self.com_ahead = p.m0 * p.rho / p.total_mass  # the whole chair's centre of mass, ahead of O
        self.R, self.l, self.rho, self.m0 = p.wheel_radius, p.half_track, p.rho, p.m0
        self.jyy_bar = 2.0 * p.Jyy + p.total_mass * p.wheel_radius**2
        self.j_bar = (p.Jzz + 2.0 * p.Jzz_wheel + p.m0 * p.rho**2 + 2.0 * p.m1 * p.half_track**2
                      + 2.0 * p.Jyy * p.half_track**2 / p.wheel_radius**2)

    def derivative(self, y: Array, moments: Array) -> Array:
        R, l, rho, m0 = self.R, self.l, self.rho, self.m0
        psi, phid1, psid = y[2], y[5], y[6]
        m1, m2 = float(moments[0]), float(moments[1])
        c, s = math.cos(psi), math.sin(psi)
        fx, fy = self.downhill_force
        pull, turn = R * (fx * c + fy * s), self.com_ahead * (c * fy - s * fx)  # gravity, 0 when flat
        psidd = (l / R * (m2 - m1) + turn - m0 * rho * psid * (l * psid + R * phid1)) / self.j_bar  # (3.53)
        phidd1 = (m1 + m2 + pull + m0 * rho * R * psid**2) / self.jyy_bar - l / R * psidd     # (3.52)
        speed = l * psid + R * phid1                                                       # (3.16)
        phid2 = phid1 + 2.0 * l / R * psid
        return np.array([speed * c, speed * s, psid, phid1, phid2, phidd1, psidd])

    def wheel_speeds(self, y: Array) -> Array:
        return np.stack([y[..., 5], y[..., 5] + 2.0 * self.l / self.R * y[..., 6]], axis=-1)

    def kinetic_energy(self, y: Array) -> Array:
        speed = self.l * y[..., 6] + self.R * y[..., 5]
        return 0.5 * self.jyy_bar / self.R**2 * speed**2 + 0.5 * self.j_bar * y[..., 6] ** 2

    def potential_energy(self, y: Array) -> Array:
        """m_t g h of the chair's centre of mass on the slope (J), zero at the odom origin."""
        psi = y[..., 2]
        return self.slope.potential_energy(self.params.total_mass, y[..., 0] + self.com_ahead * np.cos(psi),
                                           y[..., 1] + self.com_ahead * np.sin(psi))


@dataclass
class WheelchairTrajectory:
    """Samples every dt: axle midpoint O and centre of mass C, heading, wheel angles/speeds, energy."""

    t: Array
    x: Array   # C
    y: Array   # C
    x0: Array  # O, the axle midpoint
    y0: Array
    psi: Array
    speed: Array   # forward speed of O, m/s
    wz: Array
    wheel_angles: Array   # (N, 2) left, right
    wheel_speeds: Array
    torques: Array
    kinetic_energy: Array
    work: Array
    potential_energy: Array | None = None


def simulate_wheelchair(params: WheelchairParams, torques: Callable[[float], ArrayLike] | ArrayLike,
                        duration: float, dt: float = 1e-3, method: str = 'rk4',
                        initial_state: ArrayLike | None = None,
                        slope: Slope | None = None) -> WheelchairTrajectory:
    """Simulate the wheelchair with wheel moments (M1 left, M2 right) in N m.

    ``torques``: callable t -> (2,) or an array (N, 2) / (N - 1, 2) held over each step.
    ``initial_state``: (x0, y0, psi, phi1, phi2, phid1, psid), default at rest at the origin.
    ``slope``: the inclined plane, default flat.
    """
    model = WheelchairModel(params, slope)
    steps = round(duration / dt) if dt > 0 and math.isfinite(duration) and duration >= 0 else -1
    if steps < 0 or abs(steps * dt - duration) > 1e-9 * max(duration, dt):
        raise ValueError(f'duration ({duration}) must be a non-negative whole number of steps dt ({dt})')
    times = dt * np.arange(steps + 1)
    y0 = np.zeros(7) if initial_state is None else np.asarray(initial_state, dtype=float).reshape(7)
    if callable(torques):
        def moment(t: float) -> Array:
            return np.asarray(torques(t), dtype=float).reshape(2)
    else:
        table = np.asarray(torques, dtype=float)
        if table.ndim != 2 or table.shape[1] != 2 or table.shape[0] not in (steps, steps + 1):
            raise ValueError(f'torques must have shape ({steps + 1}, 2), got {table.shape}')

        def moment(t: float) -> Array:
            return table[min(math.floor(t / dt + 1e-9), table.shape[0] - 1)]

    def rhs(t: float, z: Array) -> Array:
        m = moment(t)
        return np.concatenate([model.derivative(z[:7], m), [float(m @ model.wheel_speeds(z[:7]))]])

    z = np.concatenate([y0, [0.0]])
    if method == 'adaptive':
        if not callable(torques):
            raise ValueError('method "adaptive" needs a callable torques(t)')
        sol = solve_ivp(rhs, (0.0, times[-1]), z, method='DOP853', t_eval=times, rtol=1e-12, atol=1e-12)
        out = sol.y.T
    elif method == 'rk4':
        out = np.empty((steps + 1, 8))
        out[0] = z
        for n in range(steps):
            t = times[n]
            # a callable is sampled at the stage times; a table's moment is held over the step
            t_half, t_end = (t + 0.5 * dt, t + dt) if callable(torques) else (t, t)
            k1 = rhs(t, z)
            k2 = rhs(t_half, z + 0.5 * dt * k1)
            k3 = rhs(t_half, z + 0.5 * dt * k2)
            k4 = rhs(t_end, z + dt * k3)
            z = z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            out[n + 1] = z
    else:
        raise ValueError(f'method must be "rk4" or "adaptive", got {method!r}')
    y = out[:, :7]
    rho = params.rho
    return WheelchairTrajectory(
        t=times, x=y[:, 0] + rho * np.cos(y[:, 2]), y=y[:, 1] + rho * np.sin(y[:, 2]), x0=y[:, 0],
        y0=y[:, 1], psi=y[:, 2], speed=params.half_track * y[:, 6] + params.wheel_radius * y[:, 5],
        wz=y[:, 6], wheel_angles=y[:, 3:5], wheel_speeds=model.wheel_speeds(y),
        torques=np.array([moment(t) for t in times]), kinetic_energy=model.kinetic_energy(y),
        work=out[:, 7], potential_energy=model.potential_energy(y))
