"""The controllers on ideal plants: on the reference they stay on it; off it the error decays."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_control.controllers import (
    ComputedTorqueController,
    KinematicController,
    MomentFeedForward,
    SpeedComputedTorqueController,
    SpeedLoop,
    pose_error,
)
from mecanum_control.evaluation import OFF_CENTRE_RIDER
from mecanum_control.trajectories import BUILTIN, builtin
from mecanum_dynamics_sim.control import PidGains, SpeedPID
from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.params import VehicleParams
from mecanum_dynamics_sim.state import VehicleState
from mecanum_dynamics_sim.stepper import VehicleSimulator

HEAVY = VehicleParams(payload=OFF_CENTRE_RIDER)
KINEMATIC = KinematicController(HEAVY.geometry, max_wheel_speed=50.0)
names = st.sampled_from(BUILTIN)


def on_reference(trajectory, t: float) -> VehicleState:
    ref = trajectory.sample([t])
    (x, y, psi), (vx, vy, wz) = ref.pose[0], ref.body_twist()[0]
    return VehicleState(t, x, y, psi, vx, vy, wz, wheel_speeds=HEAVY.geometry.inverse(vx, vy, wz))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(names, st.floats(0.0, 1.0))
def test_kinematic_on_the_reference_commands_the_reference_twist(name, fraction):
    trajectory = builtin(name)
    t = fraction * trajectory.duration
    ref = trajectory.sample([t])
    twist = KINEMATIC.twist(on_reference(trajectory, t), ref.pose[0], ref.velocity[0])
    np.testing.assert_allclose(twist, ref.body_twist()[0], atol=1e-12)


def integrate_twist(state: VehicleState, twist: np.ndarray, dt: float) -> VehicleState:
    """An ideal base: it moves with the commanded body twist (exact for a constant twist over dt)."""
    vx, vy, wz = twist
    psi1 = state.psi + wz * dt
    if abs(wz) > 1e-9:
        dx = (vx * (np.sin(psi1) - np.sin(state.psi)) + vy * (np.cos(psi1) - np.cos(state.psi))) / wz
        dy = (vx * (np.cos(state.psi) - np.cos(psi1)) + vy * (np.sin(psi1) - np.sin(state.psi))) / wz
    else:
        c, s = np.cos(state.psi), np.sin(state.psi)
        dx, dy = (c * vx - s * vy) * dt, (s * vx + c * vy) * dt
    return VehicleState(state.t + dt, state.x + dx, state.y + dy, psi1, vx, vy, wz)


offsets = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.5, 0.5)).filter(
    lambda o: np.hypot(o[0], o[1]) > 0.05 or abs(o[2]) > 0.05)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(names, offsets)
def test_kinematic_error_decays_from_a_perturbed_start(name, offset):
    trajectory, dt = builtin(name), 0.02
    state = on_reference(trajectory, 0.0)
    state = VehicleState(0.0, state.x + offset[0], state.y + offset[1], state.psi + offset[2])
    start = np.abs(pose_error(trajectory.sample([0.0]).pose[0], state))
    for k in range(150):  # 3 s: the error shrinks by exp(-1.5 * 3) = 1 %
        ref = trajectory.sample([k * dt])
        state = integrate_twist(state, KINEMATIC.twist(state, ref.pose[0], ref.velocity[0]), dt)
    final = np.abs(pose_error(trajectory.sample([150 * dt]).pose[0], state))
    # a few mm / mrad from holding each command over dt while the reference moves on
    assert np.all(final <= 0.05 * start.max() + 5e-3), (start, final)


def run_computed_torque(trajectory, start: VehicleState, seconds: float, dt: float = 0.01):
    controller = ComputedTorqueController(InverseDynamics(HEAVY), max_moment=50.0)
    sim = VehicleSimulator(HEAVY, dt=dt, initial_state=start)
    state = sim.state
    for k in range(round(seconds / dt)):
        ref = trajectory.sample([k * dt])
        state = sim.step(controller.moments(state, ref.pose[0], ref.velocity[0], ref.acceleration[0]))
    return np.abs(pose_error(trajectory.sample([seconds]).pose[0], state))


@settings(max_examples=6, deadline=None, derandomize=True)
@given(names)
def test_computed_torque_on_the_reference_stays_on_it(name):
    trajectory = builtin(name)
    final = run_computed_torque(trajectory, on_reference(trajectory, 0.0), 8.0)  # ramp and cruise
    assert np.all(final < 1e-3), final


@settings(max_examples=6, deadline=None, derandomize=True)
@given(names, offsets)
def test_computed_torque_error_decays_from_a_perturbed_start(name, offset):
    trajectory = builtin(name)
    state = on_reference(trajectory, 0.0)
    state = VehicleState(0.0, state.x + offset[0], state.y + offset[1], state.psi + offset[2])
    start = np.abs(pose_error(trajectory.sample([0.0]).pose[0], state))
    final = run_computed_torque(trajectory, state, 5.0)  # (1 + 2t) exp(-2t) at 5 s: 0.05 %
    assert np.all(final <= 0.02 * start.max() + 2e-3), (start, final)


# ---- computed torque through a speed-only drive ------------------------------------------------
gains = st.tuples(st.floats(0.005, 0.2), st.one_of(st.just(0.0), st.floats(0.1, 10.0)))
duty_steps = st.lists(st.floats(-0.02, 0.02), min_size=5, max_size=60)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(gains, st.floats(0.0, 0.5), duty_steps, st.sampled_from([0.005, 0.01, 0.02]))
def test_the_speed_offsets_make_the_drives_own_pid_give_the_wanted_duty(pi, start, steps, period):
    """The drive's PI (the sim's and the board's law, SpeedPID) on the reference, fed the reference
    speed + the offsets, outputs exactly the duty the feed-forward asks for, at every step."""
    loop = SpeedLoop(pi[0], pi[1])
    pid = SpeedPID(PidGains(*pi), period=period, speed_limit=1e4)
    feed_forward = MomentFeedForward(loop)
    w_ref = np.full(4, 500.0)  # a fast wheel: the set points keep one sign (no anti-windup clamps)
    duty = np.full(4, 0.3 + start)
    for step in steps:
        duty = duty + np.array([step, -step, 0.5 * step, 0.0])
        out = pid.update(w_ref + feed_forward.offsets(duty, period), w_ref)
        np.testing.assert_allclose(out, duty, atol=1e-9)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.floats(-0.85, 0.85), st.floats(-10.0, 10.0))
def test_the_loop_duty_gives_the_moment_on_the_motor(moment, wheel_speed):
    motor = MotorParams()
    duty = SpeedLoop.of(motor).duty(np.array([moment]), np.array([wheel_speed]))
    if abs(duty[0]) <= 1.0:
        np.testing.assert_allclose(motor.torque(duty, [wheel_speed]), [moment], atol=1e-9)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(names, st.floats(0.0, 1.0), offsets, st.floats(0.005, 0.5))
def test_speed_set_points_never_turn_a_wheel_against_the_feedback_and_stay_within_the_limit(
        name, fraction, offset, dt):
    trajectory = builtin(name)
    t = fraction * trajectory.duration
    state = on_reference(trajectory, t)
    state = VehicleState(t, state.x + offset[0], state.y + offset[1], state.psi + offset[2],
                         state.vx, state.vy, state.wz)
    limit = 10.0
    kinematic = KinematicController(HEAVY.geometry, max_wheel_speed=limit)
    controller = SpeedComputedTorqueController(kinematic, InverseDynamics(HEAVY), SpeedLoop(), 0.9)
    ref = trajectory.sample([t])
    out = controller.wheel_speeds(state, *ref.at(0), dt)
    feedback = kinematic.wheel_speeds(state, ref.pose[0], ref.velocity[0])
    assert np.all(out * feedback >= 0.0) and np.max(np.abs(out)) <= limit * (1 + 1e-12), (out, feedback)
