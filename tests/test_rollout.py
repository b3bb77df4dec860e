import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import disturbance as dist_mod
from aerojax import compensators, env, evaluate, rollout
from aerojax import reference as ref_mod


@pytest.mark.slow
def test_reference_derivatives_are_analytic():
    ref = ref_mod.Reference(amplitude=0.7, omega=0.9)
    t = jnp.linspace(0.0, 20.0, 7)
    a, a_dot, a_ddot = ref_mod.desired(ref, t)
    d1 = jax.vmap(jax.grad(lambda s: ref_mod.desired(ref, s)[0]))(t)
    d2 = jax.vmap(jax.grad(jax.grad(lambda s: ref_mod.desired(ref, s)[0])))(t)
    np.testing.assert_allclose(a_dot, d1, atol=1e-5)
    np.testing.assert_allclose(a_ddot, d2, atol=1e-5)


def test_reference_randomisation_stays_in_its_range():
    refs = jax.vmap(lambda k: ref_mod.sample_reference(k, 0.2))(jax.random.split(jax.random.PRNGKey(0), 500))
    a, w = np.asarray(refs.amplitude) / ref_mod.NOMINAL_AMPLITUDE, np.asarray(refs.omega) / ref_mod.NOMINAL_OMEGA
    for u in (a, w):
        assert u.min() >= 0.8 and u.max() <= 1.2 and u.std() > 0.1


def test_disturbance_formula_and_ranges():
    d = dist_mod.Disturbance(A_d=0.4, w_d=1.3)
    t = 2.1
    s, c = np.sin(1.3 * t), np.cos(1.3 * t)
    assert float(dist_mod.disturbance(d, t)) == pytest.approx(0.4 * (s + c + 0.2 * s * c), rel=1e-6)
    rng = dist_mod.DisturbanceRange()
    ds = jax.vmap(dist_mod.sample_disturbance)(jax.random.split(jax.random.PRNGKey(1), 300))
    assert rng.A_d_min <= float(ds.A_d.min()) and float(ds.A_d.max()) <= rng.A_d_max
    assert rng.w_d_min <= float(ds.w_d.min()) and float(ds.w_d.max()) <= rng.w_d_max


def test_reward_is_eq15_at_the_next_instant():
    r = env.reward(jnp.array([-2.0, 0.5]), jnp.array([0.1, 59.0]))
    np.testing.assert_allclose(r, [-2.0 * np.log(1.1), -0.5 * np.log(60.0)], rtol=1e-6)


def test_episode_has_600_steps_and_records_substeps():
    spec = env.EpisodeSpec()
    assert spec.steps == 600 and spec.plant_dt == pytest.approx(0.01)
    p = env.paper_params()
    tr = rollout.episode(p, env.init_state(p, jnp.array([0.7, 0.0])), lambda o, xi: 0.0, jnp.zeros(600),
                         record_substeps=True)
    assert tr.obs.shape == (600, 4) and tr.substates.shape == (600, 10, 2)
    np.testing.assert_allclose(tr.substates[-1, -1], tr.final)
    np.testing.assert_allclose(tr.obs[1:, :2], tr.substates[:-1, -1], rtol=1e-6)


@pytest.mark.slow
def test_vmapped_episodes_equal_episodes_one_by_one():
    spec = env.EpisodeSpec(duration=20.0)
    scn = env.paper_params(timing=spec)
    keys = jax.random.split(jax.random.PRNGKey(3), 5)
    x0s = jax.vmap(env.initial_state)(keys)
    noise = jax.random.normal(jax.random.PRNGKey(4), (5, spec.steps))

    def run(x0, xi):
        return rollout.episode(scn, env.init_state(scn, x0), lambda obs, z: 0.3 * jnp.tanh(obs[0]) + z, xi)

    batched = jax.jit(jax.vmap(run))(x0s, noise)
    single = jax.jit(run)
    for i in range(5):
        one = single(x0s[i], noise[i])
        np.testing.assert_allclose(batched.obs[i], one.obs, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(batched.voltage[i], one.voltage, rtol=1e-6, atol=1e-5)


@pytest.mark.slow
def test_simulate_compiles_once_for_new_inputs():
    cfg = evaluate.EvalConfig(runs=7)  # a batch size no other test uses
    scn = env.paper_params()
    before = evaluate.simulate._cache_size()
    outs = []
    for seed in (0, 1, 2):
        x0s, _, _ = evaluate.draw_conditions(evaluate.EvalConfig(runs=7, seed=seed))
        outs.append(evaluate.simulate(scn, x0s, None, None, compensators.zero_compensator, 10.0))
    assert evaluate.simulate._cache_size() == before + 1
    assert outs[0]["alpha"].shape == (7, 6001)
    assert not np.allclose(outs[0]["alpha"][:, 0], outs[1]["alpha"][:, 0])
