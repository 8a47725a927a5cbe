"""Board emulator: the Nexus 10011 firmware's behaviour on a pseudo-terminal.

``nexus_emulator [--link PATH] [fault switches]`` opens a pty, prints the slave's path on stdout (and
optionally symlinks it), then behaves like the firmware (docs/protocol.md): HELLO -> VERSION
handshake before anything else is accepted, ACK/NAK, FEEDBACK streaming at the period set by
SET_STREAM, the 250 ms command watchdog (motors stop, status flag), ESTOP/CLEAR, SET_PWM, SET_PID.
The four motors and the vehicle are ``mecanum_dynamics_sim.drive.DrivenVehicle`` driven by duty
(``plant``); the board's protocol side is ``board``, its wheel side ``firmware_model``: each
wheel's encoder shows the vendor's A/B phase for its motor's rotation (B leads A in the DIR-HIGH
sense; the right-side motors mounted mirrored, as on the kit), the firmware's x4 table decodes it
edge by edge (3072 counts per turn, the 12 CPR encoders behind the 64:1 gearbox,
docs/design.md#nexus-10011-kit; ``--counts-per-turn 768`` for single-edge counting), config.h's
signs turn motor sense into wheel sense, and the firmware's own speed PID and runaway guard run every 10 ms on
the speeds measured from those counts. So a sign error anywhere in that chain runs away here as it
would on the kit; ``--motor-signs``/``--encoder-signs`` wire a kit's motor leads or encoder channels
the other way round.

Fault injection (CLI flags at start, or at run time through ``--control SOCKET``, one text command per
connection, answered with one JSON line): ``drop P``, ``corrupt P`` (per byte, both directions unless
``direction tx|rx|both``), ``delay MS`` (board -> host), ``silent on|off`` (the board answers nothing
and streams nothing, but keeps running), ``reboot`` (counts and board time reset, HELLO required
again), ``version N`` (claim protocol version N), ``stats``, ``executed`` (the commands the board
actually obeyed), ``executed_pwm`` (the SET_PWM duties it obeyed), ``estop`` (the e-stop
button: as the host's ESTOP), ``state`` (board time, wheel speeds, counts, the vehicle's true pose
and body twist). SIGUSR1 reboots, SIGUSR2 toggles silence.
``--never-ready`` (start only): a broken board that answers HELLO, then NAKs NOT_READY to everything.
``--params-file FILE``: the vehicle the board drives, in sim_node's parameter names (a params file
as ``mecanum_identify`` writes or sim_node takes: payload, mass properties, losses, motor constants,
geometry, slope), read as sim_node would read it (``mecanum_ros_common.params_file``: rcl's rules):
the entries that match ``<--namespace>/sim_node`` (``/**``, ``sim_node``, ``/ns/*``, ...) apply, in
file order; the other entries and sim_node's other parameters (PID gains, rates, ...) are named and
ignored: the board has its own.
"""

from __future__ import annotations

import argparse
import math
import random
import signal
import sys
from pathlib import Path

from mecanum_ros_common.params_file import fully_qualified, parameters_for
from nexus_driver.protocol import PROTOCOL_VERSION

from .board import COUNTS_PER_TURN, Board
from .control import MAX_HEADER_VERSION
from .faults import Faults
from .plant import VEHICLE_PARAMETERS, make_vehicle
from .pty_io import Emulator


def _signs(text: str) -> tuple[int, ...]:
    values = tuple(int(v) for v in text.split(','))
    if len(values) != 4 or any(v not in (-1, 1) for v in values):
        raise argparse.ArgumentTypeError('four comma-separated signs, e.g. 1,-1,1,-1')
    return values


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError('a probability in [0, 1]')
    return value


def vehicle_parameters(path: Path, node: str = '/sim_node') -> tuple[dict[str, object], list[str]]:
    """The vehicle's parameters in a ROS params file as the node ``node`` (sim_node's fully qualified
    name) takes them, and the names in them that are not the vehicle's; ValueError naming what is
    wrong."""
    vehicle, ignored, _ = _vehicle_file(path, node)
    return vehicle, ignored


