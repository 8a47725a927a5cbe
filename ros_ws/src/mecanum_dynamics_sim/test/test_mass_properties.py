"""Mass properties apart from the geometry: the centre of mass anywhere in base_link.

The oracles: outputs recorded before the split (data/outputs_before_mass_properties.json, written by
``recorded_outputs`` on the code before it), the thesis's rho1 != rho2 coupling d = 2 m1 (rho2 - rho1)
as the centre of mass of the wheels, the multiplier form against the Maggi form for random mass
properties, a move of base_link that moves nothing physical, and the mirror image in y.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim import (
    VehicleParams,
    VehicleSimulator,
    VehicleState,
    WheelchairParams,
    inverse_dynamics,
    simulate,
    simulate_batch,
    thesis_ramp,
)
from mecanum_dynamics_sim.models import make_model
from mecanum_dynamics_sim.params import Body, MassProperties, Slope
from mecanum_dynamics_sim.scenarios import SCENARIOS
from mecanum_kinematics import MecanumGeometry

RECORDED = Path(__file__).parent / 'data' / 'outputs_before_mass_properties.json'
SHIFTED = VehicleParams(rho_front=0.1, rho_rear=0.3)


def _final(traj) -> list[float]:
    return [float(traj.x[-1]), float(traj.y[-1]), float(traj.psi[-1]), float(traj.vx[-1]),
            float(traj.vy[-1]), float(traj.wz[-1]), *map(float, traj.wheel_angles[-1]),
            float(traj.kinetic_energy[-1]), float(traj.work[-1])]


def recorded_outputs() -> dict[str, list[float]]:
    """Final states of a few runs of every model; the JSON holds this function's result on the code
    before mass properties and geometry were parted."""
    out = {}
    for name in ('curve', 'complex', 'lateral_arc', 'left'):
        ramp = thesis_ramp(SCENARIOS[name].moments)
        for label, p in (('default', VehicleParams()), ('shifted', SHIFTED)):
            for model in ('suggested', 'approximation_rotated'):
                out[f'{name}/{label}/{model}'] = _final(simulate(p, ramp, 3.0, model=model))
            out[f'{name}/{label}/suggested_kkt'] = _final(simulate(p, ramp, 1.0, model='suggested_kkt'))
    moments = np.array([[0.9, 0.27, 0.9, 0.27], [1, -0.8, -0.5, 1]])
    b = simulate_batch([VehicleParams(), SHIFTED], moments, 1.0)
    ends = np.concatenate([b.x[-1], b.y[-1], b.psi[-1], b.wheel_angles[-1].ravel()])
    out['batch'] = [float(v) for v in ends]
    sim = VehicleSimulator(SHIFTED, model='suggested')
    for _ in range(500):
        s = sim.step([0.9, 0.27, 0.9, 0.27])
    out['stepper'] = [s.x, s.y, s.psi, s.vx, s.vy, s.wz, *map(float, s.wheel_angles)]
    out['inverse'] = list(map(float, inverse_dynamics(
        SHIFTED, VehicleState(vx=0.3, vy=-0.1, wz=0.7, psi=0.4), 0.2, -0.1, 0.5)))
    w = simulate(WheelchairParams(), thesis_ramp([1.0, 2.0]), 3.0, model='wheelchair')
    out['wheelchair'] = [float(w.x[-1]), float(w.y[-1]), float(w.psi[-1]), *map(float, w.wheel_angles[-1]),
                         float(w.kinetic_energy[-1]), float(w.work[-1])]
    return out


@pytest.fixture(scope='module')
def outputs_now() -> dict[str, list[float]]:
    return recorded_outputs()


@pytest.mark.parametrize('key', list(json.loads(RECORDED.read_text())))
def test_every_result_is_what_it_was_before_the_split(key, outputs_now):
    """Defaults (C in the middle) and the thesis's shifted C (rho1 = 0.3, rho2 = 0.1): 1e-12 relative."""
    before = np.array(json.loads(RECORDED.read_text())[key])
    now = np.array(outputs_now[key])
    scale = np.maximum(np.abs(before), 1e-9)
    assert np.max(np.abs(now - before) / scale) <= 1e-12, key


