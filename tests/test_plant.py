import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aerojax import plant


def test_table1_in_si_units():
    p, n = plant.true_plant(), plant.nominal_plant()
    # b = 2 K_v D_t / I_p with K_v in N/V and D_t in m (Table 1 gives mN/V and mm).
    assert float(plant.input_gain(p)) == pytest.approx(2 * 5e-3 * 0.158 / 2.15e-2)
    assert float(plant.input_gain(n)) == pytest.approx(2 * 3e-3 * 0.200 / 1e-2)
    # f(pi/2) = -M_b g D_m / I_p
    assert float(plant.drift(p, jnp.pi / 2)) == pytest.approx(-1.075 * 9.81 * 7.95e-3 / 2.15e-2, rel=1e-6)
    assert float(plant.drift(n, jnp.pi / 2)) == pytest.approx(-1.0 * 9.81 * 5e-3 / 1e-2, rel=1e-6)


def _forced(t, x, p):
    """A forced, time-varying test problem built from the plant's own vector field."""
    return plant.vector_field(p, x, 5.0 * jnp.cos(t), 0.3 * jnp.sin(2.0 * t))


def _integrate(dt, t_end, x0, p):
    n = int(round(t_end / dt))
    step = jax.jit(lambda t, x: plant.rk4_step(lambda tau, y: _forced(tau, y, p), t, x, dt))
    x = jnp.asarray(x0)
    for i in range(n):
        x = step(i * dt, x)
    return np.asarray(x)


def test_rk4_is_fourth_order(x64):
    p = plant.true_plant()
    x0 = np.array([1.0, -0.5])
    t_end = 4.0

    def rhs(t, x):
        v, d = 5.0 * math.cos(t), 0.3 * math.sin(2.0 * t)
        f = -p.M_b * p.g * p.D_m * math.sin(x[0]) / p.I_p
        return [x[1], f + 2 * p.K_v * p.D_t / p.I_p * v + d]

    ref = solve_ivp(rhs, (0.0, t_end), x0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    dts = np.array([0.2, 0.1, 0.05, 0.025])
    errs = np.array([np.max(np.abs(_integrate(dt, t_end, x0, p) - ref)) for dt in dts])
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 3.7 < slope < 4.3, (slope, errs)
    assert errs[-1] < 1e-6  # a 4th-order error constant of O(1e-2) at this forcing


def _free_pendulum(x0, dt, t_end, p):
    """Zero voltage, no disturbance, via hold_step exactly as episodes use it."""
    substeps = 10
    n = int(round(t_end / (dt * substeps)))

    def body(x, k):
        x_next, sub = plant.hold_step(p, x, k * dt * substeps, 0.0, lambda t: 0.0, dt, substeps, record=True)
        return x_next, sub

    x0 = jnp.asarray(x0)
    _, subs = jax.lax.scan(body, (x0[0], x0[1]), jnp.arange(n))
    return np.concatenate([np.asarray(x0)[None], np.asarray(subs).reshape(-1, 2)])


@pytest.mark.slow
def test_unforced_energy_is_conserved_to_rk4_accuracy(x64):
    p = plant.true_plant()
    x0 = jnp.array([1.0, 0.3])
    drift = {}
    for dt in (0.02, 0.01):
        xs = _free_pendulum(x0, dt, 60.0, p)
        e = np.asarray(jax.vmap(lambda x: plant.energy(p, x))(jnp.asarray(xs)))
        drift[dt] = np.max(np.abs(e - e[0])) / e[0]
    assert drift[0.01] < 1e-7, drift
    # the energy error of RK4 falls like dt^4: halving dt divides it by about 16
    assert 8.0 < drift[0.02] / drift[0.01] < 32.0, drift


def test_small_angle_motion_matches_the_linear_pendulum(x64):
    p = plant.true_plant()
    a0 = 1e-2
    xs = _free_pendulum(jnp.array([a0, 0.0]), 0.01, 60.0, p)
    t = np.arange(xs.shape[0]) * 0.01
    w0 = math.sqrt(p.M_b * p.g * p.D_m / p.I_p)
    analytic = a0 * np.cos(w0 * t)
    # the amplitude-dependent frequency shift (a0^2/16) accrues about 1e-5 rad of phase error here
    assert np.max(np.abs(xs[:, 0] - analytic)) < 1e-3 * a0


@pytest.mark.slow
@pytest.mark.parametrize("substeps", [10, 20])
def test_scanned_hold_step_is_the_unrolled_one(substeps):
    """The evaluation's recorded interval (a scan over the substeps) integrates the same RK4 steps at
    the same times as the training's unrolled loop: with a fast time-varying d_ext (where a wrong
    substep time would show), the recorded states and the end state agree to float32 rounding
    (each is within about 5e-6 of a float64 integration here; a substep shifted by dt is 1e-4 off)."""
    p = plant.true_plant()
    dt = 0.01

    def d_ext(tau):
        return 30.0 * jnp.sin(40.0 * tau)

    x = (jnp.float32(0.4), jnp.float32(-0.3))
    t = jnp.float32(3.7)
    ends, recs = [], []
    for scan in (False, True):
        end, rec = jax.jit(lambda x, t, s=scan: plant.hold_step(p, x, t, 2.0, d_ext, dt, substeps, record=True,
                                                                scan=s))(x, t)
        ends.append(np.asarray(jnp.stack(end)))
        recs.append(np.asarray(rec))
    assert recs[1].shape == (substeps, 2)
    np.testing.assert_allclose(recs[1], recs[0], rtol=0, atol=2e-5)
    np.testing.assert_array_equal(ends[1], recs[1][-1])
    np.testing.assert_allclose(ends[1], ends[0], rtol=0, atol=2e-5)
    shifted, _ = plant.hold_step(p, x, t + dt, 2.0, d_ext, dt, substeps, record=True, scan=True)
    assert np.max(np.abs(np.asarray(jnp.stack(shifted)) - ends[0])) > 1e-4  # the times matter here
