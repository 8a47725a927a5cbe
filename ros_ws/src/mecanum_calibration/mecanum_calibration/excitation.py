"""Excitation signals for identification runs: multisine with random phases and PRBS (pure numpy).

Both return an array of shape (samples, channels) on the grid t_k = k / rate, k = 0 .. duration *
rate - 1, and scale every channel to the peak ``amplitude`` exactly (a duty never leaves
[-amplitude, amplitude]). Channels get independent phases / sequences, so the four wheels are
excited independently: translation, strafing and yaw all appear in one run.

- ``multisine``: the sum of equal-amplitude sines at every multiple of 1 / duration inside
  ``band`` (Hz), random (Schroeder-free) phases from ``seed``; its spectrum is flat in the band and
  empty outside, which is what lets the differentiating filter's cut-off be chosen from the band.
- ``prbs``: a pseudo-random binary sequence held for 1 / band[1] s per bit (so its power sits below
  band[1]), +-amplitude.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def _check(amplitude: float, band: tuple[float, float], duration: float, rate: float,
           channels: int) -> int:
    for name, value in (('amplitude', amplitude), ('duration', duration), ('rate', rate)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f'{name} must be finite and positive, got {value!r}')
    low, high = band
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low < high <= rate / 2.0):
        raise ValueError(f'band must satisfy 0 <= low < high <= rate/2 = {rate / 2.0}, got {band!r}')
    if channels < 1:
        raise ValueError(f'channels must be at least 1, got {channels}')
    samples = round(duration * rate)
    if samples < 2:
        raise ValueError(f'duration * rate must give at least 2 samples, got {samples}')
    return samples


def sample_times(duration: float, rate: float) -> NDArray[np.float64]:
    """The grid t_k = k / rate the signals are given on (s)."""
    return np.arange(round(duration * rate)) / rate


def _to_peak(signal: NDArray[np.float64], amplitude: float) -> NDArray[np.float64]:
    peak = np.max(np.abs(signal), axis=0)
    return signal * (amplitude / np.where(peak > 0.0, peak, 1.0))


def multisine(amplitude: float, band: tuple[float, float], duration: float, rate: float, *,
              channels: int = 4, seed: int = 0) -> NDArray[np.float64]:
    """Random-phase multisine, flat between band[0] and band[1] Hz, peak ``amplitude``."""
    _check(amplitude, band, duration, rate, channels)
    resolution = 1.0 / duration
    harmonics = np.arange(max(1, math.ceil(band[0] / resolution)), math.floor(band[1] / resolution) + 1)
    if harmonics.size == 0:
        raise ValueError(f'no multiple of 1/duration = {resolution:g} Hz lies in the band {band!r}')
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(harmonics.size, channels))
    t = sample_times(duration, rate)[:, None, None]
    angles = 2.0 * math.pi * harmonics[None, :, None] * resolution * t + phases[None]
    return _to_peak(np.sin(angles).sum(axis=1), amplitude)


def prbs(amplitude: float, band: tuple[float, float], duration: float, rate: float, *,
         channels: int = 4, seed: int = 0) -> NDArray[np.float64]:
    """Random +-amplitude bits, each held 1 / band[1] s (band[0] is not used: a PRBS reaches DC)."""
    samples = _check(amplitude, band, duration, rate, channels)
    hold = max(1, round(rate / band[1]))
    rng = np.random.default_rng(seed)
    bits = rng.choice([-1.0, 1.0], size=(math.ceil(samples / hold), channels))
    return amplitude * np.repeat(bits, hold, axis=0)[:samples]
