"""Pinned values: what this code computed on 2026-12-15 (Intel Xeon with AMX, jax 0.10.2), so a
change that moves every code path together (the key derivation, the initial gains, a reward unit,
a plant constant, the reference) fails here, where the determinism tests that compare two paths
of the same commit cannot see it.

The tolerances are float32 rounding across machines (another CPU's vector code, another XLA
fusion), orders of magnitude below what any of those changes moves: the first episode's return
moves by tens when a constant of the plant or the reward does. A deliberate change of the model
updates these numbers in the same commit, saying why.
"""

import jax
import numpy as np
import pytest

from aerojax import compensators, env, evaluate, grid, run, stopping, sweep


def test_initial_conditions_of_seed_0():
    x0 = jax.vmap(env.initial_state)(jax.random.split(jax.random.PRNGKey(0), 2))
    np.testing.assert_allclose(np.asarray(x0), [[0.6716306209564209, -0.07914192974567413],
                                                [0.8266746997833252, -0.08183281868696213]], rtol=0, atol=1e-6)


@pytest.mark.slow
def test_fl_alone_on_the_papers_set_up():
    cfg = evaluate.EvalConfig(runs=4)
    res = evaluate.evaluate(cfg, {"fl": (compensators.zero_compensator, None)}, evaluate.env_params(cfg))["fl"]
    np.testing.assert_allclose(res["rmse_steady"], [0.05999606102705002] * 4, rtol=1e-5)
    np.testing.assert_allclose(res["rms_voltage"], [22.41539764404297, 22.3902587890625, 22.4046630859375,
                                                    22.55245018005371], rtol=1e-5)


@pytest.mark.slow
def test_three_training_episodes_of_both_algorithms():
    # chunks of 10 (the results do not depend on the chunk: test_train), so test_train's program
    cfg = run.TrainConfig(episodes=3, chunk=10, eval_every=0, stop_return="discounted",
                            stop=stopping.StopRule(window=10, patience=10, delta=5.0, delta_mode="absolute"))
    runs = grid.grid(["baseline", "reinforce"], [1e-4], 1)
    st, prog, _ = sweep.run(cfg, runs, devices=2, host=sweep.HostConfig(progress=False))
    np.testing.assert_allclose(prog.history[:, :, 0],
                               [[-211.9697723388672, -221.41949462890625, -251.348388671875],
                                [-211.9697723388672, -221.4451904296875, -251.51943969726562]], rtol=1e-4)
    sums = [float(np.asarray(x)[0].astype(np.float64).sum()) for x in jax.tree.leaves(st.params["actor"])]
    np.testing.assert_allclose(sums, [-0.0010282879884471186, 4.03703796165064, 0.0004971754242433235,
                                      0.37679547659354284, -0.0012042428425047547, 7.167493041533817,
                                      -0.0001852449495345354, 0.008327076851855963, 5.264024730422534e-05],
                               rtol=1e-3, atol=1e-5)
