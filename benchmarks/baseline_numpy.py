"""Plain NumPy baseline of the training throughput benchmark (no JAX anywhere in this file).

What it is: one run of REINFORCE-with-baseline on the AERO pitch axis, written the way a
researcher would first write it: a Python loop over the 600 control steps of an episode (each
with 10 RK4 substeps of the zero-order hold), NumPy for the networks, hand-written backprop
batched over the episode's steps, and a hand-written clip-by-global-norm + Adam. One run at a time.

Why it exists: benchmarks/throughput.py reports the JAX trainer's episodes/s side by side with
this loop's, so the speed-up is measured against an honest reference rather than a strawman. The
maths is that of aerojax (plant.py, reference.py, controller.py, rollout.py, networks.py,
returns.py, losses.py and pg.collect / loss_fn / train_episode / optimiser):
- true plant alpha'' = -M_b g D_m sin(alpha) / I_p + (2 K_v D_t / I_p) V, RK4, dt = 0.01 s;
- controller Eq. (4) with the nominal model and lam = 3; d_hat = mu(s) + sigma xi, xi ~ N(0, 1);
- reward r_k = -|eta(t_{k+1})| ln(1 + t_{k+1}); reference A sin(w t), A and w redrawn within
  +-20 % of (pi/4, pi/5) every 400 episodes; x0 ~ U(pi/6, pi/3) x U(-0.1, 0.1);
- actor 4-64-64-64-1 tanh, mu = 10 tanh(raw / 10), scalar log sigma (init 0); critic same torso,
  V = 100 raw; orthogonal init (gain sqrt 2, last layer 0.01 actor / 1 critic), zero biases;
- G: discounted returns (gamma 0.999), GAE (beta 0.98, V(s_T) = 0), weights = normalise(A);
  actor loss -sum w ln N(a; mu, sigma^2), critic loss mean(((V - G) / 100)^2);
- per network: clip to global norm 0.5, Adam (optax.adam defaults) with lr kappa (1 - u / 20000).
Left out (they cost nothing measurable and do not change the work per episode): early stopping
and the divergence/freeze bookkeeping of train_episode. Random numbers come from NumPy, so the
runs are not bit-equal to the JAX trainer's; tests/test_baseline_numpy.py checks that the same
weights and data give the same episode, losses, gradients and Adam step as aerojax (float64).

Fairness choices: float64 (NumPy's default); the scalar plant/controller arithmetic uses Python
floats and `math` (faster than NumPy 0-d arrays), the networks use NumPy arrays.

Usage: python benchmarks/baseline_numpy.py --episodes 5 [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

# --- plant (Table 1, SI units), controller, episode timing, reference -------------------------
G_EARTH = 9.81
TRUE = dict(I_p=2.15e-2, M_b=1.075, D_m=7.95e-3, K_v=5e-3, D_t=0.158)
NOMINAL = dict(I_p=1e-2, M_b=1.0, D_m=5e-3, K_v=3e-3, D_t=0.2)
K_TRUE = TRUE["M_b"] * G_EARTH * TRUE["D_m"] / TRUE["I_p"]  # f(alpha) = -K sin(alpha)
B_TRUE = 2.0 * TRUE["K_v"] * TRUE["D_t"] / TRUE["I_p"]  # b
K_HAT = NOMINAL["M_b"] * G_EARTH * NOMINAL["D_m"] / NOMINAL["I_p"]
B_HAT = 2.0 * NOMINAL["K_v"] * NOMINAL["D_t"] / NOMINAL["I_p"]
LAM = 3.0
STEPS, CONTROL_DT, SUBSTEPS = 600, 0.1, 10
PLANT_DT = CONTROL_DT / SUBSTEPS
A0, W0, REF_EVERY, REF_SPREAD = math.pi / 4, math.pi / 5, 400, 0.2

# --- learning ----------------------------------------------------------------------------------
HIDDEN, MEAN_BOUND, VALUE_SCALE = (64, 64, 64), 10.0, 100.0
GAMMA, GAE_BETA, MAX_GRAD_NORM = 0.999, 0.98, 0.5
KAPPA, HORIZON = 1e-4, 20_000
B1, B2, EPS = 0.9, 0.999, 1e-8
LOG_2PI = math.log(2.0 * math.pi)


# --- networks: a parameter list [W0, b0, W1, b1, W2, b2, W3, b3] (+ [log_std] for the actor) ---
def orthogonal(rng: np.random.Generator, n_in: int, n_out: int, gain: float) -> np.ndarray:
    """Orthogonal (n_in, n_out) matrix times `gain`, as flax's orthogonal initialiser."""
    q, r = np.linalg.qr(rng.standard_normal((max(n_in, n_out), min(n_in, n_out))))
    q = q * np.sign(np.diag(r))
    return gain * (q.T if n_in < n_out else q)


