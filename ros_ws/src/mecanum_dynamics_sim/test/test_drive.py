"""DrivenVehicle: PIDs and motors in front of the dynamics; the kinematics are the oracle."""

import math

import numpy as np
import pytest

from mecanum_dynamics_sim.drive import DrivenVehicle, with_rotor_inertia
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.params import Slope, VehicleParams
from mecanum_dynamics_sim.ramp import THESIS_RIDER
from mecanum_dynamics_sim.stepper import VehicleSimulator
from mecanum_dynamics_sim.stopping import StopResult, stop_figures
from mecanum_kinematics import MecanumGeometry, se2_exp
from mecanum_kinematics.command import CommandCore

GEOMETRY = MecanumGeometry()


@pytest.mark.parametrize('twist', [(0.3, 0.0, 0.0), (0.0, -0.25, 0.0), (0.3, 0.1, 0.2), (0.0, 0.0, -1.0)])
def test_speed_targets_are_reached_and_the_vehicle_moves_as_the_kinematics_say(twist):
    drive = DrivenVehicle()
    targets = GEOMETRY.inverse(*twist)
    drive.set_speed_targets(targets)
    state = drive.advance(2.0)
    np.testing.assert_allclose(state.wheel_speeds, targets, atol=1e-6)
    np.testing.assert_allclose(state.twist, twist, atol=1e-7)
    # Then the pose follows the SE(2) exponential of the constant twist.
    start = drive.state
    end = drive.advance(1.0)
    dx, dy = se2_exp(*twist)
    c, s = math.cos(start.psi), math.sin(start.psi)
    assert end.x - start.x == pytest.approx(c * dx - s * dy, abs=1e-6)
    assert end.y - start.y == pytest.approx(s * dx + c * dy, abs=1e-6)
    assert end.psi - start.psi == pytest.approx(twist[2], abs=1e-6)


def test_targets_beyond_the_motor_are_limited_to_its_no_load_speed():
    drive = DrivenVehicle()
    drive.set_speed_targets(np.full(4, 30.0))
    state = drive.advance(3.0)
    assert np.all(state.wheel_speeds <= drive.motor.no_load_speed + 1e-9)
    assert np.all(state.wheel_speeds > 0.99 * drive.motor.no_load_speed)


def test_open_loop_duty_runs_the_wheels_at_duty_times_no_load_speed():
    drive = DrivenVehicle()
    w0 = drive.motor.no_load_speed
    for duty, expected in ((0.5, 0.5 * w0), (2.0, w0), (-0.25, -0.25 * w0)):  # 2.0 is clipped to 1
        drive.set_duty(np.full(4, duty))
        state = drive.advance(3.0)
        np.testing.assert_allclose(state.wheel_speeds, expected, rtol=1e-6)
        np.testing.assert_allclose(drive.motor_torques, 0.0, atol=1e-6)  # no load: no moment
    # A pure rotation at half voltage: wheel speeds -+-+ of half the no-load speed.
    drive.set_duty([-0.5, 0.5, -0.5, 0.5])
    state = drive.advance(4.0)
    np.testing.assert_allclose(state.wheel_speeds, [-w0 / 2, w0 / 2, -w0 / 2, w0 / 2], rtol=1e-5)
    assert state.vx == pytest.approx(0.0, abs=1e-9) and state.wz > 0.0


@pytest.mark.parametrize('duty', [0.2, 0.5, -0.8, 1.0])
def test_speed_targets_at_the_measured_speeds_take_over_from_duty_without_a_jump(duty):
    """From open loop to the speed loop (a drive's stop after wheel_duty starts at the measured
    speeds): the loop starts from the duty in force, so the wheels neither brake nor lurch (the
    integral starting at zero gave zero duty: the motors' back-EMF braked at full strength)."""
    drive = DrivenVehicle()
    drive.set_duty(np.full(4, duty))
    before = drive.advance(2.0).wheel_speeds.copy()
    drive.set_speed_targets(before)
    after = drive.advance(0.2).wheel_speeds
    np.testing.assert_allclose(after, before, rtol=0.02)
    np.testing.assert_allclose(drive.duty, np.clip(duty, -1.0, 1.0), atol=0.02)


@pytest.mark.parametrize('moment', [0.0, 0.15, -0.3, -0.8])
def test_speed_targets_at_the_measured_speeds_take_over_from_moments_without_a_jump(moment):
    """From wheel moments to the speed loop (sim_node's stop after wheel_efforts, a follower's stop
    on wheel_commands): the loop starts from the duty that gives the moment in force, so the wheel
    moment carries on unchanged (from zero duty the back-EMF braked the wheels at the current
    limit, far beyond any stop's deceleration)."""
    drive = DrivenVehicle()
    drive.set_torques(np.full(4, 0.3))
    drive.advance(0.5)  # rolling forward
    drive.set_torques(np.full(4, moment))
    before = drive.advance(0.01).wheel_speeds.copy()
    assert np.all(before > 1.0)
    drive.set_speed_targets(before)
    drive.step()
    np.testing.assert_allclose(drive.motor_torques, moment, atol=1e-9)


def test_torque_mode_is_the_bare_simulator():
    drive = DrivenVehicle()
    bare = VehicleSimulator(VehicleParams())
    moments = [0.9, 0.27, 0.9, 0.27]
    drive.set_torques(moments)
    for _ in range(500):
        expected = bare.step(moments)
    state = drive.advance(0.5)
    assert state.x == expected.x and state.psi == expected.psi
    np.testing.assert_array_equal(drive.motor_torques, moments)


def test_stop_brakes_to_standstill():
    drive = DrivenVehicle()
    drive.set_torques([0.9] * 4)
    drive.advance(1.0)
    assert drive.state.vx > 1.0
    drive.stop()
    state = drive.advance(3.0)
    np.testing.assert_allclose(state.wheel_speeds, 0.0, atol=1e-6)
    assert drive.mode == 'speed'


