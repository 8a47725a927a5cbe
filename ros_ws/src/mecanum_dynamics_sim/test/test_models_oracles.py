"""The thesis's closed forms as oracles for the constrained solve (suggested_kkt) and the Maggi form.

(3.139)-(3.151) with the multipliers, (3.168)-(3.170), (3.172)-(3.174), (4.1)-(4.3); and the
typos: (3.143) as printed (xd, yd where xdd, ydd belong) and (4.3)'s 4 J1/R^2 (should be 2 J1/R^2).
"""

from __future__ import annotations

import numpy as np
import pytest
from mecanum_dynamics_sim.params import VehicleParams
from mecanum_dynamics_sim.suggested import SuggestedModel
from mecanum_dynamics_sim.suggested_kkt import SuggestedKKTModel

RNG = np.random.default_rng(42)
SHIFTS = [(0.2, 0.2), (0.12, 0.28), (0.3, 0.1)]  # (rho_front, rho_rear)


def random_case(params: VehicleParams):
    """A world state on the constraints and random moments; returns (y_kkt, moments, psi, xd, yd, psid)."""
    psi, xd, yd, psid = RNG.uniform(-3, 3), RNG.uniform(-1, 1), RNG.uniform(-1, 1), RNG.uniform(-5, 5)
    moments = RNG.uniform(-1, 1, 4)
    model = SuggestedKKTModel(params)
    c, s = np.cos(psi), np.sin(psi)
    twist = np.array([c * xd + s * yd, -s * xd + c * yd, psid])
    phid = model.jacobian @ twist / params.wheel_radius
    y = np.concatenate([[0.0, 0.0, psi], np.zeros(4), [xd, yd, psid], phid])
    return y, moments, psi, xd, yd, psid


def thesis_168_170(p: VehicleParams, psi, xd, yd, psid, M):
    """The linear system (3.168)-(3.170) for (xdd, ydd, psidd), as printed."""
    m1, J1, R, l = p.m1, p.J1, p.wheel_radius, p.half_track
    r1, r2 = p.rho_rear, p.rho_front
    c, s = np.cos(psi), np.sin(psi)
    m = p.m0 + 4 * m1
    jc = p.J0 + 4 * p.J2 + 2 * m1 * (r1**2 + r2**2 + 2 * l**2)  # (3.171)
    k = 2 * m1 + 2 * J1 / R**2
    lhs = np.array([
        [m + 4 * J1 / R**2, 0.0, k * s * (r1 - r2)],
        [0.0, m + 4 * J1 / R**2, -k * c * (r1 - r2)],
        [k * s * (r1 - r2), -k * c * (r1 - r2), jc + 2 * J1 / R**2 * ((l + r2) ** 2 + (l + r1) ** 2)],
    ])
    rhs = np.array([
        -4 * J1 / R**2 * yd * psid - 2 * m1 * psid**2 * c * (r1 - r2)
        + (c + s) / R * (M[0] + M[3]) + (c - s) / R * (M[1] + M[2]),
        4 * J1 / R**2 * xd * psid - 2 * m1 * psid**2 * s * (r1 - r2)
        - (c - s) / R * (M[0] + M[3]) + (c + s) / R * (M[1] + M[2]),
        -2 * J1 / R**2 * xd * psid * c * (r1 - r2) - 2 * J1 / R**2 * yd * psid * s * (r1 - r2)
        + (l + r2) / R * (M[1] - M[0]) + (l + r1) / R * (M[3] - M[2]),
    ])
    return np.linalg.solve(lhs, rhs)


