"""The board's plant: the dynamics package's DrivenVehicle (motors + vehicle model), driven by duty.

The only module of the emulator that imports mecanum_dynamics_sim (scipy, numba).
"""

from __future__ import annotations

from collections.abc import Mapping

from mecanum_dynamics_sim.drive import DrivenVehicle
from mecanum_dynamics_sim.vehicle_config import VEHICLE_DEFAULTS, vehicle_setup

VEHICLE_PARAMETERS = frozenset(VEHICLE_DEFAULTS)  # the names of sim_node's the board's vehicle takes


def make_vehicle(physics_dt: float = 1e-3, model: str = 'suggested',
                 parameters: Mapping[str, object] | None = None) -> DrivenVehicle:
    """The dynamics package's driven vehicle (motors + vehicle model), driven by the board's duty;
    ``parameters``: sim_node's vehicle parameters (geometry, masses, payload, losses, motor, slope;
    ValueError on a value out of range), the Table 4.2 vehicle where not given."""
    setup = vehicle_setup(parameters or {})
    vehicle = DrivenVehicle(vehicle=setup.vehicle, motor=setup.motor, model=model, physics_dt=physics_dt,
                            control_period=0.01, slope=setup.slope)
    vehicle.simulator.set_mass_properties(setup.loaded)
    vehicle.advance(0.02)  # compile/warm the model's fast path now, not on the first command
    vehicle.reset()
    return vehicle
