"""mecanum_excite: its pure parts, and real runs through the entry points against sim_node and
against driver_node on the board emulator's pty; the bags are read back with rosbags."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from mecanum_calibration.bag_input import read_recording
from mecanum_calibration.excite import (
    EXIT_BOARD,
    EXIT_DONE,
    EXIT_SPEED,
    EXIT_START,
    GapWatch,
    _wait_for_start,
    board_estopped,
    checked_args,
    make_plan,
    over_speed,
)
from mecanum_calibration.signals import uniform_grid
from mecanum_ros_common.bagio import bag_topics, read_bag
from nexus_driver.emulator_harness import control_request

finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(derandomize=True, deadline=None, max_examples=200)
@given(st.lists(finite, min_size=4, max_size=4), st.floats(0.1, 100.0),
       st.sampled_from([None, math.nan, math.inf, -math.inf]), st.integers(0, 3))
def test_any_wheel_beyond_the_limit_or_not_finite_stops_the_run(speeds, limit, poison, wheel):
    if poison is not None:
        speeds[wheel] = poison
    beyond = poison is not None or any(abs(v) > limit for v in speeds)
    assert over_speed(speeds, limit) == beyond


@settings(derandomize=True, deadline=None, max_examples=200)
@given(st.lists(st.floats(0.0, 0.2), min_size=12, max_size=200), st.floats(0.005, 0.05))
def test_a_gap_stops_the_run_exactly_where_the_identification_would_refuse_it(extra, period):
    """The run stops at the first gap in the joint_states stamps the identification refuses (the
    driver re-handshaking after a silent board), so the bag before it stays one usable run."""
    stamps = [0.0]
    for k, late in enumerate(extra):  # the first samples set the period
        stamps.append(stamps[-1] + period + (late if k >= 12 else 0.0))
    watch, stop = GapWatch(), None
    for k, stamp in enumerate(stamps):
        if watch.gap(stamp) is not None:
            stop = k
            break
    kept = np.array(stamps[:stop])
    uniform_grid(kept)  # what is kept, the identification takes
    if stop is not None:
        with pytest.raises(ValueError, match='gap'):
            uniform_grid(np.array(stamps[:stop + 1]))


def test_the_plan_holds_each_sample_and_ends():
    plan = make_plan('prbs', 0.4, (0.1, 5.0), 2.0, 50.0, seed=1)
    assert plan.samples.shape == (100, 4) and np.all(np.abs(plan.samples) <= 0.4 + 1e-12)
    np.testing.assert_array_equal(plan.at(0.5), plan.samples[25])
    np.testing.assert_array_equal(plan.at(0.519), plan.samples[25])
    assert plan.at(2.0) is None and np.all(plan.at(-1.0) == 0.0)


def test_the_board_e_stop_is_read_from_the_driver_diagnostics():
    assert board_estopped({'status_flags': '2'}) and board_estopped({'status_flags': '7'})
    assert not board_estopped({'status_flags': '4'}) and not board_estopped({})
    assert not board_estopped({'status_flags': 'junk'})


@pytest.mark.parametrize('argv, reason', [
    (['--target', 'board', '--mode', 'effort'], 'no wheel moments'),
    (['--mode', 'duty', '--amplitude', '1.5'], 'beyond what wheel_duty takes'),
    (['--mode', 'speed', '--amplitude', '8', '--speed-limit', '5'], 'beyond --speed-limit'),
    (['--band', '3', '1'], 'band'),
])
def test_runs_the_nodes_would_refuse_are_refused_before_start(tmp_path, argv, reason):
    with pytest.raises(ValueError, match=reason):
        checked_args([*argv, '--output', str(tmp_path / 'bag')])


def test_an_existing_bag_is_never_overwritten(processes, tmp_path):
    (tmp_path / 'bag').mkdir()
    process = processes.start('mecanum_excite', '--output', str(tmp_path / 'bag'))
    assert process.wait(timeout=60) == EXIT_START
    log = processes.started[-1][1].read_text()
    assert log.count('cannot start:') == 1 and 'Traceback' not in log


def messages(bag, topic):
    return [deserialize_message(m.data, JointState) for m in read_bag(bag, [topic])]


def excite(processes, namespace, bag, *options):
    return processes.start('mecanum_excite', '--output', str(bag), *options,
                           '--ros-args', '-r', f'__ns:=/{namespace}')


class _Spins:
    """An executor that only counts its spins."""

    def __init__(self) -> None:
        self.spins = 0

    def spin_once(self, timeout_sec: float) -> None:
        self.spins += 1


def test_the_run_starts_only_once_joint_states_reach_the_bag():
    """The recorder subscribes on discovery and can match after the run's own subscription: under
    load a CI run's bag missed its first 0.6 s of joint_states (3.42 s recorded of a 4 s run)."""
    run = SimpleNamespace(joint_states=10, input=SimpleNamespace(get_subscription_count=lambda: 1),
                          args=SimpleNamespace(mode='duty'))
    executor = _Spins()
    assert _wait_for_start(executor, run, 30.0, lambda: 1 if executor.spins >= 5 else 0) is None
    assert executor.spins == 5
    why = _wait_for_start(_Spins(), run, 0.2, lambda: 0)
    assert why is not None and 'none reached the bag' in why


