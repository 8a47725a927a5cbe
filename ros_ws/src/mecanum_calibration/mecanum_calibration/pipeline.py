"""From a recording to the identification's signals and the validation's segments (pure numpy).

The joint_states samples go onto a uniform grid (short gaps bridged by interpolation of the
unwrapped angles, long ones refused), the input onto the same grid as the mean of the held
commands over each sample, then the common low-pass and the derivatives (``signals``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .bag_input import Recording
from .regressor import Signals
from .signals import derivatives, excitation_cutoff, lowpass, uniform_grid, zoh_average
from .validate import Segment

MIN_DURATION_S = 10.0
MIN_SAMPLES = 200


class RunError(ValueError):
    """A recording that cannot be used (too short, broken up)."""


@dataclass(frozen=True)
class Prepared:
    """A recording on its uniform grid with its filtered signals."""

    recording: Recording
    t: NDArray[np.float64]
    angles: NDArray[np.float64]
    signals: Signals
    bridged: int           # grid samples filled in by interpolation

    def signals_between(self, start: int, stop: int) -> Signals:
        s = self.signals
        return Signals(s.rate, s.cutoff, s.speeds[start:stop], s.accels[start:stop],
                       s.inputs[start:stop], s.kind)

    def segment(self, start: int, stop: int) -> Segment:
        rec = self.recording
        pose = None
        # truth within one of its periods of both ends (np.interp holds the end values)
        slack = float(np.median(np.diff(rec.truth_t))) if rec.truth_t is not None else 0.0
        if (rec.truth_t is not None and rec.truth_t[0] <= self.t[start] + slack
                and self.t[stop - 1] <= rec.truth_t[-1] + slack):
            times = self.t[start:stop]
            pose = np.stack([np.interp(times, rec.truth_t, rec.truth[:, i]) for i in range(3)], axis=1)
        return Segment(self.t[start:stop], self.angles[start:stop], self.signals.speeds[start:stop],
                       rec.command_t, rec.commands, rec.kind, pose)


def prepare(recording: Recording, cutoff: float | None = None) -> Prepared:
    """The recording on a uniform grid, low-passed and differentiated; RunError if unusable."""
    t = recording.t
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    if len(t) < MIN_SAMPLES or duration < MIN_DURATION_S:
        raise RunError(f'the run is too short: {len(t)} joint_states samples over {duration:.1f} s; '
                       f'identification needs at least {MIN_SAMPLES} samples and {MIN_DURATION_S:g} s')
    try:
        grid, bridged = uniform_grid(t)
    except ValueError as error:
        raise RunError(str(error)) from None
    angles = np.stack([np.interp(grid, t, recording.angles[:, i]) for i in range(4)], axis=1)
    inputs = zoh_average(recording.command_t, recording.commands, grid)
    rate = 1.0 / float(grid[1] - grid[0])
    try:
        chosen = excitation_cutoff(inputs, rate) if cutoff is None else float(cutoff)
    except ValueError as error:
        raise RunError(str(error)) from None
    if not 0.0 < chosen < rate / 2.0:
        raise RunError(f'the cut-off {chosen:g} Hz must lie between 0 and half the sample rate '
                       f'({rate / 2.0:g} Hz)')
    speeds, accels = derivatives(angles, chosen, rate)
    signals = Signals(rate, chosen, speeds, accels, lowpass(inputs, chosen, rate), recording.kind)
    return Prepared(recording, grid, angles, signals, bridged)
