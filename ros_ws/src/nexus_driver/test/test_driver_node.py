"""driver_node as a real process against the emulator on a real pty (hardware_stack: mecanum_bringup's
tests)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from hypothesis import given
from hypothesis import strategies as st
from sensor_msgs.msg import JointState

from mecanum_kinematics import MecanumGeometry
from mecanum_kinematics.joint_commands import JOINT_NAMES

pytestmark = pytest.mark.ros


def wheel_command(speeds, names=JOINT_NAMES) -> JointState:
    msg = JointState()
    msg.name = list(names)
    msg.velocity = [float(v) for v in speeds]
    return msg


def link_values(diagnostics, namespace) -> dict[str, str]:
    """Key/values of the newest driver status of ``namespace``."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name.startswith(f'/{namespace}/driver_node'):
                return {kv.key: kv.value for kv in status.values} | {'_level': status.level}
    return {}


def start_driver(processes, ros_probe, board, namespace, *params, executable='driver_node'):
    processes.start(executable, '--ros-args', '-r', f'__ns:=/{namespace}', '-p', f'port:={board.link}',
                    *params)
    joints = ros_probe.collect(JointState, f'/{namespace}/joint_states')
    diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
    return joints, diagnostics


def executed(board) -> list[tuple[int, list[float], float]]:
    return board.control('executed')['executed']


def drive_until(pub, command, condition, what: str, timeout: float = 20.0) -> None:
    """Publish ``command`` at 20 Hz until ``condition()`` holds (bounded): the command stays fresh
    while it is judged, however late this process runs on a loaded machine."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pub.publish(command)
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f'{what}: not within {timeout} s')


def scaled(speeds, target, quantum: float = 2e-3) -> bool:
    """``speeds`` is ``c * target`` for some 0 <= c <= 1 (a stop on its way, or either end): one
    factor on all wheels, within the wire's mrad/s rounding."""
    target = np.asarray(target, dtype=float)
    c = float(np.dot(speeds, target) / np.dot(target, target))
    return -1e-9 <= c <= 1.0 + 1e-6 and np.allclose(speeds, c * target, atol=quantum)


def check_ramp(set_points, start, limit: float = 1.0, period: float = 0.02) -> None:
    """Set points the board obeyed during a stop from ``start`` (rad/s): one factor on all wheels,
    each wheel monotonically to zero without reversing, every step within the body deceleration
    ``limit`` over at most two command periods (the link's cap after a stall), never a step to zero
    from speed; the last is zero."""
    wheels = np.array([start, *set_points], dtype=float)
    assert all(scaled(w, start) for w in wheels), 'not one factor on all wheels'
    assert np.all(wheels * np.sign(wheels[0]) >= -1e-9), 'a wheel reversed'
    assert np.all(np.diff(np.abs(wheels), axis=0) <= 2e-3), 'a wheel sped up'
    twists = MecanumGeometry().forward(wheels)
    step = np.hypot(*np.diff(twists, axis=0)[:, :2].T)
    assert np.max(step) <= limit * 2 * period + 1e-3, f'a step of {np.max(step):.3f} m/s'
    assert np.all(wheels[-1] == 0.0)
    assert len(set_points) > 10, 'a step, not a ramp'


def stop_set_points(board, since: int) -> list[list[float]]:
    """The set points the board obeyed from index ``since`` on, up to the first zero."""
    points = [speeds for _, speeds, _ in executed(board)[since:]]
    zero = next(i for i, p in enumerate(points) if p == [0.0] * 4)
    return points[:zero + 1]