def wheel_bodies(params: VehicleParams) -> list[Body]:
    """The thesis's mass model as separate bodies: the chassis at the origin, four wheels at the contacts."""
    return [Body(params.m0, 0.0, 0.0, params.J0),
            *(Body(params.m1, x, y, params.J2) for x, y in params.geometry.contact_points)]


@settings(max_examples=40)
@given(front=st.floats(0.0, 0.4), rear=st.floats(0.05, 0.4), m1=st.floats(0.0, 3.0))
def test_thesis_offset_coupling_is_the_centre_of_mass_of_the_wheels(front, rear, m1):
    """d = 2 m1 (rho2 - rho1) of (3.102) is m cx; (3.171) is the parallel-axis sum over the bodies."""
    params = VehicleParams(m1=m1, rho_front=front, rho_rear=rear)
    mp = params.mass_properties
    parts = MassProperties.combined(wheel_bodies(params), params.J1)
    assert mp.first_moment[0] == pytest.approx(2.0 * m1 * (front - rear), abs=1e-14)
    assert mp.com_y == 0.0 and parts.com_y == pytest.approx(0.0, abs=1e-15)
    assert mp.com_x == pytest.approx(parts.com_x, rel=1e-12, abs=1e-15)
    assert mp.yaw_inertia == pytest.approx(parts.yaw_inertia, rel=1e-12)
    assert params.yaw_inertia == pytest.approx(
        params.J0 + 4 * params.J2 + 2 * m1 * (front**2 + rear**2 + 2 * 0.18**2), rel=1e-12)


def test_a_payload_adds_by_the_parallel_axis_theorem():
    bare = VehicleParams()
    rider = Body(100.0, -0.05, 0.02, 3.0)
    loaded = bare.with_payload(rider).mass_properties
    assert loaded.mass == pytest.approx(121.2)
    assert (loaded.com_x, loaded.com_y) == pytest.approx((-5.0 / 121.2, 2.0 / 121.2))
    direct = MassProperties.combined([*wheel_bodies(bare), rider], bare.J1)
    assert loaded.yaw_inertia == pytest.approx(direct.yaw_inertia, rel=1e-12)
    assert loaded.wheel_inertia == bare.J1 and bare.with_payload(None) == bare
    assert bare.with_payload(Body(0.0)).mass_properties.mass == bare.mass


random_mass = st.builds(
    MassProperties, mass=st.floats(5.0, 200.0), yaw_inertia=st.floats(0.05, 30.0),
    wheel_inertia=st.floats(1e-5, 1e-2), com_x=st.floats(-0.3, 0.3), com_y=st.floats(-0.3, 0.3))
random_slope = st.builds(Slope, angle=st.floats(0.0, 0.4), direction=st.floats(-math.pi, math.pi))
finite = st.floats(-3.0, 3.0)


@settings(max_examples=80)
@given(mass=random_mass, slope=random_slope, psi=st.floats(-4.0, 4.0),
       twist=st.lists(finite, min_size=3, max_size=3), moments=st.lists(finite, min_size=4, max_size=4))
def test_multiplier_and_maggi_forms_give_the_same_accelerations(mass, slope, psi, twist, moments):
    """Random mass properties (centre of mass anywhere), slope, state and moments: to round-off."""
    params = VehicleParams()
    state = VehicleState(psi=psi, vx=twist[0], vy=twist[1], wz=twist[2])
    fast = make_model(params, 'suggested', mass, slope)
    kkt = make_model(params, 'suggested_kkt', mass, slope)
    accel = fast.derivative(fast.pack(state), np.array(moments))[3:6]
    reference = kkt.derivative(kkt.pack(state), np.array(moments))[7:10]
    assert np.max(np.abs(accel - reference)) <= 1e-10 * max(1.0, np.max(np.abs(reference)))


@settings(max_examples=5, suppress_health_check=[HealthCheck.too_slow])
@given(mass=random_mass, slope=random_slope,
       moments=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4))
def test_multiplier_and_maggi_forms_agree_over_a_run(mass, slope, moments):
    params = VehicleParams()
    ramp = thesis_ramp(moments, 0.5)
    fast = simulate(params, ramp, 1.0, mass_properties=mass, slope=slope)
    kkt = simulate(params, ramp, 1.0, model='suggested_kkt', mass_properties=mass, slope=slope)
    for field in ('x', 'y', 'psi', 'wheel_angles'):
        a, b = getattr(fast, field), getattr(kkt, field)
        assert np.max(np.abs(a - b)) <= 1e-9 * max(1.0, np.max(np.abs(b))), field