def init_mlp(rng: np.random.Generator, out_gain: float) -> list[np.ndarray]:
    sizes, params = (4, *HIDDEN, 1), []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        params += [orthogonal(rng, n_in, n_out, out_gain if i == len(HIDDEN) else math.sqrt(2.0)), np.zeros(n_out)]
    return params


def mlp_forward(params: list[np.ndarray], x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """raw output (...,) and the inputs of each layer (for backprop); x has shape (..., 4)."""
    hs = [x]
    for i in range(0, len(HIDDEN) * 2, 2):
        hs.append(np.tanh(hs[-1] @ params[i] + params[i + 1]))
    return (hs[-1] @ params[-2] + params[-1])[..., 0], hs


def mlp_backward(params: list[np.ndarray], hs: list[np.ndarray], g_raw: np.ndarray) -> list[np.ndarray]:
    """Gradients [dW0, db0, ...] of a loss given dL/draw (N,) and the forward's layer inputs."""
    grads, g = [], g_raw[:, None]
    for layer in reversed(range(len(hs))):
        w, h = params[2 * layer], hs[layer]
        grads = [h.T @ g, g.sum(axis=0)] + grads
        if layer:
            g = (g @ w.T) * (1.0 - h * h)  # h = tanh(z), dh/dz = 1 - h^2
    return grads


def actor_mean(actor: list[np.ndarray], obs: np.ndarray):
    raw, hs = mlp_forward(actor[:-1], obs)
    return MEAN_BOUND * np.tanh(raw / MEAN_BOUND), hs


# --- one episode: Python loop over control steps, RK4 substeps in Python floats ----------------
def episode(actor: list[np.ndarray], x0, xi: np.ndarray, amplitude: float, omega: float, steps: int = STEPS):
    """(obs (T, 4), d_hat (T,), eta_next (T,), final state) of one closed-loop episode."""
    return closed_loop(lambda o: float(actor_mean(actor, np.array(o))[0]), math.exp(float(actor[-1])), x0, xi,
                       amplitude, omega, steps)


def closed_loop(mean, sigma: float, x0, xi: np.ndarray, amplitude: float, omega: float, steps: int = STEPS):
    """The Python loop of `episode` for any policy mean `mean(obs) -> float` (rad/s^2; obs a tuple of
    4 floats) and sigma; baseline_torch.py runs its torch actor through this same loop."""
    alpha, rate = float(x0[0]), float(x0[1])
    h = PLANT_DT
    obs, d_hat, eta_next = np.empty((steps, 4)), np.empty(steps), np.empty(steps)
    for k in range(steps):
        t = k * CONTROL_DT
        s, c = math.sin(omega * t), math.cos(omega * t)
        ad, ad_dot, ad_ddot = amplitude * s, amplitude * omega * c, -amplitude * omega * omega * s
        obs[k] = o = (alpha, rate, ad, ad_dot)
        d = mean(o) + sigma * xi[k]
        e, e_dot = alpha - ad, rate - ad_dot
        v = (K_HAT * math.sin(alpha) - d + ad_ddot - LAM * e_dot - LAM * (e_dot + LAM * e)) / B_HAT
        u = B_TRUE * v
        for _ in range(SUBSTEPS):  # zero-order hold: V constant over the RK4 substeps
            k1a, k1r = rate, u - K_TRUE * math.sin(alpha)
            k2a, k2r = rate + 0.5 * h * k1r, u - K_TRUE * math.sin(alpha + 0.5 * h * k1a)
            k3a, k3r = rate + 0.5 * h * k2r, u - K_TRUE * math.sin(alpha + 0.5 * h * k2a)
            k4a, k4r = rate + h * k3r, u - K_TRUE * math.sin(alpha + h * k3a)
            alpha += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            rate += h / 6.0 * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
        t1 = t + CONTROL_DT
        e1, e1_dot = alpha - amplitude * math.sin(omega * t1), rate - amplitude * omega * math.cos(omega * t1)
        d_hat[k], eta_next[k] = d, e1_dot + LAM * e1
    return obs, d_hat, eta_next, (alpha, rate)


def rewards_of(eta_next: np.ndarray) -> np.ndarray:
    t_next = np.arange(1, len(eta_next) + 1) * CONTROL_DT
    return -np.abs(eta_next) * np.log1p(t_next)


# --- losses and their gradients ----------------------------------------------------------------
def discounted_returns(rewards: np.ndarray) -> np.ndarray:
    g, acc = np.empty_like(rewards), 0.0
    for k in reversed(range(len(rewards))):
        acc = rewards[k] + GAMMA * acc
        g[k] = acc
    return g


def gae(rewards: np.ndarray, values: np.ndarray) -> np.ndarray:
    deltas = rewards + GAMMA * np.append(values[1:], 0.0) - values
    adv, acc = np.empty_like(rewards), 0.0
    for k in reversed(range(len(rewards))):
        acc = deltas[k] + GAMMA * GAE_BETA * acc
        adv[k] = acc
    return adv


def losses_and_grads(actor, critic, obs, d_hat, rewards):
    """(actor loss, critic loss, actor grads, critic grads, G_0), grads by hand-written backprop."""
    n = len(rewards)
    mu, hs_a = actor_mean(actor, obs)
    v_raw, hs_c = mlp_forward(critic, obs)
    values = VALUE_SCALE * v_raw
    g = discounted_returns(rewards)
    adv = gae(rewards, values)
    w = (adv - adv.mean()) / (adv.std() + 1e-8)  # constants of the actor loss (stop-gradient)
    log_std = float(actor[-1])
    z = (d_hat - mu) * math.exp(-log_std)
    loss_a = -np.sum(w * (-0.5 * z * z - log_std - 0.5 * LOG_2PI))
    loss_c = np.mean(((values - g) / VALUE_SCALE) ** 2)
    g_mu = -w * z * math.exp(-log_std)  # d loss_a / d mu
    g_raw_a = g_mu * (1.0 - (mu / MEAN_BOUND) ** 2)  # mu = B tanh(raw / B)
    g_log_std = -np.sum(w * (z * z - 1.0))
    grads_a = mlp_backward(actor[:-1], hs_a, g_raw_a) + [np.asarray(g_log_std)]
    g_raw_c = 2.0 * (values - g) / VALUE_SCALE / n  # d loss_c / d raw, V = 100 raw
    grads_c = mlp_backward(critic, hs_c, g_raw_c)
    return loss_a, loss_c, grads_a, grads_c, g[0]


class Adam:
    """optax.chain(clip_by_global_norm(0.5), adam(linear_schedule(kappa, 0, horizon))), in place."""

    def __init__(self, params: list[np.ndarray], kappa: float = KAPPA, horizon: int = HORIZON):
        self.m = [np.zeros_like(p) for p in params]
        self.v = [np.zeros_like(p) for p in params]
        self.count, self.kappa, self.horizon = 0, kappa, horizon

    def step(self, params: list[np.ndarray], grads: list[np.ndarray]) -> None:
        norm = math.sqrt(sum(float(np.sum(gr * gr)) for gr in grads))
        if norm >= MAX_GRAD_NORM:
            grads = [gr * (MAX_GRAD_NORM / norm) for gr in grads]
        lr = self.kappa * max(0.0, 1.0 - self.count / self.horizon)  # schedule sees the count before
        self.count += 1
        c1, c2 = 1.0 - B1 ** self.count, 1.0 - B2 ** self.count
        for p, m, v, gr in zip(params, self.m, self.v, grads):
            m *= B1
            m += (1.0 - B1) * gr
            v *= B2
            v += (1.0 - B2) * gr * gr
            p -= lr * (m / c1) / (np.sqrt(v / c2) + EPS)


# --- the training loop -------------------------------------------------------------------------
def run(episodes: int, seed: int = 0) -> dict:
    """Train one run for `episodes` episodes; the benchmark's result dict (mean_return = mean G_0)."""
    rng = np.random.default_rng(seed)
    actor = init_mlp(rng, 0.01) + [np.asarray(0.0)]  # last entry: log sigma
    critic = init_mlp(rng, 1.0)
    opt_a, opt_c = Adam(actor), Adam(critic)
    returns = []
    start = time.perf_counter()
    for n in range(episodes):
        if n % REF_EVERY == 0:
            amplitude, omega = (np.array([A0, W0]) * rng.uniform(1 - REF_SPREAD, 1 + REF_SPREAD, 2)).tolist()
        x0 = (rng.uniform(math.pi / 6, math.pi / 3), rng.uniform(-0.1, 0.1))
        xi = rng.standard_normal(STEPS)
        obs, d_hat, eta_next, _ = episode(actor, x0, xi, amplitude, omega)
        _, _, grads_a, grads_c, g0 = losses_and_grads(actor, critic, obs, d_hat, rewards_of(eta_next))
        opt_a.step(actor, grads_a)
        opt_c.step(critic, grads_c)
        returns.append(g0)
    elapsed = time.perf_counter() - start
    return {"impl": "numpy_loop", "episodes_per_s": episodes / elapsed, "episodes": episodes,
            "mean_return": float(np.mean(returns))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=5, help="episodes of the one run (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error("--episodes must be >= 1")
    res = run(args.episodes, args.seed)
    print(f"numpy_loop: {res['episodes_per_s']:.2f} episodes/s over {res['episodes']} episodes "
          f"(mean return {res['mean_return']:.1f})")
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