def test_driver_drives_by_joint_name_zeroes_stale_and_nan_and_stops_on_shutdown(
        processes, ros_probe, emulator):
    board = emulator('--counts-per-turn', '768')  # a board counting one edge: the driver adapts
    joints, diagnostics = start_driver(processes, ros_probe, board, 'drv')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states from the driver')
    first = executed(board)[0]
    assert first[1] == [0.0] * 4  # the first command of a session is zero
    pub = ros_probe.node.create_publisher(JointState, '/drv/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    # Wheel speeds the rigid vehicle can follow (a consistent set: forward, left, turning left).
    target = [round(float(w), 3) for w in MecanumGeometry().inverse(0.1, 0.05, 0.3)]
    shuffled = [JOINT_NAMES[i] for i in (2, 0, 3, 1)]
    drive_until(pub, wheel_command([target[i] for i in (2, 0, 3, 1)], shuffled),  # names reordered
                lambda: executed(board)[-1][1] == target
                and np.allclose(joints[-1].velocity, target, atol=0.4),
                'the target on the board and its measured speeds')
    assert list(joints[-1].name) == JOINT_NAMES
    ros_probe.wait_for(lambda: 'link_state' in link_values(diagnostics, 'drv'), what='driver diagnostics')
    values = link_values(diagnostics, 'drv')
    assert values['link_state'] == 'ready' and values['_level'] == DiagnosticStatus.OK
    assert int(values['battery_mv']) == 12300 and int(values['decoder_crc_errors']) == 0

    # Stale: no more wheel_commands -> after cmd_timeout (0.5 s) the stop, then zeros, at the fixed rate.
    ros_probe.wait_for(lambda: executed(board)[-1][1] == [0.0] * 4, what='zero after cmd_timeout')
    stats = board.control('stats')
    assert stats['watchdog_trips'] == 0  # the driver kept commanding: the board never timed out
    # At rest, joint positions are the board's counts (768 per turn here) in radians.
    ros_probe.wait_for(lambda: np.allclose(joints[-1].velocity, 0.0), what='wheels at rest')
    ros_probe.wait_for(
        lambda: np.allclose(joints[-1].position,
                            np.array(board.control('state')['counts']) * 2 * math.pi / 768,
                            atol=2.5 * 2 * math.pi / 768),  # the last FEEDBACK may be 2 counts behind
        what='positions from counts')

    # NaN: never reaches the board; zero is sent instead.
    drive_until(pub, wheel_command(target), lambda: executed(board)[-1][1] == target, 'driving again')
    pub.publish(wheel_command([1.0, math.nan, 1.0, 1.0]))
    ros_probe.wait_for(lambda: executed(board)[-1][1] == [0.0] * 4, what='zero after a NaN command')
    assert all(all(math.isfinite(v) for v in speeds) for _, speeds, _ in executed(board))
    ros_probe.wait_for(lambda: int(link_values(diagnostics, 'drv').get('rejected_commands', 0)) >= 1,
                       what='the NaN command counted')

    # Beyond max_command_speed (50 rad/s, as sim_node) or a joint named twice: rejected, counted and
    # the stop begins, never clamped to a full-speed command (kept fresh while judged).
    hostile = [wheel_command([1e308] * 4), wheel_command([1e6, -1e6, 1e6, -1e6]),
               wheel_command([2.0, 2.0, 2.0, 2.0, -2.0], [*JOINT_NAMES, JOINT_NAMES[0]])]
    for bad in hostile:
        drive_until(pub, wheel_command(target), lambda: executed(board)[-1][1] == target, 'driving again')
        drive_until(pub, bad, lambda: executed(board)[-1][1] == [0.0] * 4, f'zero for {list(bad.velocity)}')
    assert all(scaled(speeds, target) for _, speeds, _ in executed(board))
    ros_probe.wait_for(lambda: int(link_values(diagnostics, 'drv').get('rejected_commands', 0)) >= 4,
                       what='the hostile commands counted')

    # Shutdown (SIGINT) while driving: the stop is played out, the last command the board obeyed is zero.
    drive_until(pub, wheel_command(target), lambda: executed(board)[-1][1] == target,
                'driving before the shutdown')
    since = len(executed(board))
    driver = processes.started[-1][0]
    assert processes.stop(driver) == 0
    ros_probe.wait_for(lambda: executed(board)[-1][1] == [0.0] * 4, timeout=5.0, what='zero at shutdown')
    check_ramp(stop_set_points(board, since), target)


@pytest.mark.parametrize('how', ['timeout', 'nan', 'absurd'])
def test_a_timeout_or_a_rejected_command_ramps_the_set_points_down_never_a_step(
        processes, ros_probe, emulator, how):
    """What the board obeyed after the commands stopped (or a bad one came): set points ramping
    down along the stop profile, not zero at once from speed (the board's PID would brake as hard
    as the motors allow); a valid command afterwards drives again."""
    board = emulator()
    timeout = '0.3' if how == 'timeout' else '30.0'
    joints, diagnostics = start_driver(processes, ros_probe, board, 'ramp', '-p', f'cmd_timeout:={timeout}')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states from the driver')
    pub = ros_probe.node.create_publisher(JointState, '/ramp/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    target = [8.0] * 4  # 0.4 m/s straight ahead
    drive_until(pub, wheel_command(target), lambda: executed(board)[-1][1] == target
                and np.allclose(joints[-1].velocity, target, atol=0.4), 'driving at 0.4 m/s')
    since = len(executed(board))
    if how == 'nan':
        pub.publish(wheel_command([8.0, math.nan, 8.0, 8.0]))
    elif how == 'absurd':
        pub.publish(wheel_command([1e6] * 4))
    ros_probe.wait_for(lambda: executed(board)[-1][1] == [0.0] * 4, what='the stop at its end')
    check_ramp(stop_set_points(board, since), target)
    ros_probe.wait_for(lambda: int(link_values(diagnostics, 'ramp').get('stops', 0)) >= 1,
                       what='the stop counted')
    values = link_values(diagnostics, 'ramp')
    assert int(values['rejected_commands']) == (how != 'timeout')
    drive_until(pub, wheel_command(target), lambda: executed(board)[-1][1] == target, 'driving again')


def test_each_new_command_reaches_the_board_on_arrival_not_at_the_refresh_tick(
        processes, ros_probe, emulator):
    """With a slow refresh (command_rate 5 Hz: a tick every 200 ms) a stream of distinct commands
    at 40 Hz still reaches the board command by command, in order: each goes out when it arrives
    (the driver's serial thread wakes on it), not with whatever is newest at the next tick."""
    board = emulator()
    joints, _ = start_driver(processes, ros_probe, board, 'fresh', '-p', 'command_rate:=5.0')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states from the driver')
    pub = ros_probe.node.create_publisher(JointState, '/fresh/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    drive_until(pub, wheel_command([1.0] * 4), lambda: executed(board)[-1][1] == [1.0] * 4, 'driving')
    since = len(executed(board))
    stream = [round(1.0 + 0.02 * (i + 1), 3) for i in range(40)]
    for speed in stream:  # 1 s of commands; the 5 Hz tick alone would carry about 5 of them
        pub.publish(wheel_command([speed] * 4))
        time.sleep(0.025)
    ros_probe.wait_for(lambda: executed(board)[-1][1] == [stream[-1]] * 4, what='the last command')
    seen = [speeds[0] for _, speeds, _ in executed(board)[since:] if speeds[0] in stream]
    assert seen == sorted(seen), 'an older command reached the board after a newer one'
    assert len(set(seen)) >= len(stream) // 2, f'only {len(set(seen))} of {len(stream)} commands sent'


def test_wheel_and_encoder_signs_map_a_mirrored_kit(processes, ros_probe, emulator):
    board = emulator('--motor-signs', '1,-1,1,-1', '--encoder-signs', '1,-1,1,-1')
    joints, _ = start_driver(processes, ros_probe, board, 'signs', '-p', 'wheel_signs:=[1, -1, 1, -1]',
                             '-p', 'encoder_signs:=[1, -1, 1, -1]')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states')
    pub = ros_probe.node.create_publisher(JointState, '/signs/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    # On the wire: the board's directions, which turn every wheel forward; the driver's joint
    # states are forward too.
    drive_until(pub, wheel_command([3.0] * 4),
                lambda: executed(board)[-1][1] == [3.0, -3.0, 3.0, -3.0]
                and all(w > 2.0 for w in board.control('state')['wheel_speeds'])
                and np.allclose(joints[-1].velocity, 3.0, atol=0.4)
                and board.control('state')['pose'][0] > 0.05, 'signed command, forward wheels')
    assert abs(board.control('state')['pose'][1]) < 0.01
    assert all(p > 0.0 for p in joints[-1].position)


def test_emulator_killed_and_restarted_driver_reconnects_and_resumes(processes, ros_probe, emulator):
    board = emulator()
    joints, diagnostics = start_driver(processes, ros_probe, board, 'plug')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states')
    pub = ros_probe.node.create_publisher(JointState, '/plug/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    board.kill()  # unplugged: the pty vanishes under the driver
    ros_probe.wait_for(lambda: link_values(diagnostics, 'plug').get('link_state') != 'ready',
                       what='the driver noticing the unplug')
    for path in (board.link, board.control_path):
        path.unlink(missing_ok=True)
    board.start()  # plugged in again (a new pty behind the same link)
    ready_at = time.monotonic()
    # Bounded wait: the reconnect backoff is capped at 0.5 s, so 2 s is ample.
    while not executed(board) and time.monotonic() - ready_at < 2.0:
        pub.publish(wheel_command([2.0] * 4))
        time.sleep(0.05)
    history = executed(board)
    assert history, 'the driver did not reconnect within 2 s of the board coming back'
    assert history[0][1] == [0.0] * 4  # the first command after a reconnect is zero
    drive_until(pub, wheel_command([2.0] * 4), lambda: executed(board)[-1][1] == [2.0] * 4, 'resumed driving')
    ros_probe.wait_for(lambda: int(link_values(diagnostics, 'plug').get('disconnects', 0)) >= 1
                       and link_values(diagnostics, 'plug')['link_state'] == 'ready', what='diagnostics')


def test_a_noisy_line_is_survived_counted_and_never_moves_a_wheel_wrongly(processes, ros_probe, emulator):
    # 1 % of the board's bytes get a flipped bit: about a quarter of the 32-byte FEEDBACKs are hit
    board = emulator('--corrupt', '0.01', '--direction', 'tx')
    joints, diagnostics = start_driver(processes, ros_probe, board, 'noisy')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states through the noise')
    pub = ros_probe.node.create_publisher(JointState, '/noisy/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    drive_until(pub, wheel_command([2.0] * 4),
                lambda: executed(board)[-1][1] == [2.0] * 4
                and np.allclose(joints[-1].velocity, 2.0, atol=0.4), 'driving through the noise')
    ros_probe.wait_for(lambda: int(link_values(diagnostics, 'noisy').get('decoder_crc_errors', 0))
                       + int(link_values(diagnostics, 'noisy').get('decoder_framing_errors', 0)) > 0,
                       what='the damaged frames counted')
    assert link_values(diagnostics, 'noisy')['link_state'] == 'ready'
    # the board only ever obeyed what was sent: the commanded speeds, zero, or a stop between them
    assert all(scaled(speeds, [2.0] * 4) for _, speeds, _ in executed(board))
    assert all(np.all(np.isfinite(j.velocity)) and np.all(np.isfinite(j.position)) for j in list(joints))


def test_wrong_protocol_version_is_an_error_and_nothing_moves(processes, ros_probe, emulator):
    board = emulator('--protocol-version', '3')
    _, diagnostics = start_driver(processes, ros_probe, board, 'wrong')
    pub = ros_probe.node.create_publisher(JointState, '/wrong/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    ros_probe.wait_for(lambda: link_values(diagnostics, 'wrong').get('link_state') == 'version_mismatch',
                       timeout=30.0, what='the version mismatch in diagnostics')
    for _ in range(20):
        pub.publish(wheel_command([5.0] * 4))
        time.sleep(0.05)
    values = link_values(diagnostics, 'wrong')
    assert values['_level'] == DiagnosticStatus.ERROR
    assert values['commands_sent'] == '0' and values['protocol_version'] == '3'
    assert board.control('stats')['commands'] == 0
    assert board.control('state')['wheel_speeds'] == [0.0] * 4


def diagnostic_samples(diagnostics, namespace) -> list[tuple[float, dict[str, str]]]:
    """(stamp in s, key/values) of every driver status of ``namespace`` so far."""
    out = []
    for array in list(diagnostics):
        for status in array.status:
            if status.name.startswith(f'/{namespace}/driver_node'):
                stamp = array.header.stamp.sec + 1e-9 * array.header.stamp.nanosec
                out.append((stamp, {kv.key: kv.value for kv in status.values} | {'_level': status.level}))
    return out


def test_a_board_rebooted_into_another_protocol_version_stops_the_driver_with_an_error(
        processes, ros_probe, emulator):
    board = emulator()
    joints, diagnostics = start_driver(processes, ros_probe, board, 'reflash')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states')
    pub = ros_probe.node.create_publisher(JointState, '/reflash/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    drive_until(pub, wheel_command([2.0] * 4), lambda: executed(board)[-1][1] == [2.0] * 4, 'driving')
    board.control('version 3')  # from here the board NAKs our frames BAD_VERSION, in its own framing
    board.control('reboot')
    obeyed = board.control('stats')['commands']
    # commanding on: the driver must notice the other board at once, not go on "driving"
    drive_until(pub, wheel_command([2.0] * 4),
                lambda: link_values(diagnostics, 'reflash').get('link_state') == 'version_mismatch'
                and link_values(diagnostics, 'reflash')['_level'] == DiagnosticStatus.ERROR,
                'the version mismatch at ERROR in diagnostics')
    values = link_values(diagnostics, 'reflash')
    assert values['protocol_version'] == '3' and int(values['unexpected_frames']) >= 1
    assert board.control('stats')['commands'] == obeyed  # the new board never obeyed a command
    ros_probe.wait_for(lambda: max(map(abs, board.control('state')['wheel_speeds'])) < 1e-3,
                       what='the wheels at rest')


def test_a_board_that_refuses_everything_gets_backed_off_handshakes_and_few_log_lines(
        processes, ros_probe, emulator):
    board = emulator('--never-ready')
    _, diagnostics = start_driver(processes, ros_probe, board, 'refuse')
    pub = ros_probe.node.create_publisher(JointState, '/refuse/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    started = time.monotonic()
    drive_until(pub, wheel_command([2.0] * 4),
                lambda: len(diagnostic_samples(diagnostics, 'refuse')) >= 5
                and int(diagnostic_samples(diagnostics, 'refuse')[-1][1]['handshakes']) >= 3,
                'four seconds of handshakes with the refusing board', timeout=60.0)
    samples = diagnostic_samples(diagnostics, 'refuse')
    (t0, first), (t1, last) = samples[0], samples[-1]
    # the backoff is capped at 0.5 s: at most two handshakes a second (was one per round trip)
    assert int(last['handshakes']) - int(first['handshakes']) <= 2.0 * (t1 - t0) + 3
    assert last['_level'] == DiagnosticStatus.ERROR and 'NOT_READY' in last['fault']
    assert board.control('stats')['commands'] == 0
    lines = processes.started[-1][1].read_text().splitlines()
    assert len(lines) <= 10 + 2.0 * (time.monotonic() - started)  # each kind of line every 5 s


@pytest.mark.parametrize(('executable', 'baud'), [
    ('driver_node', '-1'), ('driver_node', '99999999999'), ('driver_node', '12345'),
    ('hardware_stack', '0')])
def test_a_baud_rate_that_is_not_a_standard_one_is_refused_at_start(processes, executable, baud):
    process = processes.start(executable, '--ros-args', '-p', f'baud:={baud}', '-p', 'port:=/nonexistent')
    assert process.wait(60) == 2
    log = processes.started[-1][1].read_text()
    assert sum('cannot start:' in line for line in log.splitlines()) == 1 and 'baud' in log
    assert 'Traceback' not in log


@given(st.integers(-(2**63), 2**63 - 1))
def test_only_standard_baud_rates_are_accepted(baud):
    from nexus_driver.node import STANDARD_BAUD_RATES, check_baud

    if baud in STANDARD_BAUD_RATES:
        assert check_baud(baud) == baud
    else:
        with pytest.raises(ValueError, match='baud'):
            check_baud(baud)


def test_an_exception_in_the_serial_thread_is_reported_retried_with_a_backoff_and_survived(
        ros_probe, emulator, monkeypatch):
    """The real DriverNode in this process (its serial thread is the thing under test), the
    emulator on a real pty; the port's read raises something no handler expects, for a while."""
    from rclpy.parameter import Parameter

    from nexus_driver import node as driver_module

    failing = {'on': True}

    class FailingPort(driver_module.SerialPort):
        def read(self) -> bytes:
            if failing['on']:
                raise RuntimeError('boom in the serial thread')
            return super().read()

    monkeypatch.setattr(driver_module, 'SerialPort', FailingPort)
    board = emulator()
    diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
    driver = driver_module.DriverNode(context=ros_probe.context, namespace='boom',
                                      parameter_overrides=[Parameter('port', value=str(board.link))])
    try:
        ros_probe.executor.add_node(driver)
        ros_probe.wait_for(lambda: int(link_values(diagnostics, 'boom').get('io_errors', 0)) >= 3,
                           timeout=30.0, what='the serial thread errors in diagnostics')
        values = link_values(diagnostics, 'boom')
        assert values['_level'] == DiagnosticStatus.ERROR and 'boom in the serial thread' in values['fault']
        assert driver._io.is_alive()
        # backed off: reopened about every 0.5 s at most, never in a tight loop
        ros_probe.wait_for(lambda: len(diagnostic_samples(diagnostics, 'boom')) >= 4, what='more diagnostics')
        samples = diagnostic_samples(diagnostics, 'boom')
        (t0, first), (t1, last) = samples[0], samples[-1]
        assert int(last['connects']) - int(first['connects']) <= 2.0 * (t1 - t0) + 3
        failing['on'] = False  # the trouble is over: the same thread drives again
        ros_probe.wait_for(lambda: link_values(diagnostics, 'boom').get('link_state') == 'ready'
                           and link_values(diagnostics, 'boom')['_level'] == DiagnosticStatus.OK,
                           timeout=30.0, what='the driver back to ready and OK')
    finally:
        driver.close()
        ros_probe.executor.remove_node(driver)
        driver.destroy_node()


def wheel_duty(duty, names=JOINT_NAMES) -> JointState:
    msg = JointState()
    msg.name = list(names)
    msg.effort = [float(v) for v in duty]
    return msg


def test_wheel_duty_goes_out_as_set_pwm_under_the_speed_commands_rules(processes, ros_probe, emulator):
    """Open-loop duty (calibration runs): by joint name, bad ones -> zero (counted), silence -> zero,
    and the board's e-stop holds the wheels whatever duty arrives."""
    board = emulator()
    joints, diagnostics = start_driver(processes, ros_probe, board, 'pwm', '-p', 'wheel_signs:=[1,-1,1,1]')
    ros_probe.wait_for(lambda: len(joints) > 3, timeout=30.0, what='joint_states from the driver')
    pub = ros_probe.node.create_publisher(JointState, '/pwm/wheel_duty', 10)
    ros_probe.wait_for_subscribers(pub)
    pwm = lambda: board.control('executed_pwm')['executed']  # noqa: E731
    duty = [0.3, 0.2, -0.1, 0.25]
    on_board = [0.3, -0.2, -0.1, 0.25]  # wheel_signs apply to duty as to speeds
    shuffled = [JOINT_NAMES[i] for i in (3, 1, 0, 2)]
    drive_until(pub, wheel_duty([duty[i] for i in (3, 1, 0, 2)], shuffled),
                lambda: pwm() and pwm()[-1][1] == on_board and board.control('state')['mode'] == 'pwm',
                'SET_PWM with the duty on the board')
    ros_probe.wait_for(lambda: joints[-1].velocity[0] > 1.0, what='the duty turns the wheels')
    # beyond max_duty (0.6 by default), non-finite, a name twice, a wheel missing: zero speed, counted
    hostile = [wheel_duty([0.7, 0.0, 0.0, 0.0]), wheel_duty([math.inf, 0.0, 0.0, 0.0]),
               wheel_duty([0.1] * 5, [*JOINT_NAMES, JOINT_NAMES[1]]), wheel_duty([0.1] * 3, JOINT_NAMES[:3])]
    for bad in hostile:
        drive_until(pub, wheel_duty(duty), lambda: pwm()[-1][1] == on_board
                    and board.control('state')['mode'] == 'pwm', 'duty again')
        drive_until(pub, bad, lambda: board.control('state')['mode'] == 'speed'
                    and executed(board)[-1][1] == [0.0] * 4, f'zero for {list(bad.effort)}')
    assert all(max(abs(v) for v in d) <= 0.6 for _, d, _ in pwm())
    assert all(d == on_board for _, d, _ in pwm())
    ros_probe.wait_for(lambda: int(link_values(diagnostics, 'pwm').get('rejected_commands', 0)) >= 4,
                       what='the hostile duty counted')
    # silence: after cmd_timeout speed set points from the measured wheel speeds down to zero, never
    # the last duty, never zero duty (it would coast) nor zero speed at once (a lurch)
    drive_until(pub, wheel_duty(duty), lambda: board.control('state')['mode'] == 'pwm'
                and joints[-1].velocity[0] > 1.0
                and np.allclose(joints[-1].velocity, joints[-10].velocity, atol=0.1),
                'steady duty before silence')
    since = len(executed(board))
    measured = np.array(joints[-1].velocity)  # the board's own directions (encoder_signs all 1)
    ros_probe.wait_for(lambda: board.control('state')['mode'] == 'speed'
                       and executed(board)[-1][1] == [0.0] * 4, what='zero after cmd_timeout')
    ramp = stop_set_points(board, since)
    np.testing.assert_allclose(ramp[0], measured, rtol=0.25, atol=0.3)  # from where the wheels were
    check_ramp(ramp[1:], ramp[0])
    ros_probe.wait_for(lambda: np.allclose(joints[-1].velocity, 0.0, atol=0.05), what='wheels at rest')
    # the e-stop button: duty is refused by the board, the wheels stay still, diagnostics say so
    board.control('estop')
    count = len(pwm())
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        pub.publish(wheel_duty(duty))
        time.sleep(0.05)
    assert len(pwm()) == count
    assert all(abs(w) < 0.05 for w in board.control('state')['wheel_speeds'])
    ros_probe.wait_for(lambda: 'e-stopped' in next(
        (s.message for a in reversed(diagnostics) for s in a.status if s.name.startswith('/pwm/driver_node')),
        ''), what='e-stop in the diagnostics')


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_joint_states_carry_the_boards_sample_times_and_the_acked_duties_are_published(
        processes, ros_probe, emulator):
    """For a record of an open-loop run (calibration): joint_states are stamped when the board
    measured them, even when the driver reads them late (here: stopped for 0.2 s, then reading the
    frames that piled up at once), and each SET_PWM the board ACKed is published on
    wheel_duty_applied in wheel sense, stamped when the board got it."""
    import os
    import signal

    board = emulator()
    driver = processes.start('driver_node', '--ros-args', '-r', '__ns:=/stamps', '-p', f'port:={board.link}',
                             '-p', 'wheel_signs:=[1,-1,1,1]')
    joints = ros_probe.collect(JointState, '/stamps/joint_states')
    applied = ros_probe.collect(JointState, '/stamps/wheel_duty_applied')
    ros_probe.wait_for(lambda: len(joints) > 10, timeout=30.0, what='joint_states from the driver')
    pub = ros_probe.node.create_publisher(JointState, '/stamps/wheel_duty', 10)
    ros_probe.wait_for_subscribers(pub)
    duty = [0.2, 0.1, -0.1, 0.15]
    drive_until(pub, wheel_duty(duty), lambda: len(applied) >= 20, 'duties the board ACKed')
    assert all(list(m.effort) == pytest.approx(duty) and list(m.name) == list(JOINT_NAMES) for m in applied)
    stamps = [stamp_s(m) for m in list(applied)]
    assert np.all(np.diff(stamps) > 0)
    assert len(board.control('executed_pwm')['executed']) >= len(stamps)  # none the board did not obey
    # the driver stops reading for 0.2 s: the frames pile up and are read at once
    count = len(joints)
    os.kill(driver.pid, signal.SIGSTOP)
    time.sleep(0.2)
    os.kill(driver.pid, signal.SIGCONT)
    ros_probe.wait_for(lambda: len(joints) > count + 50, timeout=20.0, what='joint_states after the pause')
    sample_times = sorted(stamp_s(m) for m in list(joints)[count - 10:count + 50])
    gaps = np.diff(sample_times)
    assert np.max(gaps) < 0.1, f'joint_states stamps have a gap of {np.max(gaps):.3f} s over the pause'
