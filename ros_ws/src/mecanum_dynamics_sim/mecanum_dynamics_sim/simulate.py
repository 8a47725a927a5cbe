"""Open-loop simulation of the four-wheeled models from given wheel moments.

    traj = simulate(VehicleParams(), thesis_ramp([0.9, 0.9, 0.9, 0.9]), duration=8.0)
    traj.x[-1], traj.psi[-1], traj.wheel_speeds[-1]

Torques are either a callable t -> (4,) (sampled at the RK4 stage times, or wherever the adaptive
solver asks) or an array (N, 4) / (N - 1, 4) of moments held over each step of dt (zero-order hold,
the way a controller applies them). Outputs are sampled every dt.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from . import _kernels
from .losses import effective_moments
from .model_base import Model
from .models import make_model
from .params import VehicleParams
from .state import VehicleState

Array = NDArray[np.float64]
TorqueInput = Callable[[float], ArrayLike] | ArrayLike

ADAPTIVE_RTOL = 1e-12
ADAPTIVE_ATOL = 1e-12


@dataclass(frozen=True)
class ThesisRamp:
    """The driving moment of Fig. 4.1: linear from 0 to ``moments`` in ``ramp_time`` s, then held.

    Callable with a scalar time (returns (4,)) or an array of times (returns (N, 4)).
    """

    moments: tuple[float, float, float, float]
    ramp_time: float = 2.0

    def __call__(self, t: ArrayLike) -> Array:
        times = np.asarray(t, dtype=float)
        scale = np.clip(times / self.ramp_time, 0.0, 1.0) if self.ramp_time > 0 else np.ones_like(times)
        return scale[..., None] * np.asarray(self.moments)


def thesis_ramp(moments: ArrayLike, ramp_time: float = 2.0) -> ThesisRamp:
    """Fig. 4.1's moment profile for the four wheels (N m, FL FR RL RR)."""
    values = np.asarray(moments, dtype=float).reshape(-1)
    if values.shape != (4,) or not np.all(np.isfinite(values)):
        raise ValueError(f'moments must be 4 finite numbers (N m), got {moments!r}')
    if not (math.isfinite(ramp_time) and ramp_time >= 0.0):
        raise ValueError(f'ramp_time must be a non-negative number of seconds, got {ramp_time!r}')
    return ThesisRamp(tuple(values.tolist()), float(ramp_time))  # type: ignore[arg-type]


@dataclass
class Trajectory:
    """Samples every dt: pose of C (psi unwrapped), body twist, wheels, moments and energy bookkeeping.

    ``work`` is the integral of sum(M_i phid_i) of the applied moments and ``dissipated`` that of
    the bearing losses (both from t[0]); without losses kinetic_energy - kinetic_energy[0] == work.
    ``lambdas`` are the constraint multipliers (N, 4) of ``suggested_kkt`` (None for other models).
    """

    model: str
    params: VehicleParams
    t: Array
    x: Array
    y: Array
    psi: Array
    vx: Array
    vy: Array
    wz: Array
    wheel_angles: Array
    wheel_speeds: Array
    torques: Array
    kinetic_energy: Array
    work: Array
    dissipated: Array
    lambdas: Array | None = None
    raw: Array = field(default=None, repr=False)  # type: ignore[assignment]

    def state_at(self, index: int) -> VehicleState:
        return VehicleState(t=self.t[index], x=self.x[index], y=self.y[index], psi=self.psi[index],
                            vx=self.vx[index], vy=self.vy[index], wz=self.wz[index],
                            wheel_angles=self.wheel_angles[index], wheel_speeds=self.wheel_speeds[index])

    @property
    def final_state(self) -> VehicleState:
        return self.state_at(-1)


def _steps_for(duration: float, dt: float) -> int:
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt must be a positive number of seconds, got {dt!r}')
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration >= 0.0):
        raise ValueError(f'duration must be a non-negative number of seconds, got {duration!r}')
    steps = round(duration / dt)
    if abs(steps * dt - duration) > 1e-9 * max(duration, dt):
        raise ValueError(f'duration ({duration} s) must be a whole number of steps of dt ({dt} s)')
    return steps