@settings(max_examples=6, suppress_health_check=[HealthCheck.too_slow])
@given(shift=st.floats(-0.1, 0.1), rider=st.builds(Body, mass=st.floats(0.0, 120.0), x=st.floats(-0.2, 0.2),
                                                   y=st.floats(-0.2, 0.2), yaw_inertia=st.floats(0.0, 5.0)),
       slope=random_slope)
def test_moving_base_link_moves_nothing_physical(shift, rider, slope):
    """base_link moved forward by a: contact points and centre of mass are a nearer the rear in the new
    frame; the vehicle's motion is the same, base_link's pose just sits a ahead."""
    first = VehicleParams(rho_front=0.25, rho_rear=0.15, payload=rider)
    mp = first.mass_properties
    moved = VehicleParams(rho_front=0.25 - shift, rho_rear=0.15 + shift)
    moved_mass = dataclasses.replace(mp, com_x=mp.com_x - shift)
    torques = thesis_ramp(SCENARIOS['curve'].moments, 0.5)
    a = simulate(first, torques, 1.5, slope=slope)
    b = simulate(moved, torques, 1.5, slope=slope, mass_properties=moved_mass,
                 initial_state=VehicleState(x=shift))
    assert np.max(np.abs(b.psi - a.psi)) <= 1e-10
    assert np.max(np.abs(b.x - (a.x + shift * np.cos(a.psi)))) <= 1e-10
    assert np.max(np.abs(b.y - (a.y + shift * np.sin(a.psi)))) <= 1e-10
    assert np.max(np.abs(b.wheel_angles - a.wheel_angles)) <= 1e-9
    assert np.max(np.abs(b.kinetic_energy - a.kinetic_energy)) <= 1e-9 * max(1.0, np.max(a.kinetic_energy))


MIRROR = [1, 0, 3, 2]  # FL <-> FR, RL <-> RR


@settings(max_examples=6, suppress_health_check=[HealthCheck.too_slow])
@given(mass=random_mass, slope=random_slope, moments=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
       model=st.sampled_from(['suggested', 'suggested_kkt']))
def test_centre_of_mass_mirrored_in_y_mirrors_the_motion(mass, slope, moments, model):
    mirrored_mass = dataclasses.replace(mass, com_y=-mass.com_y)
    mirrored_slope = Slope(slope.angle, -slope.direction)
    params = VehicleParams()
    a = simulate(params, thesis_ramp(moments, 0.5), 1.0, model=model, mass_properties=mass, slope=slope)
    b = simulate(params, thesis_ramp(np.array(moments)[MIRROR], 0.5), 1.0, model=model,
                 mass_properties=mirrored_mass, slope=mirrored_slope)
    scale = max(1.0, np.max(np.abs(a.wheel_angles)))
    assert np.max(np.abs(b.x - a.x)) <= 1e-12 * scale
    assert np.max(np.abs(b.y + a.y)) <= 1e-12 * scale
    assert np.max(np.abs(b.psi + a.psi)) <= 1e-12 * scale
    assert np.max(np.abs(b.wheel_angles - a.wheel_angles[:, MIRROR])) <= 1e-12 * scale


@pytest.mark.parametrize('model', ['suggested', 'suggested_kkt', 'approximation'])
def test_new_mass_properties_mid_run_keep_the_state(model):
    """A rider gets on: the state is continuous, the motion from then on is the new masses'."""
    params = VehicleParams()
    sim = VehicleSimulator(params, model=model)
    for _ in range(300):
        sim.step([0.9, 0.27, 0.9, 0.27])
    before = sim.state
    loaded = params.with_payload(Body(100.0, -0.05, 0.03, 3.0)).mass_properties
    sim.set_mass_properties(loaded)
    after = sim.state
    for name in ('x', 'y', 'psi', 'vx', 'vy', 'wz'):
        assert getattr(after, name) == pytest.approx(getattr(before, name), rel=1e-14, abs=1e-15)
    assert np.allclose(after.wheel_angles, before.wheel_angles, rtol=1e-14, atol=0.0)
    fresh = VehicleSimulator(params, model=model, initial_state=before, mass_properties=loaded)
    assert sim.mass_properties == loaded
    for _ in range(50):
        moved, reference = sim.step([0.9, 0.27, 0.9, 0.27]), fresh.step([0.9, 0.27, 0.9, 0.27])
    assert (moved.x, moved.y, moved.psi) == pytest.approx((reference.x, reference.y, reference.psi),
                                                         rel=1e-12, abs=1e-12)


