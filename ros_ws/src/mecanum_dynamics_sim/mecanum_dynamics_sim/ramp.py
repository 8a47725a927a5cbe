"""Standing and climbing on a ramp: which wheel moments hold the vehicle still, and can its motors climb?

The rollers turn freely, so nothing but the motors holds a Mecanum vehicle on a slope. At rest (and
in any steady straight climb: the Euler-Poincare term vanishes without yaw) the wheel moments must
cancel gravity's generalised force exactly; the least-norm moments doing so are the inverse dynamics
of the suggested model with zero acceleration (``InverseDynamics`` with the slope). They scale with
sin(angle), so the steepest slope the drives can hold follows from one of them. Climbing at full
duty: each motor turns at the speed at which it gives its holding moment (``MotorParams.steady_speed``),
the slowest wheel sets the pace (its PID holds the others back).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .inverse_dynamics import InverseDynamics
from .motor import MotorParams
from .params import Body, MassProperties, Slope, VehicleParams
from .state import VehicleState

THESIS_RAMP_DEG = 9.0       # sec. 5.2.7 and Fig. 5.5: the ramp of the motion-capture tests
THESIS_RIDER = Body(100.0)  # a 100 kg rider, centre at base_link's origin


def holding_moments(params: VehicleParams, slope: Slope, heading: float = 0.0,
                    mass_properties: MassProperties | None = None) -> NDArray[np.float64]:
    """Least-norm wheel moments (N m, FL FR RL RR) that hold the vehicle at rest on ``slope`` with
    its x axis ``heading`` rad from the uphill direction (0: facing uphill)."""
    state = VehicleState(psi=slope.direction + heading)
    return InverseDynamics(params, slope, mass_properties).moments(state, 0.0, 0.0, 0.0)


def steepest_holdable_deg(params: VehicleParams, motor: MotorParams, heading: float = 0.0) -> float:
    """The steepest slope (deg) whose holding moments stay within the motors' moment limit."""
    unit = Slope(math.asin(0.1))  # holding moments are proportional to sin(angle)
    peak_per_sine = float(np.max(np.abs(holding_moments(params, unit, heading)))) / 0.1
    if peak_per_sine <= motor.max_torque:
        return 90.0
    return math.degrees(math.asin(motor.max_torque / peak_per_sine))


@dataclass(frozen=True)
class HeadingCase:
    """Holding the vehicle with its x axis ``heading`` (rad) from uphill."""

    heading: float
    moments: NDArray[np.float64]
    held: bool                  # every |moment| within the motor limit
    climb_speed: float | None   # m/s straight uphill at full duty (None: the motors cannot)
    wheel_power: float | None   # W, the largest mechanical power of one wheel while climbing
    unlimited: HeadingCase | None = None  # the same without the current limit (up to stall)


def heading_case(params: VehicleParams, motor: MotorParams, slope: Slope, heading: float) -> HeadingCase:
    moments = holding_moments(params, slope, heading)
    held = bool(np.max(np.abs(moments)) <= motor.max_torque)
    if not held:
        stall = dataclasses.replace(motor, max_torque=motor.stall_torque)
        lifted = motor.max_torque < stall.max_torque
        unlimited = heading_case(params, stall, slope, heading) if lifted else None
        return HeadingCase(heading, moments, False, None, None, unlimited)
    # straight uphill climb: in body axes uphill is (cos h, -sin h); phid = J xi / R (rad/s per m/s)
    uphill = np.array([math.cos(heading), -math.sin(heading), 0.0])
    rates = params.geometry.jacobian @ uphill / params.wheel_radius
    # the moment's sign follows each wheel's sense of rotation; a wheel that does not turn limits nothing
    speeds = [motor.steady_speed(math.copysign(1.0, r), m) / r for r, m in zip(rates, moments, strict=True)
              if abs(r) > 1e-12]
    speed = max(0.0, min(speeds))
    return HeadingCase(heading, moments, True, speed, float(np.max(np.abs(moments * rates * speed))))


@dataclass(frozen=True)
class RampReport:
    """The moments that hold a vehicle on a ramp and whether its motors climb it, facing uphill and
    sideways."""

    slope_deg: float
    mass: float
    com: tuple[float, float]
    motor: MotorParams
    cases: tuple[HeadingCase, ...]
    steepest_deg: float

    def lines(self) -> list[str]:
        m = self.motor
        out = [f'{self.slope_deg:g} deg ramp, {self.mass:.1f} kg, centre of mass at '
               f'({self.com[0]:.3f}, {self.com[1]:.3f}) m in base_link; motors: limit {m.max_torque:g} N m, '
               f'no-load {m.no_load_speed:.2f} rad/s']
        for case in self.cases:
            moments = ', '.join(f'{v:+.3f}' for v in case.moments)
            verdict = (f'holds; climbs at {case.climb_speed:.3f} m/s at full duty, '
                       f'{case.wheel_power:.1f} W per wheel' if case.held
                       else f'cannot hold: needs {np.max(np.abs(case.moments)):.3f} N m '
                            f'> {m.max_torque:g} N m')
            free = case.unlimited
            if free is not None:
                verdict += (f' (without the limit: climbs at {free.climb_speed:.3f} m/s, '
                            f'{free.wheel_power:.1f} W per wheel)' if free.held else ' (nor at stall)')
            out.append(f'  heading {math.degrees(case.heading):+6.1f} deg from uphill: '
                       f'M = ({moments}) N m: {verdict}')
        out.append(f'  steepest slope it holds facing uphill: {self.steepest_deg:.2f} deg')
        return out


def ramp_report(params: VehicleParams, motor: MotorParams | None = None, slope_deg: float = THESIS_RAMP_DEG,
                headings_deg: tuple[float, ...] = (0.0, 90.0, 45.0)) -> RampReport:
    """Holding moments and climbing on a ``slope_deg`` ramp for these headings (deg from uphill)."""
    motor = motor if motor is not None else MotorParams()
    slope = Slope.degrees(slope_deg)
    mass = params.mass_properties
    cases = tuple(heading_case(params, motor, slope, math.radians(h)) for h in headings_deg)
    return RampReport(slope_deg, mass.mass, (mass.com_x, mass.com_y), motor, cases,
                      steepest_holdable_deg(params, motor))
