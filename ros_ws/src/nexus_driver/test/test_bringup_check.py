"""A kit wired against the vendor's convention: nexus_bringup (the real CLI process on the emulator's
pty) tells which sign to change, and the driver reports the board's runaway at ERROR. The emulator
closes its speed loop on the decoded vendor-phase counts, so a lone wrong motor or encoder sign is a
positive feedback loop there as on the kit."""

from __future__ import annotations

import subprocess
import time

import numpy as np
import pytest

from mecanum_kinematics.joint_commands import JOINT_NAMES


def bringup(console_script, port, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([console_script('nexus_bringup'), str(port), '--pulse', '0.4', *args],
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize(('wiring', 'turned', 'code', 'expect'), [
    ((), 'FL=forward,FR=forward,RL=forward,RR=forward', 0, ['FL: ok', 'FR: ok', 'RL: ok', 'RR: ok']),
    (('--motor-signs', '1,-1,1,1'), 'FR=backward', 1,
     ['FR        -', 'AGAINST', 'MOTOR_SIGN_FR flipped']),
    (('--encoder-signs', '1,1,-1,1'), 'RL=forward', 1, ['ENCODER_SIGN_RL flipped']),
    (('--motor-signs', '1,-1,1,-1', '--encoder-signs', '1,-1,1,-1'),
     'FL=forward,FR=backward,RL=forward,RR=backward', 1,
     ['wheel_signs:="[1, -1, 1, -1]" -p encoder_signs:="[1, -1, 1, -1]"']),
])
def test_bringup_tells_which_sign_to_set(emulator, console_script, wiring, turned, code, expect):
    board = emulator(*wiring)
    result = bringup(console_script, board.link, '--turned', turned)
    assert result.returncode == code, result.stdout + result.stderr
    for text in expect:
        assert text in result.stdout, result.stdout


def test_bringup_cannot_start_without_a_board(console_script, tmp_path):
    result = bringup(console_script, tmp_path / 'no-such-port')
    assert result.returncode == 2 and result.stderr.startswith('cannot start: '), result.stderr


@pytest.mark.ros
def test_driver_reports_a_runaway_at_error(processes, ros_probe, emulator):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState

    board = emulator('--motor-signs', '1,1,1,-1')  # RR's motor leads swapped
    processes.start('driver_node', '--ros-args', '-r', '__ns:=/run', '-p', f'port:={board.link}')
    diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
    pub = ros_probe.node.create_publisher(JointState, '/run/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    command = JointState(name=list(JOINT_NAMES), velocity=[0.0, 0.0, 0.0, 2.0])  # RR alone

    def newest() -> tuple[int, str, dict[str, str]]:
        for array in reversed(diagnostics):
            for status in array.status:
                if status.name.startswith('/run/driver_node'):
                    return status.level, status.message, {kv.key: kv.value for kv in status.values}
        return DiagnosticStatus.OK, '', {}

    stopped = False
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not stopped:  # keep commanding while judging
        pub.publish(command)
        time.sleep(0.05)
        level, message, values = newest()
        stopped = (level == DiagnosticStatus.ERROR and 'runaway' in message
                   and values.get('runaway_wheels') == 'RR'
                   and np.allclose(board.control('state')['wheel_speeds'], 0.0, atol=0.1))
    assert stopped, newest()
