"""PyTorch + Python-loop baseline of the training throughput benchmark (no JAX anywhere in this file).

What it is: the run of benchmarks/baseline_numpy.py (REINFORCE-with-baseline on the AERO pitch
axis) written the way a researcher would write it in PyTorch: a Python loop over the 600 control
steps (10 RK4 substeps each, in Python floats / `math`, the same arithmetic and constants as
baseline_numpy.py, imported from it), the actor called once per step under torch.no_grad(); then
one batched forward/backward over the episode with autograd, clip_grad_norm_(0.5) per network and
torch.optim.Adam per network with lr kappa (1 - u / 20000) (LambdaLR). Networks: nn.Sequential
4-64-64-64-1 tanh; mu = 10 tanh(raw / 10) with a scalar learnable log sigma (init 0), V = 100 raw.
The initial weights are baseline_numpy's orthogonal init, copied, and the data (reference, x0, xi)
come from NumPy in the same order, so both baselines start and draw alike.

Why it exists: the NumPy baseline could be thought slow because NumPy lacks autograd and a tuned
runtime; this is the other obvious reference, the framework most readers would reach for.
tests/test_baseline_torch.py checks (float64) that the same weights and data give the same episode
as rollout.episode and baseline_numpy.episode, the same losses and gradients as jax.grad of
pg.loss_fn, and the same clip + Adam steps as pg.optimiser. (One difference from optax:
clip_grad_norm_ scales by 0.5 / (norm + 1e-6) rather than 0.5 / norm, a relative 1e-6.)
Left out, as in baseline_numpy.py: early stopping and the divergence/freeze bookkeeping.

Fairness choices: float32 (torch's default; the JAX trainer is float32 too), while the scalar plant
stays in Python floats (faster than 0-d tensors); one intra-op and one inter-op thread per process
(torch.set_num_threads(1), torch.set_num_interop_threads(1)), so that "counted for P cores" means
P processes at once (--processes P) with their episodes/s added; steady state: one warm-up episode
(with its update) is not timed.

Usage: python benchmarks/baseline_torch.py --episodes 5 [--seed 0] [--json] [--processes P]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
import baseline_numpy as bn  # noqa: E402
from baseline_numpy import (A0, HORIZON, KAPPA, MAX_GRAD_NORM, MEAN_BOUND, REF_EVERY, REF_SPREAD,  # noqa: E402
                            STEPS, VALUE_SCALE, W0)


def mlp(params: list[np.ndarray], dtype: torch.dtype) -> nn.Sequential:
    """nn.Sequential of Linear/Tanh with the weights of a baseline_numpy list [W0, b0, ...]."""
    layers = []
    for w, b in zip(params[0::2], params[1::2]):
        lin = nn.Linear(*w.shape, dtype=dtype)
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w.T))
            lin.bias.copy_(torch.from_numpy(b))
        layers += [lin, nn.Tanh()]
    return nn.Sequential(*layers[:-1])


class Actor(nn.Module):
    def __init__(self, params: list[np.ndarray], dtype: torch.dtype = torch.float32):  # log sigma last
        super().__init__()
        self.torso = mlp(params[:-1], dtype)
        self.log_std = nn.Parameter(torch.tensor(float(params[-1]), dtype=dtype))

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        return MEAN_BOUND * torch.tanh(self.torso(obs).squeeze(-1) / MEAN_BOUND)


class Critic(nn.Module):
    def __init__(self, params: list[np.ndarray], dtype: torch.dtype = torch.float32):
        super().__init__()
        self.torso = mlp(params, dtype)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return VALUE_SCALE * self.torso(obs).squeeze(-1)


@torch.no_grad()
def episode(actor: Actor, x0, xi: np.ndarray, amplitude: float, omega: float, steps: int = STEPS):
    """(obs (T, 4), d_hat (T,) tensors, eta_next (T,) array, final state): baseline_numpy's Python
    loop (closed_loop) with this torch actor called once per step."""
    dtype = actor.log_std.dtype
    obs, d_hat, eta_next, final = bn.closed_loop(lambda o: float(actor.mean(torch.tensor(o, dtype=dtype))),
                                                 math.exp(float(actor.log_std)), x0, xi, amplitude, omega, steps)
    return torch.tensor(obs, dtype=dtype), torch.tensor(d_hat, dtype=dtype), eta_next, final


def losses(actor: Actor, critic: Critic, obs: torch.Tensor, d_hat: torch.Tensor, rewards: np.ndarray):
    """(actor loss, critic loss, G_0): the returns and GAE weights are constants (NumPy, float64)."""
    mu, values = actor.mean(obs), critic(obs)
    g = bn.discounted_returns(rewards)
    adv = bn.gae(rewards, values.detach().double().numpy())
    w = torch.as_tensor((adv - adv.mean()) / (adv.std() + 1e-8), dtype=mu.dtype)
    log_prob = torch.distributions.Normal(mu, actor.log_std.exp(), validate_args=False).log_prob(d_hat)
    loss_a = -(w * log_prob).sum()
    loss_c = (((values - torch.as_tensor(g, dtype=values.dtype)) / VALUE_SCALE) ** 2).mean()
    return loss_a, loss_c, float(g[0])


def optimiser(net: nn.Module, kappa: float = KAPPA, horizon: int = HORIZON):
    """(Adam, LambdaLR): the u-th step (from 0) uses lr = kappa max(0, 1 - u / horizon)."""
    opt = torch.optim.Adam(net.parameters(), lr=kappa)
    return opt, torch.optim.lr_scheduler.LambdaLR(opt, lambda u: max(0.0, 1.0 - u / horizon))


def step(net: nn.Module, opt: torch.optim.Optimizer, sched) -> None:
    """Clip net's gradients to global norm 0.5, one Adam step, advance the learning-rate decay."""
    nn.utils.clip_grad_norm_(net.parameters(), MAX_GRAD_NORM)
    opt.step()
    sched.step()


