"""The wheel speed loops' gains scheduled by the payload (pure: no rclpy), one law for sim_node's
drives and for the board, to which driver_node sends them with SET_PID.

Per wheel the PI loop is J s^2 + (G_e + G_u kp) s + G_u ki with J = M r^2 / 4 + J1 (G_u = 3.6 N m
per duty, G_e = 0.29 N m s from the motor). The vehicle's own gains suit it empty: the vendor's are
damped 0.54 at 21 kg but only 0.23 with a 100 kg rider, whose start then passed its target by
20-33 mm/s (the integral carries the acceleration moment past it). RIDER_GAINS damp a rider's
inertia (1.1-1.3 at 60-120 kg) and reach the target from below, but the empty vehicle cannot take
their kp: its small yaw inertia per wheel makes one 10 ms period's step G_u kp T / J 2.6, past the
sampled loop's bound of 2, and it oscillates on turns. So the gains move linearly with the payload's
mass from the vehicle's own (none aboard) to RIDER_GAINS (from RIDER_GAINS_FROM on).
"""

from __future__ import annotations

import math

Gains = tuple[float, float, float]  # kp (duty per rad/s), ki (duty per rad), kd (duty s per rad)

RIDER_GAINS: Gains = (0.2, 0.8, 0.0)
RIDER_GAINS_FROM = 60.0  # kg of payload: from here on RIDER_GAINS


def payload_gains(empty: Gains, payload_mass: float) -> Gains:
    """The gains with ``payload_mass`` kg aboard: ``empty`` at none, RIDER_GAINS from
    RIDER_GAINS_FROM on, linear in between; ValueError on a negative or non-finite mass."""
    if not (math.isfinite(payload_mass) and payload_mass >= 0.0):
        raise ValueError(f'payload mass must be finite and non-negative, got {payload_mass!r}')
    share = min(1.0, payload_mass / RIDER_GAINS_FROM)
    kp, ki, kd = (a + share * (b - a) for a, b in zip(empty, RIDER_GAINS, strict=True))
    return kp, ki, kd
