"""The voltage exact tracking needs (aerojax.feasibility), against closed forms, brute force over
time and the reference's spread, and the plant integrated by scipy under that voltage."""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, optimize

from aerojax import disturbance as dist_mod
from aerojax import env, feasibility, plant, run
from aerojax import reference as ref_mod

G = 9.81


def _coeffs(p):
    """omega0_sq (1/s^2) and b (rad/s^2 per V) from the parameters, Eq. (2), by hand."""
    return p.M_b * G * p.D_m / p.I_p, 2 * p.K_v * p.D_t / p.I_p


def _brute_peak(p, amplitude, omega, n=200_001):
    """max |V_ref| over one period, V_ref from numerically differentiated alpha_d (np.gradient)."""
    w0sq, b = _coeffs(p)
    t = np.linspace(0.0, 2 * np.pi / omega, n)
    a = amplitude * np.sin(omega * t)
    add = np.gradient(np.gradient(a, t), t)
    v = (add + w0sq * np.sin(a)) / b
    return np.max(np.abs(v[2:-2]))


def test_holding_pi_over_4_on_table_1_takes_37_5_volts():
    for p, volts in ((plant.true_plant(), 37.52), (plant.aero2_plant(), 10.69)):
        exact = p.M_b * G * p.D_m * np.sin(np.pi / 4) / (2 * p.K_v * p.D_t)
        assert feasibility.holding_voltage(p, np.pi / 4) == pytest.approx(exact, rel=1e-12)
        assert exact == pytest.approx(volts, abs=0.01)


@pytest.mark.parametrize("amplitude,omega", [(np.pi / 4, np.pi / 5), (1.2, 1.5), (0.3, 3.0), (2.5, 0.2)])
def test_peak_voltage_matches_brute_force_over_time(amplitude, omega):
    """At u = A (the nominal case) and at an interior critical point (A = 1.2, w = 1.5 on Table 1:
    cos u = w^2 / omega0_sq at u = 0.956 < A)."""
    for p in (plant.true_plant(), plant.aero2_plant()):
        assert feasibility.peak_voltage(p, amplitude, omega) == pytest.approx(_brute_peak(p, amplitude, omega),
                                                                              rel=1e-5)


def test_the_nominal_peak_on_table_1_in_closed_form():
    """Nominal alpha_d: cos u = w^2 / omega0_sq has no root below pi/4, so the peak is at
    alpha_d = pi/4: (omega0_sq sin(pi/4) - pi/4 (pi/5)^2) / b = 33.3 V."""
    p = plant.true_plant()
    w0sq, b = _coeffs(p)
    exact = (w0sq * np.sin(np.pi / 4) - np.pi / 4 * (np.pi / 5) ** 2) / b
    assert np.arccos((np.pi / 5) ** 2 / w0sq) > np.pi / 4
    assert feasibility.peak_voltage(p, np.pi / 4, np.pi / 5) == pytest.approx(exact, rel=1e-12)
    assert exact == pytest.approx(33.30, abs=0.01)


@pytest.mark.slow
def test_reference_voltage_makes_the_plant_follow_the_reference(x64):
    """scipy integrates Eq. (2) (written here by hand) under V_ref(t) from alpha_d's initial state:
    it stays on alpha_d, with and without an injected disturbance."""
    p = plant.true_plant()
    w0sq, b = _coeffs(p)
    ref = ref_mod.Reference(amplitude=0.6, omega=0.9)
    for dist in (None, dist_mod.Disturbance(A_d=0.4, w_d=1.3)):
        def rhs(t, x):
            v = float(feasibility.reference_voltage(p, ref, jnp.float64(t), dist))
            d = 0.0 if dist is None else dist.A_d * (np.sin(dist.w_d * t) + np.cos(dist.w_d * t)
                                                     + 0.2 * np.sin(dist.w_d * t) * np.cos(dist.w_d * t))
            return [x[1], -w0sq * np.sin(x[0]) + b * v + d]

        sol = integrate.solve_ivp(rhs, (0.0, 10.0), [0.0, 0.6 * 0.9], rtol=1e-10, atol=1e-12, dense_output=True)
        t = np.linspace(0.0, 10.0, 101)
        np.testing.assert_allclose(sol.sol(t)[0], 0.6 * np.sin(0.9 * t), atol=1e-6)