def _checked(values: ArrayLike, shape: tuple[int, ...], what: str) -> Array:
    array = np.asarray(values, dtype=float)
    if array.shape != shape:
        raise ValueError(f'{what} must have shape {shape}, got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{what} must be finite')
    return array


def _sample_callable(torques: Callable[[float], ArrayLike], times: Array) -> Array:
    """torques(t) at every time, vectorised when the callable accepts an array of times."""
    try:
        values = np.asarray(torques(times), dtype=float)  # type: ignore[arg-type]
        if values.shape == (times.size, 4):
            return _checked(values, (times.size, 4), 'torques(t)')
    except Exception:
        pass
    return _checked(np.array([np.asarray(torques(float(t)), dtype=float).reshape(-1) for t in times]),
                    (times.size, 4), 'torques(t)')


def stage_moments(torques: TorqueInput, t0: float, dt: float, steps: int) -> tuple[Array, Array]:
    """Moments at each step's RK4 stage times (steps, 3, 4) and at the samples (steps + 1, 4)."""
    if callable(torques):
        half = _sample_callable(torques, t0 + 0.5 * dt * np.arange(2 * steps + 1))
        samples = half[::2]
        stages = np.stack([half[0:-1:2], half[1::2], half[2::2]], axis=1)
        return stages, samples
    array = np.asarray(torques, dtype=float)
    if array.ndim != 2 or array.shape[1] != 4 or array.shape[0] not in (steps, steps + 1):
        raise ValueError(f'a torque array must have shape ({steps + 1}, 4) or ({steps}, 4) for '
                         f'{steps} steps, got {array.shape}')
    array = _checked(array, array.shape, 'torques')
    held = array[:steps]
    samples = np.vstack([held, array[-1:]]) if array.shape[0] == steps + 1 else np.vstack([held, held[-1:]])
    if steps == 0:
        samples = array[:1]
    return np.repeat(held[:, None, :], 3, axis=1), samples


def _rk4_generic(model: Model, y0: Array, stages: Array, dt: float) -> tuple[Array, Array, Array]:
    """RK4 with moments at the stage times; work and dissipated energy integrated by the same stages."""
    steps = stages.shape[0]
    states = np.empty((steps + 1, y0.size))
    work = np.zeros(steps + 1)
    lost = np.zeros(steps + 1)
    states[0] = y = y0
    weights = (1.0, 2.0, 2.0, 1.0)
    params = model.params
    for n in range(steps):
        ma, mb, mc = stages[n]
        moments = (ma, mb, mb, mc)
        ks = []
        power = loss = 0.0
        stage_y = y
        for i in range(4):
            if i:
                stage_y = y + (dt if i == 3 else 0.5 * dt) * ks[-1]
            ks.append(model.derivative(stage_y, moments[i]))
            speeds = model.outputs(stage_y)['wheel_speeds']
            power += weights[i] * float(moments[i] @ speeds)
            if params.has_losses:
                loss += weights[i] * float((moments[i] - effective_moments(params, moments[i], speeds)) @ speeds)
        y = model.finish_step(y + (dt / 6.0) * (ks[0] + 2.0 * ks[1] + 2.0 * ks[2] + ks[3]))
        states[n + 1] = y
        work[n + 1] = work[n] + dt / 6.0 * power
        lost[n + 1] = lost[n] + dt / 6.0 * loss
    return states, work, lost