def thesis_41_43(p: VehicleParams, psi, xd, yd, psid, M, j1_factor=4.0):
    """The explicit form (4.1)-(4.3); j1_factor = 4 is the J as printed, 2 the corrected one."""
    m0, m1, J1, R, l = p.m0, p.m1, p.J1, p.wheel_radius, p.half_track
    r1, r2 = p.rho_rear, p.rho_front
    c, s = np.cos(psi), np.sin(psi)
    m = m0 + 4 * m1
    A = m * R**2 + 4 * J1
    B = m1 * R**2 + J1
    al = B / A
    J = (p.J0 + 4 * p.J2 + 2 * m1 * (r1**2 + r2**2 + 2 * l**2)
         + j1_factor * J1 / R**2 * ((l + r1) ** 2 + (l + r2) ** 2) - 4 * B / R**2 * al * (r1 - r2) ** 2)
    M1, M2, M3, M4 = M
    bracket = (l * (M2 - M1 + M4 - M3) + r2 * (M2 - M1) + r1 * (M4 - M3)
               - 2 * al * (r1 - r2) * (M1 - M2 - M3 + M4))
    xdd = (-2 * m1 * R**2 / A * (r1 - r2) * c * psid**2
           + 2 * J1 * m0 * al / (J * A) * (r1 - r2) ** 2 * np.sin(2 * psi) * xd * psid
           + 4 * J1 / A * (m0 * al / J * (r1 - r2) ** 2 * s**2 - 1) * yd * psid
           - 2 * al / (J * R) * (r1 - r2) * bracket * s
           + R / A * ((M1 + M2 + M3 + M4) * c + (M1 - M2 - M3 + M4) * s))
    ydd = (-2 * m1 * R**2 / A * (r1 - r2) * s * psid**2
           - 4 * J1 / A * (m0 * al / J * (r1 - r2) ** 2 * c**2 - 1) * xd * psid
           - 2 * J1 * m0 * al / (J * A) * (r1 - r2) ** 2 * np.sin(2 * psi) * yd * psid
           + 2 * al / (J * R) * (r1 - r2) * bracket * c
           + R / A * ((M1 + M2 + M3 + M4) * s - (M1 - M2 - M3 + M4) * c))
    psidd = (-2 * J1 * m0 / (J * A) * (r1 - r2) * (xd * c + yd * s) * psid + bracket / (J * R))
    return np.array([xdd, ydd, psidd])


@pytest.mark.parametrize(('front', 'rear'), SHIFTS)
def test_kkt_and_maggi_satisfy_3168_3170(front, rear):
    p = VehicleParams(rho_front=front, rho_rear=rear)
    kkt, maggi = SuggestedKKTModel(p), SuggestedModel(p)
    for _ in range(20):
        y, M, psi, xd, yd, psid = random_case(p)
        expected = thesis_168_170(p, psi, xd, yd, psid, M)
        qdd = kkt.derivative(y, M)[7:10]
        np.testing.assert_allclose(qdd, expected, rtol=1e-11, atol=1e-11)
        ym = np.concatenate([[0.0, 0.0, psi, xd, yd, psid], np.zeros(4)])
        np.testing.assert_allclose(maggi.derivative(ym, M)[3:6], expected, rtol=1e-11, atol=1e-11)


