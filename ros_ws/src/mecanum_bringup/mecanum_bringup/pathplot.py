"""Driven paths from recorded poses, and their PNG (pure core: numpy + matplotlib, no rclpy).

Poses are taken from message objects by duck typing, so nav_msgs/Odometry, PoseStamped and
PoseWithCovarianceStamped all work: ``msg.pose.pose`` or ``msg.pose``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mecanum_ros_common.stamps import stamp_seconds


@dataclass(frozen=True)
class Path2D:
    """A planar path: time (s), x, y (m), yaw (rad, unwrapped)."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    yaw: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.t)

    def at(self, t: float) -> tuple[float, float, float]:
        """Linearly interpolated pose at time t (clamped to the ends)."""
        return (float(np.interp(t, self.t, self.x)), float(np.interp(t, self.t, self.y)),
                float(np.interp(t, self.t, self.yaw)))

    @property
    def final(self) -> tuple[float, float, float]:
        return float(self.x[-1]), float(self.y[-1]), float(self.yaw[-1])

    @property
    def length(self) -> float:
        return float(np.sum(np.hypot(np.diff(self.x), np.diff(self.y))))


def yaw_of(q) -> float:
    """Yaw (rad) of a quaternion with x, y, z, w attributes."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_of(msg):
    """The geometry_msgs/Pose inside an Odometry / PoseStamped / PoseWithCovarianceStamped / Pose."""
    pose = getattr(msg, 'pose', msg)
    return getattr(pose, 'pose', pose)


def stamp_of(msg, fallback_ns: int) -> float:
    header = getattr(msg, 'header', None)
    if header is not None and (header.stamp.sec or header.stamp.nanosec):
        return stamp_seconds(header.stamp)
    return fallback_ns * 1e-9


def path_from_messages(stamped: Iterable[tuple[int, object]], use_header_stamp: bool = False) -> Path2D:
    """[(receive stamp ns, message)] → Path2D (time from the receive stamps unless told otherwise)."""
    t, x, y, yaw = [], [], [], []
    for stamp_ns, msg in stamped:
        pose = pose_of(msg)
        t.append(stamp_of(msg, stamp_ns) if use_header_stamp else stamp_ns * 1e-9)
        x.append(pose.position.x)
        y.append(pose.position.y)
        yaw.append(yaw_of(pose.orientation))
    return Path2D(np.array(t), np.array(x), np.array(y), np.unwrap(np.array(yaw)))


def plot_paths(paths: Sequence[tuple[str, Path2D]], png: Path | str, title: str,
               marks: Sequence[tuple[str, float]] = ()) -> Path:
    """PNG of the paths in the x-y plane (equal axes) with heading arrows, and yaw over time.

    ``marks``: (label, t) with t in s since the first sample of the first path."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax, ax_yaw) = plt.subplots(1, 2, figsize=(12, 5.5), gridspec_kw={'width_ratios': [3, 2]})
    styles = ['-', '--', ':', '-.']
    t0 = min(p.t[0] for _, p in paths if len(p))
    for k, (label, path) in enumerate(paths):
        if not len(path):
            continue
        line, = ax.plot(path.x, path.y, styles[k % len(styles)], lw=2, label=label)
        step = max(1, len(path) // 25)
        ax.quiver(path.x[::step], path.y[::step], np.cos(path.yaw[::step]), np.sin(path.yaw[::step]),
                  color=line.get_color(), scale=30, width=0.003, alpha=0.6)
        ax_yaw.plot(path.t - t0, path.yaw, styles[k % len(styles)], color=line.get_color(), label=label)
    reference = paths[0][1]
    for name, t in marks:
        if len(reference):
            x, y, _ = reference.at(t0 + t)
            ax.annotate(name, (x, y), textcoords='offset points', xytext=(6, 6), fontsize=8)
            ax.plot([x], [y], 'k.', ms=6)
        ax_yaw.axvline(t, color='0.8', lw=0.8)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    ax.set_title(title)
    ax_yaw.set_xlabel('t (s)')
    ax_yaw.set_ylabel('yaw (rad)')
    ax_yaw.grid(True, alpha=0.3)
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
