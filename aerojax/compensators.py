"""The controller registry of the evaluation: every compensator the law (4) can use, built for one
environment (an env.EnvParams from env.build), so the classical designs follow the episode's plant,
lambda, control period and voltage limit.

    controllers, designs = compensators.build(["fl", "fl_smc", "fl_eso"], params)
    results = evaluate.evaluate(cfg, controllers, params)

| name | d_hat in (4) |
|---|---|
| fl | 0: feedback linearisation alone |
| fl_rl | mu_theta(s), Eq. (14): the learned compensator of a checkpoint (`policy`) |
| fl_smc | k sat(eta / phi): the smooth sliding-mode term, baselines.smc_for |
| fl_eso | the extended state observer's estimate, baselines.eso_for |
| fl_int | k_p eta + k_i integral of eta: integral action (PI on the sliding variable), baselines.integral_for |
| fl_oracle | 0, with the true plant as the law's model: FL with the true model (not a floor: a compensator may go below it) |
| fl_lam | 0, with lambda retuned on the simulator (retune.retuned_lam) |

Every classical design follows a rule written in aerojax/baselines.py before any evaluation;
`designs` records the values it gave.
"""

from __future__ import annotations

import jax.numpy as jnp

from aerojax import baselines, memory, retune

NAMES = ("fl", "fl_rl", "fl_smc", "fl_eso", "fl_int", "fl_oracle", "fl_lam")


def zero_compensator(params, obs):
    """d_hat = 0: feedback linearisation alone."""
    return jnp.zeros((), obs.dtype)


def build(names, params, policy=None) -> tuple[dict, dict]:
    """({name: (mean_fn, compensator params[, tune])}, {name: its design values}) for `names` in
    the environment `params` (tune: the change of each run's environment, evaluate.simulate);
    `policy` (mean_fn, actor params) is fl_rl's. ValueError for an unknown name or fl_rl without
    a policy."""
    controllers, designs = {}, {}
    for name in names:
        if name == "fl":
            controllers[name] = (zero_compensator, None)
        elif name == "fl_rl":
            if policy is None:
                raise ValueError("fl_rl needs a trained policy (--checkpoint DIR)")
            fn, p, *tune = policy  # with memory, its integrator holds at this environment's limit
            controllers[name] = (fn, memory.deployed(p, params.v_max), *tune)
        elif name == "fl_smc":
            smc = baselines.smc_for(params)
            controllers[name] = (baselines.smc_compensator, smc)
            designs[name] = {"k": float(smc.k), "phi": float(smc.phi), "lam": float(smc.lam)}
        elif name == "fl_eso":
            eso = baselines.eso_for(params)
            controllers[name] = (baselines.ESO_COMPENSATOR, eso)
            designs[name] = {"omega_o": float(eso.omega_o), "dt": eso.dt}
        elif name == "fl_int":
            pi = baselines.integral_for(params)
            controllers[name] = (baselines.INTEGRAL_COMPENSATOR, pi)
            designs[name] = {"k_p": float(pi.k_p), "k_i": float(pi.k_i), "lam": float(pi.lam), "dt": pi.dt,
                             "pole": pi.p, "ladder_steps": pi.ladder_steps, "margins_met": pi.margins_met,
                             "gain_margin_db": pi.gain_margin_db, "gain_margin_low_db": pi.gain_margin_low_db,
                             "phase_margin_deg": pi.phase_margin_deg}
        elif name == "fl_oracle":
            controllers[name] = (zero_compensator, None, baselines.OracleFL())
            designs[name] = {"model": "the true plant of each run"}
        elif name == "fl_lam":
            lam, table = retune.retuned_lam(params)
            controllers[name] = (zero_compensator, None, baselines.SetLam(lam))
            designs[name] = {"lam": lam, "sweep": table, "design_runs": retune.LAM_DESIGN_RUNS,
                             "design_seed": retune.LAM_DESIGN_SEED}
        else:
            raise ValueError(f"controller: got {name!r}; expected one of {', '.join(NAMES)}")
    return controllers, designs
