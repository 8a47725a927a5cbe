"""The control socket against hostile commands: every request is answered with one JSON line, a bad
one with ok false and nothing changed, and the emulator keeps running (a real pty, a real socket)."""

from __future__ import annotations

import json
import socket

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nexus_emulator.board import Board
from nexus_emulator.control import MAX_HEADER_VERSION, serve_one
from nexus_emulator.faults import Faults
from nexus_emulator.plant import make_vehicle
from nexus_emulator.pty_io import Emulator

NAMES = ('drop', 'corrupt', 'delay', 'direction', 'silent', 'reboot', 'version', 'stats',
         'executed', 'state', 'bogus', '')
WORDS = ('', 'x', '-1', 'nan', 'inf', '1e9', '2', '0.5', '7', '8', '256', 'on', 'tx', '\u00ff', '1 2')
REQUESTS = st.tuples(st.sampled_from(NAMES), st.lists(st.sampled_from(WORDS), max_size=2)).map(
    lambda t: ' '.join((t[0], *t[1])))


@pytest.fixture(scope='module')
def running(tmp_path_factory):
    emulator = Emulator(Board(make_vehicle()), Faults(),
                        control=tmp_path_factory.mktemp('ctl') / 'nexus.ctl')
    yield emulator
    emulator.close()


def ask(emulator: Emulator, request: str) -> dict:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
        client.connect(str(emulator.control_path))
        client.sendall(request.encode())
        client.shutdown(socket.SHUT_WR)
        serve_one(emulator.control, emulator)
        return json.loads(client.makefile().readline())


@settings(max_examples=300, deadline=None, derandomize=True)
@given(REQUESTS | st.text(max_size=20))
def test_every_control_request_is_answered_and_a_bad_one_changes_nothing(running, request):
    before = (running.faults.drop, running.faults.corrupt, running.faults.delay_ms,
              running.board.protocol_version)
    reply = ask(running, request)
    assert isinstance(reply['ok'], bool)
    if not reply['ok']:
        assert reply['error']
        assert before == (running.faults.drop, running.faults.corrupt, running.faults.delay_ms,
                          running.board.protocol_version)
    assert 0 <= running.board.protocol_version <= MAX_HEADER_VERSION
    assert 0.0 <= running.faults.drop <= 1.0 and 0.0 <= running.faults.corrupt <= 1.0
    running.send(running.board.advance(running.board_time()))  # the board still runs and frames encode
