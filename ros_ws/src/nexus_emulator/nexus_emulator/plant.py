"""The board's plant: the dynamics package's DrivenVehicle (motors + vehicle model), driven by duty.

The only module of the emulator that imports mecanum_dynamics_sim (scipy, numba).
"""

from __future__ import annotations

from mecanum_dynamics_sim.drive import DrivenVehicle
from mecanum_dynamics_sim.params import VehicleParams


def make_vehicle(physics_dt: float = 1e-3, model: str = 'suggested') -> DrivenVehicle:
    """The dynamics package's driven vehicle (motors + vehicle model), driven by the board's duty."""
    vehicle = DrivenVehicle(vehicle=VehicleParams(), model=model, physics_dt=physics_dt,
                            control_period=0.01)
    vehicle.advance(0.02)  # compile/warm the model's fast path now, not on the first command
    vehicle.reset()
    return vehicle

