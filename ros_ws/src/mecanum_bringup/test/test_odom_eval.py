"""SE(2) alignment, ATE/RPE against known transforms and noise, and the odom_eval CLI on a bag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_bringup.odom_eval import main as odom_eval_main
from mecanum_bringup.trajectory_eval import (
    Trajectory,
    align_se2,
    associate,
    ate,
    evaluate,
    rot2,
    rpe,
    transform,
)
from mecanum_ros_common.bagio import BagMessage, write_bag


def _path(n: int = 400, duration: float = 20.0) -> Trajectory:
    """A curvy planar drive: a lemniscate-like path with yaw along the tangent."""
    t = np.linspace(0.0, duration, n)
    s = 2 * np.pi * t / duration
    xy = np.stack([3.0 * np.sin(s), 1.5 * np.sin(2 * s)], axis=1)
    d = np.gradient(xy, t, axis=0)
    return Trajectory(t, xy, np.arctan2(d[:, 1], d[:, 0]))


@settings(max_examples=40, deadline=None)
@given(theta=st.floats(-math.pi + 1e-3, math.pi - 1e-3), tx=st.floats(-50, 50), ty=st.floats(-50, 50))
def test_alignment_recovers_a_known_transform(theta, tx, ty):
    ref = _path(100, 5.0)
    # the estimate lives in a frame rotated/shifted from the truth: ref = R est + t
    est = Trajectory(ref.t, (ref.xy - [tx, ty]) @ rot2(theta), ref.yaw - theta)
    th, t = align_se2(est.xy, ref.xy)
    assert math.remainder(th - theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(t, [tx, ty], atol=1e-8)
    ev = evaluate(est, ref)
    assert ev.ate.rmse == pytest.approx(0.0, abs=1e-8)
    assert ev.ate.yaw_rmse_deg == pytest.approx(0.0, abs=1e-6)
    assert ev.rpe.trans_rmse == pytest.approx(0.0, abs=1e-8)


def test_ate_of_identical_path_is_zero_and_of_offset_path_is_the_offset():
    ref = _path()
    assert ate(ref, ref).rmse == 0.0
    shifted = transform(ref, 0.0, np.array([0.3, -0.4]))
    # without alignment the error is the constant offset (0.5 m) everywhere
    ev = evaluate(shifted, ref, align='none')
    assert ev.ate.rmse == pytest.approx(0.5, abs=1e-12)
    assert ev.ate.max == pytest.approx(0.5, abs=1e-12)
    # a constant offset is a rigid motion: relative motions are exact, SE(2) alignment removes it
    assert ev.rpe.trans_rmse == pytest.approx(0.0, abs=1e-12)
    assert evaluate(shifted, ref, align='se2').ate.rmse == pytest.approx(0.0, abs=1e-12)
    # 'first' makes the first poses coincide: a rotated copy becomes exact too
    rotated = transform(ref, 0.7, np.array([1.0, 2.0]))
    assert evaluate(rotated, ref, align='first').ate.rmse == pytest.approx(0.0, abs=1e-9)


def test_noise_gives_the_expected_ate_and_rpe():
    rng = np.random.default_rng(1)
    ref = _path(4000, 200.0)
    sigma = 0.01
    noisy = Trajectory(ref.t, ref.xy + rng.normal(0, sigma, ref.xy.shape), ref.yaw)
    ev = evaluate(transform(noisy, -1.2, np.array([5.0, -3.0])), ref)
    # isotropic 2-D Gaussian: E|e|^2 = 2 sigma^2; the fitted 3 DOF remove a negligible part
    assert ev.ate.rmse == pytest.approx(math.sqrt(2) * sigma, rel=0.05)
    assert math.remainder(ev.theta - 1.2, 2 * math.pi) == pytest.approx(0.0, abs=2e-3)
    # relative error of two independent noisy positions: sqrt(4) sigma
    assert rpe(noisy, ref, 1.0, 'm').trans_rmse == pytest.approx(2 * sigma, rel=0.05)


def test_rpe_of_a_scale_error_per_distance_and_time():
    ref = Trajectory(np.arange(101) * 0.1, np.stack([np.arange(101) * 0.05, np.zeros(101)], axis=1),
                     np.zeros(101))  # 0.5 m/s straight along x
    long = Trajectory(ref.t, ref.xy * 1.1, ref.yaw)  # odometry overestimates distance by 10 %
    r = rpe(long, ref, 1.0, 'm')
    assert r.trans_rmse == pytest.approx(0.1, abs=1e-9)
    assert r.drift_percent == pytest.approx(10.0, abs=1e-6)
    assert rpe(long, ref, 2.0, 's').trans_rmse == pytest.approx(0.1, abs=1e-9)  # 1 m in 2 s
    # a constant yaw-rate error shows in the rotational RPE
    drift = Trajectory(ref.t, ref.xy, np.radians(1.0) * ref.t)  # 1 deg/s
    assert rpe(drift, ref, 1.0, 's').rot_rmse_deg == pytest.approx(1.0, abs=1e-9)


def test_association_interpolates_and_drops_samples_outside_or_in_gaps():
    ref = Trajectory([0.0, 1.0, 2.0, 5.0], [[0, 0], [1, 0], [2, 0], [5, 0]], [0, 0, 0, 0])
    est = Trajectory([-0.5, 0.5, 1.25, 3.0, 6.0], np.zeros((5, 2)), np.zeros(5))
    e, r = associate(est, ref, max_gap=1.5)
    np.testing.assert_allclose(e.t, [0.5, 1.25])  # -0.5, 6.0 outside; 3.0 in a 3 s gap
    np.testing.assert_allclose(r.xy[:, 0], [0.5, 1.25])
    # yaw is interpolated the short way round across +-pi
    e, r = associate(Trajectory([0.5], [[0, 0]], [0.0]),
                     Trajectory([0.0, 1.0], [[0, 0], [0, 0]], [math.pi - 0.1, -math.pi + 0.1]), max_gap=2.0)
    assert abs(r.yaw[0]) == pytest.approx(math.pi, abs=1e-9)
    with pytest.raises(ValueError):
        associate(Trajectory([10.0], [[0, 0]], [0]), ref)


def _write_bag(path, topics: dict[str, Trajectory], stamp_offset: float = 100.0,
               garbage: dict[str, int] | None = None) -> None:
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    kind = 'nav_msgs/msg/Odometry'
    records = []
    events = sorted((float(tr.t[k]), name, k) for name, tr in topics.items() for k in range(len(tr)))
    for t, name, k in events:
        tr = topics[name]
        msg = Odometry()
        stamp = t + stamp_offset
        msg.header.stamp = Time(sec=int(stamp), nanosec=round((stamp % 1) * 1e9) % 1_000_000_000)
        msg.header.frame_id = 'odom'
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x, msg.pose.pose.position.y = map(float, tr.xy[k])
        msg.pose.pose.orientation.z = math.sin(tr.yaw[k] / 2)
        msg.pose.pose.orientation.w = math.cos(tr.yaw[k] / 2)
        # the bag's receive time lags the stamp by 5 ms: the CLI must use the header stamps
        records.append(BagMessage(name, kind, int((stamp + 0.005) * 1e9), serialize_message(msg)))
        if garbage and garbage.get(name) == k:  # a record that is not CDR Odometry at all
            records.append(BagMessage(name, kind, int((stamp + 0.006) * 1e9), b'\x00\x01garbage'))
    write_bag(path, records)


def test_odom_eval_cli_on_a_bag(tmp_path, capsys):
    ref = _path(200, 10.0)
    # odometry at other stamps (13 ms later), in its own frame (rotated 0.4 rad and shifted)
    t_odom = ref.t[:-1] + 0.013
    gt_at = associate(Trajectory(t_odom, np.zeros((len(t_odom), 2)), np.zeros(len(t_odom))), ref)[1]
    odom = transform(gt_at, 0.4, np.array([-2.0, 1.0]))
    bag = tmp_path / 'run_bag'
    _write_bag(bag, {'/odom': odom, '/mocap/vehicle/odom': ref})
    png = tmp_path / 'paths.png'
    assert odom_eval_main([str(bag), '--plot', str(png)]) == 0
    out = capsys.readouterr().out
    assert 'against mocap/vehicle/odom' in out
    ate_line = next(line for line in out.splitlines() if line.startswith('ATE'))
    assert float(ate_line.split('rmse')[1].split()[0]) < 2e-3  # interpolation error of the truth only
    assert '-22.918 deg' in out  # the alignment undoes the 0.4 rad rotation
    assert png.read_bytes()[:4] == b'\x89PNG'
    # the simulator's topic name, chosen explicitly; a missing topic is a clean error
    bag2 = tmp_path / 'sim_bag'
    _write_bag(bag2, {'/robot1/odom': odom, '/robot1/ground_truth': ref})
    assert odom_eval_main([str(bag2), '--gt', 'ground_truth', '--align', 'none']) == 0
    out = capsys.readouterr().out
    assert 'against ground_truth' in out
    assert odom_eval_main([str(bag2), '--gt', 'mocap/vehicle/odom']) == 2
    assert 'not in the bag' in capsys.readouterr().err
    assert odom_eval_main([str(tmp_path / 'nothing')]) == 2


def test_odom_eval_survives_nan_poses_and_corrupt_records(tmp_path, capsys):
    ref = _path(200, 10.0)
    odom = Trajectory(ref.t, ref.xy.copy(), ref.yaw.copy())
    odom.xy[50] = np.nan  # a broken estimate sample
    bag = tmp_path / 'bad_bag'
    _write_bag(bag, {'/odom': odom, '/ground_truth': ref}, garbage={'/odom': 10, '/ground_truth': 20})
    assert odom_eval_main([str(bag)]) == 0
    captured = capsys.readouterr()
    assert 'skipped 2 undecodable messages' in captured.err
    assert '199 associated poses' in captured.out
    ate_line = next(line for line in captured.out.splitlines() if line.startswith('ATE'))
    assert float(ate_line.split('rmse')[1].split()[0]) < 1e-9
    # an estimate that never overlaps the truth in time is a clean error
    late = Trajectory(ref.t + 1000.0, ref.xy, ref.yaw)
    bag2 = tmp_path / 'late_bag'
    _write_bag(bag2, {'/odom': late, '/ground_truth': ref})
    assert odom_eval_main([str(bag2)]) == 2
    assert 'no estimate sample' in capsys.readouterr().err
