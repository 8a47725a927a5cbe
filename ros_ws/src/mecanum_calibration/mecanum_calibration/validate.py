"""Validation: a parameter set simulated on a recorded input, against the recorded wheel speeds (and
pose, where the run has ground truth).

The simulation is sim_node's physics: the suggested model at 1 ms RK4 steps, the input held per
step, moment_i = clip(G_u u_i - G_e phid_i, +-max_torque) - D_i phid_i - fc_i sgn(phid_i) for a
duty run (u_i the duty) or tau_i - D_i phid_i - fc_i sgn(phid_i) for a moment run. The losses are
computed per step here (per wheel, which VehicleParams' single viscous coefficient cannot hold)
and the model itself runs loss-free. It starts from the recorded state at the segment's start
(wheel speeds from the filter, the twist from the kinematics, the pose from ground truth or zero)
and runs open loop to its end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mecanum_dynamics_sim import MassProperties, MotorParams, VehicleParams, VehicleSimulator, VehicleState
from mecanum_kinematics import MecanumGeometry

from .regressor import InputKind

PHYSICS_DT = 1e-3


@dataclass(frozen=True)
class ModelParams:
    """What the simulator needs: mass properties, per-wheel losses and the motor's linear model."""

    mass_properties: MassProperties
    viscous_friction: NDArray[np.float64]
    dry_friction: NDArray[np.float64]
    stall_torque: float
    damping: float
    max_torque: float

    @classmethod
    def defaults(cls, geometry: MecanumGeometry, max_torque: float | None = None) -> ModelParams:
        """sim_node's defaults (Table 4.2, the rated motor, no bearing losses): the uncalibrated model."""
        vehicle, motor = VehicleParams(geometry=geometry), MotorParams()
        return cls(vehicle.mass_properties, np.array(vehicle.viscous_friction),
                   np.array(vehicle.dry_friction), motor.stall_torque, motor.damping,
                   motor.max_torque if max_torque is None else max_torque)

    def with_values(self, params: dict[str, float | list[float]]) -> ModelParams:
        """These parameters with sim_node-named values replaced (the calibrated ones)."""
        mp = self.mass_properties
        mass = MassProperties(mass=float(params.get('mass', mp.mass)),
                              yaw_inertia=float(params.get('yaw_inertia', mp.yaw_inertia)),
                              wheel_inertia=float(params.get('wheel_inertia', mp.wheel_inertia)),
                              com_x=float(params.get('com_x', mp.com_x)),
                              com_y=float(params.get('com_y', mp.com_y)))
        return ModelParams(mass, np.array(params.get('viscous_friction', self.viscous_friction), dtype=float),
                           np.array(params.get('dry_friction', self.dry_friction), dtype=float),
                           float(params.get('motor_stall_torque', self.stall_torque)),
                           float(params.get('motor_damping', self.damping)), self.max_torque)


@dataclass(frozen=True)
class Segment:
    """A recorded stretch: sample times and wheel data, the input commands, optional truth."""

    t: NDArray[np.float64]                 # (N,) s
    angles: NDArray[np.float64]            # (N, 4) rad
    speeds: NDArray[np.float64]            # (N, 4) rad/s, filtered
    command_t: NDArray[np.float64]         # (K,) s
    commands: NDArray[np.float64]          # (K, 4) duty or N m
    kind: InputKind
    pose: NDArray[np.float64] | None = None  # (N, 3) x, y, psi of base_link at t, if known


@dataclass(frozen=True)
class Tracking:
    speeds: NDArray[np.float64]            # (N, 4) simulated
    pose: NDArray[np.float64]              # (N, 3) simulated
    speed_rms: float                       # rad/s, against the recorded speeds
    position_rms: float | None             # m, against ground truth


