"""Offline closed-loop evaluation (no ROS): a controller drives a simulated vehicle along a trajectory.

The plant is ``DrivenVehicle`` (suggested model at 1 ms): the kinematic controller's twist becomes
wheel speed targets for the vehicle's speed PIDs and motors (as kinematics_node and the board do);
the computed-torque controller's moments go straight to the wheels (as sim_node's wheel_efforts);
computed_torque_speed's set points (kinematic + moment feed-forward) go to the speed PIDs, as on
a drive that takes only speeds.
Each controller runs at ``rate`` Hz on the true state. The run is compared with the reference by
the existing evaluation core (``mecanum_bringup.trajectory_eval``, no alignment: a tracking error).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mecanum_bringup.trajectory_eval import Evaluation, evaluate
from mecanum_bringup.trajectory_eval import Trajectory as Poses
from mecanum_dynamics_sim.control import PidGains, payload_gains
from mecanum_dynamics_sim.drive import DrivenVehicle, default_gains, with_rotor_inertia
from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.params import Body, VehicleParams
from mecanum_dynamics_sim.state import VehicleState
from mecanum_dynamics_sim.vehicle_config import vehicle_setup

from .controllers import (
    ComputedTorqueController,
    KinematicController,
    SpeedComputedTorqueController,
    SpeedLoop,
)
from .feasibility import Limits
from .trajectories import Trajectory, builtin

ControllerKind = Literal['kinematic', 'computed_torque', 'computed_torque_speed']
CONTROLLERS: tuple[ControllerKind, ...] = ('kinematic', 'computed_torque', 'computed_torque_speed')
# the output each controller drives: a body twist, wheel moments, or wheel speed set points
OUTPUTS: dict[ControllerKind, str] = {'kinematic': 'cmd_vel', 'computed_torque': 'wheel_efforts',
                                      'computed_torque_speed': 'wheel_commands'}
# the heavy case: a 100 kg rider sitting 0.1 m ahead of and 0.08 m left of base_link
OFF_CENTRE_RIDER = Body(mass=100.0, x=0.1, y=0.08, yaw_inertia=6.0)
LOADS: dict[str, Body | None] = {'20 kg': None, '100 kg off-centre': OFF_CENTRE_RIDER}


@dataclass(frozen=True)
class Run:
    reference: Poses
    actual: Poses
    saturated: float  # fraction of control steps whose command was scaled into a limit

    def evaluation(self, delta: float = 0.5) -> Evaluation:
        """ATE and RPE (pairs ``delta`` m of reference path apart) of the run against its reference."""
        return evaluate(self.actual, self.reference, align='none', delta=delta, unit='m')


def drive_of(values: Mapping[str, object]) -> tuple[Limits, SpeedLoop]:
    """The drive of a follower's parameters (``pid_kp``, ``pid_ki``, ``motor_stall_torque``,
    ``motor_damping``): the limits of its motor, which every trajectory and command is held to, and
    its speed PI, scheduled by ``rider_mass`` as sim_node schedules it by payload_mass
    (``payload_gains``). The motor is sim_node's of the same constants (``vehicle_setup``)."""
    motor = vehicle_setup(values).motor
    gains = payload_gains(PidGains(float(values['pid_kp']), float(values['pid_ki'])),
                          float(values.get('rider_mass', 0.0)))
    return Limits.of_motor(motor), SpeedLoop.of(motor, gains)


def make_controller(kind: ControllerKind, vehicle: VehicleParams, limits: Limits,
                    loop: SpeedLoop | None = None):
    """A fresh controller ``kind`` (computed_torque_speed keeps state: one per run); ``loop`` is the
    drive's speed loop (default: ``limits``' motor with the vendor PI scheduled by the payload, as
    DrivenVehicle's)."""
    if kind == 'kinematic':
        return KinematicController(vehicle.geometry, limits.max_wheel_speed)
    if kind == 'computed_torque':
        return ComputedTorqueController(InverseDynamics(vehicle), limits.motor.max_torque)
    if kind == 'computed_torque_speed':
        return SpeedComputedTorqueController(KinematicController(vehicle.geometry, limits.max_wheel_speed),
                                             InverseDynamics(vehicle),
                                             loop if loop is not None else SpeedLoop.of(
                                                 limits.motor, default_gains(vehicle)),
                                             limits.motor.max_torque)
    raise ValueError(f'controller is one of {", ".join(CONTROLLERS)}, got {kind!r}')


