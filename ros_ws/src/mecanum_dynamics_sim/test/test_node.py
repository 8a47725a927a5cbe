"""sim_node as a real process, driven and judged over DDS from the test process (sim_stack:
mecanum_bringup's tests)."""

import itertools
import math

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from mecanum_dynamics_sim import DrivenVehicle, Slope, VehicleParams
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_kinematics import MecanumGeometry
from mecanum_kinematics.joint_commands import JOINT_NAMES

pytestmark = pytest.mark.ros

GEOMETRY = MecanumGeometry()
SHUFFLED = [JOINT_NAMES[i] for i in (3, 0, 2, 1)]


def wheel_msg(values, names=JOINT_NAMES, field='velocity'):
    msg = JointState()
    msg.name = list(names)
    setattr(msg, field, [float(v) for v in values])
    return msg


def counter(diagnostics, namespace, key):
    values = [int(kv.value) for array in diagnostics for status in array.status
              if f'/{namespace}/' in status.name for kv in status.values if kv.key == key]
    return max(values, default=0)


def start_sim(processes, ros_probe, namespace, *params):
    process = processes.start('sim_node', '--ros-args', '-r', f'__ns:=/{namespace}', *params)
    truth = ros_probe.collect(Odometry, f'/{namespace}/ground_truth')
    odom = ros_probe.collect(Odometry, f'/{namespace}/odom')
    joints = ros_probe.collect(JointState, f'/{namespace}/joint_states')
    diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
    ros_probe.wait_for(lambda: len(truth) > 0 and len(odom) > 0, what='first ground_truth and odom')
    return truth, odom, joints, diagnostics, process


def test_wheel_commands_move_the_vehicle_as_the_motors_allow(processes, ros_probe):
    truth, odom, joints, _, process = start_sim(processes, ros_probe, 'drive', '-p', 'real_time_factor:=0.0')
    clock = ros_probe.collect(Clock, '/clock')
    pub = ros_probe.node.create_publisher(JointState, '/drive/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    # Forward-left at 4 and 16 rad/s (names out of order): 16 is beyond the motors' 120 rpm.
    wanted = GEOMETRY.inverse(0.2, 0.2, 0.0)  # (0, 8, 8, 0)
    command = np.where(wanted > 0, 16.0, 0.0)
    with ros_probe.repeating(pub, wheel_msg([command[JOINT_NAMES.index(n)] for n in SHUFFLED], SHUFFLED)):
        ros_probe.wait_for(lambda: truth[-1].pose.pose.position.x > 0.4, timeout=30, what='moving')
    last_truth, last_joints = truth[-1], joints[-1]
    no_load = MotorParams().no_load_speed
    assert list(last_joints.name) == JOINT_NAMES
    np.testing.assert_allclose(last_joints.velocity, [0.0, no_load, no_load, 0.0], atol=0.05)
    # The motors' speed, not the command's: a diagonal at R * 12.57 / 2 m/s each way.
    speed = GEOMETRY.wheel_radius * no_load / 2.0
    assert last_truth.twist.twist.linear.x == pytest.approx(speed, abs=0.01)
    assert last_truth.twist.twist.linear.y == pytest.approx(speed, abs=0.01)
    p = last_truth.pose.pose.position
    assert p.y == pytest.approx(p.x, rel=0.02)
    # Encoder odometry and ground truth agree (no slip is modelled; 768-count encoders).
    pair_truth, pair_odom = ros_probe.latest_pair(truth, odom)
    assert pair_truth.pose.pose.position.x > 0.3
    assert pair_odom.pose.pose.position.x == pytest.approx(pair_truth.pose.pose.position.x, abs=5e-3)
    assert pair_odom.pose.pose.position.y == pytest.approx(pair_truth.pose.pose.position.y, abs=5e-3)
    stamps = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clock]
    assert len(stamps) > 10 and all(b > a for a, b in itertools.pairwise(stamps))
    assert processes.stop(process) == 0  # Ctrl-C while simulating flat out: a clean exit


