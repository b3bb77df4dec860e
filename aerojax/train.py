"""Training state, optimiser and one jitted chunk of REINFORCE(-with-baseline) episodes.

One *run* is one agent (actor + critic + Adam states + PRNG key + early-stopping state). A chunk
advances every run by `chunk` episodes with one update per episode; runs are independent and are
batched with `vmap` (and sharded over CPU devices by `sweep.py`). Per-run hyperparameters that a
sweep varies (initial learning rate kappa, the algorithm switch, the seed) are traced values in the
state, so all runs share one compiled program.

Per episode n of a run (keys derive from the run's seed and n only, so results do not depend on
how episodes are grouped into chunks or runs into programs):
1. every `ref_every` episodes a new reference amplitude/frequency is drawn (reference.py);
2. x0 ~ rho_0, exploration noise xi ~ N(0, 1) for all T steps in one call;
3. rollout with d_hat_k = mu(s_k) + sigma xi_k (Eq. 13), rewards r_k (Eq. 17);
4. loss (losses.py), gradients, then per network: clip to global norm 0.5, Adam with the learning
   rate kappa (1 - u / episodes) after u updates (linear decay to 0 over the horizon);
5. the early-stopping rule (stopping.py) sees the episode's return G_0 (discounted, Eq. 7).
A run that has stopped (early stop, budget, divergence) is frozen: its state no longer changes and
its per-episode outputs are NaN. A run diverges when its return or new parameters are non-finite
or the pitch leaves +-alpha_limit; it keeps the parameters from before the bad episode.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import optax
from flax import struct

from aerojax import controller as ctl
from aerojax import losses, networks, plant, rollout, stopping
from aerojax import reference as ref_mod

RUNNING, EARLY_STOP, BUDGET, DIVERGED = 0, 1, 2, 3
REASONS = {RUNNING: "running", EARLY_STOP: "early_stop", BUDGET: "budget", DIVERGED: "diverged"}
OUTPUTS = ("return", "steady_rmse", "log_std")
"""Per-episode outputs of a chunk, in order: G_0, RMS tracking error at the control instants
with t >= steady_after (rad), log sigma after the update."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static training configuration (hashable; changing it compiles a new program).

    episodes: training horizon = episode budget and length of the linear learning-rate decay;
    chunk: episodes per jitted call; gamma (Eq. 8), gae_beta (Eq. 12), lam (Eq. 5, 1/s),
    max_grad_norm; stop: early-stopping rule; ref_every / ref_spread: reference randomisation;
    reward_time_unit (s, Eq. 17); alpha_limit (rad): divergence bound on the pitch;
    steady_after (s): start of the steady window of the logged tracking error.
    """

    episodes: int = 20_000
    chunk: int = 100
    gamma: float = 0.999
    gae_beta: float = 0.98
    lam: float = 3.0
    max_grad_norm: float = 0.5
    stop: stopping.StopRule = stopping.StopRule()
    ref_every: int = 400
    ref_spread: float = 0.2
    reward_time_unit: float = 1.0
    alpha_limit: float = math.pi
    steady_after: float = 10.0
    net: networks.NetConfig = networks.NetConfig()
    spec: rollout.EpisodeSpec = rollout.EpisodeSpec()


@struct.dataclass
class RunSpec:
    """What distinguishes one run: initial learning rate kappa, w_baseline (1.0 for
    REINFORCE-with-baseline, 0.0 for vanilla REINFORCE) and the integer seed."""

    kappa: jax.Array
    w_baseline: jax.Array
    seed: jax.Array


@struct.dataclass
class TrainState:
    """Complete state of one run (every leaf gains a leading run axis when batched)."""

    params: dict
    opt_actor: optax.OptState
    opt_critic: optax.OptState
    stop: stopping.StopState
    key: jax.Array
    kappa: jax.Array
    w_baseline: jax.Array
    reason: jax.Array  # RUNNING, EARLY_STOP, BUDGET or DIVERGED

    @property
    def episode(self) -> jax.Array:
        """Episodes done."""
        return self.stop.n


def optimiser(kappa: jax.Array, cfg: TrainConfig) -> optax.GradientTransformation:
    """Global-norm clipping then Adam with lr = kappa (1 - u / episodes) after u updates."""
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                       optax.adam(optax.linear_schedule(kappa, 0.0, cfg.episodes)))


def init_state(cfg: TrainConfig, run: RunSpec) -> TrainState:
    """Fresh state of one run: networks from PRNGKey(seed), the data key split from it."""
    k_init, k_data = jax.random.split(jax.random.PRNGKey(run.seed))
    params = networks.init_params(k_init, cfg.net)
    opt = optimiser(run.kappa, cfg)
    return TrainState(params=params, opt_actor=opt.init(params["actor"]), opt_critic=opt.init(params["critic"]),
                      stop=stopping.init(cfg.stop), key=k_data,
                      kappa=jnp.asarray(run.kappa, jnp.float32), w_baseline=jnp.asarray(run.w_baseline, jnp.float32),
                      reason=jnp.asarray(RUNNING, jnp.int32))


def training_scenario(cfg: TrainConfig, ref: ref_mod.Reference) -> rollout.Scenario:
    """True plant, the paper's nominal model with gain cfg.lam, reference `ref`, no disturbance."""
    return rollout.Scenario(plant=plant.true_plant(), controller=ctl.Controller(plant.nominal_plant(), cfg.lam),
                            reference=ref, disturbance=None)


