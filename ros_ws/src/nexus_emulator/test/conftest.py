"""Fixtures for the hardware-path tests: the board emulator as a real process on a real pty."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import serial

from nexus_driver.emulator_harness import EmulatorFactory
from nexus_driver.protocol import Frame, FrameDecoder, encode_frame


@pytest.fixture
def emulator(processes, tmp_path):
    """Factory: ``emulator(*cli_args)`` starts a board emulator and returns its handle."""
    return EmulatorFactory(processes, tmp_path)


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
