"""The off-the-shelf peer of benchmarks/sac.py: Stable-Baselines3's SAC, its defaults, one thread.

    python benchmarks/sac_sb3.py [--episodes 20] [--seed 0] [--json]

Needs torch and stable-baselines3 (`make bench` installs them: the `bench` extra). The set-up of
issue 26: `AeroPitchEnv(env.paper_params(ref_spread=0.2))` (aerojax's Gymnasium wrapper: the same
closed loop, actions scaled to d_hat = 10 a, the time in the observation), `SAC("MlpPolicy", env)`
with every default (256-256 ReLU networks, lr 3e-4, buffer 10^6, batch 256, 100 learning starts,
one update per step, gamma 0.99, automatic temperature), `torch.set_num_threads(1)`. Trains
episodes x 600 steps, timed (wall clock, the model's construction excluded), then evaluates the
deterministic policy for one episode from alpha(0) = pi/4, alpha_dot(0) = 0 with the nominal
reference: the steady RMSE (t >= 10 s) at the control instants, against FL alone's (action 0) in
the same episode. Prints one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np


def steady_rmse(gym_env, policy, steady_after: float = 10.0) -> float:
    obs, _ = gym_env.reset(seed=0, options={"alpha0": math.pi / 4, "alpha_dot0": 0.0})
    err, done = [], False
    while not done:
        if obs[4] >= steady_after:
            err.append(obs[0] - obs[2])
        obs, _, term, trunc, _ = gym_env.step(policy(obs))
        done = term or trunc
    return float(np.sqrt(np.mean(np.square(err))))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=20, help="training episodes of 600 steps (default: 20)")
    p.add_argument("--seed", type=int, default=0, help="SAC's seed (default: 0)")
    p.add_argument("--json", action="store_true", help="only the JSON line (default: also a summary line)")
    a = p.parse_args(argv)
    import jax
    import stable_baselines3
    import torch
    from stable_baselines3 import SAC

    from aerojax import env
    from aerojax.gym_env import AeroPitchEnv

    torch.set_num_threads(1)
    train_env = AeroPitchEnv(env.paper_params(ref_spread=0.2))
    model = SAC("MlpPolicy", train_env, seed=a.seed, verbose=0)
    steps = a.episodes * train_env.params.timing.steps
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    eval_env = AeroPitchEnv(env.paper_params(ref_spread=0.0))
    rmse = steady_rmse(eval_env, lambda o: model.predict(o, deterministic=True)[0])
    fl = steady_rmse(eval_env, lambda o: np.zeros(1, np.float32))
    out = {"peer": "stable-baselines3 SAC", "sb3": stable_baselines3.__version__, "torch": torch.__version__,
           "jax": jax.__version__, "episodes": a.episodes, "steps": steps, "wall_s": wall,
           "steady_rmse": rmse, "fl_steady_rmse": fl, "cut": 1.0 - rmse / fl, "threads": 1}
    if not a.json:
        print(f"SB3 SAC, {a.episodes} episodes: {wall:.0f} s; steady RMSE {rmse:.4f} rad "
              f"({100 * out['cut']:.0f} % cut of FL's {fl:.4f})")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
