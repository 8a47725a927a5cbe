"""Least-squares identification of the regressor's parameters, with standard errors and an
identifiability check (pure numpy; see ``regressor`` for the model).

Steps:
1. Known quantities (the weighed mass, or a known motor gain) move to the right-hand side. A duty
   run without one is homogeneous: every parameter is known only up to one common scale.
2. Samples are used where the model is linear and the signals are clean: away from the filter's
   edge transients, with every wheel faster than ``min_speed`` (the sign of the dry friction is
   ambiguous near a reversal, and stiction lives there) and, for duty, no motor at its current
   limit |G_u u - G_e phid| >= max_torque. The limit test needs G_u and G_e, so the fit is iterated:
   mark the samples at the limit, fit, mark again with the fitted gains, refit (G_e: the given
   motor damping, else the split the params file will use). The first marking assumes the rated
   motor (``Options.prior_gain``, ``prior_damping``): a fit on saturated samples underestimates
   the gain and would then miss the saturation. Marked samples are widened by a quarter period of
   the cut-off, the main lobe of the filter, which smears a saturated sample over its neighbours.
3. Weighted least squares: each of the three equation rows (N, N, N m) is weighted by its own
   residual standard deviation (from a first pass).
4. Identifiability: with the columns scaled to unit norm, directions with a singular value below
   ``dependence_tol`` of the largest are combinations the data cannot tell apart; the parameters
   with a large share in them are reported by name and the solution is the minimum-norm one on
   the rest. Covariance sigma^2 (Phi^T W Phi)^-1 is inflated by the residuals' integrated
   autocorrelation time: the low-pass makes neighbouring residuals alike, so N rows are worth
   fewer independent ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mecanum_dynamics_sim import MotorParams
from mecanum_kinematics import MecanumGeometry

from .regressor import MOTOR_GAIN, WHEELS, Signals, parameter_names, regressor

DEPENDENCE_TOL = 1e-3   # singular value ratio below which a direction is not determined
SHARE_IN_NULL = 0.3     # |component| of a parameter in such a direction that names it
SATURATION_MARGIN = 0.97  # a moment above this fraction of the limit counts as at the limit
MAX_ITERATIONS = 6


class IdentificationError(ValueError):
    """The run cannot give the parameters asked for (too short, nothing left to fit, ...)."""


@dataclass(frozen=True)
class Options:
    max_torque: float = 0.9       # N m, the driver's current limit (duty runs)
    min_speed: float = 0.1        # rad/s, slower wheels are left out (dry friction's sign)
    prior_gain: float = MotorParams().stall_torque   # N m, G_u for the first limit test
    prior_damping: float = MotorParams().damping     # N m s/rad, G_e for the first limit test
    motor_damping: float | None = None  # N m s/rad, G_e if known (else the smallest b_i)
    edge_periods: float = 2.0     # filter periods trimmed at both ends


@dataclass
class Fit:
    """theta over ``names`` with its covariance; ``undetermined`` maps a name to the reason."""

    names: tuple[str, ...]
    values: NDArray[np.float64]
    covariance: NDArray[np.float64]
    known: dict[str, float]
    samples_used: int
    samples_total: int
    excluded_at_limit: int
    excluded_slow: int
    excluded_edges: int
    residual_rms: NDArray[np.float64]     # per equation row (N, N, N m)
    condition: float
    undetermined: dict[str, str] = field(default_factory=dict)

    def value(self, name: str) -> float:
        if name in self.known:
            return self.known[name]
        return float(self.values[self.names.index(name)])

    def std_error(self, name: str) -> float:
        if name in self.known:
            return 0.0
        i = self.names.index(name)
        return float(math.sqrt(max(self.covariance[i, i], 0.0)))


def _dilate(mask: NDArray[np.bool_], reach: int) -> NDArray[np.bool_]:
    if reach <= 0 or not mask.any():
        return mask
    kernel = np.ones(2 * reach + 1)
    return np.convolve(mask.astype(float), kernel, mode='same') > 0.0


def _autocorrelation_time(residuals: NDArray[np.float64]) -> float:
    """1 + 2 sum of the residuals' autocorrelations up to where they first drop below 0.05."""
    centred = residuals - residuals.mean()
    spectrum = np.fft.rfft(centred, n=2 * len(centred))
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:len(centred)]
    if not acf[0] > 0.0:
        return 1.0
    acf = acf / acf[0]
    below = np.flatnonzero(acf < 0.05)
    end = int(below[0]) if below.size else len(acf)
    return float(max(1.0, 1.0 + 2.0 * acf[1:end].sum()))


@dataclass(frozen=True)
class _Solution:
    values: NDArray[np.float64]
    covariance: NDArray[np.float64]
    residual_rms: NDArray[np.float64]
    condition: float
    dependent: dict[str, str]


