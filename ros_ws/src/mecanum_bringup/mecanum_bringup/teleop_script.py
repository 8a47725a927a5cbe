"""The scripted teleop: the thesis's simple trajectories as a sequence of body twists (pure core).

Table 4.1 drives the vehicle forward, sideways (left), diagonally and in rotation about C, each
from rest; here the same motions follow one another as a teleop user would command them on
cmd_vel, with a stop at the end. Speeds stay well below the 120 rpm wheel limit (Table 4.2:
0.63 m/s of wheel rim speed) so the kinematics node never has to scale a command.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from mecanum_kinematics import se2_exp


@dataclass(frozen=True)
class Segment:
    name: str
    vx: float        # m/s, body frame (x forward)
    vy: float        # m/s, body frame (y left)
    wz: float        # rad/s, counter-clockwise
    duration: float  # s


THESIS_SIMPLE_TRAJECTORIES: tuple[Segment, ...] = (
    Segment('forward', 0.3, 0.0, 0.0, 3.0),
    Segment('left strafe', 0.0, 0.3, 0.0, 3.0),
    Segment('diagonal (forward-left)', 0.2, 0.2, 0.0, 3.0),
    Segment('rotation about C', 0.0, 0.0, 0.6, 4.0),
    Segment('stop', 0.0, 0.0, 0.0, 2.0),
)


def total_duration(segments: Sequence[Segment]) -> float:
    return sum(s.duration for s in segments)


def command_at(segments: Sequence[Segment], t: float) -> tuple[float, float, float]:
    """The commanded twist (vx, vy, wz) at time t (s) since the start; zero after the end."""
    start = 0.0
    for segment in segments:
        if start <= t < start + segment.duration:
            return segment.vx, segment.vy, segment.wz
        start += segment.duration
    return 0.0, 0.0, 0.0


def segment_at(segments: Sequence[Segment], t: float) -> Segment | None:
    start = 0.0
    for segment in segments:
        if start <= t < start + segment.duration:
            return segment
        start += segment.duration
    return None


def samples(segments: Sequence[Segment], rate: float) -> Iterator[tuple[float, tuple[float, float, float]]]:
    """(t, twist) at ``rate`` Hz over the whole script, ending with one zero command."""
    steps = math.ceil(total_duration(segments) * rate)
    for k in range(steps):
        yield k / rate, command_at(segments, k / rate)
    yield steps / rate, (0.0, 0.0, 0.0)


def ideal_poses(segments: Sequence[Segment], start: tuple[float, float, float] = (0.0, 0.0, 0.0)
                ) -> list[tuple[float, float, float]]:
    """Poses (x, y, yaw) at the end of each segment for an ideal vehicle that follows the twist at once.

    Exact for a twist constant over a segment (the SE(2) exponential)."""
    x, y, yaw = start
    poses = []
    for s in segments:
        dx, dy = se2_exp(s.vx * s.duration, s.vy * s.duration, s.wz * s.duration)
        c, n = math.cos(yaw), math.sin(yaw)
        x, y, yaw = x + c * dx - n * dy, y + n * dx + c * dy, yaw + s.wz * s.duration
        poses.append((x, y, yaw))
    return poses
