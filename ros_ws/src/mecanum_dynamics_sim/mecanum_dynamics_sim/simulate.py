"""Open-loop simulation of the four-wheeled models from given wheel moments.

    traj = simulate(VehicleParams(), thesis_ramp([0.9, 0.9, 0.9, 0.9]), duration=8.0)
    traj.x[-1], traj.psi[-1], traj.wheel_speeds[-1]

Torques are either a callable t -> (4,) (sampled at the RK4 stage times, or wherever the adaptive
solver asks) or an array (N, 4) / (N - 1, 4) of moments held over each step of dt (zero-order hold,
the way a controller applies them). Outputs are sampled every dt.
"""

from __future__ import annotations

import itertools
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
from .params import MassProperties, Slope, VehicleParams, WheelchairParams
from .state import VehicleState
from .wheelchair import simulate_wheelchair

Array = NDArray[np.float64]
TorqueInput = Callable[[float], ArrayLike] | ArrayLike

ADAPTIVE_RTOL = 1e-12
ADAPTIVE_ATOL = 1e-12


@dataclass(frozen=True)
class ThesisRamp:
    """The driving moment of Fig. 4.1: linear from 0 to ``moments`` in ``ramp_time`` s, then held.

    Callable with a scalar time (returns (4,)) or an array of times (returns (N, 4)).
    """

    moments: tuple[float, ...]
    ramp_time: float = 2.0

    def __call__(self, t: ArrayLike) -> Array:
        times = np.asarray(t, dtype=float)
        scale = np.clip(times / self.ramp_time, 0.0, 1.0) if self.ramp_time > 0 else np.ones_like(times)
        return scale[..., None] * np.asarray(self.moments)


def thesis_ramp(moments: ArrayLike, ramp_time: float = 2.0) -> ThesisRamp:
    """Fig. 4.1's moment profile: 4 wheel moments (N m, FL FR RL RR), or 2 for the wheelchair."""
    values = np.asarray(moments, dtype=float).reshape(-1)
    if values.shape not in ((4,), (2,)) or not np.all(np.isfinite(values)):
        raise ValueError(f'moments must be 4 (or 2) finite numbers (N m), got {moments!r}')
    if not (math.isfinite(ramp_time) and ramp_time >= 0.0):
        raise ValueError(f'ramp_time must be a non-negative number of seconds, got {ramp_time!r}')
    return ThesisRamp(tuple(values.tolist()), float(ramp_time))  # type: ignore[arg-type]


@dataclass
class _Samples:
    """What every recorded run holds: times, pose of C (psi unwrapped), body twist, wheels, energy."""

    t: Array
    x: Array
    y: Array
    psi: Array
    vx: Array
    vy: Array
    wz: Array
    wheel_angles: Array
    wheel_speeds: Array
    kinetic_energy: Array
    work: Array


@dataclass
class Trajectory(_Samples):
    """Samples every dt: pose of base_link (psi unwrapped), body twist, wheels, moments and energy.

    ``work`` is the integral of sum(M_i phid_i) of the applied moments and ``dissipated`` that of
    the bearing losses (both from t[0]); without losses the change of kinetic_energy +
    potential_energy (m g h of the centre of mass on a slope, 0 on flat ground) equals work.
    ``lambdas`` are the constraint multipliers (N, 4) of ``suggested_kkt`` (None for other models).
    """

    model: str = ''
    params: VehicleParams | None = None
    torques: Array | None = None
    dissipated: Array | None = None
    lambdas: Array | None = None
    raw: Array | None = field(default=None, repr=False)
    potential_energy: Array | None = None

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
    # samples: the N + 1 moments given, or the N held ones with the last repeated at the end
    samples = array.copy() if array.shape[0] == steps + 1 else np.vstack([array, array[-1:]])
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
                lost_moments = moments[i] - effective_moments(params, moments[i], speeds)
                loss += weights[i] * float(lost_moments @ speeds)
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
        for a, b in itertools.pairwise(bounds):
            value = held[a].copy()
            segment = solve(rhs_for(lambda _t, v=value: v), z, (times[a], times[b]), times[a:b + 1])
            # re-project the multiplier model at piece ends, exactly as after an RK4 step
            segment[-1, :size] = model.finish_step(segment[-1, :size])
            pieces.append(segment[1:])
            z = segment[-1]
        out = np.vstack(pieces)
    return out[:, :size], out[:, size], out[:, size + 1]


