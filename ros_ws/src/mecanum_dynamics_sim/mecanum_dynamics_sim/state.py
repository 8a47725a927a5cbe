"""The vehicle state shared by every four-wheeled model, the stepper and the simulator."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


def _zeros4() -> NDArray[np.float64]:
    return np.zeros(4)


@dataclass
class VehicleState:
    """Pose of base_link in the world (odom) frame, body twist, wheel angles and speeds.

    t (s); x, y (m) and psi (rad, unwrapped) of base_link (the thesis's C, the chassis's centre of
    mass, with the default parameters); vx, vy (m/s) its velocity in the body frame (3.77) and wz
    (rad/s) the yaw rate, whatever the mass properties; wheel_angles (rad) and wheel_speeds (rad/s)
    in the order FL, FR, RL, RR (thesis wheels 1..4), positive driving the vehicle forward.
    """

    t: float = 0.0
    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0
    wheel_angles: NDArray[np.float64] = field(default_factory=_zeros4)
    wheel_speeds: NDArray[np.float64] = field(default_factory=_zeros4)

    def __post_init__(self) -> None:
        for name in ('t', 'x', 'y', 'psi', 'vx', 'vy', 'wz'):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise ValueError(f'VehicleState.{name} must be finite, got {value}')
            setattr(self, name, value)
        for name in ('wheel_angles', 'wheel_speeds'):
            array = np.array(getattr(self, name), dtype=float).reshape(-1)
            if array.shape != (4,) or not np.all(np.isfinite(array)):
                raise ValueError(f'VehicleState.{name} must be 4 finite numbers, got {array}')
            setattr(self, name, array)

    @classmethod
    def trusted(cls, t: float, x: float, y: float, psi: float, vx: float, vy: float, wz: float,
                wheel_angles: NDArray[np.float64], wheel_speeds: NDArray[np.float64]) -> VehicleState:
        """Build without validation, for values the integrators produced (the 1 kHz stepper path)."""
        obj = cls.__new__(cls)
        obj.__dict__.update(t=t, x=x, y=y, psi=psi, vx=vx, vy=vy, wz=wz, wheel_angles=wheel_angles,
                            wheel_speeds=wheel_speeds)
        return obj

    @property
    def twist(self) -> NDArray[np.float64]:
        """Body twist (vx, vy, wz)."""
        return np.array([self.vx, self.vy, self.wz])
