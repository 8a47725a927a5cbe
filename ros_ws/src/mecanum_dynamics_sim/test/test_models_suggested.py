"""Suggested model: Maggi form vs multiplier form, energy balance, constraints, stepper and batch."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim.params import VehicleParams
from mecanum_dynamics_sim.scenarios import SCENARIOS
from mecanum_dynamics_sim.simulate import simulate, simulate_batch, thesis_ramp
from mecanum_dynamics_sim.state import VehicleState
from mecanum_dynamics_sim.stepper import VehicleSimulator
from mecanum_dynamics_sim.suggested_kkt import SuggestedKKTModel

FIELDS = ('x', 'y', 'psi', 'vx', 'vy', 'wz', 'wheel_angles', 'wheel_speeds')
SHIFTED = VehicleParams(rho_front=0.14, rho_rear=0.26)
# any roller angles (general-delta constraints): four different ones and a shifted mass centre
SKEWED = VehicleParams(rho_front=0.25, rho_rear=0.15,
                       roller_angles=tuple(math.radians(a) for a in (40.0, 50.0, 35.0, 55.0)))


GROUPS = {'x': ('x', 'y'), 'y': ('x', 'y'), 'vx': ('vx', 'vy'), 'vy': ('vx', 'vy')}


def relative_gap(a, b, reference=None) -> float:
    """max |a - b| over the run, relative to the largest magnitude of the quantity (or its group)."""
    scale = np.max(np.abs(b)) if reference is None else reference
    return float(np.max(np.abs(a - b)) / max(scale, 1e-12))


def agreement(fast, kkt) -> dict[str, float]:
    """Relative gap of every output over the run.

    x/y and vx/vy are measured against the translational scale of the vehicle: the larger of the
    motion of C and of a wheel about C (half track times the yaw angle or rate). A vehicle spinning
    in place (the rotation scenario with a shifted mass centre) moves C by millimetres while its
    wheels travel metres; RK4 at 1 ms itself is off by 1e-10 m there.
    """
    gaps = {}
    l = kkt.params.half_track
    for field in FIELDS:
        group = GROUPS.get(field, (field,))
        reference = max(np.max(np.abs(getattr(kkt, g))) for g in group)
        if field in ('x', 'y'):
            reference = max(reference, l * np.max(np.abs(kkt.psi - kkt.psi[0])))
        if field in ('vx', 'vy'):
            reference = max(reference, l * np.max(np.abs(kkt.wz)))
        if field in ('psi', 'wz'):
            reference = max(reference, 1.0)  # rad, rad/s: a vehicle that does not turn
        gaps[field] = relative_gap(getattr(fast, field), getattr(kkt, field), reference)
    return gaps


def energy_gap(traj) -> float:
    change = traj.kinetic_energy - traj.kinetic_energy[0]
    return float(np.max(np.abs(change - traj.work)) / max(np.max(np.abs(traj.work)), 1e-12))


@pytest.mark.parametrize('params', [SHIFTED, SKEWED], ids=['shifted', 'skewed_rollers'])
@pytest.mark.parametrize('name', list(SCENARIOS))
def test_maggi_form_agrees_with_multiplier_form(name, params):
    """RK4 at 1 ms, the first 3 s of every scenario."""
    scenario = SCENARIOS[name]
    torques = thesis_ramp(scenario.moments, scenario.ramp_time)
    fast = simulate(params, torques, 3.0, model='suggested')
    kkt = simulate(params, torques, 3.0, model='suggested_kkt')
    gaps = agreement(fast, kkt)
    assert max(gaps.values()) <= 1e-9, gaps
    # one multiplier per constraint and step (checked against (3.145)-(3.151) in test_models_oracles)
    assert kkt.lambdas is not None and kkt.lambdas.shape == (fast.t.size, 4)


@pytest.mark.parametrize('name', list(SCENARIOS))
def test_maggi_form_agrees_with_multiplier_form_over_the_whole_scenario(name):
    """The whole run (8 s; 5.5 s complex), skewed rollers and a shifted mass centre, integrated with
    tight tolerances. RK4 at 1 ms is not enough here: the two forms integrate different coordinates,
    and their truncation errors part by up to 5e-7 in the wheel angles of the spinning scenarios over
    8 s (16 times less per halved step: integration error, not a model difference)."""
    scenario = SCENARIOS[name]
    torques = thesis_ramp(scenario.moments, scenario.ramp_time)
    fast = simulate(SKEWED, torques, scenario.duration, model='suggested', method='adaptive')
    kkt = simulate(SKEWED, torques, scenario.duration, model='suggested_kkt', method='adaptive')
    gaps = agreement(fast, kkt)
    assert max(gaps.values()) <= 1e-9, gaps


@pytest.mark.parametrize('name', list(SCENARIOS))
def test_energy_balance_every_scenario(name):
    scenario = SCENARIOS[name]
    torques = thesis_ramp(scenario.moments, scenario.ramp_time)
    for params in (VehicleParams(), SHIFTED):
        rk4 = simulate(params, torques, scenario.duration, model='suggested')
        assert energy_gap(rk4) <= 1e-5
        adaptive = simulate(params, torques, 4.0, model='suggested', method='adaptive')
        assert energy_gap(adaptive) <= 1e-8
        # the work integrated independently from the samples (Simpson) agrees too
        power = np.sum(rk4.torques * rk4.wheel_speeds, axis=1)
        dt = rk4.t[1] - rk4.t[0]
        simpson = dt / 3.0 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
        change = rk4.kinetic_energy[-1] - rk4.kinetic_energy[0]
        assert simpson == pytest.approx(change, rel=1e-6)


def test_energy_balance_multiplier_form_and_constraint_residual():
    model = SuggestedKKTModel(SHIFTED)
    for name in ('complex', 'lateral_arc'):
        torques = thesis_ramp(SCENARIOS[name].moments)
        for method, tol in (('rk4', 1e-5), ('adaptive', 1e-8)):
            traj = simulate(SHIFTED, torques, 2.5, model='suggested_kkt', method=method)
            assert energy_gap(traj) <= tol
            residual = np.abs(model.constraint_residual(traj.raw))
            scale = np.max(np.abs(traj.raw[:, 7:]))
            limit = 1e-13 if method == 'rk4' else 1e-9  # RK4 steps are projected; adaptive drifts by tol
            assert np.max(residual) <= limit * scale * SHIFTED.wheel_radius


def test_multiplier_dynamics_keep_the_constraints_without_the_projection():
    """The constraint residual stays at round-off in the RK4 runs because every step is projected;
    this checks the dynamics themselves: along the KKT accelerations d/dt (A(q) qd) = 0, and a raw
    RK4 step (no projection) leaves a constraint drift of fifth order in dt."""
    model = SuggestedKKTModel(SKEWED)
    traj = simulate(SKEWED, thesis_ramp(SCENARIOS['complex'].moments), 3.0, model='suggested_kkt')
    y, moments = traj.raw[-1], np.asarray(traj.torques[-1])
    f = model.derivative(y, moments)
    h = 1e-6
    rate = (model.constraint_residual(y + h * f) - model.constraint_residual(y - h * f)) / (2 * h)
    assert np.max(np.abs(rate)) <= 1e-11 * np.max(np.abs(f[7:]))  # m/s^2 against the accelerations

    def raw_rk4(dt: float) -> np.ndarray:
        k1 = model.derivative(y, moments)
        k2 = model.derivative(y + dt / 2 * k1, moments)
        k3 = model.derivative(y + dt / 2 * k2, moments)
        k4 = model.derivative(y + dt * k3, moments)
        return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    drift = [np.max(np.abs(model.constraint_residual(raw_rk4(dt)))) for dt in (4e-3, 2e-3, 1e-3)]
    assert drift[0] > 1e-12  # a real drift to measure, above round-off
    for coarse, fine in itertools.pairwise(drift):
        assert 20.0 < coarse / fine < 50.0  # 2^5 = 32: fifth order


moment_histories = st.lists(st.tuples(*[st.floats(-1.0, 1.0)] * 4), min_size=2, max_size=6)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(history=moment_histories, front=st.floats(0.05, 0.35), rear=st.floats(0.05, 0.35))
def test_random_moment_histories_and_mass_centres(history, front, rear):
    params = VehicleParams(rho_front=front, rho_rear=rear)
    steps = 400
    table = np.repeat(np.array(history), -(-steps // len(history)), axis=0)[:steps]  # piecewise constant
    fast = simulate(params, table, 0.4, model='suggested')
    kkt = simulate(params, table, 0.4, model='suggested_kkt')
    assert energy_gap(fast) <= 1e-5 and energy_gap(kkt) <= 1e-5
    gaps = agreement(fast, kkt)
    assert max(gaps.values()) <= 1e-9, gaps
    adaptive = simulate(params, table, 0.4, model='suggested', method='adaptive')
    assert energy_gap(adaptive) <= 1e-8


def test_stepper_matches_simulate_with_held_moments():
    table = np.tile([0.9, 0.27, -0.5, 0.6], (500, 1))
    start = VehicleState(t=1.0, x=0.5, y=-0.2, psi=0.3, vx=0.2, vy=0.1, wz=0.4)
    for model in ('suggested', 'suggested_kkt', 'approximation'):
        sim = VehicleSimulator(SHIFTED, model=model, dt=1e-3, initial_state=start)
        for row in table:
            state = sim.step(row)
        traj = simulate(SHIFTED, table, 0.5, model=model, initial_state=start)
        final = traj.final_state
        assert state.t == pytest.approx(1.5)
        for field in ('x', 'y', 'psi', 'vx', 'vy', 'wz'):
            assert getattr(state, field) == pytest.approx(getattr(final, field), abs=1e-12)
        np.testing.assert_allclose(state.wheel_angles, final.wheel_angles, atol=1e-12)
        again = sim.reset()
        assert again.x == 0.5 and again.t == 1.0
    assert VehicleSimulator(SHIFTED, 'suggested_kkt').lambdas is not None


def test_stepper_refuses_bad_input():
    with pytest.raises(ValueError, match='unknown model'):
        VehicleSimulator(VehicleParams(), model='magic')
    with pytest.raises(ValueError, match='dt'):
        VehicleSimulator(VehicleParams(), dt=0.0)
    sim = VehicleSimulator(VehicleParams())
    for bad in ([1, 2, 3], [np.nan, 0, 0, 0], [np.inf, 0, 0, 0]):
        with pytest.raises(ValueError, match='torques'):
            sim.step(bad)
    assert sim.state.t == 0.0  # nothing moved


def test_batch_equals_single_runs():
    params = [VehicleParams(), SHIFTED, VehicleParams(rho_front=0.3, rho_rear=0.1)]
    moments = np.array([SCENARIOS['complex'].moments, SCENARIOS['curve'].moments,
                        SCENARIOS['left'].moments])

    def torques(t):
        return np.clip(t / 2.0, 0.0, 1.0) * moments

    batch = simulate_batch(params, torques, 2.5, record_every=250)
    assert batch.t.shape == (11,) and batch.x.shape == (11, 3)
    for j, p in enumerate(params):
        single = simulate(p, thesis_ramp(moments[j]), 2.5)
        for field in ('x', 'y', 'psi', 'vx', 'vy', 'wz', 'work', 'kinetic_energy'):
            np.testing.assert_allclose(getattr(batch, field)[:, j], getattr(single, field)[::250],
                                       rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(batch.wheel_angles[:, j], single.wheel_angles[::250], atol=1e-10)
    shared = simulate_batch(VehicleParams(), moments, 1.0)
    assert shared.x.shape == (2, 3)
    assert np.allclose(shared.kinetic_energy[-1] - shared.kinetic_energy[0], shared.work[-1], rtol=1e-9)


def test_pure_python_kernel_matches_the_compiled_one():
    """The fallback without numba runs the very same code: compare it with the compiled kernel."""
    from mecanum_dynamics_sim import _kernels
    from mecanum_dynamics_sim.suggested import SuggestedModel

    model = SuggestedModel(SHIFTED)
    y = model.pack(VehicleState(psi=0.4, vx=0.3, vy=-0.2, wz=2.0))
    ma, mb, mc = (np.array(SCENARIOS['complex'].moments) * f for f in (0.5, 0.6, 0.7))
    compiled = _kernels.rk4_step(model.constants, y, ma, mb, mc, 1e-3)
    python = getattr(_kernels.rk4_step, 'py_func', _kernels.rk4_step)
    plain = python(model.constants, y, ma, mb, mc, 1e-3)
    np.testing.assert_allclose(plain[0], compiled[0], rtol=1e-14, atol=1e-15)
    assert plain[1] == pytest.approx(compiled[1], rel=1e-13)
    # and both equal the generic numpy RK4 of the model's derivative with the moments held
    held = model.rk4_step(y, ma, 1e-3)
    generic = super(SuggestedModel, model).rk4_step(y, ma, 1e-3)
    np.testing.assert_allclose(held, generic, rtol=1e-13, atol=1e-15)


def test_vehicle_state_validation():
    with pytest.raises(ValueError, match='finite'):
        VehicleState(x=np.nan)
    with pytest.raises(ValueError, match='4 finite'):
        VehicleState(wheel_angles=[0, 0, 0])
    state = VehicleState(vx=1.0, wheel_speeds=[1, 2, 3, 4])
    assert state.twist.tolist() == [1.0, 0.0, 0.0] and state.wheel_speeds.dtype == float