def _vehicle_file(path: Path, node: str) -> tuple[dict[str, object], list[str], tuple[str, ...]]:
    """vehicle_parameters, and the file's entries that are not for ``node``."""
    read = parameters_for(path, node, require_entry=True)
    vehicle = {name: value for name, value in read.parameters.items() if name in VEHICLE_PARAMETERS}
    return vehicle, sorted(set(read.parameters) - set(vehicle)), read.ignored


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='nexus_emulator', description=__doc__.split('\n\n')[0])
    parser.add_argument('--link', type=Path, help='place a symlink to the pty here (e.g. /tmp/nexus)')
    parser.add_argument('--control', type=Path, help='UNIX socket for run-time fault commands')
    parser.add_argument('--drop', type=_probability, default=0.0, help='probability to drop a byte')
    parser.add_argument('--corrupt', type=_probability, default=0.0,
                        help='probability to flip a bit of a byte')
    parser.add_argument('--delay-ms', type=float, default=0.0, help='delay of every board->host write')
    parser.add_argument('--direction', choices=('tx', 'rx', 'both'), default='both',
                        help='which direction drop/corrupt affect (tx = board to host)')
    parser.add_argument('--silent', action='store_true', help='start silent (answers nothing)')
    parser.add_argument('--protocol-version', type=int, default=PROTOCOL_VERSION,
                        help='protocol version the board claims (a wrong one tests the driver)')
    parser.add_argument('--counts-per-turn', type=int, default=COUNTS_PER_TURN)
    parser.add_argument('--never-ready', action='store_true',
                        help='fault: answer HELLO, then NAK NOT_READY to every other frame')
    parser.add_argument('--motor-signs', type=_signs, default=(1, 1, 1, 1),
                        help="motor leads per wheel FL,FR,RL,RR against the vendor's wiring (-1: swapped)")
    parser.add_argument('--encoder-signs', type=_signs, default=(1, 1, 1, 1),
                        help="encoder channels per wheel FL,FR,RL,RR against the vendor's (-1: A, B swapped)")
    parser.add_argument('--battery-mv', type=int, default=12300)
    parser.add_argument('--physics-dt', type=float, default=1e-3, help='vehicle model step, s')
    parser.add_argument('--model', default='suggested', help='mecanum_dynamics_sim model name')
    parser.add_argument('--seed', type=int, default=1, help='seed of the fault injection')
    parser.add_argument('--params-file', type=Path,
                        help="the vehicle in sim_node's parameter names (e.g. mecanum_identify's output)")
    parser.add_argument('--namespace', default='/',
                        help="the namespace of the sim_node whose entries of --params-file apply (default /)")
    args = parser.parse_args(argv)
    if not math.isfinite(args.delay_ms) or args.delay_ms < 0.0:
        parser.error('--delay-ms must be >= 0')
    if not 0 <= args.protocol_version <= MAX_HEADER_VERSION:
        parser.error(f'--protocol-version must be 0..{MAX_HEADER_VERSION} (three header bits)')
    if args.counts_per_turn <= 0:
        parser.error('--counts-per-turn must be positive')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    parameters: dict[str, object] = {}
    try:
        if args.params_file is not None:
            node = fully_qualified('sim_node', args.namespace)
            parameters, ignored, other_entries = _vehicle_file(args.params_file, node)
            if other_entries:
                print(f'nexus_emulator: {args.params_file}: entries not for {node}, ignored: '
                      f'{", ".join(other_entries)}', file=sys.stderr, flush=True)
            if ignored:
                print(f'nexus_emulator: {args.params_file}: not the vehicle\'s, ignored: '
                      f'{", ".join(ignored)}', file=sys.stderr, flush=True)
        vehicle = make_vehicle(args.physics_dt, args.model, parameters)
    except ValueError as exc:
        print(f'cannot start: {exc}', file=sys.stderr, flush=True)
        return 2
    board = Board(vehicle, protocol_version=args.protocol_version, counts_per_turn=args.counts_per_turn,
                  motor_signs=args.motor_signs, encoder_signs=args.encoder_signs,
                  battery_mv=args.battery_mv)
    board.never_ready = args.never_ready
    faults = Faults(drop=args.drop, corrupt=args.corrupt, delay_ms=args.delay_ms,
                    direction=args.direction, silent=args.silent, rng=random.Random(args.seed))
    emulator = Emulator(board, faults, link=args.link, control=args.control)

    def stop(_signum: int, _frame: object) -> None:
        emulator.running = False

    def reboot(_signum: int, _frame: object) -> None:
        emulator.reboot_requested = True

    def toggle_silent(_signum: int, _frame: object) -> None:
        emulator.toggle_silent_requested = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGUSR1, reboot)
    signal.signal(signal.SIGUSR2, toggle_silent)
    print(emulator.path, flush=True)
    print(f'nexus_emulator: board on {emulator.path}'
          f'{" (link " + str(args.link) + ")" if args.link else ""}, protocol {args.protocol_version}, '
          f'{args.counts_per_turn} counts/turn'
          f'{", vehicle of " + str(args.params_file) if args.params_file else ""}',
          file=sys.stderr, flush=True)
    try:
        emulator.run()
    finally:
        emulator.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())