def _solve(phi: NDArray[np.float64], rhs: NDArray[np.float64], names: tuple[str, ...],
           row_scale: NDArray[np.float64]) -> _Solution:
    """Weighted, column-scaled, rank-aware least squares on rows (n, 3, P) / (n, 3)."""
    weighted = phi * (1.0 / row_scale)[None, :, None]
    target = rhs / row_scale[None, :]
    a = weighted.reshape(-1, phi.shape[-1])
    b = target.reshape(-1)
    norms = np.linalg.norm(a, axis=0)
    norms = np.where(norms > 0.0, norms, 1.0)
    u, s, vt = np.linalg.svd(a / norms, full_matrices=False)
    keep = s > DEPENDENCE_TOL * s[0]
    dependent: dict[str, str] = {}
    for k in np.flatnonzero(~keep):
        involved = [names[i] for i in np.flatnonzero(np.abs(vt[k]) > SHARE_IN_NULL)]
        for name in involved:
            others = [n for n in involved if n != name]
            dependent[name] = ('its regressor column is (near) zero: not excited' if not others else
                               'only a combination with ' + ', '.join(others) + ' is determined')
    inverse_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    scaled = vt.T @ (inverse_s * (u.T @ b))
    values = scaled / norms
    residual = (a @ values - b).reshape(-1, 3)
    dof = max(1, a.shape[0] - int(keep.sum()))
    sigma2 = float((residual**2).sum()) / dof
    tau = max(_autocorrelation_time(residual[:, row]) for row in range(3))
    scaled_cov = (vt.T * inverse_s**2) @ vt
    covariance = sigma2 * tau * scaled_cov / np.outer(norms, norms)
    residual_rms = np.sqrt((residual**2).mean(axis=0)) * row_scale
    return _Solution(values, covariance, residual_rms, float(s[0] / s[keep][-1]), dependent)


def _at_limit(signals: Signals, fit_values: dict[str, float], options: Options) -> NDArray[np.bool_]:
    """Samples where some motor is at its current limit, |G_u u - G_e phid| >= max_torque, with
    G_e the given motor damping or else the split the params file uses (the smallest b_i)."""
    emf = options.motor_damping
    if emf is None:
        emf = min(fit_values[f'damping_{w}'] for w in WHEELS)
    moment = fit_values[MOTOR_GAIN] * signals.inputs - emf * signals.speeds
    return (np.abs(moment) >= SATURATION_MARGIN * options.max_torque).any(axis=1)


def identify(signals: Signals, geometry: MecanumGeometry, known: dict[str, float],
             options: Options | None = None) -> Fit:
    """Fit the parameters of ``parameter_names(signals.kind)`` not in ``known``."""
    options = options or Options()
    all_names = parameter_names(signals.kind)
    unknown_known = set(known) - set(all_names)
    if unknown_known:
        raise IdentificationError(f'unknown known quantities {sorted(unknown_known)}')
    if signals.kind == 'duty' and not {'mass', MOTOR_GAIN} & set(known):
        # a known J1 alone fixes the scale only through its small share of the inertia: too weakly
        raise IdentificationError('a duty run determines the parameters only up to one common scale: '
                                  'give one known quantity (the mass, or the motor gain)')
    phi_all, rhs_all = regressor(signals, geometry)
    free = [i for i, n in enumerate(all_names) if n not in known]
    names = tuple(all_names[i] for i in free)
    rhs_all = rhs_all - sum(known[n] * phi_all[..., all_names.index(n)] for n in known)
    phi_all = phi_all[..., free]

    count = len(signals.speeds)
    reach = math.ceil(signals.rate / signals.cutoff)
    edges = np.zeros(count, dtype=bool)
    edge = math.ceil(options.edge_periods * reach)
    edges[:edge] = edges[count - edge:] = True
    slow = _dilate((np.abs(signals.speeds) < options.min_speed).any(axis=1), 2)
    base = ~edges & ~slow
    at_limit = np.zeros(count, dtype=bool)
    if signals.kind == 'duty':
        prior = {MOTOR_GAIN: options.prior_gain} | {f'damping_{w}': options.prior_damping for w in WHEELS}
        at_limit = _dilate(_at_limit(signals, prior | known, options), reach // 4)
    lever = geometry.half_track + max(geometry.rho_front, geometry.rho_rear)
    row_scale = np.array([1.0, 1.0, lever])
    solution, fitted_limit = None, at_limit
    for _ in range(MAX_ITERATIONS):
        use, fitted_limit = base & ~at_limit, at_limit
        if use.sum() < 10 * len(names):
            raise IdentificationError(
                f'only {int(use.sum())} usable samples of {count} ({int(edges.sum())} filter edges, '
                f'{int((slow & ~edges).sum())} with a wheel slower than {options.min_speed} rad/s, '
                f'{int((at_limit & base).sum())} at the current limit): too little of the run '
                f'can be fitted; record a longer run with more excitation')
        first = _solve(phi_all[use], rhs_all[use], names, row_scale)
        solution = _solve(phi_all[use], rhs_all[use], names, np.maximum(first.residual_rms, 1e-12))
        if signals.kind != 'duty':
            break
        values = dict(zip(names, solution.values, strict=True)) | known
        limit = _dilate(_at_limit(signals, values, options), reach // 4)
        if np.array_equal(limit, at_limit):
            break
        at_limit = limit
    assert solution is not None
    used = base & ~fitted_limit  # the samples of the last fit (the limit test may still move)
    return Fit(names=names, values=solution.values, covariance=solution.covariance, known=dict(known),
               samples_used=int(used.sum()), samples_total=count,
               excluded_at_limit=int((fitted_limit & base).sum()), excluded_slow=int((slow & ~edges).sum()),
               excluded_edges=int(edges.sum()), residual_rms=solution.residual_rms,
               condition=solution.condition, undetermined=dict(solution.dependent))
