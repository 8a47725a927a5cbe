"""System test of the hardware stack: kinematics + driver (hardware_stack) + the board emulator on a pty.

Two golden teleop bags are played one after the other: tests/fixtures/teleop_forward_left (forward,
left strafe, stop), during which the emulator process is killed and restarted (same --link path: a
new pty behind the same name) at the start of the left strafe; then, once joint_states flow again,
tests/fixtures/teleop_thesis (forward, left strafe, diagonal, rotation, stop).
Stated tolerances, from the recorded odom:
- first bag, before the fault: the forward segment runs along +x at 0.3 m/s within 0.03 m/s, y
  within 0.02 m;
- over the fault: odom never jumps (consecutive poses less than 0.05 m apart), keeps its pose
  through the outage, and the driver process ends cleanly;
- second bag, after the recovery: every segment moves as commanded: odom's body twist (median
  over the segment after its ramp) is the commanded one within 0.03 (m/s, rad/s); the displacement
  (forward 0.9 m, strafe 0.9 m, diagonal (0.6, 0.6) m) within 0.1 m + 20 % and the rotation's 2.4 rad
  within 0.15 rad + 20 % (a loaded host can miss the board's 250 ms command watchdog for a moment).
(How long the outage lasts depends on the machine's load: the restarted emulator must import the
vehicle model; so the judgement after the fault uses a whole second bag, not the first one's tail.)
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from syslib import first_motion_ns, play_and_record, session, wait_until

from mecanum_bringup.pathplot import path_from_messages
from mecanum_bringup.teleop_script import THESIS_SIMPLE_TRAJECTORIES, ideal_poses

TOPICS = ['cmd_vel', 'odom', 'wheel_commands', 'joint_states']
FAULT_AT_S = 3.2  # into the first pass: the start of the left strafe (3 .. 6 s)


def rotate(dx: float, dy: float, yaw: float) -> tuple[float, float]:
    """A displacement in the odom frame expressed in the body frame of heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * dx + s * dy, -s * dx + c * dy


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import JointState

    with session(tmp_path_factory.mktemp('hw')) as (processes, probe, tmp):
        link = tmp / 'nexus'
        emulator = {'process': processes.start('nexus_emulator', '--link', str(link))}
        wait_until(link.exists, 30, 'the emulator pty link')
        stack = processes.start('hardware_stack', '--ros-args', '-p', f'port:={link}')
        commands = probe.collect(Twist, '/cmd_vel')
        joints = probe.collect(JointState, '/joint_states')
        fault = {}

        def restart_emulator(player, k: int) -> None:
            if k:
                return
            wait_until(lambda: any(m.linear.x > 0 for m in list(commands)) or player.poll() is not None,
                       30, 'the first motion command')
            time.sleep(FAULT_AT_S)
            fault['ns'] = time.time_ns()
            processes.stop(emulator['process'])
            time.sleep(0.3)  # the board stays unplugged for a moment
            emulator['process'] = processes.start('nexus_emulator', '--link', str(link))

        def recovered(k: int) -> None:
            # joint_states flow again: 25 more messages than when the first pass ended (50 Hz).
            count = len(joints)
            wait_until(lambda: len(joints) >= count + 25, 40, 'joint_states after the emulator restart')

        bag = play_and_record(processes, probe, tmp / 'bag', ['teleop_forward_left', 'teleop_thesis'], TOPICS,
                              ready_publishers=['/odom', '/joint_states', '/wheel_commands'],
                              cmd_subscribers={'/cmd_vel': 3}, during=restart_emulator,
                              between=recovered, settle=2.0)
        bag['_fault_ns'] = fault['ns']
        bag['_stack_rc'] = processes.stop(stack)
        return bag


@pytest.mark.ros
def test_forward_before_the_fault(recorded):
    t0 = first_motion_ns(recorded['/cmd_vel'])
    odom = path_from_messages(recorded['/odom'])
    t = odom.t - t0 * 1e-9
    window = (t >= 1.0) & (t <= 2.8)
    assert window.sum() > 10
    assert np.polyfit(t[window], odom.x[window], 1)[0] == pytest.approx(0.3, abs=0.03)
    assert np.max(np.abs(odom.y[t <= 2.8])) < 0.02


@pytest.mark.ros
def test_odometry_never_jumps_and_survives_the_restart(recorded):
    odom = path_from_messages(recorded['/odom'])
    assert all(math.isfinite(v) for v in (*odom.x, *odom.y, *odom.yaw))
    assert np.max(np.hypot(np.diff(odom.x), np.diff(odom.y))) < 0.05
    assert np.max(np.abs(np.diff(odom.yaw))) < 0.1
    # The fault was real: joint_states paused after it (the board was gone) ...
    stamps = np.array([s for s, _ in recorded['/joint_states']]) * 1e-9
    fault = recorded['_fault_ns'] * 1e-9
    around = stamps[(stamps > fault - 1.0)]
    assert np.max(np.diff(around)) > 0.3, 'no outage seen: did the emulator restart?'
    # ... and the stack came back: odom flows during the whole second pass.
    second = recorded['_play_starts'][1] * 1e-9
    assert len(odom.t[odom.t > second]) > 100, 'odom stopped after the emulator restart'
    assert recorded['_stack_rc'] == 0


@pytest.mark.ros
def test_second_pass_after_the_restart_moves_as_commanded(recorded):
    t0 = first_motion_ns(recorded['/cmd_vel'], after_ns=recorded['_play_starts'][1]) * 1e-9
    odom = path_from_messages(recorded['/odom'])
    ideal = [(0.0, 0.0, 0.0), *ideal_poses(THESIS_SIMPLE_TRAJECTORIES)]
    start = 0.0
    for k, segment in enumerate(THESIS_SIMPLE_TRAJECTORIES[:-1]):
        end = start + segment.duration
        # The body twist odom reports, median over the segment after its ramp (robust against the
        # moments a loaded host misses the board's 250 ms command watchdog).
        window = [m.twist.twist for s, m in recorded['/odom']
                  if t0 + start + 1.0 <= s * 1e-9 <= t0 + end - 0.2]
        assert len(window) > 20, segment.name
        twist = np.median([(w.linear.x, w.linear.y, w.angular.z) for w in window], axis=0)
        assert twist == pytest.approx((segment.vx, segment.vy, segment.wz), abs=0.03), segment.name
        # The displacement over the segment (poses at its boundaries plus a quarter second, for the
        # ramps), within 0.1 m + 20 % of the ideal one.
        a, b = odom.at(t0 + start + 0.25), odom.at(t0 + end + 0.25)
        want = rotate(ideal[k + 1][0] - ideal[k][0], ideal[k + 1][1] - ideal[k][1], ideal[k][2])
        got = rotate(b[0] - a[0], b[1] - a[1], a[2])
        tolerance = 0.1 + 0.2 * math.hypot(*want)
        assert math.hypot(got[0] - want[0], got[1] - want[1]) < tolerance, segment.name
        turn = segment.wz * segment.duration
        assert b[2] - a[2] == pytest.approx(turn, abs=0.15 + 0.2 * abs(turn)), segment.name
        start = end
