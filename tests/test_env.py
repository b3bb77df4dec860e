"""The functional environment: one step shared by the rollout, the trainer and Gymnasium."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import disturbance as dist_mod
from aerojax import env, networks, plant, rollout, run
from aerojax import reference as ref_mod


def _policy():
    cfg = run.TrainConfig()
    params = networks.init_params(jax.random.PRNGKey(5), cfg.net)["actor"]
    # a non-trivial compensator: the initial actor's mean is ~0, so scale its raw output up
    return lambda obs, xi: 3.0 * jnp.tanh(obs[0] - obs[2]) + networks.d_hat_train(cfg.net, params, obs, xi)


@pytest.mark.slow
@pytest.mark.parametrize("with_disturbance", [False, True])
def test_stepping_600_times_reproduces_the_rollout_bit_for_bit(with_disturbance):
    params = env.paper_params(ref_spread=0.2,
                              disturbance=dist_mod.DisturbanceRange() if with_disturbance else None)
    _, state0 = env.reset(jax.random.PRNGKey(11), params)
    xi = jax.random.normal(jax.random.PRNGKey(12), (params.timing.steps,))
    d_hat_fn = _policy()
    traj = jax.jit(lambda s, z: rollout.episode(params, s, d_hat_fn, z))(state0, xi)

    @jax.jit
    def one(state, xi_k):
        obs = env.observe(state)
        d_hat = d_hat_fn(obs, xi_k)
        obs_next, state, r, done, info = env.step(jax.random.PRNGKey(0), state, d_hat, params)
        return obs, obs_next, state, r, done, info

    observe = jax.jit(env.observe)
    state, rows, dones = state0, [], []
    for k in range(params.timing.steps):
        obs, obs_next, state, r, done, info = one(state, xi[k])
        rows.append(np.concatenate([np.asarray(obs), [info["d_hat"], info["voltage"], info["eta"], r]]))
        dones.append(bool(done))
        np.testing.assert_array_equal(obs_next, observe(state))  # the next step's s_k
    rows = np.stack(rows)
    for col, got in enumerate([traj.obs, traj.d_hat, traj.voltage, traj.eta_next, traj.reward]):
        want = rows[:, col:col + 4] if col == 0 else rows[:, 3 + col]
        np.testing.assert_array_equal(np.asarray(got), want)
    np.testing.assert_array_equal(np.asarray(traj.final), [state.alpha, state.alpha_dot])
    assert dones == [False] * (params.timing.steps - 1) + [True]  # the time limit, not divergence
    assert int(state.k) == 600 and float(state.t) == pytest.approx(60.0)


@pytest.mark.slow
def test_reset_draws_within_rho0_and_the_reference_spread():
    params = env.paper_params(ref_spread=0.2, disturbance=dist_mod.DisturbanceRange())
    obs, st = jax.vmap(lambda k: env.reset(k, params))(jax.random.split(jax.random.PRNGKey(0), 400))
    a0, w0 = np.asarray(st.alpha), np.asarray(st.alpha_dot)
    assert np.pi / 6 <= a0.min() and a0.max() <= np.pi / 3 and np.abs(w0).max() <= 0.1
    u = np.asarray(st.reference.amplitude) / ref_mod.NOMINAL_AMPLITUDE
    assert 0.8 <= u.min() and u.max() <= 1.2 and u.std() > 0.1
    assert 0.1 <= float(st.disturbance.A_d.min()) and float(st.disturbance.A_d.max()) <= 0.5
    np.testing.assert_array_equal(obs[:, 0], a0)
    assert np.all(np.asarray(st.k) == 0) and np.all(np.asarray(st.t) == 0)
    _, nominal = env.reset(jax.random.PRNGKey(0), env.paper_params())
    assert float(nominal.reference.amplitude) == pytest.approx(ref_mod.NOMINAL_AMPLITUDE)
    assert nominal.disturbance is None


def test_step_matches_the_control_law_and_the_reward_by_hand():
    """One step from a known state: V_m from Eq. (4), the state from RK4 under the held voltage,
    r from Eq. (15) at t_{k+1}."""
    params = env.paper_params()
    state = env.init_state(params, jnp.array([0.5, -0.2]), k=37)
    assert float(state.t) == pytest.approx(3.7)
    d_hat = 1.3
    _, new, r, done, info = env.step(jax.random.PRNGKey(0), state, d_hat, params)
    n, lam = plant.nominal_plant(), 3.0
    a_d, ad_d, add_d = (float(v) for v in ref_mod.desired(ref_mod.Reference(), 3.7))
    e, e_dot = 0.5 - a_d, -0.2 - ad_d
    v = (-float(plant.drift(n, 0.5)) - d_hat + add_d - lam * e_dot - lam * (e_dot + lam * e)) / float(plant.input_gain(n))
    assert float(info["voltage"]) == pytest.approx(v, rel=1e-5)
    x, _ = plant.hold_step(plant.true_plant(), (jnp.float32(0.5), jnp.float32(-0.2)), jnp.float32(3.7),
                           jnp.float32(v), lambda t: 0.0, 0.01, 10)
    np.testing.assert_allclose([new.alpha, new.alpha_dot], x, rtol=1e-5)
    a_d1, ad_d1, _ = (float(v) for v in ref_mod.desired(ref_mod.Reference(), 3.8))
    eta = (float(x[1]) - ad_d1) + lam * (float(x[0]) - a_d1)
    assert float(info["eta"]) == pytest.approx(eta, rel=1e-4)
    assert float(r) == pytest.approx(-abs(eta) * np.log(1 + 3.8), rel=1e-4)
    assert int(new.k) == 38 and not bool(done) and not bool(info["diverged"])


def test_divergence_is_done_and_flagged():
    params = env.paper_params(alpha_limit=0.3)
    state = env.init_state(params, jnp.array([0.29, 5.0]))
    _, new, _, done, info = env.step(jax.random.PRNGKey(0), state, 0.0, params)
    assert bool(done) and bool(info["diverged"]) and not bool(info["truncated"])


@pytest.mark.slow
def test_a_batch_of_different_plants_is_a_batched_params_pytree():
    params = env.paper_params()
    heavy = jax.tree.map(lambda a, b: jnp.stack([jnp.asarray(a), jnp.asarray(b)]), params,
                         params.replace(plant=params.plant.replace(M_b=2.0)))
    state = env.init_state(params, jnp.array([0.5, 0.0]))
    out = jax.vmap(lambda p: env.step(jax.random.PRNGKey(0), state, 0.0, p)[1].alpha_dot)(heavy)
    assert float(out[1]) < float(out[0])  # more weight, more gravity pulling the pitch down


def test_substep_reward_sums_eq15_over_the_rk4_substeps():
    """reward_rate = "substeps": r_k = sum_i -|eta(tau_i)| ln(1 + tau_i) over the 10 RK4 states of
    the period, tau_i = t_k + (i + 1) 0.01 s; the last term is the control-rate reward."""
    params = env.paper_params(reward_rate="substeps")
    state = env.init_state(params, jnp.array([0.6, 0.1]), k=12)
    _, new, r, _, info = env.step(jax.random.PRNGKey(0), state, 0.7, params, record_substeps=True)
    sub = np.asarray(info["substates"], np.float64)
    tau = 1.2 + 0.01 * np.arange(1, 11)
    ref = ref_mod.Reference()
    a_d = ref.amplitude * np.sin(ref.omega * tau)
    ad_d = ref.amplitude * ref.omega * np.cos(ref.omega * tau)
    eta = (sub[:, 1] - ad_d) + 3.0 * (sub[:, 0] - a_d)
    assert float(r) == pytest.approx(np.sum(-np.abs(eta) * np.log1p(tau)), rel=1e-5)
    _, _, r_control, _, _ = env.step(jax.random.PRNGKey(0), state, 0.7, env.paper_params())
    assert float(r_control) == pytest.approx(-abs(eta[-1]) * np.log1p(tau[-1]), rel=1e-5)
    np.testing.assert_array_equal([new.alpha, new.alpha_dot], np.asarray(info["substates"])[-1])
