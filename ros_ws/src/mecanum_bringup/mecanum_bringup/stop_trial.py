"""Stops of the hardware stack on the board emulator, judged on the emulated vehicle's ground truth.

For ``bench/bench_stopping.py`` and ``tests/test_system_stopping.py``: ``start_loaded_stack`` starts
``nexus_emulator`` (the vehicle, with or without a rider, from a params file in sim_node's names) and
``hardware_stack`` (kinematics_node + driver_node) on its pty; ``StopTrials.run`` drives straight on
``cmd_vel`` in real time, stops one way (``cmd_timeout``: the commands end; ``zero``: zero commands;
``e_stop``: ``e_stop`` true while the drive command goes on, released afterwards), and returns
``mecanum_dynamics_sim.stopping.stop_figures`` of the true motion.

The ground truth is the emulator's ``state`` reply (true pose and body twist, on board time), polled
over its control socket from a thread: exact values of the simulated vehicle, not the encoders'
odometry, and on the board's clock, which skips the emulator's own stalls, so a loaded machine
only thins the samples (the deceleration is then averaged over longer spans, never shorter).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mecanum_dynamics_sim.params import Body
from mecanum_dynamics_sim.stopping import STILL, StopResult, stop_figures
from nexus_driver.emulator_harness import EmulatorProcess, control_request

STOP_KINDS = ('cmd_timeout', 'zero', 'e_stop')
COMMAND_PERIOD = 0.05  # s: a teleop client's 20 Hz
POLL_PERIOD = 0.004    # s between two ground-truth requests (the socket's round trip adds ~1 ms)
WHEELS = ('FL', 'FR', 'RL', 'RR')


def params_file(path: Path, payload: Body | None) -> Path:
    """A params file of the vehicle in sim_node's names: the rider, or none (the 20 kg platform)."""
    lines = ['sim_node:', '  ros__parameters:']
    if payload is not None:
        lines += [f'    payload_mass: {payload.mass!r}', f'    payload_x: {payload.x!r}',
                  f'    payload_y: {payload.y!r}', f'    payload_yaw_inertia: {payload.yaw_inertia!r}']
    else:
        lines += ['    payload_mass: 0.0']
    path.write_text('\n'.join(lines) + '\n')
    return path


def start_loaded_stack(processes: Any, folder: Path, payload: Body | None,
                       *stack_args: str) -> EmulatorProcess:
    """The emulator carrying ``payload`` and hardware_stack on its pty (driver_node told the
    payload's mass: the board's speed loop on the gains for it), kinematics_node's default
    ramps (a rider's wheels lag them at the current limit; the firmware's runaway guard tells that
    from a runaway); ``processes`` is the repository's process harness (``start(name, *args)``)."""
    folder.mkdir(parents=True, exist_ok=True)
    board = EmulatorProcess(processes, folder, '--params-file',
                            str(params_file(folder / 'vehicle.yaml', payload)))
    # driver_node gives the board the speed-loop gains for the payload it carries, as a kit's would
    aboard = ('-p', f'payload_mass:={float(payload.mass)}') if payload is not None else ()
    processes.start('hardware_stack', '--ros-args', '-p', f'port:={board.link}', *aboard, *stack_args)
    return board


class GroundTruth:
    """Polls the emulator's ``state`` from a thread: samples (request wall time, board time, x, y,
    psi, vx); a failed request (the emulator busy or gone) or a reply without them is skipped."""

    def __init__(self, control_path: Path) -> None:
        self.control_path = control_path
        self.samples: list[tuple[float, float, float, float, float, float]] = []
        self.last: dict[str, Any] = {}  # the latest reply (board flags: mode, runaway, ...)
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(POLL_PERIOD):
            asked = time.monotonic()
            try:
                state = control_request(self.control_path, 'state', timeout=2.0)
            except (OSError, ValueError):
                continue
            try:
                x, y, psi = state['pose']
                row = (asked, float(state['board_time']), x, y, psi, state['twist'][0])
            except (KeyError, TypeError, ValueError):  # not a state reply (an error, an old emulator)
                continue
            with self.lock:
                self.samples.append(row)
                self.last = state

    def since(self, wall: float) -> np.ndarray:
        """The samples asked for at or after the wall-clock instant ``wall`` (rows as above)."""
        with self.lock:
            rows = [s for s in self.samples if s[0] >= wall]
        return np.array(rows).reshape(-1, 6)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


@dataclass(frozen=True)
class Trial:
    kind: str
    result: StopResult
    samples: int  # ground-truth samples over the stop


