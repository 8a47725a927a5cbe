"""System test: the robot and the operator on two hosts, and the link between them cut mid-drive.

Two network namespaces joined by a veth pair stand for the robot's computer and the operator's
machine (addresses only inside those namespaces; DDS discovers across them with
ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET over multicast on the veth, the run's ROS_DOMAIN_ID, UDP only:
Fast DDS's shared-memory transport would otherwise carry the data past the cut link, as both
"hosts" share /dev/shm). Robot side, once per stack: sim_stack, or hardware_stack on the board
emulator's pty (nexus_emulator --link); a recorder of its topics; a watcher that prints the
vehicle's speed (this process lives in neither namespace). Where the vehicle is: the simulator's
ground_truth, on the hardware stack the driver's odom (from the emulated board's encoders).
Operator side: a teleop stand-in (tests/two_hosts/side.py teleop, forward 0.2 m/s at 20 Hz while a
flag file exists) and a recorder. Needs root (CI runs as root); skipped with the reason where
namespaces cannot be made.

The drive: forward; the link is cut (`ip link set DEV down`, the time taken on the recorders'
clock); the teleop goes on for 1 s into the cut (those commands never arrive, or arrive late, when
the link returns) and then lets go; the link returns; nobody commands for 3 s; the teleop commands
again. Judged from the robot side's recording (the operator's loses data during the cut):
- the robot moved forward before the cut, and the operator's recorder saw where it was;
- after the cut the wheel commands start to fall within cmd_timeout plus one period (plus any
  stall of the stack's process there), never rise again, and reach zero; the robot then stands;
- reverse travel along the driving direction after the cut is at most 1 mm (kinematics_node's
  bounded stop profile: a step to zero let the simulated vehicle swing back);
- after the link returns it stands still (zero wheel commands, under 2 mm) until the fresh
  command, then it moves again (the stack's defaults: kinematics_node takes cmd_vel best effort;
  measured with cmd_vel_best_effort:=false: the teleop's reliable publisher re-sent the 10 commands
  the cut held back 1.6 s after the link returned, and the wheels turned for 0.5 s, unasked).
"""

from __future__ import annotations

import math
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from syslib import session, wait_until

from mecanum_ros_common.bagio import deserialize_all

HERE = Path(__file__).resolve().parent
CMD_TIMEOUT = 0.5  # kinematics_node's default
PERIOD = 1.0 / 50.0  # its publish_rate's default
SPEED = 0.2
# Per stack: the topic that shows where the vehicle is (the simulator's ground truth; on the
# hardware stack the driver's odom from the emulated board's encoders).
TRUTH = {'sim_stack': 'ground_truth', 'hardware_stack': 'odom'}
# Fast DDS: UDP only (no shared memory across the "hosts"), discovery over the veth's subnet.
DDS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, timeout=30)


class TwoHosts:
    """Two network namespaces (robot, operator) joined by a veth pair, multicast on, lo up."""

    def __init__(self) -> None:
        tag = os.getpid() % 100000
        self.robot, self.operator = f'mecr{tag}', f'meco{tag}'
        self.robot_dev, self.operator_dev = f'vmr{tag}', f'vmo{tag}'
        self.made: list[str] = []

    def make(self) -> None:
        for ns in (self.robot, self.operator):
            ip('netns', 'add', ns)
            self.made.append(ns)
        ip('link', 'add', self.robot_dev, 'type', 'veth', 'peer', 'name', self.operator_dev)
        for ns, dev, address in ((self.robot, self.robot_dev, '10.231.0.1/24'),
                                 (self.operator, self.operator_dev, '10.231.0.2/24')):
            ip('link', 'set', dev, 'netns', ns)
            ip('-n', ns, 'addr', 'add', address, 'dev', dev)
            ip('-n', ns, 'link', 'set', 'lo', 'up')
            ip('-n', ns, 'link', 'set', dev, 'multicast', 'on')
            self.link_up(ns, dev)

    def link_up(self, ns: str, dev: str) -> None:
        ip('-n', ns, 'link', 'set', dev, 'up')
        # DDS discovery's multicast needs a route; the kernel drops it with the link, so again.
        ip('-n', ns, 'route', 'replace', '224.0.0.0/4', 'dev', dev)

    def cut(self) -> None:
        ip('-n', self.robot, 'link', 'set', self.robot_dev, 'down')

    def restore(self) -> None:
        self.link_up(self.robot, self.robot_dev)
        self.link_up(self.operator, self.operator_dev)

    def remove(self) -> None:
        for ns in self.made:  # deleting a namespace deletes its end of the veth, and so the pair
            subprocess.run(['ip', 'netns', 'delete', ns], capture_output=True, timeout=30)

    def argv(self, ns: str, exe: str, *args: str) -> tuple[str, ...]:
        """Arguments for Processes.start('ip', ...): ``exe`` run inside ``ns``."""
        return ('netns', 'exec', ns, exe, *args)


