"""Training state, optimiser and one jitted chunk of REINFORCE(-with-baseline) episodes.

One *run* is one agent (actor + critic + Adam states + PRNG key + early-stopping state). A chunk
advances every run by `chunk` episodes with one update per episode; runs are independent and are
batched with `vmap` (and sharded over CPU devices by `aerojax.sweep`). Per-run hyperparameters that
a sweep varies (initial learning rate kappa, the algorithm switch, the seed) are traced values in
the state, so all runs share one compiled program. The command line is `python -m aerojax.train`
(aerojax/train/__main__.py, through aerojax.cli).

Per episode n of a run (keys derive from the run's seed and n only, so results do not depend on
how episodes are grouped into chunks or runs into programs):
1. every `ref_every` episodes a new reference amplitude/frequency is drawn (reference.py);
2. x0 ~ rho_0, exploration noise xi ~ N(0, 1) for all T steps in one call;
3. rollout (env.step scanned by rollout.episode) with d_hat_k = mu(s_k) + sigma xi_k (Eq. (13)),
   rewards r_k (Eq. (15));
4. loss (losses.py), gradients, then per network: clip to global norm 0.5, Adam with the learning
   rate kappa (1 - u / episodes) after u updates (linear decay to 0 over the horizon);
5. the early-stopping rule (stopping.py) sees the episode's return G_0 (discounted: the sum inside J,
   Eq. (6)) or, with stop_return = "undiscounted", the plain sum of its rewards. With stop_return =
   "eval" it sees instead, every eval_every episodes, G_0 of the periodic deterministic evaluation
   (`eval_decide`, called between chunks by aerojax.sweep): the mean policy from fixed initial
   conditions with the nominal reference, a signal that changes only when the policy does.
A run that has stopped (early stop, budget, divergence) is frozen: its state no longer changes and
its per-episode outputs are NaN. A run diverges when its return or new parameters are non-finite
or the pitch leaves +-alpha_limit; it keeps the parameters from before the bad episode.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from aerojax import env, losses, metrics, networks, plant, returns, rollout, run, sac, stopping
from aerojax import reference as ref_mod
from aerojax.run import Hyper, TrainConfig

RUNNING, EARLY_STOP, BUDGET, DIVERGED = 0, 1, 2, 3
REASONS = {RUNNING: "running", EARLY_STOP: "early_stop", BUDGET: "budget", DIVERGED: "diverged"}
OUTPUTS = ("return", "steady_rmse", "log_std", "return_sum",
           "grad_norm_actor", "grad_norm_critic", "critic_rmse", "mu_abs_mean", "mu_abs_max")
"""Per-episode outputs of a chunk, in order: G_0 (discounted), RMS tracking error at the control
instants with t >= steady_after (rad), log sigma after the update, the undiscounted sum of the
episode's rewards; diagnostics: the global norms of the actor's and the critic's gradients before
clipping, the critic's RMS error against G_t (units of return), the mean and the largest |mu| of
the episode (rad/s^2; near mean_bound the bounded mean saturates)."""
EVAL_OUTPUTS = ("eval_return", "eval_return_sum", "eval_steady_rmse")
"""Outputs of the periodic deterministic evaluation, each a mean over the eval_runs episodes: the
discounted return G_0, the undiscounted return, the steady RMSE at the control instants (rad)."""


def padded_size(n_runs: int, devices: int) -> int:
    """The run axis is padded (with frozen copies of the last run) to a multiple of the devices."""
    return math.ceil(n_runs / devices) * devices


def run_specs(runs: list, pad_to: int, cfg: TrainConfig) -> tuple[jax.Array, Hyper, np.ndarray]:
    """(seeds (pad_to,) uint32, the stacked run.Hyper, the boolean pad mask) of `runs` (Run objects
    or their dicts) padded by repeating the last run to `pad_to`. The HYPER names that some run
    sets become traced values of every run (run.hyper_batch); the others stay cfg's constants (the
    numbers of a sweep without a grid are those of the configuration alone)."""
    runs = run.as_runs(runs)
    padded = runs + [runs[-1]] * (pad_to - len(runs))
    seeds = jnp.asarray([r.seed for r in padded], jnp.uint32)
    return seeds, run.hyper_batch(cfg, padded), np.arange(pad_to) >= len(runs)


@struct.dataclass
class TrainState:
    """Complete state of one run (every leaf gains a leading run axis when batched); `hyper` holds
    its traced scalars (kappa, w_baseline and the HYPER names a grid varies, run.Hyper)."""

    params: dict
    opt_actor: optax.OptState
    opt_critic: optax.OptState
    stop: stopping.StopState
    stop_eval: stopping.StopState
    key: jax.Array
    reason: jax.Array  # RUNNING, EARLY_STOP, BUDGET or DIVERGED
    hyper: Hyper

    @property
    def episode(self) -> jax.Array:
        """Episodes done."""
        return self.stop.n


def optimiser(kappa: jax.Array, cfg: TrainConfig, h: Hyper | None = None) -> optax.GradientTransformation:
    """Global-norm clipping (at h's max_grad_norm, default cfg's) then Adam with
    lr = kappa (1 - u / episodes) after u updates."""
    return optax.chain(optax.clip_by_global_norm(run.resolve(cfg, h).max_grad_norm),
                       optax.adam(optax.linear_schedule(kappa, 0.0, cfg.episodes)))


def init_state(cfg: TrainConfig, seed: jax.Array, hyper: Hyper, learner: str = "pg") -> TrainState | sac.SacState:
    """Fresh state of one run: networks from PRNGKey(seed) (the initial log sigma and the last
    layer's gain from the run's scalars), the data key split from it. learner "sac" (static: the
    runs' run.learner): a SAC run's sac.SacState, the same actor from the same key."""
    k_init, k_data = jax.random.split(jax.random.PRNGKey(seed))
    hyper = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), hyper)
    h = run.resolve(cfg, hyper)
    common = dict(stop=stopping.init(cfg.stop), stop_eval=stopping.init(eval_rule(cfg)), key=k_data,
                  reason=jnp.asarray(RUNNING, jnp.int32), hyper=hyper)
    if learner == "sac":
        return sac.init_state(cfg, sac.init_params(k_init, cfg.net, h), h, **common)
    params = networks.init_params(k_init, cfg.net, h)
    opt = optimiser(h.kappa, cfg, h)
    return TrainState(params=params, opt_actor=opt.init(params["actor"]), opt_critic=opt.init(params["critic"]),
                      **common)


def init_params(cfg: TrainConfig, key: jax.Array, learner: str = "pg") -> dict:
    """One run's {'actor', 'critic'} networks as init_state draws them (the layout of params.npz)."""
    return sac.init_params(key, cfg.net) if learner == "sac" else networks.init_params(key, cfg.net)


def episode_rule(cfg: TrainConfig) -> stopping.StopRule:
    """The rule applied to every training episode's return: cfg.stop, or (stop_return = "eval")
    a one-episode window whose patience exceeds the budget: it only counts episodes, never fires."""
    if cfg.stop_return == "eval":
        return stopping.StopRule(window=1, patience=cfg.episodes + 1)
    return cfg.stop


def eval_rule(cfg: TrainConfig) -> stopping.StopRule:
    """The rule applied to the periodic evaluations (stop_return = "eval"): cfg.stop with window and
    patience counted in evaluations, W / eval_every and P / eval_every (a one-sample placeholder
    for the other readings)."""
    if cfg.stop_return != "eval" or not cfg.eval_every:
        return stopping.StopRule(1, 1)
    return dataclasses.replace(cfg.stop, window=max(1, cfg.stop.window // cfg.eval_every),
                               patience=max(1, cfg.stop.patience // cfg.eval_every))


def env_params(cfg: TrainConfig, h: Hyper | None = None) -> env.EnvParams:
    """The training environment of cfg with a run's scalars h: env.build (the one builder)."""
    return env.build(cfg, run.resolve(cfg, h))


def episode_keys(key: jax.Array, n: jax.Array, ref_every: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(reference, initial-state, noise) keys of episode n: functions of the run key and n only."""
    k_ep, k_ref = jax.random.split(key)
    k_x0, k_noise = jax.random.split(jax.random.fold_in(k_ep, n))
    return jax.random.fold_in(k_ref, n // ref_every), k_x0, k_noise


def episode_start(cfg: TrainConfig, h: Hyper, key: jax.Array,
                  n: jax.Array) -> tuple[env.EnvParams, env.EnvState, jax.Array]:
    """(environment, initial state, exploration noise xi (T,)) of episode n of a run with resolved
    scalars h. With a param_spread S (traced by a grid, or a non-zero constant) the episode's true
    plant is drawn within +-S of the preset from the episode's own key (plant.perturbed_plant); at
    the constant 0 the program is the plain one (the preset's plant as a constant)."""
    k_ref, k_x0, k_noise = episode_keys(key, n, cfg.ref_every)
    params = env.build(cfg, h)
    if not (isinstance(h.param_spread, float) and h.param_spread == 0.0):  # robust training: this episode's plant
        params = params.replace(plant=plant.perturbed_plant(jax.random.fold_in(k_x0, 2), h.param_spread, params.plant))
    ref = ref_mod.sample_reference(k_ref, h.ref_spread)
    state0 = env.init_state(params, env.initial_state(k_x0), ref, sensor_key=jax.random.fold_in(k_x0, 1))
    return params, state0, jax.random.normal(k_noise, (cfg.spec.steps,))


def collect(cfg: TrainConfig, actor_params, key: jax.Array, n: jax.Array,
            h: Hyper | None = None) -> rollout.Trajectory:
    """Roll out episode n of a run (episode_start) with the stochastic policy of Eq. (13); the
    trajectory keeps the actor's hidden activations of every step (traj.aux) for the update."""
    h = run.resolve(cfg, h)
    params, state0, xi = episode_start(cfg, h, key, n)
    return rollout.episode(params, state0,
                           lambda obs, xi_k: networks.d_hat_train_trace(cfg.net, actor_params, obs, xi_k, h), xi,
                           with_aux=True)


def sac_update(cfg: TrainConfig, s: sac.SacState) -> tuple[sac.SacState, rollout.Trajectory, jax.Array, jax.Array]:
    """Episode s.episode of a SAC run, learning at every step (sac.episode): what `update` returns
    for a REINFORCE run (the same episode start: keys, plant, reference, x0 and noise)."""
    h = run.resolve(cfg, s.hyper)
    params, state0, xi = episode_start(cfg, h, s.key, s.episode)
    k_updates = jax.random.fold_in(episode_keys(s.key, s.episode, cfg.ref_every)[2], 1)  # minibatches, policy samples
    new, rec, diag = sac.episode(cfg, h, s, params, state0, xi, k_updates)
    traj = rollout.Trajectory(**rec)
    return new, traj, returns.discounted_returns(traj.reward, h.gamma)[0], diag


def _actor(cfg: TrainConfig, h: Hyper, actor_params, traj: rollout.Trajectory) -> tuple[jax.Array, jax.Array]:
    """(mu, log_std) over the episode's states: from the activations the rollout recorded (no
    second forward pass; networks.actor_replay) when it recorded them, else recomputed."""
    if traj.aux is None:
        return networks.actor_apply(cfg.net, actor_params, traj.obs, h)
    return networks.actor_replay(cfg.net, actor_params, traj.obs, traj.aux, h)


def loss_fn(cfg: TrainConfig, params: dict, w_baseline: jax.Array, traj: rollout.Trajectory,
            h: Hyper | None = None) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
    """Actor loss (11) plus w_baseline * critic loss (12) for one episode; aux = (G_0, the
    diagnostics (critic RMS error, mean |mu|, max |mu|)). Scalars from h (default cfg's)."""
    h = run.resolve(cfg, h)
    mu, log_std = _actor(cfg, h, params["actor"], traj)
    tau = rollout.control_times(cfg.spec) / cfg.spec.duration
    values = networks.critic_apply(cfg.net, params["critic"], traj.obs, tau, h)
    weights, g = losses.policy_weights(traj.reward, values, w_baseline, h.gamma, h.gae_beta)
    la = losses.actor_loss(losses.gaussian_log_prob(traj.d_hat, mu, log_std), weights)
    lc = losses.critic_loss(values, g, h.value_scale)
    diag = jnp.stack([jnp.sqrt(jnp.mean((values - g) ** 2)), jnp.mean(jnp.abs(mu)), jnp.max(jnp.abs(mu))])
    return la + w_baseline * lc, (g[0], jax.lax.stop_gradient(diag))


def actor_only_loss(cfg: TrainConfig, actor_params: dict, traj: rollout.Trajectory,
                    h: Hyper | None = None) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
    """Vanilla REINFORCE's loss without the critic it does not use: the actor loss (11) with the
    normalised G_t. The same numbers as `loss_fn` with w_baseline = 0 (0 * A + G = G, and the
    critic term has no actor gradient), at the cost of the actor alone; the critic's RMS error in
    the diagnostics is NaN (a REINFORCE run has no trained critic)."""
    h = run.resolve(cfg, h)
    mu, log_std = _actor(cfg, h, actor_params, traj)
    g = returns.discounted_returns(traj.reward, h.gamma)
    la = losses.actor_loss(losses.gaussian_log_prob(traj.d_hat, mu, log_std),
                           jax.lax.stop_gradient(returns.normalise(g)))
    diag = jnp.stack([jnp.full((), jnp.nan, g.dtype), jnp.mean(jnp.abs(mu)), jnp.max(jnp.abs(mu))])
    return la, (g[0], jax.lax.stop_gradient(diag))


def _finite(tree) -> jax.Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def update(cfg: TrainConfig, s: TrainState,
           critic: bool = True) -> tuple[TrainState, rollout.Trajectory, jax.Array, jax.Array]:
    """Episode s.episode of a run and one optimiser step: (state with new parameters and Adam
    states, the episode's trajectory, its return G_0, the diagnostics of OUTPUTS[4:]). Stopping
    state and status are unchanged. critic = False (static; only for REINFORCE runs, w_baseline =
    0) skips the critic's forward and backward pass: its gradient is then the exact zero that
    w_baseline = 0 gives, and Adam still sees it, so every result is the same."""
    h = run.resolve(cfg, s.hyper)
    traj = collect(cfg, s.params["actor"], s.key, s.episode, h)
    if critic:
        grads, (g0, diag) = jax.grad(lambda p: loss_fn(cfg, p, h.w_baseline, traj, h), has_aux=True)(s.params)
    else:
        g_actor, (g0, diag) = jax.grad(lambda p: actor_only_loss(cfg, p, traj, h), has_aux=True)(s.params["actor"])
        grads = {"actor": g_actor, "critic": jax.tree.map(jnp.zeros_like, s.params["critic"])}
    norms = jnp.stack([optax.tree.norm(grads["actor"]), optax.tree.norm(grads["critic"])])
    opt = optimiser(h.kappa, cfg, h)
    upd_a, opt_a = opt.update(grads["actor"], s.opt_actor, s.params["actor"])
    upd_c, opt_c = opt.update(grads["critic"], s.opt_critic, s.params["critic"])
    params = {"actor": optax.apply_updates(s.params["actor"], upd_a),
              "critic": optax.apply_updates(s.params["critic"], upd_c)}
    return s.replace(params=params, opt_actor=opt_a, opt_critic=opt_c), traj, g0, jnp.concatenate([norms, diag])


def decide(cfg: TrainConfig, old: TrainState, new: TrainState, traj: rollout.Trajectory,
           g0: jax.Array) -> TrainState:
    """The status decision after an update: divergence (non-finite return or parameters, or
    |alpha| beyond alpha_limit: keep `old`'s parameters), the early-stopping rule, the budget."""
    h = run.resolve(cfg, old.hyper)
    alpha_max = jnp.maximum(jnp.max(jnp.abs(traj.obs[:, 0])), jnp.abs(traj.final[0]))
    ok = jnp.isfinite(g0) & _finite(new.params) & (alpha_max <= h.alpha_limit)
    seen = g0 if cfg.stop_return == "discounted" else jnp.sum(traj.reward)
    stop = stopping.update(episode_rule(cfg), old.stop, jnp.where(ok, seen, 0.0), h.delta)
    reason = jnp.where(~ok, DIVERGED,
                       jnp.where(stop.stopped, EARLY_STOP, jnp.where(stop.n >= cfg.episodes, BUDGET, RUNNING)))
    stop = stop.replace(stop_episode=jnp.where(reason != RUNNING, stop.n, -1))
    reason = reason.astype(jnp.int32)
    return jax.tree.map(lambda a, b: jnp.where(ok, a, b), new.replace(stop=stop, reason=reason),
                        old.replace(stop=stop, reason=reason))


def summary(cfg: TrainConfig, traj: rollout.Trajectory, g0: jax.Array, s: TrainState,
            diag: jax.Array) -> jax.Array:
    """The logged outputs of one episode, in the order of OUTPUTS: G_0, steady RMSE at the control
    instants (metrics.steady_rmse with t >= steady_after), log sigma after the decision, the
    undiscounted return, then the diagnostics `diag` of `update`."""
    h = run.resolve(cfg, s.hyper)
    steady_rmse = metrics.steady_rmse(rollout.control_times(cfg.spec), traj.error, h.steady_after)
    return jnp.concatenate([jnp.stack([g0, steady_rmse, s.params["actor"]["log_std"], jnp.sum(traj.reward)]), diag])


def train_episode(cfg: TrainConfig, s: TrainState, critic: bool = True) -> tuple[TrainState, jax.Array]:
    """One episode and one update of one run; returns (new state, outputs (len(OUTPUTS),)).
    A run that had already stopped is returned unchanged, with NaN outputs. `critic`: see update.
    The run's scalars are those of s.hyper (run.resolve). A SAC run (sac.SacState) learns within
    the episode (sac_update); the decision and outputs are the same."""
    updated, traj, g0, diag = sac_update(cfg, s) if isinstance(s, sac.SacState) else update(cfg, s, critic)
    new = decide(cfg, s, updated, traj, g0)
    out = summary(cfg, traj, g0, new, diag)
    frozen = s.reason != RUNNING
    new = jax.tree.map(lambda a, b: jnp.where(frozen, b, a), new, s)
    return new, jnp.where(frozen, jnp.nan, out)


def eval_episodes(cfg: TrainConfig) -> tuple[int, ...]:
    """After how many episodes the periodic evaluation runs: 0, every eval_every, and the budget
    (none when eval_every is 0)."""
    if not cfg.eval_every:
        return ()
    return tuple(sorted(set(range(0, cfg.episodes + 1, cfg.eval_every)) | {cfg.episodes}))


def n_evals(cfg: TrainConfig) -> int:
    """Number of periodic evaluations of a run."""
    return len(eval_episodes(cfg))


def eval_conditions(cfg: TrainConfig) -> jax.Array:
    """The fixed initial states (eval_runs, 2) of the periodic evaluation: rho_0 drawn from
    PRNGKey(0), the same for every run and every evaluation."""
    return jax.vmap(env.initial_state)(jax.random.split(jax.random.PRNGKey(0), cfg.eval_runs))


def evaluate_policy(cfg: TrainConfig, actor_params, hyper: Hyper | None = None) -> jax.Array:
    """The periodic deterministic evaluation of one run: d_hat = mu_theta(s) (Eq. (14)), the
    training environment and reward (env.build with the run's scalars `hyper`), the nominal
    reference, no exploration; means over the eval_runs episodes of EVAL_OUTPUTS."""
    h = run.resolve(cfg, hyper)
    params = env.build(cfg, h)
    zeros = jnp.zeros((cfg.spec.steps,))
    t = rollout.control_times(cfg.spec)

    def one(x0, key):
        traj = rollout.episode(params, env.init_state(params, x0, sensor_key=key),
                               lambda obs, xi: networks.d_hat_deploy(cfg.net, actor_params, obs, h), zeros)
        g0 = returns.discounted_returns(traj.reward, h.gamma)[0]
        return jnp.stack([g0, jnp.sum(traj.reward), metrics.steady_rmse(t, traj.error, h.steady_after)])

    keys = jax.random.split(jax.random.PRNGKey(1), cfg.eval_runs)  # the sensors' noise, when modelled
    return jnp.mean(jax.vmap(one)(eval_conditions(cfg), keys), axis=0)


def eval_decide(cfg: TrainConfig, s: TrainState, ev: jax.Array) -> TrainState:
    """With stop_return = "eval": account for one periodic evaluation `ev` (EVAL_OUTPUTS) of a run
    after s.episode > 0 episodes; the rule (eval_rule) sees its G_0, and when it fires a run that is
    still running stops at this episode (EARLY_STOP). Non-finite evaluations are not counted. With
    the other readings the state is returned unchanged."""
    if cfg.stop_return != "eval":
        return s
    h = run.resolve(cfg, s.hyper)
    g = ev[0]
    se = stopping.update(eval_rule(cfg), s.stop_eval, jnp.where(jnp.isfinite(g), g, 0.0), h.delta)
    se = jax.tree.map(lambda a, b: jnp.where(jnp.isfinite(g) & (s.reason == RUNNING), a, b), se, s.stop_eval)
    fire = se.stopped & (s.reason == RUNNING)
    stop = s.stop.replace(stopped=s.stop.stopped | fire, stop_episode=jnp.where(fire, s.stop.n, s.stop.stop_episode))
    return s.replace(stop_eval=se, stop=stop, reason=jnp.where(fire, EARLY_STOP, s.reason).astype(jnp.int32))


def run_chunk(cfg: TrainConfig, s: TrainState, critic: bool = True) -> tuple[TrainState, jax.Array]:
    """cfg.chunk episodes of one run: (state, outputs (chunk, len(OUTPUTS))). `critic`: see update."""
    return jax.lax.scan(lambda st, _: train_episode(cfg, st, critic), s, None, length=cfg.chunk)