def test_vehicle_params_hold_one_geometry():
    """The keywords build or change the MecanumGeometry; it alone validates them."""
    geometry = MecanumGeometry(rho_front=0.3, rho_rear=0.1, half_track=0.2)
    params = VehicleParams(geometry=geometry)
    assert params.geometry is geometry and params.rho_front == 0.3 and params.half_track == 0.2
    assert VehicleParams(rho_front=0.3, rho_rear=0.1, half_track=0.2) == params
    changed = dataclasses.replace(params, rho_rear=0.2)
    assert changed.geometry == dataclasses.replace(geometry, rho_rear=0.2)
    assert pytest.approx(20 / 12 * (4 * 0.2**2 + 0.5**2)) == changed.J0   # formula value recomputed
    for bad in ({'rho_front': -0.1}, {'wheel_radius': float('nan')}, {'roller_angles': (0.0,) * 4}):
        with pytest.raises(ValueError) as own:
            VehicleParams(**bad)
        with pytest.raises(ValueError) as geometry_error:
            MecanumGeometry(**bad)
        assert str(own.value) == str(geometry_error.value)


bad_number = st.sampled_from([float('nan'), float('inf'), -float('inf'), 'heavy', None, -1.0])


@settings(max_examples=40)
@given(field=st.sampled_from(['mass', 'yaw_inertia', 'wheel_inertia', 'com_x', 'com_y']), value=bad_number)
def test_bad_mass_properties_are_refused_by_name(field, value):
    if field.startswith('com') and value == -1.0:
        return  # a centre of mass behind or to the right of base_link is fine
    values = {'mass': 20.0, 'yaw_inertia': 0.5, 'wheel_inertia': 1e-3, field: value}
    with pytest.raises(ValueError, match=field):
        MassProperties(**values)


@settings(max_examples=30)
@given(field=st.sampled_from(['mass', 'x', 'y', 'yaw_inertia']), value=bad_number)
def test_bad_payloads_are_refused_by_name(field, value):
    if field in ('x', 'y') and value == -1.0:
        return
    with pytest.raises(ValueError, match=field):
        Body(**{'mass': 80.0, field: value})


def test_batch_follows_a_centre_of_mass_off_the_centre_line():
    """simulate_batch's m cy terms: the same as simulate() for riders sitting left and right."""
    riders = [Body(80.0, 0.05, 0.08, 2.0), Body(60.0, -0.1, -0.05, 1.0)]
    fleet = [VehicleParams(payload=r) for r in riders]
    moments = np.array([[0.9, 0.27, 0.9, 0.27], [1.0, -0.8, -0.5, 1.0]])
    batch = simulate_batch(fleet, moments, 1.0)
    for j, params in enumerate(fleet):
        one = simulate(params, np.tile(moments[j], (1001, 1)), 1.0)
        assert (batch.x[-1][j], batch.y[-1][j], batch.psi[-1][j]) == pytest.approx(
            (one.x[-1], one.y[-1], one.psi[-1]), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize('bad', [{'payload': (100.0, 0.0, 0.0)}, {'geometry': 'square'}])
def test_wrong_kinds_of_payload_and_geometry_are_refused(bad):
    with pytest.raises(TypeError, match=next(iter(bad))):
        VehicleParams(**bad)


def test_a_model_refuses_something_that_is_not_mass_properties_or_a_slope():
    with pytest.raises(TypeError, match='mass_properties'):
        make_model(VehicleParams(), 'suggested', {'mass': 20.0})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match='slope'):
        make_model(VehicleParams(), 'suggested_kkt', slope=0.1)  # type: ignore[arg-type]