def follow(trajectory: Trajectory, kind: ControllerKind, vehicle: VehicleParams,
           motor: MotorParams | None = None, rate: float = 50.0,
           start: VehicleState | None = None, controller=None) -> Run:
    """Drive a simulated ``vehicle`` along ``trajectory`` with the controller ``kind`` (it is given the
    true model: the same mass properties as the plant), or with ``controller``, one of that kind."""
    motor = motor if motor is not None else MotorParams()
    limits = Limits.of_motor(motor)
    plant = DrivenVehicle(vehicle, motor, initial_state=start)
    if controller is None:
        controller = make_controller(kind, with_rotor_inertia(vehicle, motor), limits)
    period = 1.0 / rate
    times = np.arange(0.0, trajectory.duration + period / 2, period)
    reference = trajectory.sample(times)
    actual = np.empty((len(times), 3))
    saturated = 0
    for i in range(len(times)):
        state = plant.state
        actual[i] = state.x, state.y, state.psi
        pose, velocity, acceleration = reference.at(i)
        if kind != 'computed_torque':
            speeds = (controller.wheel_speeds(state, pose, velocity) if kind == 'kinematic' else
                      controller.wheel_speeds(state, pose, velocity, acceleration, period))
            saturated += bool(np.max(np.abs(speeds)) >= limits.max_wheel_speed * (1 - 1e-9))
            plant.set_speed_targets(speeds)
        else:
            moments = controller.moments(state, pose, velocity, acceleration)
            saturated += bool(np.max(np.abs(moments)) >= controller.max_moment * (1 - 1e-9))
            plant.set_torques(moments)
        plant.advance(period)
    return Run(Poses(times, reference.pose[:, :2], reference.pose[:, 2]),
               Poses(times, actual[:, :2], actual[:, 2]), saturated / len(times))


@dataclass(frozen=True)
class Row:
    trajectory: str
    load: str
    controller: ControllerKind
    ate_m: float
    ate_yaw_deg: float
    rpe_m: float
    rpe_deg: float
    saturated: float


def table(names: tuple[str, ...], speed: float = 1.0, loads: dict[str, Body | None] | None = None,
          base: VehicleParams | None = None) -> list[Row]:
    """The three controllers on each trajectory ``names`` at ``speed``, for each load: ATE/RPE rows."""
    rows = []
    for name in names:
        trajectory = builtin(name, speed)
        for load, payload in (loads if loads is not None else LOADS).items():
            vehicle = (base if base is not None else VehicleParams()).with_payload(payload)
            for kind in CONTROLLERS:
                run = follow(trajectory, kind, vehicle)
                ev = run.evaluation()
                rows.append(Row(name, load, kind, ev.ate.rmse, ev.ate.yaw_rmse_deg, ev.rpe.trans_rmse,
                                ev.rpe.rot_rmse_deg, run.saturated))
    return rows


def format_table(rows: list[Row]) -> str:
    """A markdown table, one line per (trajectory, load): the three controllers' ATE, their ATE
    ratios to the kinematic one and the RPEs."""
    lines = ['| trajectory | load | ATE kinematic (m) | ATE CT moments (m) | ATE CT speeds (m) '
             '| ratio CT moments/kin | ratio CT speeds/kin '
             '| RPE kin (m / deg) | RPE CT moments (m / deg) | RPE CT speeds (m / deg) |',
             '|---|---|---|---|---|---|---|---|---|---|']
    by_key: dict[tuple[str, str], dict[str, Row]] = {}
    for r in rows:
        by_key.setdefault((r.trajectory, r.load), {})[r.controller] = r
    for (name, load), runs in by_key.items():
        k, c, v = (runs[kind] for kind in CONTROLLERS)
        lines.append(f'| {name} | {load} | {k.ate_m:.4f} | {c.ate_m:.4f} | {v.ate_m:.4f} '
                     f'| {c.ate_m / k.ate_m:.2f} | {v.ate_m / k.ate_m:.2f} '
                     f'| {k.rpe_m:.4f} / {k.rpe_deg:.2f} | {c.rpe_m:.4f} / {c.rpe_deg:.2f} '
                     f'| {v.rpe_m:.4f} / {v.rpe_deg:.2f} |')
    return '\n'.join(lines)