def test_short_advances_add_up_to_whole_steps():
    drive = DrivenVehicle()
    for _ in range(100):
        drive.advance(0.0105)
    assert drive.state.t == pytest.approx(1.05, abs=1e-9)


def test_pid_gains_change_the_response():
    slow, fast = DrivenVehicle(), DrivenVehicle()
    slow.set_pid_gains(0.005, 0.1, 0.0)
    for drive in (slow, fast):
        drive.set_speed_targets(np.full(4, 6.0))
        drive.advance(0.1)
    assert slow.state.wheel_speeds[0] < fast.state.wheel_speeds[0]


def test_bad_inputs_raise_and_change_nothing():
    drive = DrivenVehicle()
    drive.set_speed_targets(np.full(4, 3.0))
    for bad in ([math.nan] * 4, [1.0, 2.0, 3.0], [math.inf, 0, 0, 0]):
        with pytest.raises(ValueError):
            drive.set_speed_targets(bad)
        with pytest.raises(ValueError):
            drive.set_torques(bad)
        with pytest.raises(ValueError):
            drive.set_duty(bad)
    np.testing.assert_array_equal(drive.speed_targets, 3.0)
    with pytest.raises(ValueError):
        drive.advance(-1.0)
    with pytest.raises(ValueError):
        DrivenVehicle(physics_dt=1e-3, control_period=0.0105)


def test_rotor_inertia_adds_to_the_wheel_inertia():
    vehicle = VehicleParams()
    assert with_rotor_inertia(vehicle, MotorParams()) is vehicle
    heavier = with_rotor_inertia(vehicle, MotorParams(rotor_inertia=5.7e-7))
    assert pytest.approx(vehicle.J1 + 64 ** 2 * 5.7e-7) == heavier.J1
    # The heavier wheels accelerate the vehicle more slowly under the same moments.
    light, heavy = DrivenVehicle(), DrivenVehicle(motor=MotorParams(rotor_inertia=5.7e-7))
    for drive in (light, heavy):
        drive.set_torques([0.5] * 4)
        drive.advance(0.5)
    assert heavy.state.vx < light.state.vx


def test_on_the_9_deg_ramp_the_pids_hold_the_empty_vehicle_but_not_a_rider():
    """The speed loop at zero targets holds 0.41 N m per wheel; a 100 kg rider needs 2.3 N m, beyond the
    0.9 N m limit: the vehicle rolls back down (the hazard the ramp report names)."""
    slope = Slope.degrees(9.0)
    empty = DrivenVehicle(slope=slope)
    empty.stop()
    state = empty.advance(3.0)
    assert math.hypot(state.x, state.y) < 0.02 and np.all(np.abs(empty.motor_torques) < 0.9)
    loaded = DrivenVehicle(VehicleParams(payload=THESIS_RIDER), slope=slope)
    loaded.stop()
    state = loaded.advance(3.0)
    assert state.x < -0.5 and np.allclose(np.abs(loaded.motor_torques), 0.9)


def _stop_from_uneven_commands(speed: float, seed: int, how: str) -> StopResult:
    """kinematics_node's stop profile from ``speed`` into the 20 kg drive as a command stream
    (``at``: each set at its arrival): each command the profile at its own instant 5-35 ms after
    the last ('samples', late ticks), or sent every 20 ms and arriving 0-30 ms late in order
    ('delivery', sim_node's subscription on a loaded host)."""
    rng = np.random.default_rng(seed)
    drive, core, settle = DrivenVehicle(), CommandCore(GEOMETRY), 2.5
    sent, arrival, samples = 0.0, 0.0, []
    for k in range(1, 300):
        sent = sent + 0.005 + 0.03 * rng.uniform() if how == 'samples' else 0.02 * k
        core.command((speed if sent < settle else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), sent)
        speeds = core.step(sent, 0.02)
        arrival = max(arrival, sent if how == 'samples' else sent + 0.03 * rng.uniform())
        while drive.state.t < arrival - 1e-9:
            drive.step()
            if drive.state.t >= settle:
                samples.append((drive.state.t, drive.state.x, drive.state.vx))
        drive.set_speed_targets(speeds, at=drive.state.t)
    rows = np.array(samples)
    return stop_figures(rows[:, 0], rows[:, 1], rows[:, 2])


@pytest.mark.parametrize('how', ['samples', 'delivery'])
def test_a_stop_commanded_unevenly_keeps_the_profiles_deceleration(how):
    """As the board's firmware, sim_node's drives ramp their set points from one wheel command to
    the next (mecanum_kinematics.setpoint): the stop keeps within the profile's 1 m/s^2 + 10 %
    (1.01 here), where set points stepped at each command peaked at 1.17-1.20 m/s^2."""
    full = 4.0 * math.pi * GEOMETRY.wheel_radius  # the wheels at their 4 pi rad/s
    results = [_stop_from_uneven_commands(speed, seed, how) for speed in (0.5, full) for seed in range(4)]
    assert max(r.peak_decel for r in results) <= 1.1
    assert max(r.reverse_travel for r in results) <= 1e-3


def test_warming_up_the_simulator_leaves_its_state_as_it_was():
    drive = DrivenVehicle(VehicleParams())
    drive.set_speed_targets([3.0, -2.0, 1.0, 4.0])
    drive.advance(0.3)
    before = drive.simulator.state
    drive.simulator.warm_up()
    after = drive.simulator.state
    for name in ('t', 'x', 'y', 'psi', 'vx', 'vy', 'wz', 'wheel_angles', 'wheel_speeds'):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name), err_msg=name)
