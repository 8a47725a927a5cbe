"""Helpers of the system tests: the workspace's packages and entry points, bags, trajectories."""

from __future__ import annotations

import ast
import contextlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
SRC = REPO_ROOT / 'ros_ws' / 'src'
FIXTURES = Path(__file__).resolve().parent / 'fixtures'


@dataclass(frozen=True)
class Package:
    name: str
    path: Path

    @property
    def manifest(self) -> ET.Element:
        return ET.parse(self.path / 'package.xml').getroot()

    def dependencies(self, *kinds: str) -> set[str]:
        kinds = kinds or ('depend', 'exec_depend', 'build_depend', 'build_export_depend', 'test_depend')
        return {e.text.strip() for k in kinds for e in self.manifest.findall(k) if e.text}

    def console_scripts(self) -> list[str]:
        """Executable names of setup.py's console_scripts (read from its AST, never executed)."""
        tree = ast.parse((self.path / 'setup.py').read_text())
        names: list[str] = []
        for node in ast.walk(tree):
            if isinstance(node, ast.Dict):
                for key, value in zip(node.keys, node.values, strict=True):
                    if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                        names += [ast.literal_eval(e).split('=')[0].strip() for e in value.elts]
        return names


def packages() -> list[Package]:
    return sorted((Package(p.parent.name, p.parent) for p in SRC.glob('*/package.xml')),
                  key=lambda p: p.name)



# ---------------------------------------------------------------------------------------------
# Sessions: start a stack, record its topics, play a teleop bag, stop, read the recorded bag.

def _root_harness():
    """The repository's conftest.py (Processes, RosProbe) as a module of its own name."""
    import importlib.util
    import sys

    name = 'mecanum_root_conftest'
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO_ROOT / 'conftest.py')
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


@contextlib.contextmanager
def session(tmp: Path):
    """Processes + a probe node for a module-scoped run (the function fixtures, for a module).

    The processes' logs go to stderr when the session fails."""
    import sys

    harness = _root_harness()
    processes, probe = harness.Processes(tmp), harness.RosProbe()
    try:
        yield processes, probe, tmp
    except BaseException:
        sys.stderr.write(processes.logs())
        raise
    finally:
        processes.stop_all()
        probe.close()


