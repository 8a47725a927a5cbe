"""mecanum_excite: a bounded excitation run against sim_node or driver_node, recorded into a bag.

    mecanum_excite --target sim|board --mode duty|effort|speed --signal multisine|prbs
                   --amplitude A --band F1 F2 --duration S [--seed N] --speed-limit RAD_S
                   --output BAG [--ros-args -r __ns:=/vehicle]

Each wheel gets its own multisine or PRBS (``excitation``), peak ``--amplitude`` (a duty fraction,
N m or rad/s by mode), published on ``wheel_duty``, ``wheel_efforts`` or ``wheel_commands``. The
signal is played on the measurement's clock: each ``joint_states`` message sends the sample of its
own time since the first one, stamped with that time, so sim_node at any real-time factor and the
board alike see the designed signal, and the bag's input and angles share one time base.

The bag holds joint_states, the input and ground_truth / mocap/vehicle/odom where they are
published, under the vehicle's own names (its namespace taken off). Against sim_node each sample is sent
``--lead`` s of simulated time ahead, stamped with that time, and sim_node applies it then: the
bag's input says when each duty acted however the simulation is paced (under load sim_node
simulates several periods in one burst). The board applies a duty on arrival (lead 0), and
driver_node sends it on its next command tick: the bag also holds driver_node's
``wheel_duty_applied``, each SET_PWM the board ACKed, stamped when the board got it, which the
identification takes as the input (driver_node stamps joint_states when the board measured them).

The run stops at once, zero sent on the input and a zero wheel speed on wheel_commands (the speed
loops brake), on: the end of the signal (exit 0), Ctrl-C or SIGTERM (130 / 143), a
measured wheel speed beyond ``--speed-limit`` (3), the board's e-stop in driver_node's diagnostics,
joint_states stopping for ``--stall-timeout`` s or a gap in their stamps the identification would
refuse (over 3 sample periods: the link was lost for a moment) (4); what came before it is usable.
A start-up error is one ``cannot start:`` line, exit 2.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .bag_input import APPLIED_DUTY_TOPIC
from .excitation import multisine, prbs
from .signals import MAX_GAP_PERIODS

INPUT_TOPICS = {'duty': 'wheel_duty', 'effort': 'wheel_efforts', 'speed': 'wheel_commands'}
INPUT_FIELDS = {'duty': 'effort', 'effort': 'effort', 'speed': 'velocity'}
TRUTH_TOPICS = ('ground_truth', 'mocap/vehicle/odom')
SIGNALS = {'multisine': multisine, 'prbs': prbs}
MAX_AMPLITUDE = {'duty': 1.0, 'effort': 5.0, 'speed': 50.0}  # the nodes' own rejection limits
ESTOP_FLAG = 0x02  # nexus protocol StatusFlag.ESTOP in driver_node's 'status_flags'
EXIT_DONE, EXIT_START, EXIT_SPEED, EXIT_BOARD = 0, 2, 3, 4
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
START_SAMPLES = 10  # joint_states seen before the run starts: the measurement flows
ZERO_REPEATS = 5  # zero commands sent at the stop (one may be lost on a busy graph)
SIM_LEAD_S = 0.2  # s of simulated time a duty is sent ahead (sim_node takes up to 1 s)


# --- pure core ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Plan:
    """The designed excitation: ``samples`` (N, 4) on the grid k / rate."""

    samples: NDArray[np.float64]
    rate: float

    @property
    def duration(self) -> float:
        return len(self.samples) / self.rate

    def at(self, t: float) -> NDArray[np.float64] | None:
        """The sample held at ``t`` s since the start; None once the signal is over."""
        k = math.floor(t * self.rate + 1e-9)
        if k < 0:
            return np.zeros(4)
        return self.samples[k] if k < len(self.samples) else None


def make_plan(kind: str, amplitude: float, band: tuple[float, float], duration: float, rate: float,
              seed: int) -> Plan:
    return Plan(SIGNALS[kind](amplitude, band, duration, rate, channels=4, seed=seed), rate)


def over_speed(velocities: Sequence[float], limit: float) -> bool:
    """True when any measured wheel speed is beyond ``limit`` or not finite (judged as beyond)."""
    return any(not math.isfinite(v) or abs(v) > limit for v in velocities)


class GapWatch:
    """Judges the joint_states stamps (the samples' times) as the identification does: a gap of
    more than ``max_periods`` sample periods (the median interval so far) breaks the run, which the
    identification then refuses; a run stopped there keeps everything before it usable."""

    def __init__(self, max_periods: float = MAX_GAP_PERIODS, history: int = 50) -> None:
        self.max_periods = max_periods
        self._intervals: deque[float] = deque(maxlen=history)
        self._last: float | None = None

    def gap(self, stamp: float) -> str | None:
        """None, or what the gap before the sample stamped ``stamp`` (s) is."""
        last, self._last = self._last, stamp
        if last is None:
            return None
        interval = stamp - last
        period = float(np.median(self._intervals)) if len(self._intervals) >= START_SAMPLES else None
        self._intervals.append(interval)
        if period is None or interval <= self.max_periods * period:
            return None
        return (f'joint_states has a gap of {interval:.3f} s ({interval / period:.0f} sample periods): '
                'the identification needs one unbroken run')


def board_estopped(values: dict[str, str]) -> bool:
    """driver_node's diagnostic values say the board is e-stopped."""
    try:
        return bool(int(values.get('status_flags', '0')) & ESTOP_FLAG)
    except ValueError:
        return False


# --- command line ---------------------------------------------------------------------------------
def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text}')
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='mecanum_excite', description=__doc__.split('\n\n')[0])
    p.add_argument('--target', choices=('sim', 'board'), default='sim')
    p.add_argument('--mode', choices=tuple(INPUT_TOPICS), default='duty')
    p.add_argument('--signal', choices=tuple(SIGNALS), default='multisine')
    p.add_argument('--amplitude', type=_positive, default=0.3,
                   help='peak per wheel: duty fraction, N m or rad/s by --mode')
    p.add_argument('--band', type=_positive, nargs=2, default=(0.1, 2.0), metavar=('F1', 'F2'),
                   help='excited band (Hz); a PRBS holds each bit 1/F2 s')
    p.add_argument('--duration', type=_positive, default=20.0, help='s of excitation')
    p.add_argument('--rate', type=_positive, default=50.0, help='signal sample rate (Hz)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--speed-limit', type=_positive, default=10.0,
                   help='rad/s: a measured wheel speed beyond it stops the run at once')
    p.add_argument('--lead', type=float, default=None,
                   help=f's of simulated time each sample is sent ahead (sim: {SIM_LEAD_S:g}, board: 0)')
    p.add_argument('--stall-timeout', type=_positive, default=1.0,
                   help='s without joint_states (board stopped, driver gone) that stop the run')
    p.add_argument('--start-timeout', type=_positive, default=30.0,
                   help='s to wait for joint_states and a subscriber of the input')
    p.add_argument('--output', '-o', required=True, help='bag directory to create (must not exist)')
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    return p


