"""Fixtures for the hardware-path tests: the board emulator as a real process on a real pty."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import serial
from nexus_driver.emulator import control_request
from nexus_driver.protocol import Frame, FrameDecoder, encode_frame


class EmulatorProcess:
    """A running ``nexus_emulator`` with a stable symlink to its pty and a control socket."""

    def __init__(self, processes, tmp_path: Path, *args: str) -> None:
        self.processes = processes
        self.link = tmp_path / 'nexus'
        self.control_path = tmp_path / 'nexus.ctl'
        self.args = args
        self.process = None
        self.start()

    def start(self) -> None:
        for path in (self.link, self.control_path):
            path.unlink(missing_ok=True)
        self.process = self.processes.start('nexus_emulator', '--link', str(self.link),
                                            '--control', str(self.control_path), *self.args)
        deadline = time.monotonic() + 30.0
        while not (self.link.exists() and self.control_path.exists()):
            if self.process.poll() is not None:
                raise AssertionError(f'nexus_emulator exited with {self.process.returncode}')
            if time.monotonic() > deadline:
                raise AssertionError('nexus_emulator did not create its pty link within 30 s')
            time.sleep(0.02)

    def kill(self) -> None:
        self.process.kill()
        self.process.wait()

    def control(self, request: str) -> dict:
        return control_request(self.control_path, request)


@pytest.fixture
def emulator(processes, tmp_path):
    """Factory: ``emulator(*cli_args)`` starts a board emulator and returns its handle."""
    started = []

    def start(*args: str) -> EmulatorProcess:
        folder = tmp_path / f'board{len(started)}'
        folder.mkdir()
        board = EmulatorProcess(processes, folder, *args)
        started.append(board)
        return board

    return start


class Host:
    """A bare host on the emulator's pty: real pyserial, the protocol codec, no driver logic."""

    def __init__(self, path: Path | str) -> None:
        self.port = serial.Serial(str(path), baudrate=115200, timeout=0.05)
        self.decoder = FrameDecoder()
        self.seq = 0
        self.frames: list[Frame] = []

    def send(self, message, seq: int | None = None) -> int:
        used = self.seq if seq is None else seq
        self.port.write(encode_frame(message, used))
        self.seq = (used + 1) % 256
        return used

    def write(self, data: bytes) -> None:
        self.port.write(data)

    def pump(self, duration: float = 0.05) -> list[Frame]:
        """Read for ``duration`` seconds; returns (and keeps) the frames received."""
        new: list[Frame] = []
        end = time.monotonic() + duration
        while True:
            data = self.port.read(max(1, self.port.in_waiting))
            if data:
                new.extend(self.decoder.feed(data))
            if time.monotonic() >= end:
                break
        self.frames.extend(new)
        return new

    def wait_for(self, condition, timeout: float = 10.0, what: str = '') -> Frame:
        """Read until a frame satisfies ``condition`` (bounded wait)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for frame in self.pump(0.02):
                if condition(frame):
                    return frame
        raise AssertionError(f'no frame {what or condition} within {timeout} s')

    def close(self) -> None:
        self.port.close()


@pytest.fixture
def host_on():
    """Factory: ``host_on(path)`` opens a bare protocol host on a pty; closed at the end."""
    hosts: list[Host] = []

    def open_host(path) -> Host:
        host = Host(path)
        hosts.append(host)
        return host

    yield open_host
    for host in hosts:
        host.close()
