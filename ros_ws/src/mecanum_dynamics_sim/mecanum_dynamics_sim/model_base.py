"""The interface every four-wheeled dynamics model offers to the integrators, the stepper and simulate().

A model integrates a state vector y of its own layout. ``derivative`` and ``outputs`` accept a
single state (size,) or a stack (..., size) with moments (..., 4), so the same code serves one
vehicle and a batch.

The generalised coordinates are base_link's pose and the wheel angles, whatever the mass: a model is
built for one ``MassProperties`` value (default: the parameters') and one ``Slope`` (default: flat
ground), and ``with_mass_properties`` gives the same model for new ones, taking the same state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import NDArray

from .params import FLAT, MassProperties, Slope, VehicleParams
from .state import VehicleState

Array = NDArray[np.float64]


class Model(ABC):
    """A four-wheeled vehicle model: state layout, right-hand side, outputs and kinetic energy."""

    name: str = ''
    size: int = 0
    has_multipliers: bool = False

    def __init__(self, params: VehicleParams, mass_properties: MassProperties | None = None,
                 slope: Slope | None = None) -> None:
        self.params = params
        self.geometry = params.geometry
        self.jacobian = params.geometry.jacobian  # R * phid = J @ (vx, vy, wz), (3.78)-(3.91)
        self.radius = params.wheel_radius
        self.mass_properties = params.mass_properties if mass_properties is None else mass_properties
        self.slope = FLAT if slope is None else slope
        if not isinstance(self.mass_properties, MassProperties):
            raise TypeError(f'mass_properties must be a MassProperties, got {type(mass_properties).__name__}')
        if not isinstance(self.slope, Slope):
            raise TypeError(f'slope must be a Slope, got {type(slope).__name__}')
        # gravity along the plane on the centre of mass, odom frame (N)
        self.downhill_force = self.slope.downhill_force(self.mass_properties.mass)

    def with_mass_properties(self, mass_properties: MassProperties) -> Model:
        """The same model for other mass properties (a rider sat down); it takes the same state y."""
        return type(self)(self.params, mass_properties, self.slope)

    def gravity_body_force(self, psi: Array) -> Array:
        """Gravity's generalised force on the body twist (Fx, Fy in base_link, yaw moment about its
        origin: r_c x F), shape (..., 3). Zero on flat ground."""
        psi = np.asarray(psi, dtype=float)
        fx, fy = self.downhill_force
        c, s = np.cos(psi), np.sin(psi)
        bx, by = c * fx + s * fy, c * fy - s * fx
        mp = self.mass_properties
        return np.stack([bx, by, mp.com_x * by - mp.com_y * bx], axis=-1)

    def potential_energy(self, y: Array) -> Array:
        """m g h of the centre of mass on the slope (J), zero at the odom origin; shape (...)."""
        out = self.outputs(y)
        mp = self.mass_properties
        c, s = np.cos(out['psi']), np.sin(out['psi'])
        return self.slope.potential_energy(mp.mass, out['x'] + c * mp.com_x - s * mp.com_y,
                                           out['y'] + s * mp.com_x + c * mp.com_y)

    @abstractmethod
    def pack(self, state: VehicleState) -> Array:
        """The model's state vector for a vehicle state (wheel speeds follow the no-slip twist)."""

    @abstractmethod
    def derivative(self, y: Array, moments: Array) -> Array:
        """dy/dt for the wheel moments (N m) held, shapes (..., size) and (..., 4)."""

    @abstractmethod
    def outputs(self, y: Array) -> dict[str, Array]:
        """x, y, psi, vx, vy, wz (shape (...)) and wheel_angles, wheel_speeds (shape (..., 4))."""

    @abstractmethod
    def kinetic_energy(self, y: Array) -> Array:
        """The model's kinetic energy (J), shape (...)."""

    def multipliers(self, y: Array, moments: Array) -> Array | None:
        """Lagrange multipliers of the constraints, or None for models without them."""
        return None

    def to_state(self, t: float, y: Array) -> VehicleState:
        out = self.outputs(y)
        return VehicleState(t=t, x=float(out['x']), y=float(out['y']), psi=float(out['psi']),
                            vx=float(out['vx']), vy=float(out['vy']), wz=float(out['wz']),
                            wheel_angles=out['wheel_angles'], wheel_speeds=out['wheel_speeds'])

    def finish_step(self, y: Array) -> Array:
        """Hook applied after every integrator step (the multiplier model projects its velocities)."""
        return y

    def rk4_step(self, y: Array, moments: Array, dt: float) -> Array:
        """One classical Runge-Kutta step of dt with the moments held over the step."""
        f = self.derivative
        k1 = f(y, moments)
        k2 = f(y + 0.5 * dt * k1, moments)
        k3 = f(y + 0.5 * dt * k2, moments)
        k4 = f(y + dt * k3, moments)
        return self.finish_step(y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
