"""Benchmark of the mecanum_dynamics_sim models (not a test: prints numbers and ratios).

- real-time factor (simulated s per wall s) at 1 kHz RK4 for ``suggested`` (Maggi form, simulate()
  and the VehicleSimulator stepper) and ``suggested_kkt`` (multipliers), each against scipy's
  solve_ivp (RK45, rtol 1e-9) integrating the same model over the same run in the same process;
- batch throughput (vehicle-steps per second) of simulate_batch against the number of vehicles.
Targets: suggested >= 500x real time; batch >= 2e6 vehicle-steps/s at N = 10 000.
Runs in well under a minute.
"""

from __future__ import annotations

import os
import time

import numpy as np
from scipy.integrate import solve_ivp

from mecanum_dynamics_sim import _kernels
from mecanum_dynamics_sim.models import make_model
from mecanum_dynamics_sim.params import VehicleParams
from mecanum_dynamics_sim.simulate import simulate, simulate_batch, thesis_ramp
from mecanum_dynamics_sim.state import VehicleState
from mecanum_dynamics_sim.stepper import VehicleSimulator

PARAMS = VehicleParams(rho_front=0.15, rho_rear=0.25)
MOMENTS = (1.0, -0.8, -0.5, 1.0)  # the complex run of Fig. 4.19


def timed(fn, repeat: int = 3) -> float:
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def scipy_baseline(model_name: str, duration: float) -> float:
    model = make_model(PARAMS, model_name)
    ramp = thesis_ramp(MOMENTS)
    y0 = model.pack(VehicleState())
    t_eval = np.linspace(0.0, duration, int(duration * 1000) + 1)

    def run() -> None:
        solve_ivp(lambda t, y: model.derivative(y, ramp(t)), (0.0, duration), y0, t_eval=t_eval,
                  rtol=1e-9, atol=1e-12)
    return duration / timed(run, repeat=1)


def main() -> None:
    ramp = thesis_ramp(MOMENTS)
    simulate(PARAMS, ramp, 0.01)  # compile / load the numba kernels once
    print(f'numba acceleration: {_kernels.ACCELERATED}; load average {os.getloadavg()[0]:.1f} on '
          f'{os.cpu_count()} cores (absolute rates scale with it, the ratios much less)')
    rows = []
    duration = 8.0
    rtf = duration / timed(lambda: simulate(PARAMS, ramp, duration, model='suggested'))
    base = scipy_baseline('suggested', duration)
    rows.append(('suggested simulate() RK4 1 kHz', rtf, base))

    def stepper_run() -> None:
        sim = VehicleSimulator(PARAMS, 'suggested')
        moments = np.array(MOMENTS)
        for _ in range(2000):
            sim.step(moments)
    rows.append(('suggested VehicleSimulator.step', 2.0 / timed(stepper_run, repeat=1), base))
    kkt_duration = 1.0
    rtf_kkt = kkt_duration / timed(lambda: simulate(PARAMS, ramp, kkt_duration, model='suggested_kkt'),
                                   repeat=1)
    kkt_base = scipy_baseline('suggested_kkt', kkt_duration)
    rows.append(('suggested_kkt simulate() RK4 1 kHz', rtf_kkt, kkt_base))
    print(f'{"run":40s} {"real-time factor":>17s} {"solve_ivp RTF":>14s} {"ratio":>8s}')
    for name, value, baseline in rows:
        print(f'{name:40s} {value:17.1f} {baseline:14.1f} {value / baseline:8.1f}')
    print(f'target: suggested >= 500x real time -> {"MET" if rtf >= 500 else "MISSED"} ({rtf:.0f}x)')

    print(f'\n{"vehicles":>8s} {"steps":>6s} {"vehicle-steps/s":>16s} {"vs N=1":>8s}')
    rng = np.random.default_rng(0)
    single = None
    for n in (1, 10, 100, 1000, 10000):
        moments = rng.uniform(-0.9, 0.9, (n, 4))
        steps = max(100, min(2000, 2_000_000 // n))
        def batch(moments=moments, steps=steps) -> None:
            simulate_batch(PARAMS, moments, steps * 1e-3)
        elapsed = timed(batch, repeat=2)
        rate = n * steps / elapsed
        single = single or rate
        print(f'{n:8d} {steps:6d} {rate:16.3g} {rate / single:8.1f}')
    verdict = 'MET' if rate >= 2e6 else 'MISSED'
    print(f'target: >= 2e6 vehicle-steps/s at N = 10 000 -> {verdict} ({rate:.3g})')
    # the general case: moments that change over time (a callable sampled at every RK4 stage), on
    # the same N = 10 000 vehicles, against the held moments just measured
    n, steps = 10000, 200
    base = rng.uniform(-0.9, 0.9, (n, 4))
    phase = rng.uniform(0.0, 2.0 * np.pi, (n, 1))

    def varying(t: float) -> np.ndarray:
        return base * np.cos(2.0 * np.pi * 0.5 * t + phase)

    elapsed = timed(lambda: simulate_batch(PARAMS, varying, steps * 1e-3), repeat=2)
    varying_rate = n * steps / elapsed
    print(f'time-varying moments (callable), N = 10 000: {varying_rate:.3g} vehicle-steps/s, '
          f'{varying_rate / rate:.2f} x the held moments')


if __name__ == '__main__':
    main()
