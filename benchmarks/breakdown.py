"""Where the time of one training episode goes: rollout vs update, per program.

`python benchmarks/breakdown.py [--runs 8]` times, for R runs vmapped on one CPU device pinned
to one core (8 is what each device holds in each of a 30-run sweep's two calls), the median of
9 calls of:
  plant only        600 control steps of FL (no network): RK4 + controller + reward
  rollout           pg.collect: plant + the actor's 600 sequential forward passes (recorded)
  critic forward    the critic over the 600 recorded states
  update gradient   jax.grad of the loss: REINFORCE-with-baseline (pg.loss_fn, actor from the
                    recorded activations + critic) and REINFORCE (pg.actor_only_loss)
  train episode     train.train_episode: rollout + gradient + Adam + stopping + masking, for both
                    programs (critic=True / critic=False)
Prints a table and one JSON line (ms per run-episode).
"""

from __future__ import annotations

import argparse
import json
import os

from timing import median_ms


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=8)
    r = p.parse_args(argv).runs
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core: what one device gets in a sweep
    import jax
    import jax.numpy as jnp

    from aerojax import env, networks, rollout, run, train

    from aerojax.learners import pg

    cfg = run.TrainConfig()
    one = train.init_state(cfg, jnp.uint32(0), run.Hyper(kappa=jnp.float32(1e-4), w_baseline=jnp.float32(1.0)))
    st = jax.tree.map(lambda x: jnp.stack([x] * r), one)
    params = train.env_params(cfg)
    x0 = jnp.tile(jnp.array([[0.8, 0.0]]), (r, 1))
    traj = jax.jit(jax.vmap(lambda s: pg.collect(cfg, s.params["actor"], s.key, s.episode)))(st)

    def plant_only(x0):
        return rollout.episode(params, env.init_state(params, x0), lambda obs, xi: 0.0 * xi,
                               jnp.zeros(cfg.spec.steps)).eta_next

    rows = {
        "plant only": median_ms(jax.vmap(plant_only), x0),
        "rollout": median_ms(jax.vmap(lambda s: pg.collect(cfg, s.params["actor"], s.key, s.episode).reward), st),
        "critic forward": median_ms(jax.vmap(lambda s, t: networks.critic_apply(cfg.net, s.params["critic"], t.obs)),
                                     st, traj),
        "update gradient, baseline": median_ms(jax.vmap(lambda s, t: jax.grad(
            lambda q: pg.loss_fn(cfg, q, 1.0, t), has_aux=True)(s.params)[0]), st, traj),
        "update gradient, REINFORCE": median_ms(jax.vmap(lambda s, t: jax.grad(
            lambda q: pg.actor_only_loss(cfg, q, t), has_aux=True)(s.params["actor"])[0]), st, traj),
        "train episode, baseline": median_ms(jax.vmap(lambda s: train.train_episode(cfg, s, True)[1]), st),
        "train episode, REINFORCE": median_ms(jax.vmap(lambda s: train.train_episode(cfg, s, False)[1]), st),
    }
    per = {k: v / r for k, v in rows.items()}
    for k, v in rows.items():
        print(f"{k:28s} {v:7.2f} ms per {r} runs = {v / r:6.3f} ms per run-episode")
    print(json.dumps({"runs": r, "ms_per_run_episode": per}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