def simulate(params: VehicleParams, torques: TorqueInput, duration: float, model: str = 'suggested',
             dt: float = 1e-3, method: str = 'rk4', initial_state: VehicleState | None = None, *,
             slope: Slope | None = None, mass_properties: MassProperties | None = None) -> Trajectory:
    """Simulate one vehicle for ``duration`` s; samples every ``dt``.

    ``slope``: the inclined plane (default flat); ``mass_properties``: instead of the parameters'.

    ``method``: "rk4" (classical Runge-Kutta, fixed step dt, deterministic) or "adaptive" (scipy
    solve_ivp DOP853 with rtol = atol = 1e-12, output at the same samples).
    ``model="wheelchair"`` with WheelchairParams and 2 moments runs the two-wheeled model of
    sec. 3.2 instead (see ``wheelchair.simulate_wheelchair``; initial_state is its 7-vector there).
    """
    if model == 'wheelchair' or isinstance(params, WheelchairParams):
        if model != 'wheelchair' or not isinstance(params, WheelchairParams):
            raise ValueError('the wheelchair model needs WheelchairParams and model="wheelchair"')
        if mass_properties is not None:
            raise ValueError('the wheelchair model takes its masses from WheelchairParams')
        return simulate_wheelchair(params, torques, duration, dt=dt, method=method,  # type: ignore[return-value]
                                   initial_state=initial_state, slope=slope)  # type: ignore[arg-type]
    dynamics = make_model(params, model, mass_properties, slope)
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
        raw=states, potential_energy=dynamics.potential_energy(states))


@dataclass
class BatchTrajectory(_Samples):
    """Recorded samples of a batch run: arrays (K,) for t and (K, n) / (K, n, 4) per vehicle."""


_EXACT_HEADING_EVERY = 32  # steps between exact cos/sin of the heading in simulate_batch
_SMALL_ANGLE = 0.25  # rad: below it the Taylor series of _rotated is exact to < 1e-16


def _rotated(c: Array, s: Array, angle: Array) -> tuple[Array, Array]:
    """cos and sin of (heading + angle) from those of the heading, for small per-stage angles.

    numpy's cos/sin of 10 000 headings cost 100 times a multiplication; the stage increments
    (wz dt <= 0.25 rad) only need their Taylor series (truncation < 3e-17 there).
    """
    largest = np.max(np.abs(angle), initial=0.0)
    a2 = angle * angle
    if largest > _SMALL_ANGLE:
        cd, sd = np.cos(angle), np.sin(angle)
    elif largest < 0.02:  # next terms below 1e-18
        cd = 1.0 - a2 * (0.5 - a2 * (1.0 / 24 - a2 * (1.0 / 720)))
        sd = angle * (1.0 - a2 * (1.0 / 6 - a2 * (1.0 / 120 - a2 * (1.0 / 5040))))
    else:
        cd = 1.0 - a2 * (0.5 - a2 * (1.0 / 24 - a2 * (1.0 / 720 - a2 * (1.0 / 40320 - a2 * (
            1.0 / 3628800 - a2 / 479001600)))))
        sd = angle * (1.0 - a2 * (1.0 / 6 - a2 * (1.0 / 120 - a2 * (1.0 / 5040 - a2 * (
            1.0 / 362880 - a2 / 39916800)))))
    return c * cd - s * sd, s * cd + c * sd


class _BatchConstants:
    """The Maggi-form constants of n vehicles, shared (one parameter set) or per vehicle (n, ...)."""

    def __init__(self, params: VehicleParams | list[VehicleParams], n: int) -> None:
        if isinstance(params, VehicleParams):
            models = [make_model(params, 'suggested')]
        else:
            models = [make_model(p, 'suggested') for p in params]
            if len(models) != n:
                raise ValueError(f'{len(models)} parameter sets for {n} vehicles')
        if any(m.params.has_losses for m in models):
            raise ValueError('simulate_batch does not model bearing losses; use simulate()')

        def stack(values: list[Array]) -> Array:
            return values[0] if len(values) == 1 else np.stack(values)

        # body force J^T M / R: (4, 3) shared or (n, 4, 3)
        self.wheel_rates = stack([m.wheel_rates for m in models])       # phid = (J/R) xi
        inverse = stack([m.inverse_mass for m in models])
        self.inv = [inverse[..., i, j] for i in range(3) for j in range(3)]
        self.m = stack([np.asarray(m.m) for m in models])
        self.d = stack([np.asarray(m.d) for m in models])
        self.e = stack([np.asarray(m.e) for m in models])  # m cy: zero unless the mass sits aside
        self.mass_matrix = stack([m.mass_matrix for m in models])
        self.shared = len(models) == 1

    def body_force(self, moments: Array) -> Array:
        """J^T M / R, (n, 3), from moments (n, 4)."""
        if self.shared:
            return moments @ self.wheel_rates
        return np.einsum('ni,nij->nj', moments, self.wheel_rates)