def test_the_worst_case_over_the_spread_is_a_corner():
    """Brute force over a grid of amplitudes and frequencies within +-20 % equals the closed form."""
    p, ref, spread = plant.true_plant(), ref_mod.Reference(), 0.2
    worst = feasibility.worst_peak_voltage(p, ref, spread)
    grid = max(_brute_peak(p, ref.amplitude * fa, ref.omega * fw, 20_001)
               for fa in np.linspace(0.8, 1.2, 9) for fw in np.linspace(0.8, 1.2, 9))
    assert worst == pytest.approx(grid, rel=1e-4)
    assert worst > feasibility.peak_voltage(p, ref.amplitude, ref.omega)


def test_the_disturbance_share():
    t = np.linspace(0.0, 2 * np.pi, 1_000_001)
    bracket = np.sin(t) + np.cos(t) + 0.2 * np.sin(t) * np.cos(t)
    assert feasibility.DISTURBANCE_PEAK == pytest.approx(np.max(np.abs(bracket)), rel=1e-10)
    p = plant.true_plant()
    b = _coeffs(p)[1]
    assert feasibility.disturbance_voltage(p, dist_mod.DisturbanceRange()) == pytest.approx(
        0.5 * (np.sqrt(2) + 0.1) / b, rel=1e-12)
    assert feasibility.disturbance_voltage(p, None) == 0.0


def test_verdicts_of_the_study_conditions():
    """Table 1's plant cannot follow the nominal reference at +-24 V or +-18 V; the AERO 2 preset can."""
    paper = env.paper_params()
    assert feasibility.assess(paper).feasible  # no limit: always
    for v_max in (24.0, 18.0):
        r = feasibility.assess(paper.replace(v_max=v_max))
        assert not r.feasible and r.peak_voltage == pytest.approx(33.30, abs=0.01)
        assert r.holding_voltage == pytest.approx(37.52, abs=0.01)
        a2 = feasibility.assess(env.build(run.TrainConfig(plant="aero2", v_max=v_max)), spread=0.0)
        assert a2.feasible and a2.peak_voltage == pytest.approx(6.41, abs=0.01)
    # env.build's training spread (+-20 %) is taken from the environment unless replaced
    built = env.build(run.TrainConfig(plant="aero2", v_max=18.0))
    assert feasibility.assess(built).peak_voltage == pytest.approx(
        feasibility.worst_peak_voltage(plant.aero2_plant(), ref_mod.Reference(), 0.2), rel=1e-12)
    # the disturbance adds its share; a margin can make a feasible condition infeasible
    with_d = feasibility.assess(built, spread=0.0, disturbance=dist_mod.DisturbanceRange())
    assert with_d.peak_voltage == pytest.approx(6.41 + with_d.disturbance_voltage, abs=0.01) and with_d.feasible
    assert not feasibility.assess(built, margin=12.0, spread=0.0).feasible
    doc = json.loads(json.dumps(with_d.to_dict()))
    assert doc["feasible"] is True and doc["v_max"] == 18.0 and set(doc) == {
        "peak_voltage", "holding_voltage", "disturbance_voltage", "v_max", "margin", "feasible"}
    with pytest.raises(ValueError, match="margin"):
        feasibility.assess(built, margin=-1.0)


def test_largest_amplitude_table_1_at_24_volts():
    """Closed form: with no interior critical point the peak is at u = A, so the limit solves
    omega0_sq sin A - A w^2 = 24 b (scipy's brentq); just inside it is feasible, just outside not."""
    p = plant.true_plant()
    w0sq, b = _coeffs(p)
    w = np.pi / 5
    exact = optimize.brentq(lambda a: w0sq * np.sin(a) - a * w * w - 24.0 * b, 0.0, 1.0, xtol=1e-14)
    a = feasibility.largest_amplitude(p, 24.0)
    assert a == pytest.approx(exact, abs=1e-9) and a == pytest.approx(0.5306, abs=1e-4)
    params = env.paper_params(v_max=24.0)
    assert feasibility.assess(params.replace(reference=ref_mod.Reference(amplitude=a - 1e-6))).feasible
    assert not feasibility.assess(params.replace(reference=ref_mod.Reference(amplitude=a + 1e-6))).feasible
    # with the spread and the disturbance the worst case stays at the limit
    rng = dist_mod.DisturbanceRange()
    a2 = feasibility.largest_amplitude(p, 24.0, spread=0.2, rng=rng)
    assert a2 < a
    assert feasibility.worst_peak_voltage(p, ref_mod.Reference(amplitude=a2), 0.2) + \
        feasibility.disturbance_voltage(p, rng) == pytest.approx(24.0, abs=1e-6)
    # none at all, and the cap
    assert math.isnan(feasibility.largest_amplitude(p, 5.0, rng=rng))
    assert feasibility.largest_amplitude(plant.aero2_plant(), 24.0, upper=1.1) == 1.1