def _adaptive(model: Model, y0: Array, torques: TorqueInput, t0: float, dt: float,
              steps: int) -> tuple[Array, Array, Array]:
    """scipy solve_ivp (DOP853, rtol = atol = 1e-12) on the state augmented with work and losses."""
    times = t0 + dt * np.arange(steps + 1)
    params = model.params
    size = y0.size

    def rhs_for(moment_of_t: Callable[[float], Array]) -> Callable[[float, Array], Array]:
        def rhs(t: float, z: Array) -> Array:
            y = z[:size]
            moments = moment_of_t(t)
            speeds = model.outputs(y)['wheel_speeds']
            loss = float((moments - effective_moments(params, moments, speeds)) @ speeds)
            return np.concatenate([model.derivative(y, moments), [float(moments @ speeds), loss]])
        return rhs

    def solve(rhs, z0: Array, span: tuple[float, float], t_eval: Array) -> Array:
        sol = solve_ivp(rhs, span, z0, method='DOP853', t_eval=t_eval, rtol=ADAPTIVE_RTOL,
                        atol=ADAPTIVE_ATOL)
        if not sol.success:
            raise RuntimeError(f'solve_ivp failed: {sol.message}')
        return sol.y.T

    z0 = np.concatenate([y0, [0.0, 0.0]])
    if steps == 0:
        out = z0[None, :]
    elif callable(torques):
        def moment_of_t(t: float) -> Array:
            return _checked(np.asarray(torques(t), dtype=float).reshape(-1), (4,), 'torques(t)')
        out = solve(rhs_for(moment_of_t), z0, (times[0], times[-1]), times)
    else:
        held = stage_moments(torques, t0, dt, steps)[0][:, 0, :]
        # integrate piecewise over runs of equal moments (the input is discontinuous between them)
        change = np.flatnonzero(np.any(np.diff(held, axis=0) != 0.0, axis=1)) + 1
        bounds = [0, *change.tolist(), steps]
        pieces = [z0[None, :]]
        z = z0
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            value = held[a].copy()
            segment = solve(rhs_for(lambda _t, v=value: v), z, (times[a], times[b]), times[a:b + 1])
            # re-project the multiplier model at piece ends, exactly as after an RK4 step
            segment[-1, :size] = model.finish_step(segment[-1, :size])
            pieces.append(segment[1:])
            z = segment[-1]
        out = np.vstack(pieces)
    return out[:, :size], out[:, size], out[:, size + 1]


def simulate(params: VehicleParams, torques: TorqueInput, duration: float, model: str = 'suggested',
             dt: float = 1e-3, method: str = 'rk4',
             initial_state: VehicleState | None = None) -> Trajectory:
    """Simulate one vehicle for ``duration`` s; samples every ``dt``.

    ``method``: "rk4" (classical Runge-Kutta, fixed step dt, deterministic) or "adaptive" (scipy
    solve_ivp DOP853 with rtol = atol = 1e-12, output at the same samples).
    """
    dynamics = make_model(params, model)
    steps = _steps_for(duration, dt)
    start = initial_state if initial_state is not None else VehicleState()
    if not isinstance(start, VehicleState):
        raise TypeError(f'initial_state must be a VehicleState, got {type(start).__name__}')
    t0 = start.t
    y0 = dynamics.pack(start)
    stages, samples = stage_moments(torques, t0, dt, steps)
    if method == 'rk4':
        if dynamics.name == 'suggested' and not params.has_losses:
            states, work = _kernels.rk4_run(dynamics.constants, y0, np.ascontiguousarray(stages), float(dt),
                                            steps)
            lost = np.zeros(steps + 1)
        else:
            states, work, lost = _rk4_generic(dynamics, y0, stages, dt)
    elif method == 'adaptive':
        states, work, lost = _adaptive(dynamics, y0, torques, t0, dt, steps)
    else:
        raise ValueError(f'method must be "rk4" or "adaptive", got {method!r}')
    out = dynamics.outputs(states)
    return Trajectory(
        model=model, params=params, t=t0 + dt * np.arange(steps + 1), x=out['x'].copy(),
        y=out['y'].copy(), psi=out['psi'].copy(), vx=out['vx'], vy=out['vy'], wz=out['wz'].copy(),
        wheel_angles=out['wheel_angles'].copy(), wheel_speeds=out['wheel_speeds'], torques=samples,
        kinetic_energy=dynamics.kinetic_energy(states), work=work, dissipated=lost,
        lambdas=dynamics.multipliers(states, samples) if dynamics.has_multipliers else None,
        raw=states)