def episode_keys(key: jax.Array, n: jax.Array, ref_every: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(reference, initial-state, noise) keys of episode n: functions of the run key and n only."""
    k_ep, k_ref = jax.random.split(key)
    k_x0, k_noise = jax.random.split(jax.random.fold_in(k_ep, n))
    return jax.random.fold_in(k_ref, n // ref_every), k_x0, k_noise


def collect(cfg: TrainConfig, actor_params, key: jax.Array, n: jax.Array) -> tuple[rollout.Trajectory, jax.Array]:
    """Roll out episode n of a run with the stochastic policy; returns (trajectory, rewards)."""
    k_ref, k_x0, k_noise = episode_keys(key, n, cfg.ref_every)
    scn = training_scenario(cfg, ref_mod.sample_reference(k_ref, cfg.ref_spread))
    x0 = rollout.initial_state(k_x0)
    xi = jax.random.normal(k_noise, (cfg.spec.steps,))

    def d_hat_fn(obs, xi_k):
        mu, log_std = networks.actor_apply(cfg.net, actor_params, obs)
        return mu + jnp.exp(log_std) * xi_k

    traj = rollout.episode(scn, x0, d_hat_fn, xi, cfg.spec)
    t_next = rollout.control_times(cfg.spec) + cfg.spec.control_dt
    return traj, rollout.reward(traj.eta_next, t_next, cfg.reward_time_unit)


def loss_fn(cfg: TrainConfig, params: dict, w_baseline: jax.Array, traj: rollout.Trajectory,
            rewards: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Actor loss plus w_baseline * critic loss for one episode; aux = G_0."""
    mu, log_std = networks.actor_apply(cfg.net, params["actor"], traj.obs)
    values = networks.critic_apply(cfg.net, params["critic"], traj.obs)
    weights, g = losses.policy_weights(rewards, values, w_baseline, cfg.gamma, cfg.gae_beta)
    la = losses.actor_loss(losses.gaussian_log_prob(traj.d_hat, mu, log_std), weights)
    lc = losses.critic_loss(values, g, cfg.net.value_scale)
    return la + w_baseline * lc, g[0]


def _finite(tree) -> jax.Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def train_episode(cfg: TrainConfig, s: TrainState) -> tuple[TrainState, jax.Array]:
    """One episode and one update of one run; returns (new state, outputs (len(OUTPUTS),))."""
    traj, rewards = collect(cfg, s.params["actor"], s.key, s.episode)
    grads, g0 = jax.grad(lambda p: loss_fn(cfg, p, s.w_baseline, traj, rewards), has_aux=True)(s.params)
    opt = optimiser(s.kappa, cfg)
    upd_a, opt_a = opt.update(grads["actor"], s.opt_actor, s.params["actor"])
    upd_c, opt_c = opt.update(grads["critic"], s.opt_critic, s.params["critic"])
    params = {"actor": optax.apply_updates(s.params["actor"], upd_a),
              "critic": optax.apply_updates(s.params["critic"], upd_c)}

    alpha_max = jnp.maximum(jnp.max(jnp.abs(traj.obs[:, 0])), jnp.abs(traj.final[0]))
    ok = jnp.isfinite(g0) & _finite(params) & (alpha_max <= cfg.alpha_limit)
    stop = stopping.update(cfg.stop, s.stop, jnp.where(ok, g0, 0.0))
    reason = jnp.where(~ok, DIVERGED,
                       jnp.where(stop.stopped, EARLY_STOP, jnp.where(stop.n >= cfg.episodes, BUDGET, RUNNING)))
    stop = stop.replace(stop_episode=jnp.where(reason != RUNNING, stop.n, -1))
    new = TrainState(params=params, opt_actor=opt_a, opt_critic=opt_c, stop=stop, key=s.key, kappa=s.kappa,
                     w_baseline=s.w_baseline, reason=reason.astype(jnp.int32))
    new = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, s.replace(stop=stop, reason=new.reason))

    t = rollout.control_times(cfg.spec)
    steady = t >= cfg.steady_after
    err = traj.error
    steady_rmse = jnp.sqrt(jnp.sum(jnp.where(steady, err * err, 0.0)) / jnp.maximum(jnp.sum(steady), 1))
    out = jnp.stack([g0, steady_rmse, new.params["actor"]["log_std"]])

    frozen = s.reason != RUNNING
    new = jax.tree.map(lambda a, b: jnp.where(frozen, b, a), new, s)
    return new, jnp.where(frozen, jnp.nan, out)


def run_chunk(cfg: TrainConfig, s: TrainState) -> tuple[TrainState, jax.Array]:
    """cfg.chunk episodes of one run: (state, outputs (chunk, len(OUTPUTS)))."""
    return jax.lax.scan(lambda st, _: train_episode(cfg, st), s, None, length=cfg.chunk)


def main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.train --algo baseline --lr 1e-4 --seeds 1 --episodes 600 --out DIR`."""
    from aerojax import cli, sweep

    p = cli.Parser(prog="python -m aerojax.train", description="Train runs of one algorithm in parallel.")
    p.add_argument("--algo", choices=sorted(sweep.ALGOS), default="baseline",
                   help="baseline = REINFORCE-with-baseline (default), reinforce = vanilla REINFORCE")
    p.add_argument("--lr", type=cli.positive_float, nargs="+", default=[1e-4],
                   help="initial learning rate(s) kappa (default 1e-4)")
    p.add_argument("--seeds", type=cli.positive_int, default=1, help="seeds per learning rate (default 1)")
    cli.add_training_flags(p, "runs/train")
    args = p.parse_args(argv)
    runs = sweep.grid([args.algo], args.lr, args.seeds, args.seed)
    return cli.run_training(args, runs, "train")


if __name__ == "__main__":
    raise SystemExit(main())