def run(episodes: int, seed: int = 0, barrier=None) -> dict:
    """Train one run: a warm-up episode, then `episodes` timed ones (mean_return = their mean G_0).
    `barrier` (multiprocessing) lines up the timed windows of concurrent processes."""
    torch.set_num_threads(1)
    if torch.get_num_interop_threads() != 1:  # settable once per process, before any parallel work
        torch.set_num_interop_threads(1)
    rng = np.random.default_rng(seed)
    actor = Actor(bn.init_mlp(rng, 0.01) + [np.asarray(0.0)])  # float32, from the float64 init
    critic = Critic(bn.init_mlp(rng, 1.0))
    opt_a, opt_c = optimiser(actor), optimiser(critic)
    returns = []
    for n in range(episodes + 1):
        if n == 1:
            if barrier is not None:
                barrier.wait()
            start = time.perf_counter()
        if n % REF_EVERY == 0:
            amplitude, omega = (np.array([A0, W0]) * rng.uniform(1 - REF_SPREAD, 1 + REF_SPREAD, 2)).tolist()
        x0 = (rng.uniform(math.pi / 6, math.pi / 3), rng.uniform(-0.1, 0.1))
        xi = rng.standard_normal(STEPS)
        obs, d_hat, eta_next, _ = episode(actor, x0, xi, amplitude, omega)
        loss_a, loss_c, g0 = losses(actor, critic, obs, d_hat, bn.rewards_of(eta_next))
        opt_a[0].zero_grad()
        opt_c[0].zero_grad()
        (loss_a + loss_c).backward()  # the two losses share no parameters
        step(actor, *opt_a)
        step(critic, *opt_c)
        returns.append(g0)
    elapsed = time.perf_counter() - start
    return {"impl": "torch_loop", "episodes_per_s": episodes / elapsed, "episodes": episodes,
            "seconds": elapsed, "mean_return": float(np.mean(returns[1:])), "seed": seed,
            "torch": torch.__version__, "threads": torch.get_num_threads(),
            "interop_threads": torch.get_num_interop_threads()}


def _worker(episodes: int, seed: int, barrier, queue) -> None:
    queue.put(run(episodes, seed, barrier))


def run_processes(episodes: int, processes: int, seed: int = 0) -> dict:
    """`processes` independent runs at once (spawned, seeds seed, seed + 1, ...), one thread each."""
    ctx = multiprocessing.get_context("spawn")
    barrier, queue = ctx.Barrier(processes), ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(episodes, seed + i, barrier, queue)) for i in range(processes)]
    for p in procs:
        p.start()
    per = sorted((queue.get() for _ in procs), key=lambda r: r["seed"])
    for p in procs:
        p.join()
    return {"impl": "torch_loop", "processes": processes, "episodes": episodes, "per_process": per,
            "episodes_per_s_total": sum(r["episodes_per_s"] for r in per)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=5, help="timed episodes per process (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--processes", type=int, default=1, help="concurrent one-thread processes (default 1)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.processes < 1:
        p.error("--episodes and --processes must be >= 1")
    if args.processes == 1:
        res = run(args.episodes, args.seed)
    else:
        res = run_processes(args.episodes, args.processes, args.seed)
    per = res.get("per_process", [res])
    total, rates = sum(r["episodes_per_s"] for r in per), ", ".join(f"{r['episodes_per_s']:.2f}" for r in per)
    print(f"torch_loop, {args.processes} process(es) of 1 thread: {total:.2f} episodes/s in all ({rates}) "
          f"over {args.episodes} episodes each (torch {torch.__version__})")
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
