"""Discrete-time margins of the sampled eta loop (aerojax.margins) against independent references:
scipy's zero-order hold and frequency responses, the Jacobian of the simulated closed loop,
eigenvalues at the critical gains and delays, the continuous-time limit, and the simulation of the
FL + PI rule under the filtered rate difference."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import signal

from aerojax import baselines, compensators, env, evaluate, margins, plant, sensors
from aerojax import reference as ref_mod

NOM, TRUE = plant.nominal_plant(), plant.true_plant()
DIFF = sensors.SensorModel(enabled=True, rate="difference")
OLD_PI = margins.PI(7.0, 25.0)
"""The pole-placement gains at 10 Hz, lam = 3: what the PI rule gave before it looked at its loop."""
COMPENSATORS = {"fl": None, "pi": OLD_PI, "eso": margins.ESO(5.0)}


def _loop(comp="fl", true=TRUE, sensor=None, alpha_op=0.0, dt=0.1, lam=3.0):
    c = COMPENSATORS[comp] if isinstance(comp, str) else comp
    return margins.sampled_loop(true, NOM, lam, dt, c, sensor, alpha_op)


def _rho(a):
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def _closed(loop, k=1.0, delay=0):
    """The closed loop u_k = k V_c,k-delay as one state matrix (a delay line of `delay` samples)."""
    n = loop.A.shape[0]
    if delay == 0:
        return loop.A + k * np.outer(loop.B, loop.C)
    m = np.zeros((n + delay, n + delay))
    m[:n, :n] = loop.A
    m[:n, n + delay - 1] = k * loop.B  # the plant gets the oldest command
    m[n, :n] = loop.C
    for i in range(1, delay):
        m[n + i, n + i - 1] = 1.0
    return m


@pytest.mark.parametrize("c", [4.9, -2.0, 0.0])
def test_the_hold_is_scipys_zero_order_hold(c):
    phi, gamma = margins.zoh(c, 0.12, 0.1)
    ad, bd, *_ = signal.cont2discrete((np.array([[0.0, 1.0], [-c, 0.0]]), np.array([[0.0], [0.12]]),
                                       np.eye(2), np.zeros((2, 1))), 0.1, method="zoh")
    np.testing.assert_allclose(phi, ad, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(gamma, bd[:, 0], rtol=1e-12, atol=1e-14)


def _step_fn(params, comp, design):
    """One control period of the simulated closed loop (env.step, the sensor, the compensator) as a
    map of the stacked state (alpha, alpha_dot[, the previous reading][, compensator state])."""
    def f(z):
        meas, i = None, 2
        if params.sensor is not None:  # the reading at t_k from the state there and the previous one
            prev = sensors.Reading(alpha=z[2], rate=z[3], key=jax.random.PRNGKey(0))
            meas, i = sensors.next_reading(params.sensor, prev, z[0], z[1], jnp.int32(1), 0.1), 4
        c = z[i:] if comp is None or z[i:].size > 1 else z[i]
        s = env.EnvState(alpha=z[0], alpha_dot=z[1], k=jnp.int32(1), t=jnp.float32(0.0),
                         reference=ref_mod.Reference(0.0, 0.0), measured=meas)
        obs = env.observe(s)
        d_hat = jnp.zeros((), z.dtype) if comp is None else comp.d_hat(design, obs, c)
        _, s2, _, _, info = env.step(jax.random.PRNGKey(0), s, d_hat, params)
        parts = [jnp.stack([s2.alpha, s2.alpha_dot])]
        if meas is not None:
            parts.append(jnp.stack([meas.alpha, meas.rate]))
        if comp is not None:
            parts.append(jnp.atleast_1d(comp.update(design, c, obs, info["voltage"])))
        return jnp.concatenate(parts)
    return f


@pytest.mark.parametrize("sensor", [None, sensors.SensorModel(enabled=True, rate="difference", counts_per_rev=0,
                                                              rate_noise=0.0)])
def test_the_loop_is_the_linearised_simulation(x64, sensor):
    """A + B C equals the Jacobian of one period of the simulated closed loop (RK4 substeps, the
    sensor's filtered difference without quantisation, the compensators of baselines) at the set
    point alpha = alpha_d = 0 on Table 1's plant: the RK4 step against the exact hold, ~1e-8."""
    params = env.paper_params(sensor=sensor)
    cases = [(None, None, None), (baselines.INTEGRAL_COMPENSATOR, baselines.IntegralAction(7.0, 25.0, 3.0), OLD_PI),
             (baselines.ESO_COMPENSATOR, baselines.eso_design(), margins.ESO(5.0))]
    for comp, design, spec in cases:
        loop = margins.sampled_loop(params.plant, NOM, 3.0, 0.1, spec, sensor)
        z0 = jnp.zeros(len(loop.states), jnp.float64)
        jac = np.asarray(jax.jit(jax.jacfwd(_step_fn(params, comp, design)))(z0))
        np.testing.assert_allclose(jac, loop.A + np.outer(loop.B, loop.C), atol=1e-7)


def _composed_response(theta, true, comp, sensor, alpha_op, dt=0.1, lam=3.0):
    """L(e^{j theta}) composed from transfer functions: scipy's discretised plant (u -> alpha,
    alpha_dot), the rate filter, and the compensator's z-domain equations solved per frequency."""
    m, mh = plant.model(true), plant.model(NOM)
    c, b = float(m.omega0_sq) * math.cos(alpha_op), float(m.b)
    ch, bh = float(mh.omega0_sq) * math.cos(alpha_op), float(mh.b)
    ad, bd, *_ = signal.cont2discrete((np.array([[0.0, 1.0], [-c, 0.0]]), np.array([[0.0], [b]]), np.eye(2),
                                       np.zeros((2, 1))), dt, method="zoh")
    pa = signal.dfreqresp(signal.dlti(ad, bd, [[1.0, 0.0]], [[0.0]], dt=dt), theta)[1]
    pw = signal.dfreqresp(signal.dlti(ad, bd, [[0.0, 1.0]], [[0.0]], dt=dt), theta)[1]
    z = np.exp(1j * theta)
    if sensor is not None:
        a = math.exp(-dt / sensor.rate_tau)
        rate = signal.dfreqresp(signal.dlti([(1 - a) / dt, -(1 - a) / dt], [1.0, -a], dt=dt), theta)[1] * pa
    else:
        rate = pw
    eta = rate + lam * pa
    base = ch * pa - lam * rate - lam * eta  # b_hat V_c before d_hat
    if comp is None:
        v = base / bh
    elif isinstance(comp, margins.PI):
        v = (base - (comp.k_p + comp.k_i * dt / (z - 1.0)) * eta) / bh
    else:  # ESO: (z - 1 + dt l1) W = dt (-ch alpha + bh V + D + l1 rate), (z - 1) D = dt l2 (rate - W)
        l1, l2 = 2 * comp.omega_o, comp.omega_o ** 2
        v = np.empty_like(z)
        for i in range(z.size):
            # unknowns (W, D, V): the observer's two equations and the law b_hat V = base - D
            mat = np.array([[z[i] - 1 + dt * l1, -dt, -dt * bh], [dt * l2, z[i] - 1, 0.0], [0.0, 1.0, bh]])
            rhs = np.array([dt * (-ch * pa[i] + l1 * rate[i]), dt * l2 * rate[i], base[i]])
            v[i] = np.linalg.solve(mat, rhs)[2]
    return -v


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")  # scipy's ss -> tf: leading zeros
@pytest.mark.parametrize("comp", ["fl", "pi", "eso"])
@pytest.mark.parametrize("sensor", [None, DIFF])
def test_the_frequency_response_matches_scipy(comp, sensor):
    """margins.frequency_response against (i) scipy.signal.dfreqresp of the same state-space loop and
    (ii) L composed from independent transfer functions, on the true plant at alpha_op = pi/4."""
    loop = _loop(comp, sensor=sensor, alpha_op=math.pi / 4)
    theta = np.linspace(0.03, math.pi, 157)
    ours = margins.frequency_response(loop, theta)
    ss = signal.dlti(loop.A, loop.B[:, None], -loop.C[None, :], [[0.0]], dt=loop.dt)
    tol = {"rtol": 1e-8, "atol": 1e-12 * np.abs(ours).max()}
    np.testing.assert_allclose(ours, signal.dfreqresp(ss, theta)[1], **tol)
    np.testing.assert_allclose(ours, _composed_response(theta, TRUE, COMPENSATORS[comp], sensor, math.pi / 4), **tol)


LOOPS = [(c, p, s) for c in ("fl", "pi", "eso") for p in (NOM, TRUE, plant.aero2_plant()) for s in (None, DIFF)]


@pytest.mark.parametrize("comp, true, sensor", LOOPS)
def test_the_gain_margins_are_where_the_closed_loop_reaches_the_unit_circle(comp, true, sensor):
    """At k_up (and k_low > 0) the spectral radius of A + k B C crosses 1: below it at k (1 -+ 1e-3)
    inside the stable interval, above it outside; the interval's stability matches `stable`."""
    loop = _loop(comp, true=true, sensor=sensor)
    m = margins.margins(loop)
    assert m.stable == (_rho(_closed(loop)) < 1.0)
    assert not math.isnan(m.k_up)
    if math.isfinite(m.k_up):
        assert _rho(_closed(loop, m.k_up * (1 - 1e-3))) < 1.0 < _rho(_closed(loop, m.k_up * (1 + 1e-3)))
        assert m.gain_margin_db == pytest.approx(20 * math.log10(m.k_up))
    if m.k_low > 0:
        assert _rho(_closed(loop, m.k_low * (1 + 1e-3))) < 1.0 < _rho(_closed(loop, m.k_low * (1 - 1e-3)))
    else:  # any reduction of the gain keeps it stable
        assert all(_rho(_closed(loop, k)) < 1.0 for k in (0.01, 0.1, 0.5) if k < m.k_up)


@pytest.mark.parametrize("comp, true, sensor", [x for x in LOOPS if not (x[0] == "pi" and x[2] is DIFF)])
def test_the_delay_margin_brackets_the_destabilising_integer_delay(comp, true, sensor):
    """A pure delay of floor(N) samples keeps the loop stable and ceil(N) destabilises it (N the delay
    margin in samples); at the gain crossover |L| = 1 and the phase margin is 180 deg + arg L."""
    loop = _loop(comp, true=true, sensor=sensor)
    m = margins.margins(loop)
    n = m.delay_margin_samples
    assert m.stable and 0 < n < 10 and abs(n - round(n)) > 0.02, n
    assert _rho(_closed(loop, delay=math.floor(n))) < 1.0 < _rho(_closed(loop, delay=math.ceil(n)))
    assert m.delay_margin_s == pytest.approx(n * loop.dt)
    l_c = margins.frequency_response(loop, m.gain_crossover * loop.dt)[0]
    assert abs(l_c) == pytest.approx(1.0, abs=1e-9)
    assert abs(m.phase_margin_deg) == pytest.approx(abs((math.degrees(np.angle(l_c)) + 360.0) % 360.0 - 180.0),
                                                    abs=1e-6)


def _continuous_margins(comp, lam=3.0):
    """Phase margin (deg), its crossover (rad/s) and delay margin (s) of the continuous loop on the
    nominal model at alpha = 0, from polynomial roots: L = N / D with D = s (s^2 + c),
    N = s (2 lam s + lam^2 - c) + (k_p s + k_i)(s + lam) (k = 0 for FL)."""
    c = float(plant.model(NOM).omega0_sq)
    kp, ki = (0.0, 0.0) if comp is None else (comp.k_p, comp.k_i)
    num = np.polyadd(np.polymul([1.0, 0.0], [2 * lam, lam * lam - c]), np.polymul([kp, ki], [1.0, lam]))
    den = np.polymul([1.0, 0.0], [1.0, 0.0, c])

    def at(w):
        return np.polyval(num, 1j * w) / np.polyval(den, 1j * w)

    def conj_poly(p):  # p(-s) as coefficients
        return p * (-1.0) ** np.arange(len(p) - 1, -1, -1)
    # |N(jw)|^2 - |D(jw)|^2 = 0: N(s) N(-s) - D(s) D(-s) at s = jw, a polynomial in s
    diff = np.polysub(np.polymul(num, conj_poly(num)), np.polymul(den, conj_poly(den)))
    ws = [r.imag for r in np.roots(diff) if abs(r.real) < 1e-7 * max(1, abs(r)) and r.imag > 0]
    out = []
    for w in ws:
        lag = (math.degrees(np.angle(at(w))) + 180.0) % 360.0
        out.append(((lag + 180.0) % 360.0 - 180.0, w, math.radians(lag) / w))
    pm, w, _ = min(out, key=lambda x: abs(x[0]))
    return pm, w, min(x[2] for x in out)


@pytest.mark.parametrize("comp", [None, OLD_PI])
def test_small_periods_approach_the_continuous_margins(comp):
    """As dt -> 0 the sampled loop's phase and delay margins approach the continuous loop's (the
    hold's lag omega dt / 2 vanishes: first order), and the upper gain margin grows like 1 / dt (the
    continuous loop has none)."""
    pm_c, w_c, dm_c = _continuous_margins(comp)
    errs, ups = [], []
    for dt in (2e-3, 1e-3):
        m = margins.margins(margins.sampled_loop(NOM, NOM, 3.0, dt, comp, None))
        assert m.stable and m.gain_crossover == pytest.approx(w_c, rel=1e-2)
        errs.append((abs(m.phase_margin_deg - pm_c), abs(m.delay_margin_s - dm_c)))
        ups.append(m.k_up)
    assert errs[1][0] < 0.5 and errs[1][1] < 2e-3  # degrees, s
    assert 1.6 < errs[0][0] / errs[1][0] < 2.4 and 1.6 < errs[0][1] / errs[1][1] < 2.4
    assert 1.8 < ups[1] / ups[0] < 2.2


def test_the_margins_predict_the_pi_instability_under_the_filtered_difference():
    """REPORT section 8: FL + PI (k_p = 7, k_i = 25) diverged to 0.468 rad and 319 V RMS under
    "sensor, difference", while FL, SMC and ESO stayed bounded. The sampled loop says why: with the
    rate filter the PI's loop is unstable (spectral radius > 1; on the nominal model the gain must
    come down by 4.6 dB), without it stable with the rule's 3 dB and 30 deg (with 6 dB on Table 1's
    plant); FL and ESO are stable with it."""
    for true in (NOM, TRUE):
        with_filter = margins.margins(_loop(OLD_PI, true=true, sensor=DIFF))
        assert not with_filter.stable and with_filter.spectral_radius > 1.0
        assert with_filter.delay_margin_samples == 0.0
    assert margins.margins(_loop(OLD_PI, true=NOM, sensor=DIFF)).gain_margin_db < -4.0
    for alpha_op in (0.0, math.pi / 4):
        without = margins.margins(_loop(OLD_PI, sensor=None, alpha_op=alpha_op))
        assert without.stable and without.gain_margin_db > 6.0 and without.phase_margin_deg > 30.0
        exact = margins.margins(_loop(OLD_PI, true=NOM, sensor=None, alpha_op=alpha_op))
        assert exact.stable and exact.gain_margin_db > 3.0 and exact.phase_margin_deg > 30.0
        for comp in ("fl", "eso"):
            assert margins.margins(_loop(comp, sensor=DIFF, alpha_op=alpha_op)).stable


def _env(**kw):
    return evaluate.env_params(evaluate.EvalConfig(**kw))


def test_the_pi_rule_keeps_the_nominal_gains_and_steps_down_under_the_filter():
    """Without a sensor model (and with a measured rate, on the AERO 2 preset, with an exact model)
    the first rung meets the margins: k_p = 7, k_i = 25 as before. With the filtered difference it
    does not, and the rule lowers p by 0.8 per step to the first rung that does: a stable loop
    (spectral radius < 1 at both operating points) with the stated margins, the rung above failing
    them."""
    exact = _env().replace(controller=_env().controller.replace(nominal=TRUE))
    for params in (_env(), _env(sensor=sensors.SensorModel(enabled=True)), _env(plant="aero2"), exact):
        pi = baselines.integral_for(params)
        assert (float(pi.k_p), float(pi.k_i), pi.ladder_steps, pi.margins_met) == (7.0, 25.0, 0, True)
    params = _env(sensor=DIFF)
    pi = baselines.integral_for(params)
    assert pi.margins_met and pi.ladder_steps > 0 and pi.p == pytest.approx(5.0 * 0.8 ** pi.ladder_steps)
    assert float(pi.k_p) == pytest.approx(max(2 * pi.p - 3.0, 0.0)) and float(pi.k_i) == pytest.approx(pi.p ** 2)

    def worst(p):
        ms = [margins.margins(_loop(margins.PI(max(2 * p - 3, 0.0), p * p), sensor=DIFF, alpha_op=a))
              for a in (0.0, math.pi / 4)]
        return (all(m.stable for m in ms), min(m.gain_margin_db for m in ms),
                max(m.gain_margin_low_db for m in ms), min(abs(m.phase_margin_deg) for m in ms),
                max(m.spectral_radius for m in ms))

    stable, gm, gm_low, pm, rho = worst(pi.p)
    assert stable and rho < 1.0 and gm >= 3.0 and gm_low <= -3.0 and pm >= 30.0
    stable, gm, gm_low, pm, _ = worst(pi.p / 0.8)
    assert not (stable and gm >= 3.0 and gm_low <= -3.0 and pm >= 30.0)


@pytest.mark.slow
def test_the_new_pi_rule_tracks_under_the_filtered_difference():
    """Simulated (2 runs, the paper's protocol with the AERO 2 encoder and the filtered difference):
    the new rule's PI stays bounded with a steady error below FL's and an RMS voltage of FL's order,
    where the old gains leave a large error and hundreds of volts."""
    cfg = evaluate.EvalConfig(runs=2, sensor=DIFF)
    params = evaluate.env_params(cfg)
    controllers, designs = compensators.build(["fl", "fl_int"], params)
    controllers["old"] = (baselines.INTEGRAL_COMPENSATOR, baselines.IntegralAction(7.0, 25.0, 3.0))
    res = evaluate.evaluate(cfg, controllers, params)
    new, fl, old = res["fl_int"], res["fl"], res["old"]
    assert np.all(np.isfinite(new["rmse_steady"])) and np.all(new["rmse_steady"] < 0.8 * fl["rmse_steady"])
    assert np.all(new["rms_voltage"] < 1.2 * fl["rms_voltage"])
    assert np.all(old["rmse_steady"] > 3 * new["rmse_steady"]) and np.all(old["rms_voltage"] > 100.0)