def test_symmetric_case_3172_3174():
    p = VehicleParams()
    kkt = SuggestedKKTModel(p)
    m, J1, R, l, rho = p.mass, p.J1, p.wheel_radius, p.half_track, p.rho_front
    jc = p.J0 + 4 * (p.J2 + p.m1 * (l**2 + rho**2))
    for _ in range(20):
        y, M, psi, xd, yd, psid = random_case(p)
        c, s = np.cos(psi), np.sin(psi)
        mm = m + 4 * J1 / R**2
        expected = np.array([
            (-4 * J1 / R**2 * yd * psid + (c + s) / R * (M[0] + M[3]) + (c - s) / R * (M[1] + M[2])) / mm,
            (4 * J1 / R**2 * xd * psid - (c - s) / R * (M[0] + M[3]) + (c + s) / R * (M[1] + M[2])) / mm,
            (l + rho) / R * (M[1] - M[0] + M[3] - M[2]) / (jc + 4 * J1 / R**2 * (l + rho) ** 2),
        ])
        np.testing.assert_allclose(kkt.derivative(y, M)[7:10], expected, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize(('front', 'rear'), SHIFTS)
def test_explicit_form_41_43_holds_with_2_j1_not_with_4_j1(front, rear):
    p = VehicleParams(rho_front=front, rho_rear=rear)
    kkt = SuggestedKKTModel(p)
    worst_printed = 0.0
    for _ in range(20):
        y, M, psi, xd, yd, psid = random_case(p)
        qdd = kkt.derivative(y, M)[7:10]
        np.testing.assert_allclose(thesis_41_43(p, psi, xd, yd, psid, M, j1_factor=2.0), qdd,
                                   rtol=1e-10, atol=1e-10)
        printed = thesis_41_43(p, psi, xd, yd, psid, M, j1_factor=4.0)
        worst_printed = max(worst_printed, abs(printed[2] - qdd[2]) / max(abs(qdd[2]), 1e-9))
    # the J printed under (4.3) (4 J1/R^2) gives a visibly different yaw acceleration
    assert worst_printed > 1e-2


def test_multiplier_equations_3139_3151_and_the_3143_typo():
    p = VehicleParams(rho_front=0.12, rho_rear=0.28)
    kkt = SuggestedKKTModel(p)
    m1, J1, R, l = p.m1, p.J1, p.wheel_radius, p.half_track
    r1, r2 = p.rho_rear, p.rho_front
    printed_off = 0.0
    for _ in range(20):
        y, M, psi, xd, yd, psid = random_case(p)
        c, s = np.cos(psi), np.sin(psi)
        qdd = kkt.derivative(y, M)[7:]
        lam = kkt.multipliers(y, M)
        xdd, ydd, psidd = qdd[:3]
        m = p.m0 + 4 * m1
        # (3.139), (3.141)
        lhs139 = m * xdd + 2 * m1 * psidd * (r1 - r2) * s + 2 * m1 * psid**2 * (r1 - r2) * c
        rhs139 = -lam[0] * (c + s) + lam[1] * (c - s) + lam[2] * (c - s) + lam[3] * (c + s)
        assert lhs139 == pytest.approx(rhs139, abs=1e-10)
        lhs141 = m * ydd + 2 * m1 * psidd * (r2 - r1) * c - 2 * m1 * psid**2 * (r2 - r1) * s
        rhs141 = lam[0] * (c - s) + lam[1] * (c + s) + lam[2] * (c + s) + lam[3] * (s - c)
        assert lhs141 == pytest.approx(rhs141, abs=1e-10)
        # (3.143) with xdd, ydd (as the derivation (3.110) gives) ...
        jc = p.yaw_inertia
        rhs143 = lam[0] * (l + r2) + lam[1] * (l + r2) - lam[2] * (l + r1) + lam[3] * (l + r1)
        lhs143 = jc * psidd + 2 * m1 * xdd * (r1 - r2) * s + 2 * m1 * ydd * (r2 - r1) * c
        assert lhs143 == pytest.approx(rhs143, abs=1e-10)
        # ... but not as printed, with xd, yd
        printed = jc * psidd + 2 * m1 * xd * (r1 - r2) * s + 2 * m1 * yd * (r2 - r1) * c
        printed_off = max(printed_off, abs(printed - rhs143))
        # (3.145), (3.147), (3.149), (3.151)
        phidd = qdd[3:]
        np.testing.assert_allclose(J1 * phidd, M + np.array([1, -1, -1, -1]) * lam * R, atol=1e-12)
    assert printed_off > 1e-3


def test_kinetic_energy_3102_equals_the_sum_over_the_bodies():
    """(3.102) against chassis + four wheels from (3.97)-(3.100), and the Maggi form's 1/2 xi^T Mt xi."""
    p = VehicleParams(rho_front=0.12, rho_rear=0.28)
    kkt, maggi = SuggestedKKTModel(p), SuggestedModel(p)
    l, r1, r2 = p.half_track, p.rho_rear, p.rho_front
    for _ in range(10):
        y, _, psi, xd, yd, psid = random_case(p)
        c, s = np.cos(psi), np.sin(psi)
        wheels = [  # (3.97)-(3.100)
            (xd - r2 * psid * s - l * psid * c, yd + r2 * psid * c - l * psid * s),
            (xd - r2 * psid * s + l * psid * c, yd + r2 * psid * c + l * psid * s),
            (xd + r1 * psid * s - l * psid * c, yd - r1 * psid * c - l * psid * s),
            (xd + r1 * psid * s + l * psid * c, yd - r1 * psid * c + l * psid * s),
        ]
        phid = y[10:14]
        energy = (0.5 * p.m0 * (xd**2 + yd**2) + 0.5 * p.J0 * psid**2
                  + sum(0.5 * p.m1 * (u**2 + v**2) for u, v in wheels)
                  + 0.5 * p.J1 * np.sum(phid**2) + 4 * 0.5 * p.J2 * psid**2)   # (3.95), (3.96)
        assert float(kkt.kinetic_energy(y)) == pytest.approx(energy, rel=1e-12)
        ym = np.concatenate([[0.0, 0.0, psi, xd, yd, psid], np.zeros(4)])
        assert float(maggi.kinetic_energy(ym)) == pytest.approx(energy, rel=1e-12)
