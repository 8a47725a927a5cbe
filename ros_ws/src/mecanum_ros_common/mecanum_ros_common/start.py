"""The start and stop path every node and tool of the suite shares (kinematics_node, sim_node,
driver_node, the two stacks, mocap_node; bag_record, bag_play and drive_demo stop the same way).

A start error (an unreadable params file, a parameter of the wrong type, a value the node refuses)
ends the process with one ``cannot start: <reason>`` line and exit status 2, never a traceback. A
parameter given at start that no node of the process declares (a typo) is named in a warning.
"""

from __future__ import annotations

import difflib
import re
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import NoReturn, TypeVar

import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

NodeT = TypeVar('NodeT', bound=Node)
# rclpy's InvalidParameterValueException text: 'Invalid parameter value (V) for parameter. Reason: R: NAME'
_RCLPY_VALUE_ERROR = re.compile(r'Invalid parameter value \((.*)\) for parameter\. Reason: (.*): (\S+)')
EXIT_START_ERROR = 2


def _fatal_exit(name: str, reason: str) -> NoReturn:
    rclpy.logging.get_logger(name).fatal(f'cannot start: {reason}')
    rclpy.try_shutdown()
    raise SystemExit(EXIT_START_ERROR) from None


def init_or_exit(args: list[str] | None, name: str,
                 signal_handler_options: SignalHandlerOptions = SignalHandlerOptions.NO) -> None:
    """``rclpy.init``; a params file that is missing, a directory or not YAML, or bad ``--ros-args``,
    end the process with one ``cannot start:`` line (rcl's own message, without its source lines)."""
    try:
        rclpy.init(args=args, signal_handler_options=signal_handler_options)
    except (RuntimeError, ValueError) as error:  # rcl's RCLError is a RuntimeError
        _fatal_exit(name, re.sub(r',? at /[^\s,]+', '', str(error)))


def start_error_text(error: Exception) -> str:
    """One line for a parameter rclpy refuses at declaration; a wrong type says what was read."""
    if isinstance(error, InvalidParameterValueException):
        match = _RCLPY_VALUE_ERROR.fullmatch(str(error))
        if match:
            value, reason, name = match.groups()
            return f'{name} = {value} refused: {reason}'
    if isinstance(error, InvalidParameterTypeException):
        text = str(error)
        if "of type 'STRING'" in text:
            text += (' (ROS reads a value it cannot parse as a number, e.g. a subnormal like 1e-320 '
                     'or a quoted number, as a string)')
        return text
    return str(error)


def construct_or_exit(factory: Callable[[], NodeT], name: str,
                      also: tuple[type[Exception], ...] = ()) -> NodeT:
    """``factory()``, or, for a parameter the node refuses at start (a wrong type, a value out of its
    range: rclpy's ParameterException, the node's own ValueError/TypeError, or one of ``also``),
    one clear fatal log line and exit status 2, never a traceback or a node running on a bad value."""
    try:
        return factory()
    except (ParameterException, ValueError, TypeError, *also) as error:
        _fatal_exit(name, start_error_text(error))


class IntAsFloatNode(Node):
    """A Node whose float parameters take an integer given at start: ``-p wheel_radius:=1`` and a
    YAML ``1`` mean 1.0 (rclpy would refuse them as INTEGER for a DOUBLE), also in float lists."""

    def declare_parameter(self, name: str, value=None, descriptor=None, ignore_override: bool = False):
        override = self._parameter_overrides.get(name)  # rclpy has no public accessor for them
        if override is not None and not ignore_override:
            widened = _int_as_float(value, override.value)
            if widened is not None:
                self._parameter_overrides[name] = Parameter(name, value=widened)
        return super().declare_parameter(name, value, descriptor, ignore_override)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _int_as_float(default: object, given: object) -> float | list[float] | None:
    """``given`` as float(s) when ``default`` is a float (list) and ``given`` integer(s), else None."""
    if isinstance(default, float) and _is_int(given):
        return float(given)
    if (isinstance(default, (list, tuple)) and default and all(isinstance(v, float) for v in default)
            and isinstance(given, (list, tuple)) and given and all(_is_int(v) for v in given)):
        return [float(v) for v in given]
    return None


def unknown_start_parameters(nodes: Iterable[Node]) -> dict[str, list[str]]:
    """Parameter names given at start (``-p``, params file) that no node receiving them declares,
    each with the names of the nodes that received it."""
    received: dict[str, list[str]] = {}
    declared: set[str] = set()
    for node in nodes:
        for name in node._parameter_overrides:  # rclpy has no public accessor for them
            received.setdefault(name, []).append(node.get_name())
            if node.has_parameter(name):
                declared.add(name)
    return {name: nodes_ for name, nodes_ in received.items() if name not in declared}


def warn_unknown_parameters(nodes: Iterable[Node]) -> None:
    """One warning per parameter given at start that no node of the process declares (a typo)."""
    nodes = list(nodes)
    known = {name for node in nodes for name in node.get_parameters_by_prefix('')}
    for name, receivers in sorted(unknown_start_parameters(nodes).items()):
        close = difflib.get_close_matches(name, sorted(known), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ''
        nodes[0].get_logger().warning(
            f"parameter '{name}' is not a parameter of {' or '.join(receivers)}: ignored{hint}")


@contextmanager
def stop_signals(stop: threading.Event | None = None, restore: bool = True) -> Iterator[threading.Event]:
    """While the block runs, Ctrl-C (SIGINT) and SIGTERM only set ``stop`` (a new Event if None),
    which the block's loops check: an interrupt never lands inside a callback, a bag write, compiled
    code (numba) or rclpy's own bookkeeping (a KeyboardInterrupt there left half-built rclpy Tasks
    behind). rclpy's own handler would shut the context down first, so callers init rclpy with
    SignalHandlerOptions.NO. The previous handlers are back once the block has ended; without
    ``restore`` (a process that only exits after the block) the signals are ignored from then on: a
    second Ctrl-C neither prints a KeyboardInterrupt traceback nor, once Python's exit has put the
    default handlers back, kills the process with -2 or -15 instead of its exit status."""
    stop = threading.Event() if stop is None else stop

    def request_stop(signum, frame) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler if restore else signal.SIG_IGN)


def run_until_shutdown(executor: Executor, on_shutdown: Callable[[], None],
                       done: Callable[[], bool] = lambda: False) -> None:
    """Spin ``executor`` until Ctrl-C, SIGTERM or ``done()``, then run ``on_shutdown`` while the
    context works (a last zero command), then shut rclpy down: the end of a process.

    First names the parameters given at start that none of the executor's nodes declares. The
    signals are taken as ``stop_signals`` does, also during ``on_shutdown`` and after it: a second
    Ctrl-C never cuts the last command or the closing of a recording short.
    """
    warn_unknown_parameters(executor.get_nodes())
    with stop_signals(restore=False) as stop:
        try:
            while not stop.is_set() and not done() and executor.context.ok():
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        finally:
            if executor.context.ok():
                on_shutdown()
            rclpy.try_shutdown()
