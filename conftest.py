"""Shared pytest fixtures: DDS isolation and a small harness for tests across real ROS processes.

Every test run uses its own ROS_DOMAIN_ID on loopback (./dev test sets both; a bare `pytest` gets
them here), so parallel runs on one machine never see each other.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

REPO_ROOT = Path(__file__).resolve().parent

# Property tests judge values, never time: no per-example deadline and no "too slow" health check
# (a loaded CI machine would turn a slow example into a failure), and a fixed database-free run.
settings.register_profile('project', deadline=None, database=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile('project')

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 100)))
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ.setdefault('MPLBACKEND', 'Agg')


def executable(name: str) -> str:
    """Path of a console script of the project's environment (the venv's bin, else PATH)."""
    candidate = Path(sys.executable).with_name(name)
    if candidate.exists():
        return str(candidate)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'console script {name!r} is not installed; run ./dev setup')
    return found


_SUMMARY: list[str] = []


@pytest.fixture
def summary_line() -> Callable[[str], None]:
    """``summary_line(text)``: a line printed at the end of the run (CI shows e.g. the firmware's size)."""
    return _SUMMARY.append


def pytest_terminal_summary(terminalreporter) -> None:
    if _SUMMARY:
        terminalreporter.section('measured by the tests')
        for line in _SUMMARY:
            terminalreporter.write_line(line)


@pytest.fixture
def console_script() -> Callable[[str], str]:
    """``console_script(name)``: the path of a console script of the project's environment."""
    return executable


class Processes:
    """Starts real processes (entry points) and stops them at the end of the test.

    Output goes to a log file per process; the logs of a failing test are shown by pytest.
    """

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.started: list[tuple[subprocess.Popen, Path]] = []

    def start(self, name: str, *args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
        log = self.log_dir / f'{Path(name).name}-{len(self.started)}.log'  # a script path: its name
        argv = [executable(name), *args] if not name.endswith('.py') else [sys.executable, name, *args]
        handle = log.open('wb')
        process = subprocess.Popen(
            argv, stdout=handle, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env={**os.environ, **(env or {})}, start_new_session=True)
        self.started.append((process, log))
        return process

    def stop(self, process: subprocess.Popen, timeout: float = 10.0) -> int:
        """SIGINT (as Ctrl-C would), then SIGKILL if the process does not end."""
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        return process.returncode

    def logs(self) -> str:
        return '\n'.join(
            f'----- {log.name} -----\n{log.read_text(errors="replace")}' for _, log in self.started)

    def stop_all(self) -> None:
        for process, _ in reversed(self.started):
            self.stop(process)


@pytest.fixture
def processes(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Processes]:
    procs = Processes(tmp_path)
    yield procs
    procs.stop_all()
    report = getattr(request.node, 'rep_call', None)
    if report is not None and report.failed:
        sys.stderr.write(procs.logs())


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.when == 'call':
        item.rep_call = report
    return report


class RosProbe:
    """An rclpy node inside the test process, spun in a background thread."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f'test_probe_{os.getpid()}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down while spinning
                break

    def collect(self, msg_type, topic: str, qos=10) -> list:
        """Subscribe and return the list the messages are appended to."""
        received: list = []

        def keep(msg) -> None:
            with self.lock:
                received.append(msg)

        self.node.create_subscription(msg_type, topic, keep, qos)
        return received

    def wait_for(self, condition: Callable[[], bool], timeout: float = 15.0, what: str = '') -> None:
        """Wait until condition() holds (bounded; a hang fails the test with ``what``)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if condition():
                    return
            time.sleep(0.01)
        raise AssertionError(f'timed out after {timeout} s waiting for {what or condition}')

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 15.0) -> None:
        self.wait_for(lambda: publisher.get_subscription_count() >= count, timeout,
                      f'{count} subscriber(s) on {publisher.topic_name}')

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 15.0) -> None:
        self.wait_for(lambda: self.node.count_publishers(topic) >= count, timeout,
                      f'{count} publisher(s) on {topic}')

    def repeating(self, publisher, msg, period: float = 0.05) -> Repeater:
        """Publish ``msg`` every ``period`` s from a thread until the ``with`` block ends (what a
        commander does: the command stays fresh while the test judges)."""
        return Repeater(publisher, msg, period)

    def set_doubles(self, node_name: str, **values: float) -> list[tuple[str, bool]]:
        """Ask ``node_name`` to set double parameters one by one; the list of (name, accepted)."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        client = self.node.create_client(SetParameters, f'{node_name}/set_parameters')
        assert client.wait_for_service(timeout_sec=15.0)
        answers = []
        for name, value in values.items():
            request = SetParameters.Request(parameters=[Parameter(
                name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
            future = client.call_async(request)
            self.wait_for(future.done, what=f'set {name}')
            answers.append((name, future.result().results[0].successful))
        return answers

    def latest_pair(self, first: list, second: list) -> tuple:
        """The latest messages of two collected lists with the same header stamp (either list may
        miss a sample), waiting (bounded) for one."""
        def key(msg) -> tuple[int, int]:
            return msg.header.stamp.sec, msg.header.stamp.nanosec

        def pairs() -> list[tuple]:
            by_stamp = {key(m): m for m in second}
            return [(m, by_stamp[key(m)]) for m in first if key(m) in by_stamp]

        self.wait_for(lambda: len(pairs()) > 0, what='two messages of one stamp')
        with self.lock:
            return pairs()[-1]

    def close(self) -> None:
        self.context.try_shutdown()
        self._thread.join(timeout=5)
        self.node.destroy_node()


class Repeater:
    """Publishes one message periodically from a thread until stopped (``RosProbe.repeating``)."""

    def __init__(self, publisher, msg, period: float) -> None:
        self.publisher, self.msg, self.period = publisher, msg, period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self.publisher.publish(self.msg)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def __enter__(self) -> Repeater:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


@pytest.fixture
def ros_probe() -> Iterator[RosProbe]:
    probe = RosProbe()
    yield probe
    probe.close()
