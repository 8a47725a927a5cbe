"""DC motor electro-mechanical model of one wheel drive (the thesis's sec. 4.4 and 6.2 recommendation).

Model (per wheel, armature inductance neglected: its time constant L/R_a is far below the 1 ms
physics step, so the current follows the voltage at once)::

    u      = duty * V                          PWM duty in [-1, 1] times the supply voltage
    omega_m = N * omega_w                      motor shaft speed from the wheel speed, gear N:1
    i      = (u - k_e * omega_m) / R_a          armature current (back-EMF k_e)
    M      = eta * N * k_t * i                 moment on the wheel after the gearbox (efficiency eta)
    M      clamped to [-max_torque, max_torque] (the driver's current limit)

Derivation of the defaults (Table 4.2: 12 V, 17 W max, 120 rpm max; gear 64:1 of the Nexus kit;
sec. 4.4: rpm = 60/(2 pi) * eta P / M, "around 90 rev/min" at the largest moment 0.9 N m):

1. No-load speed 120 rpm at the wheel, omega_0 = 4 pi rad/s, at 12 V:
   k_e = V / (N omega_0) = 12 / (64 * 4 pi) = 0.014921 V s/rad, and k_t = k_e (SI units).
2. "Max. power 17 W" is the largest mechanical power of the motor, reached at half the no-load
   speed and half the stall torque: P_max = V^2 / (4 R_a), so R_a = V^2 / (4 P_max) = 2.1176 Ohm.
3. Sec. 4.4 relation at the thesis's largest moment M = 0.9 N m with the driving electric power
   P = 17 W: the electric power is P = V i = M omega_0 / eta (from the torque and current equations),
   so the gear efficiency is eta = M omega_0 / P = 0.9 * 4 pi / 17 = 0.6653.
   Check (it is not fitted): the speed at 0.9 N m is then
   omega = omega_0 - R_a M / (eta N^2 k_t k_e) = omega_0 (1 - R_a P / V^2) = 3/4 omega_0 = 90 rpm,
   which is the "around 90 rev/min" the thesis measured (Fig. 4.21); and the overall efficiency of
   the sec. 4.4 relation, M omega / P = 0.9 * 3 pi / 17 = 0.499, is eta times omega / omega_0.
4. Stall moment at the wheel eta N k_t V / R_a = 3.60 N m; the thesis recommends staying within
   0..0.9 N m to keep the current low (sec. 4.4), so the driver's current limit defaults to the
   moment 0.9 N m (``max_torque``; raise it for the complex run's 1 N m).

The gearbox efficiency multiplies the moment in both directions of power flow (a constant-eta
model; a real gearbox is less efficient when back-driven). ``rotor_inertia`` (kg m^2, motor side,
0 by default as in the thesis) enters the wheel's spin inertia as N^2 J_r: see
``reflected_inertia``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_kinematics.limits import CurrentLimit

RPM = 2.0 * math.pi / 60.0  # rad/s per rev/min


def _positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    number = float(value)
    if not math.isfinite(number) or number < 0.0 or (number == 0.0 and not allow_zero):
        need = 'non-negative' if allow_zero else 'positive'
        raise ValueError(f'{name} must be finite and {need}, got {value!r}')
    return number


@dataclass(frozen=True)
class MotorParams:
    """One wheel drive: DC motor, gearbox and driver. Defaults: see the module docstring."""

    voltage: float = 12.0                      # V, supply (Table 4.2)
    resistance: float = 12.0 ** 2 / (4 * 17.0)  # R_a, Ohm: P_max = V^2 / (4 R_a) = 17 W
    torque_constant: float = 12.0 / (64 * 120 * RPM)     # k_t, N m/A (motor side)
    back_emf_constant: float = 12.0 / (64 * 120 * RPM)   # k_e, V s/rad (motor side)
    gear_ratio: float = 64.0                   # N (motor turns per wheel turn)
    efficiency: float = 0.9 * 120 * RPM / 17.0  # eta of the gearbox, sec. 4.4 relation at 0.9 N m
    max_torque: float = 0.9                    # N m at the wheel: driver current limit
    rotor_inertia: float = 0.0                 # J_r, kg m^2 (motor side); 0 = the thesis's model

    def __post_init__(self) -> None:
        for name in ('voltage', 'resistance', 'torque_constant', 'back_emf_constant', 'gear_ratio',
                     'efficiency', 'max_torque'):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        object.__setattr__(self, 'rotor_inertia', _positive('rotor_inertia', self.rotor_inertia,
                                                            allow_zero=True))
        if self.efficiency > 1.0:
            raise ValueError(f'efficiency must lie in (0, 1], got {self.efficiency}')

    @classmethod
    def from_ratings(cls, voltage: float = 12.0, max_power: float = 17.0, no_load_rpm: float = 120.0,
                     gear_ratio: float = 64.0, rated_torque: float = 0.9,
                     max_torque: float | None = None) -> MotorParams:
        """Constants from the data-sheet ratings, as derived in the module docstring (steps 1-3).

        ``no_load_rpm`` is at the wheel; ``rated_torque`` (N m at the wheel) is the moment at which
        the electric power equals ``max_power`` (the sec. 4.4 relation)."""
        omega_0 = _positive('no_load_rpm', no_load_rpm) * RPM
        constant = _positive('voltage', voltage) / (_positive('gear_ratio', gear_ratio) * omega_0)
        efficiency = _positive('rated_torque', rated_torque) * omega_0 / _positive('max_power', max_power)
        return cls(voltage=voltage, resistance=voltage ** 2 / (4.0 * max_power),
                   torque_constant=constant, back_emf_constant=constant, gear_ratio=gear_ratio,
                   efficiency=efficiency, max_torque=rated_torque if max_torque is None else max_torque)

    def with_wheel_constants(self, stall_torque: float, damping: float) -> MotorParams:
        """This drive with the wheel-side constants an identification measures: the moment at full
        duty and standstill G_u (``stall_torque``, N m) and the back-EMF damping G_e (``damping``,
        N m s/rad). M = G_u duty - G_e omega before the current limit; voltage, gear, k_t and eta are
        kept, the resistance and k_e are what give these two."""
        resistance = (self.efficiency * self.gear_ratio * self.torque_constant * self.voltage
                      / _positive('stall_torque', stall_torque))
        back_emf = (_positive('damping', damping) * resistance
                    / (self.efficiency * self.gear_ratio ** 2 * self.torque_constant))
        return replace(self, resistance=resistance, back_emf_constant=back_emf)

    @property
    def no_load_speed(self) -> float:
        """Wheel speed (rad/s) at full voltage and no load: V / (N k_e)."""
        return self.voltage / (self.gear_ratio * self.back_emf_constant)

    @property
    def stall_torque(self) -> float:
        """Wheel moment (N m) at full voltage and standstill, without the current limit."""
        return self.efficiency * self.gear_ratio * self.torque_constant * self.voltage / self.resistance

    @property
    def damping(self) -> float:
        """Back-EMF damping seen at the wheel, dM/d(omega_w) = -eta N^2 k_t k_e / R_a (N m s/rad)."""
        return (self.efficiency * self.gear_ratio ** 2 * self.torque_constant * self.back_emf_constant
                / self.resistance)

    @property
    def current_limit(self) -> CurrentLimit:
        """G_u, G_e and the moment limit: what a speed loop needs to keep within the current limit."""
        return CurrentLimit(self.stall_torque, self.damping, self.max_torque)

    @property
    def reflected_inertia(self) -> float:
        """Rotor inertia seen at the wheel, N^2 J_r (kg m^2): add it to the wheel's J1."""
        return self.gear_ratio ** 2 * self.rotor_inertia

    def current(self, duty: ArrayLike, wheel_speed: ArrayLike) -> NDArray[np.float64]:
        """Armature current (A) before the current limit; duty is clipped to [-1, 1]."""
        volts = np.clip(np.asarray(duty, dtype=float), -1.0, 1.0) * self.voltage
        back_emf = self.back_emf_constant * self.gear_ratio * np.asarray(wheel_speed, dtype=float)
        return (volts - back_emf) / self.resistance

    def torque(self, duty: ArrayLike, wheel_speed: ArrayLike) -> NDArray[np.float64]:
        """Wheel moment (N m) for a PWM duty in [-1, 1] at a wheel speed (rad/s), current-limited."""
        gain = self.efficiency * self.gear_ratio * self.torque_constant
        unlimited = gain * self.current(duty, wheel_speed)
        return np.clip(unlimited, -self.max_torque, self.max_torque)

    def torque_floats(self, duty: list[float], wheel_speed: list[float]) -> list[float]:
        """``torque`` on plain floats (the simulator's per-step path: numpy costs more than the
        arithmetic for four wheels). Same formula, same clipping."""
        gain = self.efficiency * self.gear_ratio * self.torque_constant / self.resistance
        emf = self.back_emf_constant * self.gear_ratio
        volts, limit = self.voltage, self.max_torque
        return [min(max(gain * (min(max(d, -1.0), 1.0) * volts - emf * w), -limit), limit)
                for d, w in zip(duty, wheel_speed, strict=True)]

    def duty_for(self, torque: ArrayLike, wheel_speed: ArrayLike) -> NDArray[np.float64]:
        """The duty (clipped to [-1, 1]) at which the motor gives ``torque`` (N m) at ``wheel_speed``
        (rad/s): (M + G_e omega) / G_u, the inverse of ``torque`` within the current limit."""
        moment = np.asarray(torque, dtype=float) + self.damping * np.asarray(wheel_speed, dtype=float)
        return np.clip(moment / self.stall_torque, -1.0, 1.0)

    def steady_speed(self, duty: float, torque: float) -> float:
        """Wheel speed (rad/s) at which the motor gives ``torque`` (N m) at ``duty`` (no current limit)."""
        return (float(np.clip(duty, -1.0, 1.0)) * self.no_load_speed - torque / self.damping)

    def electric_power(self, duty: ArrayLike, wheel_speed: ArrayLike) -> NDArray[np.float64]:
        """Electric power drawn (W): u * i, with the current limit applied."""
        limited = self.torque(duty, wheel_speed) / (self.efficiency * self.gear_ratio * self.torque_constant)
        return np.clip(np.asarray(duty, dtype=float), -1.0, 1.0) * self.voltage * limited