def test_bad_commands_do_nothing_and_are_counted(processes, ros_probe):
    truth, _, joints, diagnostics, _ = start_sim(processes, ros_probe, 'bad', '-p', 'cmd_timeout:=30.0')
    pub = ros_probe.node.create_publisher(JointState, '/bad/wheel_commands', 10)
    efforts = ros_probe.node.create_publisher(JointState, '/bad/wheel_efforts', 10)
    ros_probe.wait_for_subscribers(pub)
    ros_probe.wait_for_subscribers(efforts)
    bad = [
        wheel_msg([math.nan, 1.0, 1.0, 1.0]),
        wheel_msg([1.0, 1.0, 1.0], JOINT_NAMES[:3]),                    # a wheel missing
        wheel_msg([1.0, 1.0, 1.0], JOINT_NAMES),                        # fewer values than names
        wheel_msg([1.0] * 4, [JOINT_NAMES[0]] * 2 + JOINT_NAMES[2:]),   # a name twice
        wheel_msg([1e6, 0.0, 0.0, 0.0]),                                # absurd speed
    ]
    for msg in bad:
        pub.publish(msg)
    efforts.publish(wheel_msg([math.inf, 0.0, 0.0, 0.0], field='effort'))
    efforts.publish(wheel_msg([100.0, 0.0, 0.0, 0.0], field='effort'))
    ros_probe.wait_for(lambda: counter(diagnostics, 'bad', 'rejected_wheel_commands') == 5
                       and counter(diagnostics, 'bad', 'rejected_wheel_efforts') == 2,
                       timeout=20, what='rejections counted')
    assert all(abs(t.pose.pose.position.x) < 1e-12 and abs(t.pose.pose.position.y) < 1e-12 for t in truth)
    # A good command, then bad ones: neither held nor zeroed at once, the wheels stop along the profile.
    pub.publish(wheel_msg([3.0] * 4))
    ros_probe.wait_for(lambda: np.allclose(joints[-1].velocity, 3.0, atol=0.01), timeout=20,
                       what='wheels at 3 rad/s')
    count = len(joints)
    for msg in bad:
        pub.publish(msg)
    ros_probe.wait_for(lambda: counter(diagnostics, 'bad', 'rejected_wheel_commands') == 10,
                       timeout=20, what='second rejections counted')
    ros_probe.wait_for(lambda: np.allclose(joints[-1].velocity, 0.0, atol=1e-3), timeout=20,
                       what='the wheels stopped')
    assert all(min(j.velocity) > -0.05 for j in joints[count:])  # no wheel reversed


STOP_SPEED = 0.5  # m/s: driven straight ahead at this, then stopped


def drive_then(ros_probe, pub, truth, stop, command=None) -> int:
    """Drive straight ahead with ``command`` (kept fresh; STOP_SPEED by default) until ground_truth
    has shown a steady speed, then ``stop()``; returns the index of the ground truth from which the
    stop is judged."""
    command = command or wheel_msg(GEOMETRY.inverse(STOP_SPEED, 0.0, 0.0))
    steady = lambda: len(truth) > 10 and truth[-1].twist.twist.linear.x > 0.2 and all(  # noqa: E731
        abs(t.twist.twist.linear.x - truth[-1].twist.twist.linear.x) < 0.005 for t in truth[-10:])
    with ros_probe.repeating(pub, command, period=0.02):
        ros_probe.wait_for(steady, timeout=30, what='driving steadily')
        with ros_probe.lock:
            start = len(truth) - 1
    stop()
    return start


def judge_stop(ros_probe, truth, start: int, decel_limit: float) -> None:
    """The ground truth from ``start`` on, once the vehicle is at rest: reverse travel <= 1 mm, the
    peak deceleration (over one publish period, 20 ms) within the limit + 10 %, and a stop that took
    its time (a profile, not a step)."""
    at_rest = lambda: len(truth) > start + 20 and all(abs(t.twist.twist.linear.x) < 1e-3  # noqa: E731
                                                      for t in truth[-10:])
    ros_probe.wait_for(at_rest, timeout=30, what='the vehicle at rest')
    with ros_probe.lock:
        judged = truth[start:]
    t = np.array([stamp(m) for m in judged])
    x = np.array([m.pose.pose.position.x for m in judged])
    vx = np.array([m.twist.twist.linear.x for m in judged])
    reverse = float(np.max(np.maximum.accumulate(x) - x))
    assert reverse <= 1e-3, f'{reverse * 1e3:.2f} mm backwards'
    dt = np.diff(t)
    decel = -np.diff(vx)[dt > 0] / dt[dt > 0]
    assert np.max(decel) <= 1.1 * decel_limit, f'peak deceleration {np.max(decel):.2f} m/s^2'
    braking = t[vx < 0.9 * vx[0]]
    assert t[np.argmax(np.abs(vx) < 1e-3)] - braking[0] > 0.3


