"""Test harness: the board emulator (package nexus_emulator) as a real process on a real pty.

Here, not in nexus_emulator, because this package's tests use it and nexus_emulator depends on this
package: they start the ``nexus_emulator`` executable and speak to its control socket (one text
command, one JSON line back), importing nothing of it. ``processes`` is the repository's process
harness (conftest.py: ``start(name, *args)``).
"""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path
from typing import Any


class EmulatorProcess:
    """A running ``nexus_emulator`` with a stable symlink to its pty and a control socket."""

    def __init__(self, processes: Any, tmp_path: Path, *args: str) -> None:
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


class EmulatorFactory:
    """``factory(*cli_args)`` starts one more board emulator (its own folder) and returns its handle."""

    def __init__(self, processes: Any, tmp_path: Path) -> None:
        self.processes = processes
        self.tmp_path = tmp_path
        self.started: list[EmulatorProcess] = []

    def __call__(self, *args: str) -> EmulatorProcess:
        folder = self.tmp_path / f'board{len(self.started)}'
        folder.mkdir()
        board = EmulatorProcess(self.processes, folder, *args)
        self.started.append(board)
        return board


def control_request(path: str | Path, request: str, timeout: float = 5.0) -> dict[str, Any]:
    """Send one command to a running emulator's control socket and return its JSON answer."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        sock.connect(str(path))
        sock.sendall(request.encode())
        chunks = []
        while True:
            chunk = sock.recv(65536)
            if not chunk:
                break
            chunks.append(chunk)
    return json.loads(b''.join(chunks))

