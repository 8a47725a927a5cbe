"""The propulsion analysis recovers the truth of the synthetic capture (stated tolerances below)."""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mocap_bridge.recording import BodyTrack, Recording
from wheelchair_propulsion.analyze_cli import main as analyze_main
from wheelchair_propulsion.joints import fill_gaps, motion_span
from wheelchair_propulsion.npz_recording import load_npz, save_npz
from wheelchair_propulsion.propulsion import analyze, classify_recovery, lag_by_xcorr
from wheelchair_propulsion.synthetic import PATTERNS, SyntheticConfig, generate

ANGLE_TOL = 2.0  # deg, thetaC/thetaR at 60 Hz for a slow run (one frame of rim rotation is ~2.6 deg)
START_TOL = 2.0  # deg, thetaS (the speed minimum is found to a frame)
SPEED_TOL = 0.01  # m/s, Table 5.3 statistics
JOINT_TOL = 3.0  # deg, shoulder/elbow angles with 1 mm marker noise


def _matched(pushes, truth_times, tol=1.5 / 60):
    """Index into the truth of every detected push (each within tol of a true contact)."""
    idx = [int(np.argmin(np.abs(truth_times - p.t_contact))) for p in pushes]
    assert all(abs(truth_times[i] - p.t_contact) <= tol for i, p in zip(idx, pushes, strict=True))
    return idx


@pytest.fixture(scope='module')
def slow():
    rec, truth = generate(SyntheticConfig())
    return rec, truth, analyze(rec)


def test_push_angles_cadence_and_speed_recovered(slow):
    _rec, truth, res = slow
    c = truth.config
    for side in ('left', 'right'):
        s = res.sides[side]
        assert s.rd == 1
        # every complete push found (a push cut by the end of the run may be dropped)
        assert len(truth.contact_times[side]) - 1 <= len(s.pushes) <= len(truth.contact_times[side])
        idx = _matched(s.pushes, truth.contact_times[side])
        for i, p in zip(idx, s.pushes, strict=True):
            assert p.contact_deg == pytest.approx(c.contact_angle_deg, abs=ANGLE_TOL)
            assert p.release_deg == pytest.approx(c.release_angle_deg, abs=ANGLE_TOL)
            assert p.propulsion_deg == pytest.approx(c.release_angle_deg - c.contact_angle_deg, abs=ANGLE_TOL)
            assert p.start_deg == pytest.approx(90.0 + truth.start_angles_tdc_deg[side][i], abs=START_TOL)
            assert p.radius == pytest.approx(c.hand_radius, abs=0.002)
        assert s.push_frequency == pytest.approx(c.cadence, rel=0.02)
    st = res.speed_stats
    assert st.max == pytest.approx(c.mean_speed + c.speed_amplitude, abs=SPEED_TOL)
    assert st.min == pytest.approx(c.mean_speed - c.speed_amplitude, abs=SPEED_TOL)
    assert st.mean == pytest.approx(c.mean_speed, abs=SPEED_TOL)
    assert res.contact_lag == pytest.approx(c.lag, abs=1.0 / 60)


def test_joint_angles_and_paths_exact_without_noise(slow):
    _, truth, res = slow
    for side in ('left', 'right'):
        arm = res.sides[side].arm
        np.testing.assert_allclose(arm.shoulder_deg, truth.shoulder_deg[side], atol=1e-9)
        np.testing.assert_allclose(arm.elbow_deg, truth.elbow_deg[side], atol=1e-9)
        np.testing.assert_allclose(arm.hand_xz, truth.hand_xz[side], atol=1e-9)
        np.testing.assert_allclose(arm.shoulder_xz, truth.shoulder_xz[side], atol=1e-9)
        ms, _ = motion_span(truth.hand_xz[side])
        assert res.sides[side].motion_span == pytest.approx(ms, abs=1e-9)