def wait_until(condition, timeout: float, what: str) -> None:
    """Bounded wait (a hang fails the test with ``what``)."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out after {timeout:.0f} s waiting for {what}')


# Messages each ready topic must deliver before a drive starts: its node runs, not only exists.
STREAM_MESSAGES = 25


def wait_for_streams(ros_probe, topics: list[str], count: int = STREAM_MESSAGES,
                     timeout: float = 60.0) -> None:
    """Bounded wait until every topic in ``topics`` has delivered ``count`` messages to the probe.

    A publisher exists once its node is constructed, before the node runs: sim_node publishes its
    initial state at construction, and its first tick compiles the simulator's numba kernels, which
    takes seconds where no compiled cache exists yet (a fresh clone; measured: the first tick 1 s
    late under load, once 19 s). A drive started meanwhile loses its first commands: the simulated
    world catches up that time with the wheels at rest, and the path ends short."""
    from rclpy.qos import qos_profile_sensor_data

    from mecanum_ros_common.msgtypes import import_message

    node = ros_probe.node
    types = dict(node.get_topic_names_and_types())
    counts = dict.fromkeys(topics, 0)

    def counter(topic: str):
        def count_one(_data) -> None:
            counts[topic] += 1
        return count_one

    # best effort matches reliable and best-effort publishers alike; raw: no deserialising
    subscriptions = [node.create_subscription(import_message(types[t][0]), t, counter(t),
                                              qos_profile_sensor_data, raw=True) for t in topics]
    try:
        wait_until(lambda: all(n >= count for n in counts.values()), timeout,
                   f'{count} messages on each of {topics} (the nodes running)')
    finally:
        for subscription in subscriptions:
            node.destroy_subscription(subscription)


def play_and_record(processes, ros_probe, bag: Path, fixture: str | list[str], record: list[str], *,
                    ready_publishers: list[str], cmd_subscribers: dict[str, int],
                    play_args: tuple[str, ...] = (), during=None, between=None, settle: float = 1.5,
                    timeout: float = 60.0) -> dict[str, list]:
    """Record ``record`` with bag_record, play ``fixture`` (or several, one after the other) with
    bag_play, return the recorded bag as {topic: [(stamp ns, message)]}, plus '_play_starts': the
    wall-clock ns at which each bag_play was started (the recorder stamps with the same clock).

    Waits (bounded) until every ``ready_publishers`` topic streams (``wait_for_streams``), the recorder has
    subscribed to all of them, and each ``cmd_subscribers`` topic has that many subscribers (the
    stack's plus the recorder's). ``during(player, k)`` runs while bag k plays (fault injection),
    ``between(k)`` after bag k ended and before the next one starts."""
    import time

    from mecanum_ros_common.bagio import deserialize_all

    node = ros_probe.node
    wait_until(lambda: all(node.count_publishers(t) >= 1 for t in ready_publishers), timeout,
               f'publishers on {ready_publishers}')
    wait_for_streams(ros_probe, ready_publishers, timeout=timeout)
    recorder = processes.start('bag_record', *record, '-o', str(bag))
    wait_until(lambda: all(node.count_subscribers(t) >= 1 for t in ready_publishers)
               and all(node.count_subscribers(t) >= n for t, n in cmd_subscribers.items()), timeout,
               f'the recorder on {ready_publishers} and subscribers {cmd_subscribers}')
    time.sleep(0.5)  # a few messages before the drive starts
    # Every matched subscriber of the stack and the recorder, as the probe counts them (the
    # player's own matching can lag behind: it waits for the same number).
    wanted = min(cmd_subscribers.values()) if cmd_subscribers else 1
    starts = []
    fixtures = [fixture] if isinstance(fixture, str) else list(fixture)
    for k, name in enumerate(fixtures):
        if k and between is not None:
            between(k - 1)
        starts.append(time.time_ns())
        player = processes.start('bag_play', str(FIXTURES / name), '--wait-for-subscribers', '20',
                                 '--min-subscribers', str(wanted), *play_args)
        if during is not None:
            during(player, k)
        player.wait(timeout)
        assert player.returncode == 0, f'bag_play {name} failed ({player.returncode})'
    time.sleep(settle)
    assert processes.stop(recorder) == 0, 'bag_record did not end cleanly'
    recorded = deserialize_all(bag)
    recorded['_play_starts'] = starts
    return recorded


@dataclass(frozen=True)
class Identification:
    """A finished mecanum_identify run: exit code, report (its output) and the params file it wrote."""
    code: int
    report: str
    params_file: Path
    validation_bag: Path

    @property
    def found(self) -> dict:
        """The identified values: the params file's '/**' ros__parameters (read when asked: a run
        that failed may have written none)."""
        import yaml

        return yaml.safe_load(self.params_file.read_text())['/**']['ros__parameters']

    @property
    def times_better(self) -> list[float]:
        """How many times better the calibrated model tracks the validation bag, as reported."""
        import re

        pattern = rf'validation on .*{re.escape(self.validation_bag.name)}.*\(([\d.]+) times better\)'
        return [float(x) for x in re.findall(pattern, self.report)]


def identify(processes, fit_bag: Path, validation_bag: Path, mass: float, output: Path, *args: str,
             timeout: float = 600.0) -> Identification:
    """Run mecanum_identify on ``fit_bag`` (told the weighed ``mass`` only), validated on
    ``validation_bag``, writing its params file to ``output``; ``args`` are further options."""
    run = processes.start('mecanum_identify', str(fit_bag), '-o', str(output), '--mass', f'{mass}',
                          '--validate', str(validation_bag), *args)
    code = run.wait(timeout=timeout)
    log = next(log for process, log in processes.started if process is run)
    return Identification(code, log.read_text(), output, validation_bag)


def command_times(recorded: list, t0_ns: int) -> list[tuple[float, tuple[float, float, float]]]:
    """[(stamp ns, Twist)] → [(t s since t0, (vx, vy, wz))]."""
    return [((s - t0_ns) * 1e-9, (m.linear.x, m.linear.y, m.angular.z)) for s, m in recorded]


def first_motion_ns(cmds: list, after_ns: int = 0) -> int:
    """Receive stamp of the first non-zero Twist (after ``after_ns``)."""
    for stamp, m in cmds:
        if stamp >= after_ns and (m.linear.x or m.linear.y or m.angular.z):
            return stamp
    raise AssertionError('no motion command was recorded')


def offline_vehicle_from_wheel_commands(wheel_commands: list, ground_truth: list):
    """Replay the recorded wheel_commands (what sim_node received) through DrivenVehicle offline.

    The bag stamps are receive (wall) times, while sim_node integrates in simulated time, which a
    loaded machine lets fall behind the wall clock; the recorded ground_truth pairs both clocks
    (bag stamp, header stamp), so every command is applied at the simulated time it arrived at.
    Returns the offline state at the simulated time of the last ground_truth message."""
    import numpy as np

    from mecanum_dynamics_sim.drive import DrivenVehicle

    wall = np.array([stamp for stamp, _ in ground_truth], dtype=float)
    sim = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in ground_truth])
    vehicle = DrivenVehicle()
    period = vehicle.control_period

    def advance_to(t: float) -> None:
        steps = round((t - vehicle.state.t) / period)
        if steps > 0:
            vehicle.advance(steps * period)

    for stamp, msg in wheel_commands:
        advance_to(float(np.interp(stamp, wall, sim)))
        vehicle.set_speed_targets(list(msg.velocity))
    advance_to(float(sim[-1]))
    return vehicle.state


def offline_vehicle_from_cmd_vel(cmd_vel: list, t0_ns: int, until_s: float, rate: float = 50.0,
                                 max_linear_accel: float = 1.0, max_angular_accel: float = 3.0,
                                 cmd_timeout: float = 0.5, ground_truth: list | None = None,
                                 wheel_commands: list | None = None):
    """The whole chain offline: kinematics_node's own command core with its defaults (acceleration
    ramp, timeout, stop profile, 120 rpm limit) at ``rate`` Hz → wheel speed targets → DrivenVehicle.

    With ``ground_truth`` (the recorded one of the same run) every command is taken at the
    simulated time it arrived at, as in offline_vehicle_from_wheel_commands. With
    ``wheel_commands`` too, at the simulated time kinematics_node acted on it: the node answers
    every cmd_vel at once with a wheel command, so the first one recorded after a cmd_vel is when
    it was taken; a stall of the simulator's process delays that, and the simulator then catches
    up its time with the old command (measured: a 0.34 s stall at the first command made the plain
    arrival times 0.11 m off)."""
    import numpy as np

    from mecanum_dynamics_sim.drive import DrivenVehicle
    from mecanum_kinematics import MecanumGeometry
    from mecanum_kinematics.command import CommandCore, CommandLimits

    core = CommandCore(MecanumGeometry(), CommandLimits(
        cmd_timeout=cmd_timeout, max_linear_accel=max_linear_accel, max_angular_accel=max_angular_accel))
    vehicle = DrivenVehicle()
    cmds = command_times(cmd_vel, t0_ns)
    if ground_truth is not None:
        wall = np.array([stamp for stamp, _ in ground_truth], dtype=float)
        sim = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in ground_truth])
        stamps = np.array([stamp for stamp, _ in cmd_vel], dtype=np.int64)
        if wheel_commands is not None:
            answers = np.array([stamp for stamp, _ in wheel_commands], dtype=np.int64)
            index = np.minimum(np.searchsorted(answers, stamps), len(answers) - 1)
            stamps = np.maximum(answers[index], stamps)
            t0_ns = int(stamps[np.searchsorted([s for s, _ in cmd_vel], t0_ns)])
        sim_t0 = float(np.interp(t0_ns, wall, sim))
        cmds = [(float(np.interp(stamp, wall, sim)) - sim_t0, twist) for (_, twist), stamp
                in zip(cmds, stamps.tolist(), strict=True)]
    dt = 1.0 / rate
    k = 0
    for step in range(round(until_s * rate)):
        now = step * dt
        while k < len(cmds) and cmds[k][0] <= now:
            vx, vy, wz = cmds[k][1]
            core.command((vx, vy, 0.0, 0.0, 0.0, wz), cmds[k][0])
            k += 1
        core.judge_timeout(now)
        vehicle.set_speed_targets(core.step(now, dt))
        vehicle.advance(dt)
    return vehicle.state


def stalled_seconds(wheel_commands: list, t0_ns: int) -> float:
    """How long the process publishing the 50 Hz wheel_commands stood still from 1 s before ``t0_ns``
    on: the sum of its gaps beyond one missed period. In sim_stack a stall starves the kinematics
    node while the simulated world catches up its time (as a real vehicle goes on while its
    controller hangs): the vehicle can fall behind a stall-free schedule by that long."""
    import numpy as np

    stamps = np.array([s for s, _ in wheel_commands if s >= t0_ns - 10**9], dtype=float) * 1e-9
    return float(np.sum(np.clip(np.diff(stamps) - 0.05, 0.0, None)))


def commanded_end_pose(rate: float = 50.0) -> tuple[float, float, float]:
    """Where an ideal vehicle ends that follows what kinematics_node (its defaults) makes of the
    thesis's simple trajectories: the ramp between segments, the stop profile after the last."""
    from mecanum_bringup.teleop_script import THESIS_SIMPLE_TRAJECTORIES, samples
    from mecanum_kinematics.command import CommandCore
    from mecanum_kinematics.geometry import MecanumGeometry
    from mecanum_kinematics.odometry import se2_exp

    core, x, y, yaw, period = CommandCore(MecanumGeometry()), 0.0, 0.0, 0.0, 1.0 / rate
    script = list(samples(THESIS_SIMPLE_TRAJECTORIES, rate))
    end = script[-1][0]
    for k in range(len(script) + round(5.0 * rate)):  # and the stop's own seconds after the script
        t, (vx, vy, wz) = script[k] if k < len(script) else (end + (k - len(script) + 1) * period, (0.0,) * 3)
        core.command((vx, vy, 0.0, 0.0, 0.0, wz), t)
        core.step(t, period)
        bx, by, bw = core.current
        dx, dy = se2_exp(bx * period, by * period, bw * period)
        c, n = math.cos(yaw), math.sin(yaw)
        x, y, yaw = x + c * dx - n * dy, y + n * dx + c * dy, yaw + bw * period
    return x, y, yaw


def assert_ends_at_the_ideal_pose(ground_truth: list, tolerance: float = 0.08) -> None:
    """The recorded ground truth ends at the ideal end pose of the thesis's simple trajectories, as
    kinematics_node commands them (``commanded_end_pose``)."""
    from mecanum_bringup.pathplot import path_from_messages

    truth = path_from_messages(ground_truth)
    x, y, yaw = commanded_end_pose()
    assert abs(truth.final[0] - x) < tolerance and abs(truth.final[1] - y) < tolerance, truth.final
    assert abs(math.remainder(truth.final[2] - yaw, 2 * math.pi)) < tolerance, truth.final


def assert_odometry_follows(ground_truth: list, odom: list, distance: float = 0.05,
                            angle: float = 0.05) -> None:
    """Odometry within ``distance`` (m) and ``angle`` (rad) of ground truth along the whole path."""
    import numpy as np

    from mecanum_bringup.pathplot import path_from_messages

    truth, path = path_from_messages(ground_truth), path_from_messages(odom)
    times = path.t[(path.t >= truth.t[0]) & (path.t <= truth.t[-1])]
    assert len(times) > 100
    gx, gy, gyaw = (np.interp(times, truth.t, a) for a in (truth.x, truth.y, truth.yaw))
    ox, oy, oyaw = (np.interp(times, path.t, a) for a in (path.x, path.y, path.yaw))
    assert np.max(np.hypot(ox - gx, oy - gy)) < distance
    assert np.max(np.abs(oyaw - gyaw)) < angle
