"""A gymnax-based trainer on the AERO pitch task, unchanged: rejax's PPO on aerojax.gymnax_env.

Optional (rejax comes with `make bench`, not with `make install`): shows that a trainer written
against gymnax's API runs on `AeroPitchGymnax` as it is, and how fast. Prints one JSON line: the
compile-and-train time of the first call, the steps/s of a second call (compiled), and the mean
undiscounted episode return of rejax's own evaluations at the start and the end, beside FL alone's
(action 0) on the same initial conditions and reward.

    .venv/bin/python benchmarks/rejax_ppo.py [--timesteps 240000]
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
from rejax import PPO

from aerojax.gymnax_env import AeroPitchGymnax


def fl_alone_return(env: AeroPitchGymnax, n: int = 128) -> float:
    """Mean undiscounted return of FL alone (action 0) over n episodes from rejax-like resets."""
    params = env.default_params
    steps = params.max_steps_in_episode

    def episode(key):
        obs, state = env.reset(key, params)

        def body(st, k):
            _, st, r, _, _ = env.step(k, st, jnp.zeros((1,)), params)
            return st, r
        _, r = jax.lax.scan(body, state, jax.random.split(key, steps))
        return r.sum()

    return float(jnp.mean(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.PRNGKey(7), n))))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--timesteps", type=int, default=240_000, help="PPO environment steps (default 240000: 400 episodes)")
    args = p.parse_args(argv)
    env = AeroPitchGymnax()
    algo = PPO.create(env=env, env_params=env.default_params, total_timesteps=args.timesteps, num_envs=16,
                      num_steps=600, eval_freq=args.timesteps // 4, num_epochs=4, num_minibatches=8,
                      learning_rate=3e-4)
    train = jax.jit(algo.train)
    t = time.perf_counter()
    jax.block_until_ready(train(jax.random.PRNGKey(0)))
    first = time.perf_counter() - t
    t = time.perf_counter()
    _, (lengths, returns) = jax.block_until_ready(train(jax.random.PRNGKey(1)))
    second = time.perf_counter() - t
    print(json.dumps({"devices": jax.device_count(), "timesteps": args.timesteps, "first_call_s": round(first, 2),
                      "compiled_s": round(second, 2), "steps_per_s": round(args.timesteps / second),
                      "eval_return_first": float(returns[0].mean()), "eval_return_last": float(returns[-1].mean()),
                      "fl_alone_return": fl_alone_return(env)}))


if __name__ == "__main__":
    main()
