"""The chapter-4 runs: every trajectory of Table 4.1 and the complex run of Fig. 4.19.

Moment patterns. Table 4.1 shows them as arrows; sec. 4.2.2 says "the driving moments must be
proportional to the rotation speeds of each wheel", so each pattern is the sign pattern of the
wheel speeds the roller constraints (3.81), (3.84), (3.87), (3.91) give for the wanted motion,
times the thesis's 0.9 N m, wheels [1, 2, 3, 4] = [FL, FR, RL, RR]:

- forward (vx > 0): R phid = (1, 1, 1, 1) vx; backward: the negative.
- left (vy > 0): R phid = (-1, 1, 1, -1) vy; right: the negative.
- forward-left (vx = vy): (0, 2, 2, 0) v, so only wheels 2 and 3 are driven; backward-right the
  negative; forward-right (vx = -vy): (2, 0, 0, 2) v, wheels 1 and 4; backward-left the negative.
- rotation about C (w > 0, counter-clockwise): (-(l + rho2), l + rho2, -(l + rho1), l + rho1) w.
- curve: Fig. 4.17's box, M = (0.90, 0.27, 0.90, 0.27) N m (left side stronger: a right turn).
- lateral arc: Fig. 4.18's box, M = (0.90, -0.90, 0, 0) N m (front axle only).
- complex run, sec. 4.3.2 / Fig. 4.19: M = (1, -0.8, -0.5, 1) N m.
- ramp: the forward pattern on the thesis's 9 deg ramp (sec. 5.2.7, Fig. 5.5), uphill along +x: the
  empty vehicle climbs; with a 100 kg rider the 0.9 N m drives cannot even hold it (``ramp``).

Every run ramps its moments linearly from 0 in 2 s and holds them (Fig. 4.1); the thesis's
figures speak of 8 s runs (Fig. 4.15, 4.16), the default duration here (the complex run: 5.5 s,
see COMPLEX_DURATION). The printed boxes of Figs. 4.17 and 4.18 are met at 6.745 s rather than
8 s (docs/models.md); ``mecanum_sim scenario ... --duration 6.745`` shows them.
"""

from __future__ import annotations

from dataclasses import dataclass

from .ramp import THESIS_RAMP_DEG

THESIS_MOMENT = 0.9       # N m, sec. 4.2.2 and Table 4.2
THESIS_RAMP_TIME = 2.0    # s, Fig. 4.1
THESIS_DURATION = 8.0     # s, Figs. 4.15 and 4.16
# The thesis does not print the complex run's duration. Its description (about 5 m towards -x, 3 m
# towards -y, 6 turns) fits 5.5 s: the suggested model gives x = -6.2 m, y = -3.4 m, 5.7 turns
# (at 5 s: -5.3 m, -3.6 m, 4.5 turns; no time fits all three numbers better).
COMPLEX_DURATION = 5.5    # s


@dataclass(frozen=True)
class Scenario:
    """One chapter-4 run: wheel moments [M1..M4] (N m) reached after the ramp and held."""

    name: str
    title: str
    moments: tuple[float, float, float, float]
    figure: str
    note: str = ''
    ramp_time: float = THESIS_RAMP_TIME
    duration: float = THESIS_DURATION
    slope_deg: float = 0.0        # inclined plane, rising towards +x of odom (the start heading)


def _pattern(*signs: float) -> tuple[float, float, float, float]:
    m = THESIS_MOMENT
    a, b, c, d = signs
    return (a * m, b * m, c * m, d * m)


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario('forward', 'Forward', _pattern(1, 1, 1, 1), 'Fig. 4.3'),
    Scenario('backward', 'Backward', _pattern(-1, -1, -1, -1), 'Fig. 4.4'),
    Scenario('left', 'Left', _pattern(-1, 1, 1, -1), 'Fig. 4.5',
             'rho_rear > rho_front: forward-left; rho_rear < rho_front: backward-left (sec. 4.3.1)'),
    Scenario('right', 'Right', _pattern(1, -1, -1, 1), 'Fig. 4.6'),
    Scenario('forward_left', 'Forward-left (diagonal)', _pattern(0, 1, 1, 0), 'Fig. 4.7'),
    Scenario('backward_left', 'Backward-left (diagonal)', _pattern(-1, 0, 0, -1), 'Fig. 4.8'),
    Scenario('forward_right', 'Forward-right (diagonal)', _pattern(1, 0, 0, 1), 'Fig. 4.9'),
    Scenario('backward_right', 'Backward-right (diagonal)', _pattern(0, -1, -1, 0), 'Fig. 4.10'),
    Scenario('curve', 'Curve', (0.9, 0.27, 0.9, 0.27), 'Figs. 4.12, 4.16, 4.17',
             'only the suggested model follows a curve (Table 4.1)'),
    Scenario('lateral_arc', 'Lateral arc (front axle only)', (0.9, -0.9, 0.0, 0.0), 'Figs. 4.13, 4.18',
             'only the suggested model follows a lateral arc (Table 4.1)'),
    Scenario('rotation', 'Rotation about C', _pattern(-1, 1, -1, 1), 'Fig. 4.11'),
    Scenario('complex', 'Complex run', (1.0, -0.8, -0.5, 1.0), 'Fig. 4.19',
             'thesis: about 5 m towards -x, 3 m towards -y and 6 turns', duration=COMPLEX_DURATION),
    Scenario('ramp', 'Forward up the 9 deg ramp', _pattern(1, 1, 1, 1), 'Fig. 5.5',
             'uphill along +x; 0.41 N m per wheel holds the empty vehicle', slope_deg=THESIS_RAMP_DEG),
)}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name`` (dashes and underscores alike); KeyError lists the choices."""
    key = name.strip().lower().replace('-', '_')
    try:
        return SCENARIOS[key]
    except KeyError:
        raise KeyError(f'unknown scenario {name!r}; choose one of: {", ".join(SCENARIOS)}') from None