def checked_args(argv: Sequence[str]) -> tuple[argparse.Namespace, Plan]:
    """Arguments and the plan; ValueError with the reason for anything the run cannot take."""
    args = parser().parse_args(argv)
    if args.target == 'board' and args.mode == 'effort':
        raise ValueError('the board takes no wheel moments: --mode duty or speed with --target board')
    if args.amplitude > MAX_AMPLITUDE[args.mode]:
        raise ValueError(f'--amplitude {args.amplitude:g} beyond what {INPUT_TOPICS[args.mode]} '
                         f'takes ({MAX_AMPLITUDE[args.mode]:g})')
    if args.mode == 'speed' and args.amplitude > args.speed_limit:
        raise ValueError(f'--amplitude {args.amplitude:g} rad/s is beyond --speed-limit {args.speed_limit:g}')
    if Path(args.output).exists():
        raise ValueError(f'{args.output} exists already; bags are never overwritten')
    if args.lead is None:
        args.lead = SIM_LEAD_S if args.target == 'sim' else 0.0
    if not (0.0 <= args.lead <= 0.9):  # sim_node takes duties at most 1 s ahead
        raise ValueError(f'--lead must lie in [0, 0.9] s, got {args.lead:g}')
    if args.target == 'board' and args.lead > 0.0:
        raise ValueError('the board applies a duty on arrival: --lead 0 with --target board')
    plan = make_plan(args.signal, args.amplitude, tuple(args.band), args.duration, args.rate, args.seed)
    return args, plan