@pytest.fixture(scope='module')
def hosts():
    if os.geteuid() != 0:
        pytest.skip('two hosts as network namespaces: needs root (ip netns add)')
    two = TwoHosts()
    try:
        two.make()
    except (OSError, subprocess.SubprocessError) as error:
        two.remove()
        detail = getattr(error, 'stderr', b'') or b''
        pytest.skip(f'network namespaces cannot be made here: {error} {detail.decode(errors="replace")}')
    yield two
    two.remove()


def speeds(log: Path) -> list[float]:
    """The speeds the watcher printed so far."""
    return [float(line.split()[1]) for line in log.read_text(errors='replace').splitlines()
            if line.startswith('speed ')]


def start_stack(start, ns: str, bin_dir: Path, stack: str, tmp: Path) -> None:
    """The stack on the robot side (hardware_stack on the board emulator's pty)."""
    args = ['--ros-args', '-p', f'cmd_timeout:={CMD_TIMEOUT}']  # cmd_vel best effort: the default
    if stack == 'hardware_stack':
        link = tmp / 'nexus'
        start(ns, str(bin_dir / 'nexus_emulator'), '--link', str(link))
        wait_until(link.exists, 30, 'the emulator pty link')
        args += ['-p', f'port:={link}']
    start(ns, str(bin_dir / stack), *args)


@pytest.fixture(scope='module', params=sorted(TRUTH))
def drive(hosts, tmp_path_factory, request):
    import sys

    python = sys.executable
    with session(tmp_path_factory.mktemp('two_hosts')) as (processes, _probe, tmp):
        env, flag = dict(DDS_ENV), tmp / 'stick_held'

        def start(ns: str, exe: str, *args: str):
            return processes.start('ip', *hosts.argv(ns, exe, *args), env=env)

        bin_dir = Path(python).parent
        truth = TRUTH[request.param]
        start_stack(start, hosts.robot, bin_dir, request.param, tmp)
        watcher = start(hosts.robot, python, str(HERE / 'two_hosts' / 'side.py'), 'watch', truth)
        watch_log = processes.started[-1][1]
        robot_rec = start(hosts.robot, str(bin_dir / 'bag_record'), 'cmd_vel', truth, 'wheel_commands',
                          '-o', str(tmp / 'robot'))
        operator_rec = start(hosts.operator, str(bin_dir / 'bag_record'), 'cmd_vel', truth,
                             '-o', str(tmp / 'operator'))
        start(hosts.operator, python, str(HERE / 'two_hosts' / 'side.py'), 'teleop', str(flag), str(SPEED))
        wait_until(lambda: len(speeds(watch_log)) > 20, 60, f'{truth} on the robot side')
        time.sleep(2.0)  # the recorders subscribe meanwhile
        flag.touch()
        wait_until(lambda: max(speeds(watch_log)[-5:]) > 0.8 * SPEED, 60,
                   'the robot driving on the operator\'s commands (discovery across the veth)')
        time.sleep(1.5)
        times = {'cut': time.time_ns()}
        hosts.cut()
        time.sleep(1.0)  # the operator goes on commanding into the dead link ...
        flag.unlink()  # ... and then lets go
        time.sleep(3.0)
        times['up'] = time.time_ns()
        hosts.restore()
        time.sleep(3.0)  # link back, nobody commands
        times['resume'] = time.time_ns()
        flag.touch()
        count = len(speeds(watch_log))
        wait_until(lambda: max(speeds(watch_log)[count:] or [0.0]) > 0.5 * SPEED, 60,
                   'the robot driving again on fresh commands')
        time.sleep(0.5)
        flag.unlink()
        time.sleep(1.0)
        for recorder in (robot_rec, operator_rec):
            assert processes.stop(recorder) == 0, 'bag_record did not end cleanly'
        processes.stop(watcher)
        return {'robot': deserialize_all(tmp / 'robot'), 'operator': deserialize_all(tmp / 'operator'),
                'truth': '/' + truth, 'stack': request.param, **times}


