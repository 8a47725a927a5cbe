"""drive_demo: the main job. Start the simulator stack, drive the thesis's simple trajectories, record, plot.

1. starts ``sim_stack`` (kinematics_node + sim_node in one process) as a
   separate process (``--no-stack``: use one that is already running);
2. publishes the scripted teleop (``teleop_script.THESIS_SIMPLE_TRAJECTORIES``: forward, left
   strafe, diagonal, rotation about C, stop) on ``cmd_vel`` at 20 Hz, while a bag recorder
   (``record_node.Recorder``) writes cmd_vel, odom, ground_truth, wheel_commands and joint_states;
3. writes a PNG of the driven path (ground truth vs wheel odometry) and prints where both are
   and how to drive the vehicle yourself.

    drive_demo [--out DIR] [--storage mcap|sqlite3] [--namespace NS] [--no-stack] [--manual]
               [--stack-args "--ros-args -p cmd_timeout:=2.0"]
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from mecanum_ros_common.bagio import BagError, BagWriter, deserialize_all
from mecanum_ros_common.start import stop_signals

from .pathplot import Path2D, path_from_messages, plot_paths
from .record_node import Recorder
from .teleop_script import THESIS_SIMPLE_TRAJECTORIES, Segment, ideal_poses, samples

TOPICS = ('cmd_vel', 'odom', 'ground_truth', 'wheel_commands', 'joint_states')
COMMAND_RATE = 20.0  # Hz, as teleop_twist_keyboard repeats keys
# A stop is a short stream of zeros, not one message: kinematics_node takes cmd_vel best effort.
STOP_COMMANDS = 5


def repository_out_dir() -> Path:
    """``out/`` at the repository root for a source checkout (./dev run), else ./out."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'ros_ws' / 'src').is_dir() and (parent / 'dev').is_file():
            return parent / 'out'
    return Path.cwd() / 'out'


def find_executable(package: str, name: str) -> str:
    """A console script: on PATH / next to this Python (venv), else ``ros2 run``'s lib/<pkg>/<name>."""
    beside = Path(sys.executable).with_name(name)
    if beside.exists():
        return str(beside)
    found = shutil.which(name)
    if found:
        return found
    try:
        from ament_index_python.packages import get_package_prefix

        candidate = Path(get_package_prefix(package)) / 'lib' / package / name
        if candidate.exists():
            return str(candidate)
    except (LookupError, ValueError, OSError):
        pass
    raise FileNotFoundError(
        f'cannot find {package}/{name}: is {package} installed (./dev setup, colcon build)?')


@dataclass
class DemoResult:
    bag: Path
    png: Path
    ground_truth: Path2D
    odom: Path2D
    ideal_end: tuple[float, float, float]
    counts: dict[str, int]


class Stack:
    """The simulator stack as a child process (its own session, stopped with SIGINT like Ctrl-C)."""

    def __init__(self, argv: Sequence[str], log: Path) -> None:
        self.log = log
        self._handle = log.open('wb')
        self.process = subprocess.Popen(list(argv), stdout=self._handle, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, start_new_session=True)

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 10.0) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self._handle.close()


class Spinner(threading.Thread):
    """Spins the demo's node (recorder callbacks, discovery, flushes) and keeps what ended it."""

    def __init__(self, executor: SingleThreadedExecutor) -> None:
        super().__init__(daemon=True)
        self.executor = executor
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            with contextlib.suppress(ExternalShutdownException, KeyboardInterrupt):
                self.executor.spin()
        except Exception as error:  # the recorder failed: say so, not "timed out waiting"
            self.error = error

    def check(self) -> None:
        if self.error is not None:
            raise RuntimeError(f'the recorder failed: {type(self.error).__name__}: {self.error}')


def _wait(condition, timeout: float, what: str, stack: Stack | None, spinner: Spinner | None = None) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if spinner is not None:
            spinner.check()
        if condition():
            return
        if stack is not None and not stack.alive():
            tail = stack.log.read_text(errors='replace')[-2000:]
            raise RuntimeError(f'the simulator stack exited (see {stack.log}):\n{tail}')
        time.sleep(0.05)
    raise TimeoutError(f'timed out after {timeout:.0f} s waiting for {what}')


