"""Benchmark of the stop (not a test: prints the figures; the README's "Stopping" table is its output).

For the 20 kg platform and a 100 kg rider (centred, and 0.1 m ahead / 0.08 m left of base_link),
from 0.5 m/s and from full speed (the wheels' 4 pi rad/s, 0.63 m/s), for each way of stopping
(``cmd_timeout``: the commands end, the distance includes the 0.5 s until kinematics_node gives up on
them; ``zero``: a zero command; ``e_stop``: ``e_stop`` true while the drive command goes on):
stopping distance, time to standstill (below 1 mm/s), peak deceleration (mean over 20 ms, the
limits are 1.0 m/s^2 for a stop and 2.5 m/s^2 for an e-stop), peak jerk (change of that mean over
100 ms, stopping.JERK_WINDOW; limits 2 and 10 m/s^3) and reverse travel (the rule: none, the tests
allow 1 mm):

- simulator: ``mecanum_dynamics_sim.stopping.measure_stop`` (kinematics_node's command core at
  50 Hz into DrivenVehicle at 1 kHz, offline);
- emulator: hardware_stack (kinematics_node + driver_node) on a real pty to nexus_emulator (the
  firmware's 10 ms speed PID, the vehicle carrying the rider from a params file), driven on cmd_vel
  in real time and judged on the emulator's ground truth (``mecanum_bringup.stop_trial``), on
  kinematics_node's default ramps with a rider too.

About two minutes (18 real-time runs through the emulator); ``--sim-only`` takes seconds.

    ./dev bench            (or: .venv/bin/python bench/bench_stopping.py [--sim-only])
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))
from syslib import session  # the repository's process harness and probe node

from mecanum_control.evaluation import OFF_CENTRE_RIDER
from mecanum_dynamics_sim.params import Body
from mecanum_dynamics_sim.stopping import StopResult, measure_stop, rider
from mecanum_kinematics.geometry import MecanumGeometry

FULL = 4.0 * np.pi * MecanumGeometry().wheel_radius  # m/s: the wheels' limit, 120 rpm
SPEEDS = {'0.5 m/s': 0.5, f'full ({FULL:.2f} m/s)': FULL}
LOADS: dict[str, Body | None] = {'20 kg': None, '100 kg centred': rider(),
                                 '100 kg off-centre': OFF_CENTRE_RIDER}
KINDS = ('cmd_timeout', 'zero', 'e_stop')
SIM_KIND = {'cmd_timeout': 'cmd_timeout', 'zero': 'profile', 'e_stop': 'e_stop'}
Case = tuple[str, str, str]  # load, start, stop
HEADER = ('| load | start | stop | distance (m) | time (s) | peak decel (m/s²) | peak jerk (m/s³) '
          '| reverse (mm) |\n|---|---|---|---|---|---|---|---|')


def cases() -> list[tuple[Case, Body | None, float]]:
    return [((load, start, kind), payload, speed) for load, payload in LOADS.items()
            for start, speed in SPEEDS.items() for kind in KINDS]


def cells(r: StopResult | str) -> tuple[str, ...]:
    if isinstance(r, str):
        return (r, '', '', '', '')
    return (f'{r.distance:.3f}', f'{r.duration:.2f}', f'{r.peak_decel:.2f}', f'{r.peak_jerk:.1f}',
            f'{r.reverse_travel * 1e3:.2f}')


def row(case: Case, *results: StopResult | str) -> str:
    """One table row; with two results (simulator, emulator) each cell is 'sim / emulator'."""
    columns = zip(*(cells(r) for r in results), strict=True)
    return '| ' + ' | '.join((*case, *(' / '.join(c) for c in columns))) + ' |'


def simulator() -> dict[Case, StopResult]:
    return {case: measure_stop(speed, SIM_KIND[case[2]], payload) for case, payload, speed in cases()}


def emulator() -> dict[Case, StopResult | str]:
    from mecanum_bringup.stop_trial import StopTrials, start_loaded_stack

    results: dict[Case, StopResult | str] = {}
    for load, payload in LOADS.items():
        with session(Path(tempfile.mkdtemp(prefix='bench-stop-'))) as (processes, probe, tmp):
            board = start_loaded_stack(processes, tmp / 'board', payload)
            trials = StopTrials(probe.node, board.control_path)
            try:
                trials.wait_ready()
                for case, _, speed in (c for c in cases() if c[0][0] == load):
                    try:
                        trial = trials.run(speed, case[2], least=1.0, watch=0.5)
                    except AssertionError as exc:  # a board fault: said, not measured
                        results[case] = f'failed: {exc}'
                        print(row(case, results[case]), f'(logs in {tmp})', flush=True)
                        continue
                    results[case] = trial.result
                    print(row(case, trial.result), f'({trial.samples} samples)', flush=True)
            finally:
                trials.close()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sim-only', action='store_true', help='only the simulator (seconds)')
    args = parser.parse_args()
    began = time.perf_counter()
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (the emulator runs in '
          'real time; a loaded machine thins its ground-truth samples)')
    simulated = simulator()
    print('\nsimulator (mecanum_dynamics_sim.stopping, 1 kHz):')
    print(HEADER, *(row(case, r) for case, r in simulated.items()), sep='\n')
    if not args.sim_only:
        print('\nemulator (hardware_stack + nexus_emulator on a pty, real time), as measured:')
        emulated = emulator()
        print('\nthe table, each cell simulator / emulator:')
        print(HEADER, *(row(case, simulated[case], emulated[case]) for case in simulated), sep='\n')
    print(f'({time.perf_counter() - began:.0f} s)')


if __name__ == '__main__':
    main()