@pytest.mark.parametrize('pattern', PATTERNS)
def test_stroke_pattern_classified(pattern):
    rec, _ = generate(SyntheticConfig(pattern=pattern, duration=5.0, noise=0.0005, seed=3))
    res = analyze(rec)
    assert res.pattern == pattern
    assert {s.pattern for s in res.sides.values()} == {pattern}


def test_fast_run_with_noise_dropouts_and_another_heading():
    cfg = SyntheticConfig(mean_speed=2.54, speed_amplitude=0.4, cadence=1.6, contact_angle_deg=-70,
                          release_angle_deg=40, pattern='double_looping', noise=0.001, dropout=0.02,
                          heading_deg=-130, lag=0.03, seed=7)
    rec, truth = generate(cfg)
    res = analyze(rec)
    for side in ('left', 'right'):
        s = res.sides[side]
        _matched(s.pushes, truth.contact_times[side], tol=2.5 / 60)
        assert len(s.pushes) >= len(truth.contact_times[side]) - 1
        # fast: a frame is ~8 deg of rim rotation; contact/release within 5 deg, thetaP within 6
        assert np.median([p.contact_deg for p in s.pushes]) == pytest.approx(cfg.contact_angle_deg, abs=5)
        assert np.median([p.release_deg for p in s.pushes]) == pytest.approx(cfg.release_angle_deg, abs=5)
        assert np.median([p.propulsion_deg for p in s.pushes]) == pytest.approx(110, abs=6)
        assert s.push_frequency == pytest.approx(cfg.cadence, rel=0.03)
        ok = np.isfinite(s.arm.elbow_deg)
        assert np.max(np.abs(s.arm.elbow_deg[ok] - truth.elbow_deg[side][ok])) < JOINT_TOL * 3
        assert np.median(np.abs(s.arm.elbow_deg[ok] - truth.elbow_deg[side][ok])) < JOINT_TOL / 3
    assert res.speed_stats.mean == pytest.approx(cfg.mean_speed, abs=0.02)
    assert res.speed_stats.max == pytest.approx(cfg.mean_speed + cfg.speed_amplitude, abs=0.03)
    assert res.contact_lag == pytest.approx(cfg.lag, abs=1.5 / 60)
    assert res.pattern == 'double_looping'


def test_cross_correlation_lag_of_a_pure_shift():
    # constant speed: the right arm is the left arm delayed by exactly `lag`
    rec, _truth = generate(SyntheticConfig(speed_amplitude=0.0, lag=0.08))
    res = analyze(rec)
    assert res.lag == pytest.approx(0.08, abs=0.005)
    assert res.lag_phase_deg == pytest.approx(360 * 0.08 * 1.0, abs=2.0)
    a = np.sin(np.linspace(0, 20, 600))
    assert lag_by_xcorr(a[:-6], a[6:], 60.0, 0.5) == pytest.approx(-0.1, abs=1e-3)


def test_backward_rolling_flips_rd():
    """Mirror the run in time: the wheel rolls backwards, angles stay positive along the push."""
    rec, _ = generate(SyntheticConfig(duration=5.0))
    back = rec.take(slice(None, None, -1))
    back.t = rec.t.copy()
    res = analyze(back)
    for s in res.sides.values():
        assert s.rd == -1
        assert s.pushes
        for p in s.pushes:
            # the reversed push runs from the old release to the old contact; thetaP stays > 0
            assert p.propulsion_deg == pytest.approx(105.0, abs=3.0)
            assert p.contact_deg == pytest.approx(-50.0, abs=3.0)
    assert res.speed_stats.mean == pytest.approx(-0.81, abs=0.02)


def test_classify_recovery_heuristic():
    s = np.linspace(0, 1, 50)
    r = 0.28
    assert classify_recovery(r + 0.1 * np.sin(np.pi * s) ** 2, r, 0.03) == 'single_looping'
    assert classify_recovery(r - 0.1 * np.sin(np.pi * s) ** 2, r, 0.03) == 'semicircular'
    assert classify_recovery(r + 0.1 * np.sin(2 * np.pi * s), r, 0.03) == 'double_looping'
    assert classify_recovery(r + 0.01 * s, r, 0.03) == 'arcing'


