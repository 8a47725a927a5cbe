"""Time and motion helpers of the bridge (numpy only): DTrack-to-host clock offset, frame gaps, twist."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

DAY = 86_400.0


class ClockOffset:
    """Maps the DTrack timestamp onto the host clock: stamp = t_dtrack + offset.

    The offset estimate is the running minimum of (receive time - DTrack time) over the last
    ``window`` seconds of DTrack time: network and scheduling delays only ever add to the difference,
    so the minimum is the least-delayed sample, robust to jitter and bursts, and it follows slow drift
    of the two clocks. A sample that jumps against the estimate (its offset ``jump`` s below the
    minimum, or far above it, or a DTrack time ``reset_after`` s back or far ahead: DTrack restarted,
    the midnight wrap of the seconds-since-midnight ``ts``, or one hostile datagram) moves nothing:
    it is held, and only ``confirm`` consecutive such samples that agree with each other restart the
    estimate. Held frames are stamped with their receive time, and no stamp is ever later than its
    frame's receive time (a frame cannot be measured after it arrived).
    """

    def __init__(self, window: float = 2.0, reset_after: float = 1.0, jump: float = 0.05,
                 confirm: int = 3) -> None:
        self.window = window
        self.reset_after = reset_after
        self.jump = jump
        self.confirm = confirm
        self._samples: deque[tuple[float, float]] = deque()  # (dtrack time, offset), offsets increasing
        self._held: list[tuple[float, float]] = []  # jumped samples awaiting confirmation
        self._last_t: float | None = None
        self.resets = 0
        self.held = 0  # samples held so far (jumps not, or not yet, confirmed)

    @property
    def offset(self) -> float | None:
        return self._samples[0][1] if self._samples else None

    def _jumped(self, dtrack_time: float, off: float, reference: float, last_t: float) -> bool:
        """Whether (dtrack_time, off) disagrees with an estimate ``reference`` last fed at ``last_t``."""
        return (dtrack_time < last_t - self.reset_after or dtrack_time > last_t + 10 * self.window
                or off < reference - self.jump or off > reference + max(self.reset_after, 10 * self.window))

    def _add(self, dtrack_time: float, off: float) -> None:
        self._last_t = dtrack_time
        # monotonic deque: drop samples with a larger offset (they can never be the minimum again)
        while self._samples and self._samples[-1][1] >= off:
            self._samples.pop()
        self._samples.append((dtrack_time, off))
        while self._samples[0][0] < dtrack_time - self.window:
            self._samples.popleft()

    def _hold(self, dtrack_time: float, off: float) -> bool:
        """Hold a jumped sample; True when it confirms the held ones (then the estimate restarts)."""
        if self._held:
            last_t = self._held[-1][0]
            if self._jumped(dtrack_time, off, min(o for _, o in self._held), last_t) or dtrack_time < last_t:
                self._held.clear()  # disagrees with the held ones too: start over from this one
        self._held.append((dtrack_time, off))
        self.held += 1
        if len(self._held) < self.confirm:
            return False
        self._samples.clear()
        self.resets += 1
        for sample in self._held:
            self._add(*sample)
        self._held.clear()
        return True

    def update(self, dtrack_time: float, receive_time: float) -> float:
        """Add a sample and return the stamp (host clock, s) for this frame."""
        off = receive_time - dtrack_time
        current = self.offset
        if current is not None and self._jumped(dtrack_time, off, current, self._last_t):
            if not self._hold(dtrack_time, off):
                return receive_time
        else:
            self._held.clear()  # a frame that agrees with the estimate: the held jump was a stray
            self._add(dtrack_time, off)
        return min(dtrack_time + self._samples[0][1], receive_time)

    def stamp(self, dtrack_time: float | None, receive_time: float, use_dtrack: bool = True) -> float:
        """A frame's stamp: its DTrack time on the host clock (``update``) when ``use_dtrack`` and the
        frame carries a DTrack time, else the receive time (no sample added)."""
        if use_dtrack and dtrack_time is not None:
            return self.update(dtrack_time, receive_time)
        return receive_time


@dataclass
class GapCounter:
    """Frame-counter bookkeeping: missed frames (gaps), repeats/out-of-order, counter restarts."""

    frames: int = 0
    missed: int = 0
    gap_events: int = 0
    out_of_order: int = 0
    last: int | None = None

    def update(self, frame_number: int | None) -> int:
        """Returns the number of frames missed just before this one."""
        self.frames += 1
        if frame_number is None:
            return 0
        missed = 0
        if self.last is not None:
            step = frame_number - self.last
            if step < 0 and frame_number + (1 << 32) - self.last <= 100_000:
                step += 1 << 32  # DTrack's 32-bit frame counter wrapped
            if step > 1:
                missed = step - 1
                if missed > 100_000:  # a counter restart, not a gap
                    missed = 0
                else:
                    self.missed += missed
                    self.gap_events += 1
            elif step <= 0:
                self.out_of_order += 1
                if step > -1000:
                    return 0  # keep `last`: a stale or repeated frame
        self.last = frame_number
        return missed


def rotation_log(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of a 3x3 rotation matrix."""
    cos = min(1.0, max(-1.0, (float(np.trace(rotation)) - 1.0) / 2.0))
    angle = math.acos(cos)
    skew = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                     rotation[1, 0] - rotation[0, 1]])
    if angle < 1e-6:
        return skew / 2.0
    if math.pi - angle < 1e-4:  # near 180 deg: axis from the symmetric part
        axis = np.sqrt(np.maximum((np.diag(rotation) + 1.0) / 2.0, 0.0))
        axis = np.copysign(axis, skew) if np.any(skew) else axis
        return axis / np.linalg.norm(axis) * angle
    return skew * (angle / (2.0 * math.sin(angle)))


