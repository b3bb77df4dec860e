"""FL with lambda retuned on the simulator: the `fl_lam` row's design rule (aerojax.compensators).

Rule (written before any evaluation): the best lambda of LAM_SWEEP, the smallest mean steady
RMSE (t >= STEADY_AFTER at the control instants) of FL alone over LAM_DESIGN_RUNS initial
conditions from rho_0 drawn with the design seed LAM_DESIGN_SEED, never the evaluation's; the
environment's plant, voltage limit and timing, the nominal reference, no injected disturbance;
among the lambdas whose mean RMS voltage stays within LAM_VOLTAGE_BUDGET (+10 %, about what the
learned compensator spends) of FL's at the environment's own lambda. Without that budget the rule
would take the largest lambda: lambda = 16 cuts the steady error to 2.4 mrad with an RMS voltage
of 311 V and peaks of 3,600 V (measured when this rule was set). The chosen lambda is applied by
baselines.SetLam.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from aerojax import env, metrics, rollout

LAM_SWEEP = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0)
"""The lambdas (1/s) the retuning rule tries."""
LAM_DESIGN_RUNS = 16
LAM_DESIGN_SEED = 2026
LAM_VOLTAGE_BUDGET = 1.1
"""The retuned lambda's mean RMS voltage may be at most this times FL's at the environment's lambda."""


def retuned_lam(params, lams=LAM_SWEEP, runs: int = LAM_DESIGN_RUNS, seed: int = LAM_DESIGN_SEED,
                budget: float = LAM_VOLTAGE_BUDGET) -> tuple[float, dict]:
    """The rule of the module docstring for an environment (env.EnvParams): (the chosen lambda,
    {lambda: {"steady_rmse" (rad), "rms_voltage" (V), "within_budget"}}) of FL alone over the
    design conditions; a diverging lambda scores inf. The environment's own lambda is always tried."""
    own = float(params.controller.lam)
    lams = tuple(sorted(set(map(float, lams)) | {own}))
    x0s = jax.vmap(env.initial_state)(jax.random.split(jax.random.PRNGKey(seed), runs))
    t = rollout.control_times(params.timing)
    zeros = jnp.zeros(params.timing.steps)

    def score(lam):
        p = params.replace(controller=params.controller.replace(lam=lam))

        def one(x0):
            traj = rollout.episode(p, env.init_state(p, x0), lambda obs, xi: jnp.zeros((), obs.dtype), zeros)
            return jnp.stack([metrics.steady_rmse(t, traj.obs[:, 0] - traj.obs[:, 2]),
                              jnp.sqrt(jnp.mean(traj.voltage ** 2))])
        return jnp.mean(jax.vmap(one)(x0s), axis=0)

    res = np.asarray(jax.jit(jax.vmap(score))(jnp.asarray(lams, jnp.float32)), np.float64)
    res = np.where(np.isfinite(res), res, np.inf)
    limit = budget * res[lams.index(own), 1]
    ok = res[:, 1] <= limit
    table = {lam: {"steady_rmse": float(r), "rms_voltage": float(v), "within_budget": bool(o)}
             for lam, (r, v), o in zip(lams, res, ok)}
    best = min((i for i in range(len(lams)) if ok[i]), key=lambda i: res[i, 0])
    return lams[best], table