def drive(publisher, segments: Sequence[Segment], rate: float, stop: threading.Event) -> None:
    """Publish the script in real time (absolute schedule, so delays do not accumulate)."""
    start = time.monotonic()
    for t, (vx, vy, wz) in samples(segments, rate):
        delay = start + t - time.monotonic()
        if delay > 0 and stop.wait(delay):
            break
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = vx, vy, wz
        publisher.publish(msg)
    publish_stop(publisher, rate)


def publish_stop(publisher, rate: float) -> None:
    """STOP_COMMANDS zero twists at ``rate`` (also after Ctrl-C: the stop must not be lost)."""
    for k in range(STOP_COMMANDS):
        if k:
            time.sleep(1.0 / rate)
        publisher.publish(Twist())


def run_demo(out_dir: Path, *, storage: str = 'mcap', namespace: str = '', start_stack: bool = True,
             segments: Sequence[Segment] = THESIS_SIMPLE_TRAJECTORIES, manual: bool = False,
             startup_timeout: float = 90.0, settle: float = 1.5,
             stack_args: Sequence[str] = (), stop: threading.Event | None = None) -> DemoResult:
    """The whole main job; needs rclpy initialised. Returns the paths for the caller to report.
    ``stop`` set (Ctrl-C, SIGTERM): the drive ends with a zero command, the bag is closed and plotted."""
    stamp = datetime.now(timezone.utc).strftime('%Y%m%d-%H%M%S')
    run_dir = Path(out_dir) / f'drive_demo_{stamp}'
    run_dir.mkdir(parents=True, exist_ok=False)
    bag, png = run_dir / 'bag', run_dir / 'path.png'
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''

    stack = None
    if start_stack:
        argv = [find_executable('mecanum_bringup', 'sim_stack'), *stack_args]
        if ns:
            argv += [*([] if '--ros-args' in stack_args else ['--ros-args']), '-r', f'__ns:={ns}']
        stack = Stack(argv, run_dir / 'sim_stack.log')
    node = rclpy.create_node('drive_demo', namespace=ns or None)
    writer = BagWriter(bag, storage)
    recorder = Recorder(node, writer, TOPICS)
    cmd_vel = node.create_publisher(Twist, 'cmd_vel', 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = Spinner(executor)
    spinner.start()
    stop = threading.Event() if stop is None else stop
    try:
        wanted = [f'{ns}/{t}' for t in ('odom', 'ground_truth', 'cmd_vel')]
        _wait(lambda: stop.is_set() or (cmd_vel.get_subscription_count() > 0
              and all(t in recorder.subscriptions for t in wanted)), startup_timeout,
              f'the simulator stack ({", ".join(wanted)}; a cmd_vel subscriber)', stack, spinner)
        _wait(lambda: stop.is_set() or writer.counts.get(f'{ns}/odom', 0) > 0, startup_timeout,
              'the first odom', stack,
              spinner)
        if manual:
            print(f'drive_demo: recording {", ".join(wanted)}; drive on {ns}/cmd_vel, Ctrl-C to finish',
                  flush=True)
            while not stop.wait(0.2):
                spinner.check()
                if stack is not None and not stack.alive():
                    break
        else:
            print(f'drive_demo: driving {" -> ".join(s.name for s in segments)} on {ns}/cmd_vel', flush=True)
            drive(cmd_vel, segments, COMMAND_RATE, stop)
            stop.wait(settle)
        if stop.is_set():
            publish_stop(cmd_vel, COMMAND_RATE)
        spinner.check()  # a recorder that died mid-drive: the bag is incomplete
    finally:
        recorder.close()
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        node.destroy_node()
        if stack is not None:
            stack.stop()
    recorded = deserialize_all(bag, [f'{ns}/ground_truth', f'{ns}/odom', f'{ns}/cmd_vel'])
    truth = path_from_messages(recorded.get(f'{ns}/ground_truth', []))
    odom = path_from_messages(recorded.get(f'{ns}/odom', []))
    moving = [s for s, m in recorded.get(f'{ns}/cmd_vel', []) if m.linear.x or m.linear.y or m.angular.z]
    marks, t = [], (moving[0] * 1e-9 - truth.t[0]) if moving and len(truth) else 0.0
    for segment in segments if not manual else ():
        marks.append((segment.name, t))
        t += segment.duration
    plot_paths([('ground truth (simulator)', truth), ('wheel odometry', odom)], png,
               'drive_demo: thesis simple trajectories' if not manual else 'drive_demo: manual drive',
               marks=marks)
    ideal = ideal_poses(segments)[-1] if segments and not manual else (math.nan,) * 3
    return DemoResult(bag, png, truth, odom, ideal, dict(writer.counts))


def _pose(p: tuple[float, float, float]) -> str:
    return f'x = {p[0]:+.3f} m, y = {p[1]:+.3f} m, yaw = {math.degrees(p[2]):+.1f} deg'


def report(result: DemoResult, namespace: str = '') -> str:
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    lines = [
        '',
        f'bag:  {result.bag}   ({", ".join(f"{k} {v}" for k, v in sorted(result.counts.items()))})',
        f'plot: {result.png}',
        '',
    ]
    if len(result.ground_truth):
        lines.append(f'ground truth ends at  {_pose(result.ground_truth.final)}  '
                     f'(path {result.ground_truth.length:.2f} m)')
    if len(result.odom):
        lines.append(f'wheel odometry ends at {_pose(result.odom.final)}')
    if not math.isnan(result.ideal_end[0]):
        lines.append(f'ideal (commanded)      {_pose(result.ideal_end)}')
    lines += [
        '',
        'Drive it yourself:',
        '  ./dev exec sim_stack        # the simulator stack alone',
        '  ./dev exec drive_demo --manual   # or: stack + recording + plot while you drive',
        '  then, with a stock ROS 2 Jazzy install in the same ROS_DOMAIN_ID:',
        f'  ros2 run teleop_twist_keyboard teleop_twist_keyboard{" --ros-args -r __ns:=" + ns if ns else ""}',
        '      (holonomic: hold Shift, U I O / J K L / M < >; J/L strafe left/right)',
        f'  ros2 topic pub -r 20 {ns}/cmd_vel geometry_msgs/msg/Twist '
        '"{linear: {x: 0.2, y: 0.1}, angular: {z: 0.3}}"',
        '  or from the venv (no ros2 CLI there):',
        '  ./dev exec python -c "import rclpy, time; from geometry_msgs.msg import Twist; rclpy.init(); '
        f"n = rclpy.create_node('teleop'); p = n.create_publisher(Twist, '{ns}/cmd_vel', 10); "
        'm = Twist(); m.linear.y = 0.2; [(p.publish(m), time.sleep(0.05)) for _ in range(60)]"',
        f'  record your own drive: ./dev exec bag_record {" ".join(TOPICS)} -o out/my_drive',
        f'  read the bag: ros2 bag info {result.bag}   (stock Jazzy; the bag is standard rosbag2 v9)',
    ]
    return '\n'.join(lines)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='drive_demo', description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default: out/ at the repository root)')
    parser.add_argument('-s', '--storage', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--namespace', default='', help='vehicle namespace (e.g. robot1)')
    parser.add_argument('--no-stack', action='store_true', help='do not start sim_stack; use a running one')
    parser.add_argument('--manual', action='store_true',
                        help='no script: record while you drive, Ctrl-C ends')
    parser.add_argument('--startup-timeout', type=float, default=90.0)
    parser.add_argument('--stack-args', default='',
                        help='arguments for sim_stack, e.g. "--ros-args -p cmd_timeout:=2.0"')
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    out = args.out if args.out is not None else repository_out_dir()
    # Ctrl-C and SIGTERM only set ``stop`` (no rclpy handler): the bag is closed and plotted first.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        with stop_signals(restore=False) as stop:
            result = run_demo(out, storage=args.storage, namespace=args.namespace,
                              start_stack=not args.no_stack, manual=args.manual,
                              startup_timeout=args.startup_timeout, stack_args=shlex.split(args.stack_args),
                              stop=stop)
    except (TimeoutError, RuntimeError, FileNotFoundError, BagError) as error:
        print(f'drive_demo: {error}', file=sys.stderr, flush=True)
        return 1
    except ExternalShutdownException:
        return 1
    finally:
        rclpy.try_shutdown()
    print(report(result, args.namespace), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