def simulate_batch(params: VehicleParams | list[VehicleParams],
                   torques: Callable[[float], ArrayLike] | ArrayLike, duration: float,
                   dt: float = 1e-3, initial_states: list[VehicleState] | None = None,
                   record_every: int | None = None) -> BatchTrajectory:
    """Many vehicles at once with the suggested model, RK4, vectorised over the vehicles with numpy.

    ``params``: one VehicleParams for all vehicles or one per vehicle. ``torques``: (n, 4) held for
    the whole run, (steps, n, 4) held over each step, or a callable t -> (n, 4) sampled at the RK4
    stage times. ``record_every``: keep every k-th step (and the last); None keeps only the start
    and the end (a 10 000-vehicle run at 1 kHz would not fit in memory otherwise).
    Same arithmetic as simulate(..., model="suggested", method="rk4") up to round-off.
    """
    steps = _steps_for(duration, dt)
    if callable(torques):
        first = np.asarray(torques(0.0), dtype=float)
        n = first.shape[0] if first.ndim == 2 else -1
        table = None
    else:
        table = np.asarray(torques, dtype=float)
        n = table.shape[-2] if table.ndim in (2, 3) else -1
        if table.ndim == 3 and table.shape[0] != steps:
            raise ValueError(f'per-step torques must have shape ({steps}, n, 4), got {table.shape}')
        if table.shape[-1] != 4 or not np.all(np.isfinite(table)):
            raise ValueError('torques must be finite with 4 wheel moments in the last axis')
    if n <= 0:
        raise ValueError('torques must give moments of shape (n, 4) for n >= 1 vehicles')
    k = _BatchConstants(params, n)
    starts = initial_states if initial_states is not None else [VehicleState()] * n
    if len(starts) != n:
        raise ValueError(f'{len(starts)} initial states for {n} vehicles')
    # struct of arrays: rows x, y, psi, xd, yd, wz, phi1..phi4
    z = np.empty((10, n))
    for j, s in enumerate(starts):
        c, si = math.cos(s.psi), math.sin(s.psi)
        z[:, j] = [s.x, s.y, s.psi, c * s.vx - si * s.vy, si * s.vx + c * s.vy, s.wz, *s.wheel_angles]
    work = np.zeros(n)
    every = steps if record_every is None else int(record_every)
    if every <= 0:
        raise ValueError(f'record_every must be a positive number of steps, got {record_every!r}')
    t0 = 0.0 if initial_states is None else float(starts[0].t)

    def moments_at(step: int, t: float) -> Array:
        if table is None:
            return _checked(np.asarray(torques(t), dtype=float), (n, 4), 'torques(t)')  # type: ignore[operator]
        return table if table.ndim == 2 else table[step]

    i00, i01, i02, i10, i11, i12, i20, i21, i22 = k.inv
    m, d, e = k.m, k.d, k.e
    sideways = bool(np.any(e != 0.0))  # skip the m cy terms (a tenth of the work) when all are 0

    def rates(c, s, u, v, w, f):
        # c, s: cos and sin of the stage heading; f: force row of Mt^-1 J^T M / R, (3, n)
        vx = c * u + s * v
        vy = c * v - s * u
        cx = -w * (m * vy + d * w)
        cy = m * w * vx
        cw = d * w * vx
        if sideways:
            cy = cy - e * w * w
            cw = cw + e * w * vy
        ax = f[0] - (i00 * cx + i01 * cy + i02 * cw)
        ay = f[1] - (i10 * cx + i11 * cy + i12 * cw)
        aw = f[2] - (i20 * cx + i21 * cy + i22 * cw)
        bx = ax - w * vy
        by = ay + w * vx
        return c * bx - s * by, s * bx + c * by, aw, vx, vy

    def forces(moments: Array) -> tuple[Array, Array]:
        body = k.body_force(moments).T  # (3, n)
        f = np.stack([i00 * body[0] + i01 * body[1] + i02 * body[2],
                      i10 * body[0] + i11 * body[1] + i12 * body[2],
                      i20 * body[0] + i21 * body[1] + i22 * body[2]])
        return f, body

    records: list[tuple[float, Array, Array]] = [(t0, z.copy(), work.copy())]
    h = 0.5 * dt
    q = dt / 6.0
    ma = moments_at(0, t0) if steps else None
    constant = table is not None and table.ndim == 2
    if constant:
        fa, ba = forces(table)
    for step in range(steps):
        t = t0 + step * dt
        if table is None:
            mb, mc = moments_at(step, t + h), moments_at(step, t + dt)
        elif not constant:
            ma = mb = mc = moments_at(step, t)
        if constant:
            fb, bb, fc, bc = fa, ba, fa, ba
        else:
            fa, ba = forces(ma)
            fb, bb = (fa, ba) if mb is ma else forces(mb)
            fc, bc = (fa, ba) if mc is ma else forces(mc)
        if step % _EXACT_HEADING_EVERY == 0:  # exact cos/sin now and then; rotations in between
            c, s = np.cos(z[2]), np.sin(z[2])
        u, v, w = z[3], z[4], z[5]
        u1, v1, w1, x1, y1 = rates(c, s, u, v, w, fa)
        u2, v2, w2 = u + h * u1, v + h * v1, w + h * w1
        c2, s2 = _rotated(c, s, h * w)
        u2d, v2d, w2d, x2, y2 = rates(c2, s2, u2, v2, w2, fb)
        u3, v3, w3 = u + h * u2d, v + h * v2d, w + h * w2d
        c3, s3 = _rotated(c, s, h * w2)
        u3d, v3d, w3d, x3, y3 = rates(c3, s3, u3, v3, w3, fb)
        u4, v4, w4 = u + dt * u3d, v + dt * v3d, w + dt * w3d
        c4, s4 = _rotated(c, s, dt * w3)
        u4d, v4d, w4d, x4, y4 = rates(c4, s4, u4, v4, w4, fc)
        # work: sum M.phid = (J^T M / R) . xi at each stage
        work = work + q * (ba[0] * x1 + ba[1] * y1 + ba[2] * w
                           + 2.0 * (bb[0] * (x2 + x3) + bb[1] * (y2 + y3) + bb[2] * (w2 + w3))
                           + bc[0] * x4 + bc[1] * y4 + bc[2] * w4)
        sx = q * (x1 + 2.0 * (x2 + x3) + x4)
        sy = q * (y1 + 2.0 * (y2 + y3) + y4)
        sw = q * (w + 2.0 * (w2 + w3) + w4)
        z[0] += q * (u + 2.0 * (u2 + u3) + u4)
        z[1] += q * (v + 2.0 * (v2 + v3) + v4)
        z[2] += sw
        c, s = _rotated(c, s, sw)
        z[3] += q * (u1 + 2.0 * (u2d + u3d) + u4d)
        z[4] += q * (v1 + 2.0 * (v2d + v3d) + v4d)
        z[5] += q * (w1 + 2.0 * (w2d + w3d) + w4d)
        increments = np.stack([sx, sy, sw])  # (3, n)
        if k.shared:
            z[6:10] += k.wheel_rates @ increments
        else:
            z[6:10] += np.einsum('nij,jn->in', k.wheel_rates, increments)
        if table is None:
            ma = mc
        if (step + 1) % every == 0 or step + 1 == steps:
            records.append((t + dt, z.copy(), work.copy()))
    times = np.array([r[0] for r in records])
    states = np.stack([r[1] for r in records])  # (K, 10, n)
    c, s = np.cos(states[:, 2]), np.sin(states[:, 2])
    vx = c * states[:, 3] + s * states[:, 4]
    vy = c * states[:, 4] - s * states[:, 3]
    wz = states[:, 5]
    xi = np.stack([vx, vy, wz], axis=-1)  # (K, n, 3)
    if k.shared:
        speeds = xi @ k.wheel_rates.T
        energy = 0.5 * np.einsum('kni,ij,knj->kn', xi, k.mass_matrix, xi)
    else:
        speeds = np.einsum('nij,knj->kni', k.wheel_rates, xi)
        energy = 0.5 * np.einsum('kni,nij,knj->kn', xi, k.mass_matrix, xi)
    return BatchTrajectory(t=times, x=states[:, 0], y=states[:, 1], psi=states[:, 2], vx=vx, vy=vy,
                           wz=wz, wheel_angles=np.moveaxis(states[:, 6:10], 1, 2), wheel_speeds=speeds,
                           kinetic_energy=energy, work=np.stack([r[2] for r in records]))
