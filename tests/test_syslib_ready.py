"""The system tests' drive starts only once the stack runs (syslib.play_and_record).

A stack's publishers exist from its construction on, before it runs: sim_node publishes its initial
state, then its first tick compiles the simulator's numba kernels (seconds without a cache, as in a
fresh clone). A drive started then lost its first commands: test_system_separate_nodes once ended
0.09 m short of the ideal pose in a clean-clone CI run, forward being the first segment.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from syslib import first_motion_ns, play_and_record, session

STALL_S = 20.0  # far longer than starting the recorder and bag_play takes


@pytest.mark.ros
def test_the_drive_starts_after_the_stack_streams(tmp_path):
    with session(tmp_path) as (processes, probe, tmp):
        stack = processes.start(str(Path(__file__).with_name('late_stack.py')), str(STALL_S))
        bag = play_and_record(processes, probe, tmp / 'bag', 'teleop_forward_left',
                              ['cmd_vel', 'wheel_commands'],
                              ready_publishers=['/wheel_commands'], cmd_subscribers={'/cmd_vel': 2})
        log = next(log for process, log in processes.started if process is stack).read_text()
    started = [int(line.split()[1]) for line in log.splitlines() if line.startswith('streaming ')]
    assert started, 'the whole drive was played while the stack stood still'
    assert first_motion_ns(bag['/cmd_vel']) > started[0]
