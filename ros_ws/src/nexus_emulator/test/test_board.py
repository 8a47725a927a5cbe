"""The pure board (board.py) against the driver's link core (nexus_driver.link), in process."""

from __future__ import annotations

from nexus_driver.link import Link, LinkConfig, LinkState
from nexus_emulator.board import Board
from nexus_emulator.plant import make_vehicle


def test_against_the_emulated_board_no_frame_counts_as_dropped():
    """ACKs and FEEDBACKs share the board's sequence numbers: a clean link drops nothing."""
    board, link = Board(make_vehicle()), Link(LinkConfig())
    out = link.connected(0.0)
    for k in range(2000):  # 2 s of board time, 1 ms steps
        t = k * 0.001
        link.set_command([1.0] * 4, t)
        replies = (board.receive(b''.join(out), t) if out else []) + board.advance(t)
        out = [frame for reply in replies for frame in link.receive(reply, t)] + link.poll(t)
    assert link.state is LinkState.READY
    assert link.counters.acks > 50 and len(link.feedback) > 50
    assert link.counters.dropped_frames == 0