class TwistFilter:
    """Body-frame twist of a tracked body from finite differences, low-pass filtered (first order).

    v_body = R^T (p_k - p_{k-1}) / dt, w_body = log(R_{k-1}^T R_k) / dt (REP-105: twist in the child
    frame), then y += alpha (x - y) with alpha = dt / (dt + 1 / (2 pi f_c)). Restarts after an
    untracked frame or a gap longer than ``max_gap`` s.
    """

    def __init__(self, cutoff_hz: float = 10.0, max_gap: float = 0.5) -> None:
        self.cutoff_hz = cutoff_hz
        self.max_gap = max_gap
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._p: np.ndarray | None = None
        self._r: np.ndarray | None = None
        self.linear = np.zeros(3)
        self.angular = np.zeros(3)
        self.valid = False

    def update(self, t: float, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._t is not None and (t <= self._t or t - self._t > self.max_gap):
            self.reset()
        if self._t is not None:
            dt = t - self._t
            lin = rotation.T @ (position - self._p) / dt
            ang = rotation_log(self._r.T @ rotation) / dt
            if not self.valid:
                self.linear, self.angular, self.valid = lin, ang, True
            else:
                tau = 1.0 / (2.0 * math.pi * self.cutoff_hz) if self.cutoff_hz > 0 else 0.0
                alpha = dt / (dt + tau)
                self.linear = self.linear + alpha * (lin - self.linear)
                self.angular = self.angular + alpha * (ang - self.angular)
        self._t, self._p, self._r = t, np.array(position, float), np.array(rotation, float)
        return self.linear, self.angular


class RunningStats:
    """Percentiles of the last ``size`` samples (for latency diagnostics)."""

    def __init__(self, size: int = 1000) -> None:
        self._values: deque[float] = deque(maxlen=size)

    def add(self, value: float) -> None:
        self._values.append(value)

    def percentile(self, q: float) -> float:
        return float(np.percentile(np.fromiter(self._values, float), q)) if self._values else math.nan

    def __len__(self) -> int:
        return len(self._values)