def test_fill_gaps_and_motion_span():
    t = np.arange(10) / 10
    x = np.arange(10.0)
    valid = np.ones(10, bool)
    valid[[3, 4]] = False
    valid[7:] = False
    out = fill_gaps(x, valid, t, max_gap=0.35)
    assert out[3] == pytest.approx(3.0) and out[4] == pytest.approx(4.0)
    assert np.isnan(out[7:]).all()  # no valid sample after: never extrapolated
    assert np.isnan(fill_gaps(x, valid, t, max_gap=0.2)[3])
    ms, _pts = motion_span(np.array([[0, 0], [1, 0], [0.5, 0.2], [0, 1.0], [np.nan, 5]]))
    assert ms == pytest.approx(np.sqrt(2))


def test_npz_round_trip_and_cli(tmp_path, capsys):
    rec, _ = generate(SyntheticConfig(duration=4.0, dropout=0.02))
    path = save_npz(rec, tmp_path / 'run.npz')
    back = load_npz(path)
    assert sorted(back.bodies) == sorted(rec.bodies)
    for name, b in rec.bodies.items():
        np.testing.assert_array_equal(back.bodies[name].tracked, b.tracked)
        np.testing.assert_array_equal(back.bodies[name].position, b.position)
    out = tmp_path / 'png'
    assert analyze_main([str(path), '--out', str(out), '--csv', str(tmp_path / 'p.csv')]) == 0
    text = capsys.readouterr().out
    assert 'thetaC' in text and 'chair speed' in text and 'single_looping' in text
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert pngs == ['propulsion_joint_angles.png', 'propulsion_paths.png', 'propulsion_push_angles.png']
    assert all((out / p).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' for p in pngs)
    assert (tmp_path / 'p.csv').read_text().startswith('side,n,')
    assert analyze_main([str(path), '--no-plots', '--json', str(tmp_path / 'r.json')]) == 0
    summary = json.loads((tmp_path / 'r.json').read_text())
    assert summary['pattern'] == 'single_looping'
    assert summary['speed']['mean'] == pytest.approx(0.81, abs=0.01)
    assert summary['sides']['left']['push_frequency_hz'] == pytest.approx(1.0, rel=0.02)
    assert summary['push_table'][0]['theta_C'] == pytest.approx(-55.0, abs=ANGLE_TOL)
    assert analyze_main([str(tmp_path / 'missing.npz'), '--no-plots']) == 2


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def test_wheel_target_off_the_axle_in_any_mounting_gives_the_same_result(slow):
    rec, _, res = slow
    mount = _rot([0.3, -1.0, 0.5], 1.1)  # target axes fixed on the wheel, arbitrary
    offset = np.array([0.12, 0.0, -0.05])  # target 13 cm from the hub, on the wheel
    bodies = dict(rec.bodies)
    for side in ('left', 'right'):
        w = rec.bodies[f'wheel_{side}']
        pos = w.position + np.einsum('nij,j->ni', w.rotation, offset)
        bodies[f'wheel_{side}'] = BodyTrack(pos, w.rotation @ mount, w.tracked, w.quality)
    moved = analyze(Recording(rec.t, bodies))
    for side in ('left', 'right'):
        np.testing.assert_allclose(moved.sides[side].arm.hub, res.sides[side].arm.hub, atol=1e-6)
        a = [(p.contact_deg, p.release_deg) for p in moved.sides[side].pushes]
        b = [(p.contact_deg, p.release_deg) for p in res.sides[side].pushes]
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_marker_only_capture_without_chair_body(slow):
    """TRC/C3D-style data: positions only; chair frame from the hubs, wheel rate from the speed."""
    rec, truth, _ = slow
    keep = [n for n in rec.bodies if n != 'chair']
    markers = {n: rec.bodies[n].position for n in keep}
    res = analyze(Recording(rec.t, {}, markers))
    c = truth.config
    for side in ('left', 'right'):
        s = res.sides[side]
        assert s.arm.wheel_angle is None
        assert len(s.pushes) >= len(truth.contact_times[side]) - 1
        for p in s.pushes:
            assert p.contact_deg == pytest.approx(c.contact_angle_deg, abs=ANGLE_TOL)
            assert p.release_deg == pytest.approx(c.release_angle_deg, abs=ANGLE_TOL)
        np.testing.assert_allclose(s.arm.elbow_deg, truth.elbow_deg[side], atol=1e-9)
    assert res.speed_stats.mean == pytest.approx(c.mean_speed, abs=SPEED_TOL)


def test_missing_targets_are_clean_errors_or_skipped_sides(tmp_path, capsys):
    rec, _ = generate(SyntheticConfig(duration=3.0))
    no_frame = Recording(rec.t, {n: b for n, b in rec.bodies.items() if n not in ('chair', 'wheel_left')})
    with pytest.raises(ValueError, match='chair frame'):
        analyze(no_frame)
    one_side = Recording(rec.t, {n: b for n, b in rec.bodies.items() if not n.endswith('_right')})
    res = analyze(one_side)
    assert list(res.sides) == ['left'] and np.isnan(res.lag)
    with pytest.raises(ValueError):
        analyze(rec.take(slice(0, 5)))
    # a hand never tracked: that side is skipped
    hidden = dict(rec.bodies)
    hidden['hand_right'] = BodyTrack.empty(len(rec))
    assert list(analyze(Recording(rec.t, hidden)).sides) == ['left']
    bad = tmp_path / 'bad.npz'
    np.savez(bad, x=np.zeros(3))
    assert analyze_main([str(bad), '--no-plots']) == 2
    assert 'not a recording' in capsys.readouterr().err


def test_dropped_frames_and_shuffled_stamps(slow):
    """5 % of the frames lost (gaps in t) and the rest delivered out of order: same pushes."""
    rec, truth, _ = slow
    rng = np.random.default_rng(5)
    keep = np.sort(rng.choice(len(rec), size=int(0.95 * len(rec)), replace=False))
    keep = keep[(keep > 0) & (keep < len(rec) - 1)]
    lossy = rec.take(np.concatenate([[0], rng.permutation(keep), [len(rec) - 1]]))
    out = analyze(lossy)
    np.testing.assert_allclose(out.t, rec.t, atol=1e-12)
    c = truth.config
    for side in ('left', 'right'):
        s = out.sides[side]
        assert len(s.pushes) >= len(truth.contact_times[side]) - 1
        _matched(s.pushes, truth.contact_times[side])
        for attr, want in (('contact_deg', c.contact_angle_deg), ('release_deg', c.release_angle_deg)):
            assert np.median([getattr(p, attr) for p in s.pushes]) == pytest.approx(want, abs=ANGLE_TOL)
    assert out.speed_stats.mean == pytest.approx(c.mean_speed, abs=SPEED_TOL)


def test_cli_on_a_recorded_dtrack_stream(tmp_path, capsys):
    """Synthetic run -> DTrack2 datagrams (mm, column-wise rotations) with the ids of the shipped
    config/thesis_targets.yaml -> recorded log -> mocap_analyze --names that file."""
    from ament_index_python.packages import get_package_share_directory

    from mocap_bridge.sources import recording_to_datagrams, write_dtrack_log

    params = Path(get_package_share_directory('mocap_bridge')) / 'config' / 'thesis_targets.yaml'
    order = yaml.safe_load(params.read_text())['/**']['ros__parameters']['body_names']
    rec, truth = generate(SyntheticConfig(duration=4.0))
    assert set(rec.bodies) <= set(order)  # the synthetic run uses the shipped target names
    ids = {name: order.index(name) for name in rec.bodies}
    log = tmp_path / 'run.dtrack'
    datagrams = recording_to_datagrams(rec, ids)
    write_dtrack_log(log, [(float(t), d) for t, d in zip(rec.t, datagrams, strict=True)])
    csv_path = tmp_path / 'p.csv'
    assert analyze_main([str(log), '--no-plots', '--csv', str(csv_path), '--names', str(params)]) == 0
    out = capsys.readouterr().out
    assert 'stroke pattern (heuristic): single_looping' in out
    rows = list(csv.DictReader(csv_path.open()))
    assert len(rows) >= 6
    for r in rows:
        assert float(r['theta_C']) == pytest.approx(truth.config.contact_angle_deg, abs=ANGLE_TOL)
        assert float(r['theta_R']) == pytest.approx(truth.config.release_angle_deg, abs=ANGLE_TOL)
    # without names the bodies are body<id>: nothing to analyse is a clean error
    assert analyze_main([str(log), '--no-plots']) == 2


def test_ramp_gives_the_same_chair_frame_result(slow):
    """Sec. 5.2.7: on a 9 deg ramp the analysis, done in the chair frame, sees the flat-ground run."""
    _, _, flat = slow
    ramp = analyze(generate(SyntheticConfig(incline_deg=9.0))[0])
    for side in ('left', 'right'):
        np.testing.assert_allclose(ramp.sides[side].arm.elbow_deg, flat.sides[side].arm.elbow_deg, atol=1e-9)
        np.testing.assert_allclose([p.contact_deg for p in ramp.sides[side].pushes],
                                   [p.contact_deg for p in flat.sides[side].pushes], atol=1e-6)
    assert ramp.speed_stats.mean == pytest.approx(flat.speed_stats.mean, abs=1e-9)


_NAMES = ['chair', 'wheel_left', 'wheel_right', 'hand_left', 'shoulder_left', 'upper_arm_left',
          'forearm_left', 'waist']


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 80), nan_fraction=st.floats(0.0, 1.0),
       scale=st.sampled_from([1e-6, 1.0, 1e3, 1e12]))
