"""Fixed-step simulator of one vehicle: the building block of the sim node and the board emulator.

    sim = VehicleSimulator(VehicleParams(), model='suggested', dt=1e-3)
    state = sim.step([0.9, 0.9, 0.9, 0.9])   # one RK4 step of dt with the four wheel moments held

Models: ``suggested`` (fast Maggi form), ``suggested_kkt`` (multiplier form), ``approximation``
(sec. 3.4 as the thesis integrates it) and ``approximation_rotated``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .models import make_model
from .params import MassProperties, Slope, VehicleParams
from .state import VehicleState

__all__ = ['VehicleSimulator', 'VehicleState']


def _check_moments(torques: ArrayLike) -> np.ndarray:
    """The 4 moments as a fresh float array (a copy: the caller may change its own afterwards)."""
    values = np.array(torques, dtype=float).reshape(-1)
    if values.shape != (4,) or not np.isfinite(values).all():
        raise ValueError(f'torques must be 4 finite wheel moments (N m, FL FR RL RR), got {torques!r}')
    return values


class VehicleSimulator:
    """One vehicle advanced by classical RK4 steps of ``dt`` seconds."""

    def __init__(self, params: VehicleParams, model: str = 'suggested', dt: float = 1e-3,
                 initial_state: VehicleState | None = None, *,
                 mass_properties: MassProperties | None = None, slope: Slope | None = None) -> None:
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be a positive number of seconds, got {dt!r}')
        self.params = params
        self.model = make_model(params, model, mass_properties, slope)
        self.model_name = model
        self.dt = float(dt)
        self._initial = initial_state
        self.reset(initial_state)

    @property
    def state(self) -> VehicleState:
        """The current state (a fresh object; changing it does not change the simulation)."""
        return self.model.to_state(self._t, self._y)

    @property
    def mass_properties(self) -> MassProperties:
        return self.model.mass_properties

    def set_mass_properties(self, mass_properties: MassProperties) -> None:
        """New mass properties from the next step on (a rider got on or off); the state (base_link's
        pose and velocity, the wheel angles) stays what it is."""
        self.model = self.model.with_mass_properties(mass_properties)

    @property
    def lambdas(self) -> np.ndarray | None:
        """Constraint multipliers at the current state and the last moments (suggested_kkt only)."""
        return self.model.multipliers(self._y, self._last) if self.model.has_multipliers else None

    def reset(self, state: VehicleState | None = None) -> VehicleState:
        """Start again from ``state`` (default: the initial state given at construction, else rest)."""
        start = state if state is not None else (self._initial or VehicleState())
        if not isinstance(start, VehicleState):
            raise TypeError(f'state must be a VehicleState, got {type(start).__name__}')
        self._t0 = self._t = start.t
        self._y = self.model.pack(start)
        self._steps = 0
        self._last = np.zeros(4)
        return self.state

    def warm_up(self) -> None:
        """Run one step on a copy of the state and discard it: the first call of a compiled kernel
        compiles it (seconds without numba's cache, as in a fresh clone); do that before a node
        announces itself, not in its first tick. The simulation is unchanged."""
        self.model.rk4_step(self._y.copy(), np.zeros(4), self.dt)

    def step(self, torques: ArrayLike) -> VehicleState:
        """Advance one RK4 step of dt with the 4 wheel moments (N m) held; return the new state."""
        moments = _check_moments(torques)
        self._y = self.model.rk4_step(self._y, moments, self.dt)
        self._steps += 1
        self._t = self._t0 + self._steps * self.dt  # no drift from summing dt
        self._last = moments
        return self.state