@pytest.mark.ros
def test_a_duty_run_against_sim_node_records_a_bag_the_identification_reads(processes, tmp_path):
    processes.start('sim_node', '--ros-args', '-r', '__ns:=/exsim', '-p', 'encoder_counts_per_rev:=3072')
    bag = tmp_path / 'run'
    run = excite(processes, 'exsim', bag, '--target', 'sim', '--mode', 'duty', '--signal', 'multisine',
                 '--amplitude', '0.3', '--band', '0.2', '2.0', '--duration', '4', '--speed-limit', '20')
    assert run.wait(timeout=120) == EXIT_DONE
    topics = bag_topics(bag)  # the vehicle's own names, its namespace taken off
    assert {'/joint_states', '/wheel_duty', '/ground_truth'} <= set(topics)
    duty = messages(bag, '/wheel_duty')
    assert len(duty) > 100 and max(max(abs(v) for v in m.effort) for m in duty) <= 0.3 + 1e-9
    assert any(max(abs(v) for v in m.effort) > 0.2 for m in duty)
    assert list(duty[-1].effort) == [0.0] * 4  # the stop sends zero
    recording = read_recording(bag)
    assert recording.kind == 'duty' and recording.truth is not None
    assert recording.t[-1] > 3.5 and np.ptp(recording.angles) > 0.1


@pytest.mark.ros
def test_the_speed_limit_stops_the_run_at_once_with_zero(processes, ros_probe, tmp_path):
    processes.start('sim_node', '--ros-args', '-r', '__ns:=/exfast')
    joints = ros_probe.collect(JointState, '/exfast/joint_states')
    bag = tmp_path / 'fast'
    run = excite(processes, 'exfast', bag, '--mode', 'duty', '--signal', 'prbs', '--amplitude', '0.8',
                 '--band', '0.1', '0.5', '--duration', '30', '--speed-limit', '3')
    assert run.wait(timeout=120) == EXIT_SPEED
    log = processes.started[-1][1].read_text()
    assert 'beyond --speed-limit 3' in log
    duty = messages(bag, '/wheel_duty')
    assert list(duty[-1].effort) == [0.0] * 4
    assert len(duty) < 30 * 50  # stopped long before the end of the signal
    # the zero wheel_commands after it: sim_node's speed loops brake the wheels to rest
    ros_probe.wait_for(lambda: joints and np.allclose(joints[-1].velocity, 0.0, atol=1e-2), timeout=30,
                       what='wheels braked to rest')


class Board:
    def __init__(self, processes, folder):
        self.link, self.control_path = folder / 'nexus', folder / 'nexus.ctl'
        processes.start('nexus_emulator', '--link', str(self.link), '--control', str(self.control_path))
        deadline = time.monotonic() + 30.0
        while not (self.link.exists() and self.control_path.exists()):
            assert time.monotonic() < deadline, 'the emulator did not start'
            time.sleep(0.05)

    def control(self, request):
        return control_request(self.control_path, request)


@pytest.mark.ros
def test_a_duty_run_through_driver_node_on_the_board_and_its_e_stop(processes, tmp_path):
    board = Board(processes, tmp_path)
    processes.start('driver_node', '--ros-args', '-r', '__ns:=/exboard', '-p', f'port:={board.link}')
    bag = tmp_path / 'board'
    run = excite(processes, 'exboard', bag, '--target', 'board', '--mode', 'duty', '--signal', 'prbs',
                 '--amplitude', '0.3', '--band', '0.2', '2.0', '--duration', '3', '--speed-limit', '20')
    assert run.wait(timeout=120) == EXIT_DONE
    assert {'/joint_states', '/wheel_duty'} <= set(bag_topics(bag))
    pwm = board.control('executed_pwm')['executed']
    assert len(pwm) > 50 and all(max(abs(v) for v in d) <= 0.3 + 1e-3 for _, d, _ in pwm)
    recording = read_recording(bag)
    assert recording.kind == 'duty' and recording.t[-1] > 2.5 and np.ptp(recording.angles) > 0.1
    # a second run, and the board's e-stop button in the middle of it: the run stops, zero sent
    second = tmp_path / 'estop'
    run = excite(processes, 'exboard', second, '--target', 'board', '--mode', 'duty', '--amplitude', '0.3',
                 '--duration', '60', '--speed-limit', '20')
    deadline = time.monotonic() + 60.0
    while len(board.control('executed_pwm')['executed']) < len(pwm) + 50:
        assert time.monotonic() < deadline and run.poll() is None, 'the second run drives'
        time.sleep(0.1)
    board.control('estop')
    assert run.wait(timeout=60) == EXIT_BOARD
    assert 'e-stopped' in processes.started[-1][1].read_text()
    assert list(messages(second, '/wheel_duty')[-1].effort) == [0.0] * 4
