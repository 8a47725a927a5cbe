"""Offline closed loop: both controllers drive the simulated vehicle; ATE/RPE against the reference."""

from __future__ import annotations

from mecanum_control.evaluation import OFF_CENTRE_RIDER, follow, format_table, table
from mecanum_control.trajectories import builtin
from mecanum_dynamics_sim.params import VehicleParams

HEAVY = VehicleParams(payload=OFF_CENTRE_RIDER)


def test_computed_torque_beats_kinematic_with_a_heavy_off_centre_rider_in_a_fast_turn():
    fast_turn = builtin('curve', 1.3)
    kinematic = follow(fast_turn, 'kinematic', HEAVY).evaluation()
    model_based = follow(fast_turn, 'computed_torque', HEAVY).evaluation()
    assert kinematic.ate.rmse < 0.05  # both follow it: the comparison is about how closely
    assert model_based.ate.rmse < 0.5 * kinematic.ate.rmse, (model_based.ate, kinematic.ate)
    assert model_based.rpe.trans_rmse < kinematic.rpe.trans_rmse


def test_the_moment_feed_forward_through_the_speed_loops_beats_the_kinematic_controller():
    """Same feedback, same output (wheel speed set points to the PIDs): the model's own share."""
    fast_turn = builtin('curve', 1.3)
    kinematic = follow(fast_turn, 'kinematic', HEAVY)
    speed_only = follow(fast_turn, 'computed_torque_speed', HEAVY)
    assert speed_only.saturated == 0.0
    ate_kinematic, ate_speed_only = kinematic.evaluation().ate.rmse, speed_only.evaluation().ate.rmse
    assert ate_speed_only < 0.4 * ate_kinematic, (ate_speed_only, ate_kinematic)


def test_the_table_has_the_three_controllers_and_their_ratios_per_trajectory_and_load():
    rows = table(('lateral_arc',), speed=2.0, loads={'100 kg off-centre': OFF_CENTRE_RIDER})
    assert [r.controller for r in rows] == ['kinematic', 'computed_torque', 'computed_torque_speed']
    text = format_table(rows)
    assert '| lateral_arc | 100 kg off-centre |' in text
    assert 'ratio CT moments/kin' in text and 'ratio CT speeds/kin' in text