class StopTrials:
    """Straight drives and stops through a running stack (kinematics_node's topics on ``node``)."""

    def __init__(self, node: Any, control_path: Path) -> None:
        from geometry_msgs.msg import Twist
        from std_msgs.msg import Bool
        from std_srvs.srv import Trigger

        self.node = node
        self._twist, self._bool, self._trigger = Twist, Bool, Trigger
        self.cmd_vel = node.create_publisher(Twist, 'cmd_vel', 10)
        self.e_stop = node.create_publisher(Bool, 'e_stop', 10)
        self.release = node.create_client(Trigger, 'e_stop_release')
        self.truth = GroundTruth(control_path)
        self.control_path = control_path

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Until the stack listens and the board has had its handshake (bounded)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if (self.cmd_vel.get_subscription_count() >= 1 and self.e_stop.get_subscription_count() >= 1
                    and self.release.service_is_ready()
                    and control_request(self.control_path, 'state').get('ready')):
                return
            time.sleep(0.1)
        raise AssertionError(f'the stack was not ready within {timeout:.0f} s')

    def _command(self, vx: float) -> None:
        msg = self._twist()
        msg.linear.x = float(vx)
        self.cmd_vel.publish(msg)

    def _latest(self) -> np.ndarray:
        with self.truth.lock:
            return np.array(self.truth.samples[-200:]).reshape(-1, 6)

    def _release(self, timeout: float = 10.0) -> None:
        future = self.release.call_async(self._trigger.Request())
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise AssertionError('e_stop_release did not answer')
            time.sleep(0.01)

    def drive(self, speed: float, least: float = 2.5, timeout: float = 12.0) -> float:
        """Command ``speed`` (m/s, straight ahead) for at least ``least`` s and until the true speed
        has held within 1 % over the last 0.3 s of board time (bounded); the speed reached.
        AssertionError when the board's runaway guard stopped the wheels."""
        start = time.monotonic()
        while True:
            self._command(speed)
            time.sleep(COMMAND_PERIOD)
            self._check_board()
            rows = self._latest()
            recent = rows[rows[:, 1] >= rows[-1, 1] - 0.3] if rows.size else rows
            held = recent.shape[0] >= 5 and np.ptp(recent[:, 5]) <= 0.01 * speed
            elapsed = time.monotonic() - start
            if (elapsed >= least and held) or elapsed >= timeout:
                return float(recent[-1, 5]) if recent.size else 0.0

    def run(self, speed: float, kind: str, least: float = 2.5, watch: float = 1.0,
            timeout: float = 15.0) -> Trial:
        """One stop from ``speed`` (driven for at least ``least`` s); the figures from the first
        sample asked for after the stop's trigger until ``watch`` s of board time after the vehicle
        came to rest (bounded)."""
        if kind not in STOP_KINDS:
            raise ValueError(f'unknown stop {kind!r} (one of {", ".join(STOP_KINDS)})')
        self.drive(speed, least)
        triggered = time.monotonic()
        if kind == 'e_stop':
            self.e_stop.publish(self._bool(data=True))
        deadline = triggered + timeout
        while time.monotonic() < deadline:
            if kind == 'zero':
                self._command(0.0)
            elif kind == 'e_stop':
                self._command(speed)  # latched: the drive command goes on and is ignored
            time.sleep(COMMAND_PERIOD)
            rows = self.truth.since(triggered)
            if rows.shape[0] >= 2 and self._rested_for(rows, watch):
                break
        if kind == 'e_stop':
            self._release()
        rows = self.truth.since(triggered)
        if rows.shape[0] < 2:
            raise AssertionError('no ground truth from the emulator over the stop')
        return Trial(kind, figures(rows), rows.shape[0])

    def _check_board(self) -> None:
        with self.truth.lock:
            tripped = [w for w, r in zip(WHEELS, self.truth.last.get('runaway', ()), strict=False) if r]
        if tripped:
            raise AssertionError(f"the board's runaway guard stopped the drive (wheel {', '.join(tripped)} "
                                 'at full duty fell behind its set point); the board needs a CLEAR')

    @staticmethod
    def _rested_for(rows: np.ndarray, watch: float) -> bool:
        moving = np.nonzero(np.abs(rows[:, 5]) >= STILL)[0]
        since = rows[moving[-1], 1] if moving.size else rows[0, 1]
        return rows[-1, 1] - since >= watch

    def close(self) -> None:
        self.truth.close()


def figures(rows: np.ndarray) -> StopResult:
    """stop_figures of ground-truth rows (as GroundTruth keeps them), along the heading at the
    first row (the drives are straight ahead)."""
    t, x, y, psi, vx = rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5]
    along = (x - x[0]) * math.cos(psi[0]) + (y - y[0]) * math.sin(psi[0])
    return stop_figures(t, along, vx)