def _moments(model: ModelParams, kind: InputKind, command: NDArray[np.float64],
             speeds: NDArray[np.float64]) -> NDArray[np.float64]:
    if kind == 'duty':
        drive = np.clip(model.stall_torque * np.clip(command, -1.0, 1.0) - model.damping * speeds,
                        -model.max_torque, model.max_torque)
    else:
        drive = command
    return drive - model.viscous_friction * speeds - model.dry_friction * np.sign(speeds)


def simulate(model: ModelParams, geometry: MecanumGeometry, segment: Segment) -> Tracking:
    """Run ``model`` open loop on ``segment``'s input from its recorded start."""
    twist = geometry.forward(segment.speeds[0])
    x, y, psi = segment.pose[0] if segment.pose is not None else (0.0, 0.0, 0.0)
    start = VehicleState(t=float(segment.t[0]), x=x, y=y, psi=psi, vx=twist[0], vy=twist[1], wz=twist[2],
                         wheel_angles=segment.angles[0])
    simulator = VehicleSimulator(VehicleParams(geometry=geometry), dt=PHYSICS_DT,
                                 initial_state=start, mass_properties=model.mass_properties)
    steps = int(np.ceil((segment.t[-1] - segment.t[0]) / PHYSICS_DT))
    step_times = segment.t[0] + PHYSICS_DT * np.arange(steps + 1)
    index = np.searchsorted(segment.command_t, step_times, side='right') - 1
    held = np.where((index >= 0)[:, None], segment.commands[np.clip(index, 0, None)], 0.0)
    record = np.clip(np.round((segment.t - segment.t[0]) / PHYSICS_DT).astype(int), 0, steps)
    speeds = np.zeros((steps + 1, 4))
    pose = np.zeros((steps + 1, 3))
    state = simulator.state
    for k in range(steps + 1):
        speeds[k] = state.wheel_speeds
        pose[k] = state.x, state.y, state.psi
        if k < steps:
            state = simulator.step(_moments(model, segment.kind, held[k], state.wheel_speeds))
    sim_speeds, sim_pose = speeds[record], pose[record]
    speed_rms = float(np.sqrt(np.mean((sim_speeds - segment.speeds) ** 2)))
    position_rms = None
    if segment.pose is not None:
        position_rms = float(np.sqrt(np.mean(np.sum((sim_pose[:, :2] - segment.pose[:, :2]) ** 2, axis=1))))
    return Tracking(sim_speeds, sim_pose, speed_rms, position_rms)


def plot(path: str, segment: Segment, before: Tracking, after: Tracking, title: str) -> None:
    """Recorded against uncalibrated and calibrated simulation: wheel speeds, and the path if known."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rows = 5 if segment.pose is not None else 4
    figure, axes = plt.subplots(rows, 1, figsize=(9, 2.2 * rows), constrained_layout=True)
    t = segment.t - segment.t[0]
    for i, name in enumerate(('front left', 'front right', 'rear left', 'rear right')):
        axes[i].plot(t, segment.speeds[:, i], 'k', lw=1.2, label='recorded')
        for run, colour, label in ((before, 'tab:red', 'uncalibrated'), (after, 'tab:blue', 'calibrated')):
            axes[i].plot(t, run.speeds[:, i], colour, lw=0.8, label=f'{label} ({run.speed_rms:.3g} rad/s)')
        axes[i].set_ylabel(f'{name}\nrad/s')
    axes[0].legend(loc='upper right', fontsize=7)
    axes[3].set_xlabel('t (s)')
    if segment.pose is not None:
        axes[4].plot(segment.pose[:, 0], segment.pose[:, 1], 'k', label='ground truth')
        axes[4].plot(before.pose[:, 0], before.pose[:, 1], 'tab:red', label='uncalibrated')
        axes[4].plot(after.pose[:, 0], after.pose[:, 1], 'tab:blue', label='calibrated')
        axes[4].set_xlabel('x (m)')
        axes[4].set_ylabel('y (m)')
        axes[4].axis('equal')
        axes[4].legend(fontsize=7)
    figure.suptitle(title)
    figure.savefig(path, dpi=90)
    plt.close(figure)
