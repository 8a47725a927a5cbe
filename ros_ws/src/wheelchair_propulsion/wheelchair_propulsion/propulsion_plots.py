"""PNG plots of a propulsion analysis (matplotlib, Agg backend; no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from wheelchair_propulsion.propulsion import PropulsionResult

COLOURS = {'left': 'tab:blue', 'right': 'tab:red'}


def plot_paths(result: PropulsionResult, path: Path, title: str = '') -> Path:
    """Hand and shoulder paths in the chair's x-z plane relative to the hub (Figs 5.11, 5.14, 5.20)."""
    fig, axes = plt.subplots(1, len(result.sides), figsize=(4.5 * len(result.sides), 6.0), squeeze=False)
    for ax, side in zip(axes[0], result.sides.values(), strict=True):
        hand, shoulder = side.arm.hand_xz, side.arm.shoulder_xz
        ax.plot(hand[:, 0], hand[:, 1], color=COLOURS[side.side], lw=0.8, label='hand')
        ax.plot(shoulder[:, 0], shoulder[:, 1], color='tab:green', lw=0.8, label='shoulder')
        contact = np.zeros(len(result.t), bool)
        for p in side.pushes:
            contact |= (result.t >= p.t_contact) & (result.t <= p.t_release)
        ax.plot(hand[contact, 0], hand[contact, 1], '.', ms=2, color='k', label='hand on the rim')
        if side.pushes:
            r = np.median([p.radius for p in side.pushes])
            a = np.linspace(0, 2 * np.pi, 200)
            ax.plot(r * np.sin(a), r * np.cos(a), ':', color='grey', lw=0.8, label=f'push radius {r:.3f} m')
        ax.plot(*side.span_points.T, '--', color='tab:orange', label=f'MS = {side.motion_span:.3f} m')
        ax.plot(0, 0, '+', color='k', ms=10)
        ax.set_aspect('equal')
        ax.set_xlabel('x forward from hub (m)')
        ax.set_ylabel('z up from hub (m)')
        ax.set_title(f'{side.side}: {side.pattern or "no pattern"} (RD {side.rd:+d})')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='lower left')
    fig.suptitle(title or 'Hand and shoulder paths (x-z plane, hub at origin)')
    return save_figure(fig, path)


def plot_joint_angles(result: PropulsionResult, path: Path, title: str = '') -> Path:
    """Shoulder and elbow angles about the lateral axis over time (Figs 5.10, 5.13, 5.17), with the
    contact phases shaded."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for side in result.sides.values():
        c = COLOURS[side.side]
        axes[0].plot(result.t, side.arm.shoulder_deg, color=c, lw=0.9, label=f'shoulder {side.side}')
        axes[1].plot(result.t, side.arm.elbow_deg, color=c, lw=0.9, label=f'elbow {side.side}')
        for p in side.pushes:
            axes[1].axvspan(p.t_contact, p.t_release, color=c, alpha=0.08)
    axes[2].plot(result.t, result.speed, color='k', lw=0.9, label='chair speed')
    s = result.speed_stats
    axes[2].axhline(s.mean, color='grey', ls='--', lw=0.8, label=f'mean {s.mean:.2f} m/s')
    axes[0].set_ylabel('shoulder (deg)')
    axes[1].set_ylabel('elbow (deg)')
    axes[2].set_ylabel('speed (m/s)')
    axes[2].set_xlabel('t (s)')
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='upper right')
    fig.suptitle(title or 'Joint angles (sagittal plane) and chair speed')
    return save_figure(fig, path)


def plot_push_angles(result: PropulsionResult, path: Path, title: str = '') -> Path:
    """Per-push angles thetaC, thetaR, thetaP, thetaS (Fig. 5.9) against push number."""
    fig, ax = plt.subplots(figsize=(9, 5))
    markers = {'contact_deg': ('o', 'thetaC'), 'release_deg': ('s', 'thetaR'),
               'propulsion_deg': ('^', 'thetaP'), 'start_deg': ('x', 'thetaS')}
    for side in result.sides.values():
        n = np.arange(1, len(side.pushes) + 1)
        for attr, (m, label) in markers.items():
            ax.plot(n, [getattr(p, attr) for p in side.pushes], m + '-', color=COLOURS[side.side], lw=0.6,
                    label=f'{label} {side.side}')
    ax.axhline(0, color='k', lw=0.5)
    ax.set_xlabel('push number')
    ax.set_ylabel('angle (deg; C, R from TDC; S from the rear horizontal)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(title or 'Push angles per push')
    return save_figure(fig, path)


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as a PNG (parent folders created) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_all(result: PropulsionResult, out_dir: Path, prefix: str = 'propulsion',
             title: str = '') -> list[Path]:
    out_dir = Path(out_dir)
    return [plot_paths(result, out_dir / f'{prefix}_paths.png', title),
            plot_joint_angles(result, out_dir / f'{prefix}_joint_angles.png', title),
            plot_push_angles(result, out_dir / f'{prefix}_push_angles.png', title)]