def test_random_recordings_give_a_result_or_a_value_error(seed, n, nan_fraction, scale):
    """Random positions/rotations, NaNs, untracked frames, jittery stamps: never an unexpected crash."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 2, n)) if rng.random() < 0.5 else np.arange(n) / 60.0
    bodies = {}
    for name in _NAMES[:rng.integers(0, len(_NAMES) + 1)]:
        pos = rng.normal(0, scale, (n, 3))
        pos[rng.random(n) < nan_fraction] = np.nan
        bodies[name] = BodyTrack(pos, rng.normal(0, 1, (n, 3, 3)), rng.random(n) > nan_fraction / 2,
                                 rng.random(n))
    try:
        res = analyze(Recording(t, bodies))
    except ValueError:
        return
    for s in res.sides.values():
        assert all(p.t_contact <= p.t_release for p in s.pushes)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
def test_damaged_real_runs_never_crash_and_never_warn(seed):
    """A run with long occlusions of every target and 2 % of 1 m position spikes."""
    rng = np.random.default_rng(seed)
    base, _ = _short_run()
    bodies = {}
    for name, b in base.bodies.items():
        pos, tracked = b.position.copy(), b.tracked.copy()
        a = rng.integers(0, len(pos))
        tracked[a:a + rng.integers(0, 200)] = False
        spikes = rng.random(len(pos)) < 0.02
        pos[spikes] += rng.normal(0, 1.0, (int(spikes.sum()), 3))
        bodies[name] = BodyTrack(pos, b.rotation, tracked, b.quality)
    with warnings.catch_warnings():
        warnings.simplefilter('error', RuntimeWarning)
        try:
            res = analyze(Recording(base.t, bodies))
        except ValueError:
            return
    for s in res.sides.values():
        assert all(p.t_contact <= p.t_release for p in s.pushes)


_SHORT: list = []


def _short_run():
    if not _SHORT:
        _SHORT.append(generate(SyntheticConfig(duration=3.0)))
    return _SHORT[0]