def test_a_timeout_stops_along_the_profile_without_reverse_or_a_lurch(processes, ros_probe):
    truth, _, _, diagnostics, _ = start_sim(processes, ros_probe, 'lapse', '-p', 'cmd_timeout:=0.3')
    pub = ros_probe.node.create_publisher(JointState, '/lapse/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    start = drive_then(ros_probe, pub, truth, lambda: None)  # the commands just stop
    judge_stop(ros_probe, truth, start, 1.0)
    ros_probe.wait_for(lambda: counter(diagnostics, 'lapse', 'timeouts') == 1, timeout=20,
                       what='the diagnostics count it')  # published at 1 Hz


@pytest.mark.parametrize('bad', [wheel_msg([math.nan, 10.0, 10.0, 10.0]), wheel_msg([1e6] * 4),
                                 wheel_msg([10.0] * 4, [JOINT_NAMES[0]] * 4)])
def test_a_rejected_command_mid_drive_stops_along_the_profile_too(processes, ros_probe, bad):
    """Not the previous command held (driver_node would stop), not zero at once: the stop profile,
    at the configured limit (0.6 m/s^2 here); a valid command afterwards drives again."""
    truth, _, _, diagnostics, _ = start_sim(processes, ros_probe, 'reject', '-p', 'cmd_timeout:=30.0',
                                            '-p', 'stop_decel:=0.6')
    pub = ros_probe.node.create_publisher(JointState, '/reject/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    start = drive_then(ros_probe, pub, truth, lambda: pub.publish(bad))
    judge_stop(ros_probe, truth, start, 0.6)
    ros_probe.wait_for(lambda: counter(diagnostics, 'reject', 'rejected_wheel_commands') == 1, timeout=20,
                       what='the diagnostics count it')  # published at 1 Hz
    assert counter(diagnostics, 'reject', 'timeouts') == 0
    with ros_probe.repeating(pub, wheel_msg([4.0] * 4)):
        ros_probe.wait_for(lambda: truth[-1].twist.twist.linear.x > 0.15, timeout=30, what='driving again')


def test_a_timeout_after_open_loop_duty_brakes_along_the_profile_from_the_measured_speeds(
        processes, ros_probe):
    """Zero duty would let the vehicle coast, zero speed targets would lurch: speed targets from
    the wheel speeds the duty reached, down the profile."""
    truth, _, _, diagnostics, _ = start_sim(processes, ros_probe, 'coast', '-p', 'cmd_timeout:=0.3')
    pub = ros_probe.node.create_publisher(JointState, '/coast/wheel_duty', 10)
    ros_probe.wait_for_subscribers(pub)
    start = drive_then(ros_probe, pub, truth, lambda: None, wheel_msg([0.5] * 4, field='effort'))
    judge_stop(ros_probe, truth, start, 1.0)
    ros_probe.wait_for(lambda: counter(diagnostics, 'coast', 'timeouts') == 1, timeout=20,
                       what='the diagnostics count it')  # published at 1 Hz


def test_ctrl_c_mid_drive_plays_the_stop_out_before_the_node_exits(processes, ros_probe):
    truth, _, _, _, process = start_sim(processes, ros_probe, 'ctrlc', '-p', 'cmd_timeout:=30.0')
    pub = ros_probe.node.create_publisher(JointState, '/ctrlc/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    codes = []
    start = drive_then(ros_probe, pub, truth, lambda: codes.append(processes.stop(process)))
    assert codes == [0]
    with ros_probe.lock:
        judged = truth[start:]
    vx = np.array([m.twist.twist.linear.x for m in judged])
    assert abs(vx[-1]) < 0.02, f'the node exited at {vx[-1]:.3f} m/s'
    assert np.min(vx) > -1e-3 and len(judged) > 25  # no reverse; a profile over half a second or more


def test_silence_stops_the_wheels_and_efforts_drive_the_moments(processes, ros_probe):
    truth, _, joints, diagnostics, _ = start_sim(processes, ros_probe, 'quiet', '-p', 'cmd_timeout:=0.3',
                                                 '-p', 'publish_clock:=false')
    assert ros_probe.node.count_publishers('/clock') == 0  # a second vehicle leaves /clock alone
    marker = ros_probe.collect(Marker, '/quiet/vehicle_marker')
    path = ros_probe.collect(Path, '/quiet/path')
    efforts = ros_probe.node.create_publisher(JointState, '/quiet/wheel_efforts', 10)
    ros_probe.wait_for_subscribers(efforts)
    efforts.publish(wheel_msg([0.2] * 4, SHUFFLED, field='effort'))
    # any message, not the newest: a late look may find it braking after the 0.3 s timeout already
    ros_probe.wait_for(lambda: any(t.twist.twist.linear.x > 0.05 for t in list(truth)),
                       what='moment mode accelerates')
    assert any(np.allclose(j.effort, 0.2) for j in joints)
    ros_probe.wait_for(lambda: counter(diagnostics, 'quiet', 'timeouts') == 1, timeout=20, what='timeout')
    ros_probe.wait_for(lambda: abs(truth[-1].twist.twist.linear.x) < 1e-3
                       and np.allclose(joints[-1].velocity, 0.0, atol=1e-3), timeout=20,
                       what='the PIDs brake to standstill')
    assert truth[-1].pose.pose.position.x > 0.0
    ros_probe.wait_for(lambda: len(marker) > 0 and len(path) > 0, what='marker and path')
    assert marker[-1].header.frame_id == 'odom' and len(path[-1].poses) > 1
    # Invalid updates are refused, valid ones taken.
    assert ros_probe.set_doubles('/quiet/sim_node', pid_kp=-1.0, real_time_factor=5000.0,
                       publish_rate=0.0, cmd_timeout=math.nan, pid_ki=1.0, publish_rate_=0.0) == [
        ('pid_kp', False), ('real_time_factor', False), ('publish_rate', False), ('cmd_timeout', False),
        ('pid_ki', True), ('publish_rate_', False)]


@pytest.mark.parametrize('bad', ['model:=foo', 'rho_front:=-1.0', 'control_rate:=300.0',
                                 'wheel_joint_names:=[a,a,b,c]', 'physics_rate:=1e12', 'publish_rate:=1e-300',
                                 'wheel_radius:=1e-4', 'm0:=0.0', 'max_wheel_torque:=1e300',
                                 # calibration parameters
                                 'slope_angle:=45.0', 'slope_angle:=-1.0', 'payload_mass:=-5.0',
                                 'dry_friction:=[0.1,0.2]', 'viscous_friction:=[-0.1]', 'mass:=0.0',
                                 'motor_stall_torque:=0.0', 'com_x:=1e9', 'yaw_inertia:=-1.0'])
def test_bad_start_up_parameters_end_with_a_message_not_a_traceback(processes, bad):
    process = processes.start('sim_node', '--ros-args', '-p', bad)
    assert process.wait(timeout=60) == 2
    log = processes.started[-1][1].read_text()
    assert log.count('cannot start:') == 1 and 'Traceback' not in log
    assert bad.split(':=')[0] in log or bad in ('model:=foo', 'control_rate:=300.0')


def test_the_heaviest_accepted_settings_still_stop_on_ctrl_c(processes, ros_probe):
    """The most physics per tick the ranges allow (10 kHz steps, 1 s publish periods, 1000x real
    time): each tick simulates within its wall budget, so Ctrl-C still ends the process cleanly
    (physics_rate 1e12 hung at 100 % CPU and ignored SIGINT/SIGTERM)."""
    truth, _, _, _, process = start_sim(processes, ros_probe, 'heavy', '-p', 'physics_rate:=10000.0',
                                        '-p', 'publish_rate:=1.0', '-p', 'real_time_factor:=1000.0')
    count = len(truth)
    ros_probe.wait_for(lambda: len(truth) > count, timeout=60, what='simulating')
    assert processes.stop(process) == 0  # SIGINT, SIGKILL after 10 s (a 50-period tick took 12 s)


def stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def diagnostic(diagnostics, namespace, key):
    values = [kv.value for array in diagnostics for status in array.status
              if f'/{namespace}/' in status.name for kv in status.values if kv.key == key]
    return values[-1] if values else None


def test_a_rider_sitting_down_mid_run_keeps_pose_and_twist_continuous_in_base_link(processes, ros_probe):
    truth, odom, _, diagnostics, _ = start_sim(processes, ros_probe, 'rider', '-p', 'cmd_timeout:=5.0')
    pub = ros_probe.node.create_publisher(JointState, '/rider/wheel_commands', 10)
    ros_probe.wait_for_subscribers(pub)
    with ros_probe.repeating(pub, wheel_msg([6.0, 4.0, 6.0, 4.0])):  # forward and turning
        ros_probe.wait_for(lambda: truth[-1].pose.pose.position.x > 0.1, timeout=30, what='moving')
        before = len(truth)
        # 80 kg off the centre line, one parameter at a time: each a new mass, the state kept
        assert ros_probe.set_doubles('/rider/sim_node', payload_mass=80.0, payload_x=0.1,
                           payload_y=-0.05, payload_yaw_inertia=4.0) == [
            ('payload_mass', True), ('payload_x', True), ('payload_y', True),
            ('payload_yaw_inertia', True)]
        ros_probe.wait_for(lambda: diagnostic(diagnostics, 'rider', 'mass') == f'{21.2 + 80.0:g}',
                           timeout=20, what='the rider in the mass')
        ros_probe.wait_for(lambda: len(truth) > before + 50, timeout=30, what='driving on with the rider')
    samples = sorted(list(truth), key=stamp)
    assert all(t.child_frame_id == 'base_link' for t in samples)
    # the centre of mass moved by 0.08 m: base_link's pose and twist must not jump with it
    for a, b in itertools.pairwise(samples):
        dt = stamp(b) - stamp(a)
        step = math.hypot(b.pose.pose.position.x - a.pose.pose.position.x,
                          b.pose.pose.position.y - a.pose.pose.position.y)
        assert step <= 0.5 * dt + 1e-6  # the wheels' top speed is 0.63 m/s at most
        assert abs(b.twist.twist.linear.x - a.twist.twist.linear.x) <= 5.0 * dt + 1e-6
        assert abs(b.twist.twist.angular.z - a.twist.twist.angular.z) <= 20.0 * dt + 1e-6
    # encoder odometry still follows base_link (the kinematics refer to it whatever the payload)
    pair_truth, pair_odom = ros_probe.latest_pair(truth, odom)
    assert pair_odom.pose.pose.position.x == pytest.approx(pair_truth.pose.pose.position.x, abs=0.01)
    assert pair_odom.pose.pose.position.y == pytest.approx(pair_truth.pose.pose.position.y, abs=0.01)


def test_on_a_slope_the_unbraked_vehicle_rolls_downhill_at_the_rate_the_core_predicts(processes, ros_probe):
    truth, _, _, _, _ = start_sim(processes, ros_probe, 'slope', '-p', 'slope_angle:=5.0',
                                  '-p', 'slope_direction:=0.0', '-p', 'cmd_timeout:=5.0')
    pub = ros_probe.node.create_publisher(JointState, '/slope/wheel_efforts', 10)
    ros_probe.wait_for_subscribers(pub)
    with ros_probe.repeating(pub, wheel_msg([0.0] * 4, field='effort')):  # no moment: nothing holds it
        ros_probe.wait_for(lambda: truth[-1].twist.twist.linear.x < -0.3, timeout=30, what='rolling back')
    rolling = sorted((t for t in list(truth) if t.twist.twist.linear.x < -0.05), key=stamp)
    first, last = rolling[0], rolling[-1]
    measured = (last.twist.twist.linear.x - first.twist.twist.linear.x) / (stamp(last) - stamp(first))
    core = DrivenVehicle(VehicleParams(), slope=Slope.degrees(5.0, 0.0))
    core.set_torques(np.zeros(4))
    predicted = core.advance(1.0).vx
    assert predicted < -0.5  # downhill is -x: the ground rises along +x
    assert measured == pytest.approx(predicted, rel=0.01)
    assert all(abs(t.twist.twist.linear.y) < 1e-6 and abs(t.pose.pose.orientation.z) < 1e-6 for t in rolling)


def test_wheel_duty_drives_the_motors_open_loop_and_bad_duty_is_refused(processes, ros_probe):
    truth, _, joints, diagnostics, _ = start_sim(processes, ros_probe, 'duty', '-p', 'cmd_timeout:=5.0',
                                                 '-p', 'max_command_duty:=0.8')
    pub = ros_probe.node.create_publisher(JointState, '/duty/wheel_duty', 10)
    ros_probe.wait_for_subscribers(pub)
    bad = [
        wheel_msg([math.nan, 0.1, 0.1, 0.1], field='effort'),
        wheel_msg([0.9, 0.1, 0.1, 0.1], field='effort'),                       # beyond max_command_duty
        wheel_msg([0.1] * 3, ['a', 'b', 'c'], field='effort'),  # unknown names
        wheel_msg([0.1] * 4, ['front_left_wheel_joint'] * 4, field='effort'),  # a name twice
    ]
    for msg in bad:
        pub.publish(msg)
    ros_probe.wait_for(lambda: counter(diagnostics, 'duty', 'rejected_wheel_duty') == 4, timeout=20,
                       what='bad duty counted')
    assert all(t.pose.pose.position.x == 0.0 for t in truth)
    with ros_probe.repeating(pub, wheel_msg([0.5] * 4, field='effort')):
        # half duty, no load on the wheels' speed: half the no-load speed (rolling the vehicle)
        ros_probe.wait_for(lambda: np.allclose(joints[-1].velocity, joints[-1].velocity[0], atol=1e-6)
                           and joints[-1].velocity[0] > 5.0, timeout=30, what='duty drives')
        ros_probe.wait_for(lambda: diagnostic(diagnostics, 'duty', 'mode') == 'duty', what='duty mode')


def test_a_duty_stamped_ahead_acts_at_its_stamp_and_one_too_far_ahead_is_refused(processes, ros_probe):
    """Excitation runs stamp each duty with the simulated time it is meant for: it acts from the
    physics step of that time, whatever the pacing; more than 1 s ahead is refused (counted)."""
    _, _, joints, diagnostics, _ = start_sim(processes, ros_probe, 'ahead', '-p', 'cmd_timeout:=30.0')
    pub = ros_probe.node.create_publisher(JointState, '/ahead/wheel_duty', 10)
    ros_probe.wait_for_subscribers(pub)
    ros_probe.wait_for(lambda: len(joints) > 0, what='joint_states')
    far = wheel_msg([0.3] * 4, field='effort')
    far.header.stamp.sec = joints[-1].header.stamp.sec + 5
    pub.publish(far)
    ros_probe.wait_for(lambda: counter(diagnostics, 'ahead', 'rejected_wheel_duty') == 1, timeout=20,
                       what='too far ahead refused')
    at = stamp(joints[-1]) + 0.5
    msg = wheel_msg([0.3] * 4, field='effort')
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(at), int((at - int(at)) * 1e9)
    pub.publish(msg)
    ros_probe.wait_for(lambda: any(abs(j.effort[0]) > 0.1 for j in list(joints)), timeout=20, what='acting')
    first = next(j for j in sorted(list(joints), key=stamp) if abs(j.effort[0]) > 0.1)
    assert at <= stamp(first) <= at + 0.02 + 1e-6  # the first sample published after that step


def test_a_stamped_duty_stream_that_falls_behind_holds_the_simulation_and_never_acts_late(processes,
                                                                                          ros_probe):
    """An excitation commander answers each joint_states sample with the duty for its time plus a
    0.2 s lead, then stalls for 0.8 s (as mecanum_excite under load) and answers the samples held
    meanwhile in one burst. The simulation must wait for it: every duty acts over exactly the period
    after its stamp (the torque's sign in joint_states follows the stamped duty, which alternates
    each sample), before, across and after the stall."""
    import time

    _, _, joints, _, _ = start_sim(processes, ros_probe, 'stream', '-p', 'cmd_timeout:=5.0')
    pub = ros_probe.node.create_publisher(JointState, '/stream/wheel_duty', 100)
    ros_probe.wait_for_subscribers(pub)
    ros_probe.wait_for(lambda: len(joints) > 0, what='joint_states')
    period, lead = 0.02, 0.2

    def duty(k: int) -> float:
        return 0.3 if k % 2 == 0 else -0.3

    sent: dict[int, float] = {}
    answered, stall_at = len(joints), None
    while len(sent) < 200:
        if len(sent) >= 60 and stall_at is None:
            stall_at = max(sent)
            time.sleep(0.8)  # the commander stalls; the simulation must not run past its stream
        fresh = list(joints)[answered:]
        answered += len(fresh)
        for j in fresh:
            k = round((stamp(j) + lead) / period)
            msg = wheel_msg([duty(k)] * 4, field='effort')
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 20_000_000, 10**9)
            pub.publish(msg)
            sent[k] = duty(k)
        time.sleep(0.002)
    # judged once the stream flows: its first samples may go out before discovery completes, or
    # late (the simulation runs free until a stamped duty arrives)
    first = min(round(stamp(j) / period) for j in list(joints) if j.effort[0] != 0.0) + 10
    last = max(sent)
    judged = [(round(stamp(j) / period), j.effort[0]) for j in list(joints)
              if first < round(stamp(j) / period) <= last]
    # the torque over the period ending at sample k is the duty stamped k - 1
    wrong = [(k, effort) for k, effort in judged if np.sign(effort) != np.sign(sent.get(k - 1, 0.0))]
    assert stall_at is not None and any(k > stall_at + 20 for k, _ in judged)
    assert len(judged) > 100 and not wrong, wrong[:10]


def test_a_params_file_with_the_calibration_names_loads(processes, ros_probe, tmp_path):
    """What mecanum_identify writes: the whole mass properties, per-wheel losses, motor constants."""
    params = {'mass': 101.2, 'com_x': 0.05, 'com_y': -0.03, 'yaw_inertia': 6.0, 'wheel_inertia': 4e-4,
              'viscous_friction': [0.02, 0.021, 0.019, 0.02], 'dry_friction': [0.03, 0.045, 0.05, 0.035],
              'motor_stall_torque': 3.0, 'motor_damping': 0.25}
    path = tmp_path / 'calibrated.yaml'
    path.write_text(yaml.safe_dump({'/cal/sim_node': {'ros__parameters': params}}))
    truth, _, joints, diagnostics, _ = start_sim(processes, ros_probe, 'cal', '--params-file', str(path),
                                                 '-p', 'cmd_timeout:=5.0')
    ros_probe.wait_for(lambda: diagnostic(diagnostics, 'cal', 'mass') == '101.2', timeout=20,
                       what='the calibrated mass')
    pub = ros_probe.node.create_publisher(JointState, '/cal/wheel_duty', 10)
    ros_probe.wait_for_subscribers(pub)
    # full duty: the wheels settle where G_u u = (G_e + D) w + fc (no current limit reached below 0.9)
    with ros_probe.repeating(pub, wheel_msg([0.2] * 4, field='effort')):
        ros_probe.wait_for(lambda: joints[-1].velocity[0] > 1.0, timeout=30, what='moving')
    assert truth[-1].pose.pose.position.x > 0.0


def test_bad_payload_updates_are_refused_and_the_vehicle_keeps_its_mass(processes, ros_probe):
    _, _, _, diagnostics, _ = start_sim(processes, ros_probe, 'badload')
    assert ros_probe.set_doubles('/badload/sim_node', payload_mass=-1.0, payload_x=math.nan,
                       payload_yaw_inertia=1e9, payload_mass_=1.0) == [
        ('payload_mass', False), ('payload_x', False), ('payload_yaw_inertia', False),
        ('payload_mass_', False)]
    ros_probe.wait_for(lambda: diagnostic(diagnostics, 'badload', 'mass') is not None, what='diagnostics')
    assert diagnostic(diagnostics, 'badload', 'mass') == '21.2'


WARM_UP_PROBE = '''
import json
import rclpy
from mecanum_dynamics_sim import _kernels
from mecanum_dynamics_sim.node import SimNode
compiled_at = {}
create = SimNode.create_publisher
def spy(self, msg_type, topic, *args, **kwargs):
    compiled_at.setdefault(topic, len(_kernels.rk4_step.signatures))
    return create(self, msg_type, topic, *args, **kwargs)
SimNode.create_publisher = spy
rclpy.init()
node = SimNode()
print(json.dumps(compiled_at))
node.destroy_node()
rclpy.shutdown()
'''


def test_the_model_is_compiled_before_any_topic_is_announced(tmp_path):
    """In a fresh clone numba has no cache: the first step compiles the kernels for seconds. Done
    in the first tick, sim_node had published once and then fell silent, so a drive played to a
    stack that 'was there' ran while the simulator stood (a system test ended 9 cm short)."""
    import json
    import os
    import subprocess
    import sys

    from mecanum_dynamics_sim._kernels import ACCELERATED
    if not ACCELERATED:
        pytest.skip('numba is not installed: nothing is compiled')
    env = {**os.environ, 'NUMBA_CACHE_DIR': str(tmp_path)}  # an empty cache: as in a fresh clone
    out = subprocess.run([sys.executable, '-c', WARM_UP_PROBE], env=env, capture_output=True,
                         text=True, timeout=300, check=True).stdout
    compiled_at = json.loads(out.strip().splitlines()[-1])
    for topic in ('odom', 'ground_truth', 'joint_states', 'path'):
        assert compiled_at[topic] >= 1, f'{topic} announced before the model was compiled: {compiled_at}'
