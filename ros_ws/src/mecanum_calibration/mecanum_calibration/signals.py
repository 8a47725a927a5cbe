"""Wheel speeds and accelerations from quantised encoder angles, and the input on the same grid.

Raw finite differences of quantised counts are noise: one count (2 mrad at 3072 counts/turn) per
10 ms is 0.2 rad/s of speed and 40 rad/s^2 of acceleration. Instead the unwrapped angle is passed
through a zero-phase low-pass (4th-order Butterworth, run forwards and backwards) and then
differentiated by central differences. The same low-pass goes over the input (duty or moments) and
the nonlinear regressor columns ("parallel filtering"), so both sides of the model equation see the
same filter and its attenuation cancels instead of biasing the fit.

The cut-off is chosen from the excitation band: 4 times the frequency below which 99 % of the
input's (mean-free) power lies. The input itself would pass a lower one, but the regressor's Coriolis
columns are products of two speeds, whose spectrum reaches twice the band; they are formed from the
filtered speeds, so the filter must pass twice the band unattenuated (at half the cut-off the
zero-phase filter keeps 99.6 %) or the products of filtered speeds and the filtered input disagree.
At 1.5 times the band (measured on a sim_node run, band 0.03-0.6 Hz) this bias put the yaw inertia
5 % high and the centre of mass 2-3 mm off. Much higher cut-offs let the quantisation noise into the
acceleration columns, which biases the inertias low.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, filtfilt

FILTER_ORDER = 4
POWER_FRACTION = 0.99
CUTOFF_OVER_BAND = 4.0  # twice the band (the speed products) at half the cut-off
MAX_GAP_PERIODS = 3.0  # a longer gap in the samples breaks the run: the filter needs one unbroken run


def lowpass(values: NDArray[np.float64], cutoff: float, rate: float) -> NDArray[np.float64]:
    """Zero-phase Butterworth low-pass along axis 0 (cut-off in Hz, sampling rate in Hz)."""
    b, a = butter(FILTER_ORDER, cutoff / (rate / 2.0))
    return filtfilt(b, a, values, axis=0)


def excitation_cutoff(inputs: NDArray[np.float64], rate: float) -> float:
    """The low-pass cut-off (Hz) for a run excited by ``inputs`` (samples x channels)."""
    centred = inputs - inputs.mean(axis=0)
    power = (np.abs(np.fft.rfft(centred, axis=0)) ** 2).sum(axis=1)
    freqs = np.fft.rfftfreq(len(inputs), 1.0 / rate)
    total = power.sum()
    if not total > 0.0:
        raise ValueError('the input is constant: the run holds no excitation')
    band_top = freqs[np.searchsorted(np.cumsum(power) / total, POWER_FRACTION)]
    return float(min(max(CUTOFF_OVER_BAND * band_top, 0.5), 0.4 * rate))


def derivatives(angles: NDArray[np.float64], cutoff: float,
                rate: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(speed, acceleration) of unwrapped, low-passed angles (samples x wheels), rad/s and rad/s^2."""
    smooth = lowpass(np.unwrap(angles, axis=0), cutoff, rate)
    dt = 1.0 / rate
    speed = np.gradient(smooth, dt, axis=0)
    return speed, np.gradient(speed, dt, axis=0)


def zoh_average(command_t: NDArray[np.float64], command_values: NDArray[np.float64],
                t: NDArray[np.float64]) -> NDArray[np.float64]:
    """The mean of a zero-order-hold command stream over each sample's interval.

    The commands (times ``command_t``, sorted, rows ``command_values``) hold until the next one
    (zero before the first). Sample k stands for [t_k - dt/2, t_k + dt/2]: averaging over it, not
    picking the value at t_k, keeps the half-sample offset between a command and the encoder sample
    out of the fit."""
    dt = float(np.median(np.diff(t)))
    edges = np.concatenate([t - dt / 2.0, [t[-1] + dt / 2.0]])
    # integral of the held signal from the first command to each command time
    held = np.diff(command_t)[:, None] * command_values[:-1]
    at_commands = np.vstack([np.zeros((1, command_values.shape[1])), np.cumsum(held, axis=0)])
    index = np.searchsorted(command_t, edges, side='right') - 1
    before = index < 0
    index = np.clip(index, 0, None)
    integral = at_commands[index] + (edges - command_t[index])[:, None] * command_values[index]
    integral[before] = 0.0
    return np.diff(integral, axis=0) / dt


def uniform_grid(t: NDArray[np.float64],
                 max_gap_periods: float = MAX_GAP_PERIODS) -> tuple[NDArray[np.float64], int]:
    """A uniform grid over ``t`` at its median period and how many samples it adds to bridge gaps;
    ValueError when a gap is longer than ``max_gap_periods`` periods (the filter needs one run)."""
    steps = np.diff(t)
    period = float(np.median(steps))
    if not (math.isfinite(period) and period > 0.0):
        raise ValueError('the sample times do not increase')
    worst = int(np.argmax(steps))
    if steps[worst] > max_gap_periods * period:
        raise ValueError(f'joint_states has a gap of {steps[worst]:.3f} s at t = {t[worst] - t[0]:.2f} s '
                         f'({steps[worst] / period:.0f} sample periods); identification needs one '
                         'unbroken run')
    count = round((t[-1] - t[0]) / period) + 1
    grid = t[0] + period * np.arange(count)
    return grid, max(0, count - len(t))