def truth_track(drive: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(receive time ns, xy positions, speeds) of the robot side's recorded truth topic."""
    truth = drive['robot'][drive['truth']]
    stamps = np.array([s for s, _ in truth], dtype=np.int64)
    xy = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for _, m in truth])
    speed = np.array([math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y) for _, m in truth])
    return stamps, xy, speed


def wheel_track(wheel_commands: list) -> tuple[np.ndarray, np.ndarray]:
    """(receive time ns, largest commanded wheel speed magnitude) of wheel_commands."""
    stamps = np.array([s for s, _ in wheel_commands], dtype=np.int64)
    return stamps, np.array([max(abs(v) for v in m.velocity) for _, m in wheel_commands])


@pytest.mark.ros
def test_robot_drove_on_the_operators_commands_before_the_cut(drive):
    stamps, _, speed = truth_track(drive)
    before = (stamps > drive['cut'] - 1.5e9) & (stamps < drive['cut'])
    assert np.any(speed[before] > 0.8 * SPEED)
    seen = [s for s, _ in drive['operator'].get(drive['truth'], []) if s < drive['cut']]
    assert len(seen) > 10, f"the operator's recorder saw no {drive['truth']} across the link"


@pytest.mark.ros
def test_stops_within_cmd_timeout_plus_a_period_after_the_cut(drive):
    stamps, magnitude = wheel_track(drive['robot']['/wheel_commands'])
    cut, up = drive['cut'], drive['up']
    driving = magnitude[stamps < cut][-1]
    assert driving > 0
    after = (stamps >= cut) & (stamps < up)
    falling = np.flatnonzero(after & (magnitude < 0.99 * driving))
    assert falling.size, 'the wheel commands never fell after the cut'
    first = falling[0]
    # A stall of the stack's process (or the recorder's) near the cut delays what is recorded:
    # the gaps in the 50 Hz stream beyond one period, from the cut to the first falling command.
    window = stamps[(stamps >= cut) & (stamps <= stamps[first])] * 1e-9
    stall = float(np.sum(np.clip(np.diff(window) - PERIOD, 0.0, None))) if window.size > 1 else 0.0
    assert (stamps[first] - cut) * 1e-9 <= CMD_TIMEOUT + PERIOD + stall + 0.05
    # From then on the commands never rise until the link returns, and reach zero.
    settling = magnitude[first:np.flatnonzero(after)[-1] + 1]
    assert np.all(np.diff(settling) <= 1e-9)
    assert settling[-1] == 0.0
    t, _, speed = truth_track(drive)
    standing = speed[(t > up - 0.5e9) & (t < up)]
    assert np.all(standing < 0.01), 'the robot did not stand before the link returned'


@pytest.mark.ros
def test_no_reverse_travel_along_the_driving_direction_after_the_cut(drive):
    stamps, xy, _ = truth_track(drive)
    cut, up = drive['cut'], drive['up']
    before = np.flatnonzero((stamps > cut - 0.5e9) & (stamps < cut))
    heading = xy[before[-1]] - xy[before[0]]
    heading /= np.linalg.norm(heading)
    along = xy[(stamps >= cut) & (stamps < up)] @ heading
    reverse = float(np.max(np.maximum.accumulate(along) - along))
    assert reverse <= 0.001, f'{reverse * 1000:.1f} mm back along the driving direction'


@pytest.mark.ros
def test_stands_still_after_the_link_returns_until_fresh_commands(drive):
    up, resume = drive['up'], drive['resume']
    stamps, magnitude = wheel_track(drive['robot']['/wheel_commands'])
    between = (stamps >= up) & (stamps < resume)
    assert np.count_nonzero(between) > 20
    # The robot's (reliable) recorder gets the commands the cut link held back, late; the stack must not.
    commands = [s for s, m in drive['robot']['/cmd_vel'] if up <= s < resume and m.linear.x]
    moving = stamps[between & (magnitude > 0.0)]
    assert not moving.size, (f'wheels commanded {(moving[0] - up) * 1e-9:.2f} .. '
                             f'{(moving[-1] - up) * 1e-9:.2f} s after the link returned, unasked; '
                             f'{len(commands)} old cmd_vel arrived then')
    t, xy, speed = truth_track(drive)
    still = xy[(t >= up) & (t < resume)]
    assert np.max(np.linalg.norm(still - still[0], axis=1)) < 0.002
    assert np.any(speed[t > resume] > 0.5 * SPEED), 'the robot did not move on the fresh commands'
