"""The emulator's control socket: one text command per UNIX-socket connection, one JSON line back.

Commands: ``drop P``, ``corrupt P``, ``direction tx|rx|both``, ``delay MS``, ``silent on|off``,
``reboot``, ``version N``, ``stats``, ``executed``, ``executed_pwm``, ``estop``, ``state``
(README.md). The client is ``nexus_driver.emulator_harness.control_request``.
"""

from __future__ import annotations

import contextlib
import json
import math
import socket
from dataclasses import asdict
from pathlib import Path
from typing import Any

MAX_HEADER_VERSION = 7  # three bits of the frame header (protocol.encode_raw)


def listen(path: Path) -> socket.socket:
    """A listening UNIX socket at ``path`` (a stale one from an earlier run is replaced)."""
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(path))
    listener.listen(4)
    return listener


def serve_one(listener: socket.socket, emulator: Any) -> None:
    """Accept one connection, run its command on ``emulator``, answer; a bad command is answered too."""
    conn, _ = listener.accept()
    with conn:
        conn.settimeout(1.0)
        try:
            request = conn.recv(4096).decode('utf-8', 'replace').strip()
            reply = run_command(emulator, request)
        except (OSError, ValueError, IndexError) as exc:
            reply = {'ok': False, 'error': str(exc) or type(exc).__name__}
        with contextlib.suppress(OSError):
            conn.sendall((json.dumps(reply) + '\n').encode())


def run_command(emulator: Any, request: str) -> dict[str, Any]:
    """One control command on a running ``pty_io.Emulator``; a bad or missing value raises
    ValueError or IndexError, before anything is changed."""
    words = request.split()
    if not words:
        return {'ok': False, 'error': 'empty command'}
    name, args = words[0].lower(), words[1:]
    faults, board = emulator.faults, emulator.board
    if name in ('drop', 'corrupt', 'delay'):
        value = float(args[0])
        if not math.isfinite(value) or value < 0.0 or (name != 'delay' and value > 1.0):
            raise ValueError(f'bad value for {name}: {value}')
        setattr(faults, 'delay_ms' if name == 'delay' else name, value)
    elif name == 'direction':
        if args[0] not in ('tx', 'rx', 'both'):
            raise ValueError('direction is tx, rx or both')
        faults.direction = args[0]
    elif name == 'silent':
        faults.silent = args[0].lower() in ('on', '1', 'true', 'yes')
    elif name == 'reboot':
        emulator.reboot()
    elif name == 'version':
        version = int(args[0])
        if not 0 <= version <= MAX_HEADER_VERSION:  # wider would fail every frame after it
            raise ValueError(f'bad protocol version {version}')
        board.protocol_version = version
    elif name == 'stats':
        return {'ok': True, **asdict(board.stats), 'stalls': emulator.stalls}
    elif name == 'executed':
        return {'ok': True, 'executed': [[s, list(v), t] for s, v, t in board.executed]}
    elif name == 'executed_pwm':
        return {'ok': True, 'executed': [[s, list(v), t] for s, v, t in board.executed_pwm]}
    elif name == 'estop':  # the board's e-stop button: as the host's ESTOP
        board.press_estop()
    elif name == 'state':
        emulator.send(board.advance(emulator.board_time()))
        return {'ok': True, **board.snapshot()}
    else:
        return {'ok': False, 'error': f'unknown command {name!r}'}
    return {'ok': True}