# --- ROS glue -------------------------------------------------------------------------------------
class Run:
    """Plays the plan on each joint_states message and judges when to stop."""

    def __init__(self, node, args: argparse.Namespace, plan: Plan, record: Callable[[object], None]) -> None:
        from builtin_interfaces.msg import Time
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from mecanum_kinematics.joint_commands import JOINT_NAMES

        self.node, self.args, self.plan = node, args, plan
        self.joint_names = list(JOINT_NAMES)
        self.field = INPUT_FIELDS[args.mode]
        # depth: after a stall the answers to the joint_states held meanwhile leave in one burst
        self.input = node.create_publisher(JointState, INPUT_TOPICS[args.mode], 100)
        self.brake = (self.input if args.mode == 'speed'
                      else node.create_publisher(JointState, 'wheel_commands', 10))
        self._message, self._time = JointState, Time
        self.last_sent_ns: int | None = None  # the newest stamp sent (and recorded)
        self.record = record               # writes an input message to the bag
        self.lead_ns = int(args.lead * 1e9)  # commands stamped this far ahead of the sample answered
        self.t0: int | None = None         # ns, the first joint_states stamp
        self.last_stamp = None             # the newest joint_states stamp (the zeros follow it)
        self.last_joint_wall = time.monotonic()
        self.joint_states = 0
        self.gaps = GapWatch()
        self.playing = False               # set once the measurement flows (start-up checked)
        self.outcome: tuple[int, str] | None = None
        node.create_subscription(JointState, 'joint_states', self._on_joints, 100)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _command(self, values: Sequence[float], stamp, field: str | None = None) -> object:
        msg = self._message()
        msg.header.stamp = stamp
        msg.name = list(self.joint_names)
        setattr(msg, field or self.field, [float(v) for v in values])
        return msg

    def _on_joints(self, msg) -> None:
        if self.outcome is not None:
            return
        self.last_joint_wall = time.monotonic()
        self.joint_states += 1
        self.last_stamp = msg.header.stamp
        if not self.playing:
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.t0 is None:
            self.t0 = stamp_ns
        gap = self.gaps.gap(stamp_ns / 1e9)
        if gap is not None:
            self.stop(EXIT_BOARD, gap)
            return
        if over_speed(list(msg.velocity), self.args.speed_limit):
            fastest = max((abs(v) for v in msg.velocity), default=math.nan)
            self.stop(EXIT_SPEED, f'wheel speed {fastest:.3g} rad/s beyond --speed-limit '
                                  f'{self.args.speed_limit:g}')
            return
        at_ns = stamp_ns + self.lead_ns
        sample = self.plan.at((at_ns - self.t0) / 1e9)
        if sample is None:
            self.stop(EXIT_DONE, f'excitation of {self.plan.duration:g} s complete')
            return
        command = self._command(sample, self._stamp(at_ns))
        self.input.publish(command)
        self.record(command)
        self.last_sent_ns = at_ns

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if 'driver_node' in status.name and board_estopped({kv.key: kv.value for kv in status.values}):
                self.stop(EXIT_BOARD, f'the board is e-stopped ({status.message})')

    def check_stall(self) -> None:
        if self.outcome is None and time.monotonic() - self.last_joint_wall > self.args.stall_timeout:
            self.stop(EXIT_BOARD, f'no joint_states for {self.args.stall_timeout:g} s')

    def stop(self, code: int, reason: str) -> None:
        """Zero at once on the input, and a zero speed set point so the speed loops brake."""
        if self.outcome is not None:
            return
        self.outcome = (code, reason)
        # Unstamped (time zero): applied on arrival, dropping what was queued ahead. The bag ends
        # with it just after the last duty sent; its joint_states end here (no sample of the drops).
        if self.last_sent_ns is not None:
            self.record(self._command(np.zeros(4), self._stamp(self.last_sent_ns + 1000)))
        for _ in range(ZERO_REPEATS):
            self.input.publish(self._command(np.zeros(4), self._time()))
            if self.brake is not self.input:
                self.brake.publish(self._command(np.zeros(4), self._time(), 'velocity'))

    def _stamp(self, ns: int) -> object:
        return self._time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _wait_for_start(executor, run: Run, timeout: float, recorded: Callable[[], int]) -> str | None:
    """None when joint_states flow, into the bag too (``recorded``: how many it holds; the
    recorder subscribes on discovery and can match later than the run's own subscription, and
    the run's first seconds would be missing from the bag), and the input has a subscriber; else
    why not."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if (run.joint_states >= START_SAMPLES and recorded() > 0
                and run.input.get_subscription_count() > 0):
            return None
    if run.joint_states < START_SAMPLES:
        return f'{run.joint_states} joint_states within {timeout:g} s (the measurement does not flow)'
    if recorded() == 0:
        return f'joint_states flow but none reached the bag within {timeout:g} s'
    return f'nobody subscribes to {INPUT_TOPICS[run.args.mode]} within {timeout:g} s'


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import serialize_message
    from rclpy.signals import SignalHandlerOptions

    from mecanum_bringup.record_node import Recorder
    from mecanum_ros_common.bagio import BagWriter

    class VehicleBag(BagWriter):
        """The bag with the vehicle's own topic names (its namespace taken off), as the
        identification reads them: /robot1/joint_states is stored as /joint_states."""

        def __init__(self, path: str, storage: str, namespace: str) -> None:
            super().__init__(path, storage)
            self.prefix = namespace.rstrip('/') + '/'

        def relative(self, topic: str) -> str:
            return '/' + topic[len(self.prefix):] if topic.startswith(self.prefix) else topic

        def add_topic(self, topic, msgtype, qos=()) -> None:
            super().add_topic(self.relative(topic), msgtype, qos)

        def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
            super().write(self.relative(topic), stamp_ns, data)

    argv = list(sys.argv if argv is None else argv)
    try:
        args, plan = checked_args(rclpy.utilities.remove_ros_args(argv)[1:])
    except ValueError as error:
        print(f'mecanum_excite: cannot start: {error}', file=sys.stderr, flush=True)
        return EXIT_START
    received: list[int] = []
    for number in EXIT_SIGNAL:
        signal.signal(number, lambda sig, _frame: received.append(sig))
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('mecanum_excite')
    try:
        writer = VehicleBag(args.output, args.storage, node.get_namespace())
    except (OSError, ValueError) as error:
        print(f'mecanum_excite: cannot start: {error}', file=sys.stderr, flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
        return EXIT_START
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    input_topic = '/' + INPUT_TOPICS[args.mode]
    writer.add_topic(input_topic, 'sensor_msgs/msg/JointState')
    run = Run(node, args, plan, lambda msg: writer.write(input_topic, time.time_ns(), serialize_message(msg)))
    recorder = Recorder(node, writer, ['joint_states', APPLIED_DUTY_TOPIC, *TRUTH_TOPICS])
    try:
        problem = _wait_for_start(executor, run, args.start_timeout,
                                  lambda: writer.counts.get('/joint_states', 0))
        if problem is not None and not received:
            run.stop(EXIT_START, f'cannot start: {problem}')
        run.last_joint_wall = time.monotonic()
        run.playing = True
        while run.outcome is None:
            if received:
                run.stop(EXIT_SIGNAL[received[0]], f'{signal.Signals(received[0]).name}')
                break
            executor.spin_once(timeout_sec=0.02)
            run.check_stall()
        recorder.close()  # the record ends with the stop (what follows is braking, not the run)
        end = time.monotonic() + 0.3  # the zeros reach the bag and the node
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
    finally:
        recorder.close()
        code, reason = run.outcome or (EXIT_SIGNAL[signal.SIGINT], 'interrupted')
        counts = ', '.join(f'{t}: {n}' for t, n in sorted(writer.counts.items())) or 'no messages'
        print(f'mecanum_excite: stopped: {reason}; wrote {args.output} ({counts})',
              file=sys.stderr if code else sys.stdout, flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
