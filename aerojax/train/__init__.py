"""One jitted chunk of training episodes of any learner (aerojax/learners), and what every run
has around its learning: the status decision, the logged outputs, the periodic evaluation.

One *run* is one agent (its learner's state: networks, optimiser states, for SAC a replay
buffer; a PRNG key; early-stopping states; its status). A chunk advances every run by `chunk`
episodes; runs are independent and are
batched with `vmap` (and sharded over CPU devices by `aerojax.sweep`). Per-run hyperparameters that
a sweep varies (initial learning rate kappa, the algorithm switch, the seed) are traced values in
the state, so all runs share one compiled program. The command line is `python -m aerojax.train`
(aerojax/train/__main__.py, through aerojax.cli).

Per episode n of a run (keys derive from the run's seed and n only, so results do not depend on
how episodes are grouped into chunks or runs into programs):
1. every `ref_every` episodes a new reference amplitude/frequency is drawn (reference.py), x0 ~
   rho_0 and the exploration noise xi ~ N(0, 1) for all T steps (episodes.episode_start);
2. the learner's episode (learners.get(name).episode): REINFORCE(-with-baseline) rolls out the
   stochastic policy of Eq. (13) with rewards (15) and takes one update (learners/pg.py), SAC
   learns at every step (learners/sac.py);
3. the early-stopping rule (stopping.py) sees the episode's return G_0 (discounted: the sum inside J,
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
import types

import jax
import jax.numpy as jnp
import numpy as np

from aerojax import env, learners, memory, metrics, networks, returns, rollout, run, stopping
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


def init_state(cfg: TrainConfig, seed: jax.Array, hyper: Hyper, learner: str = "pg"):
    """Fresh state of one run of `learner` (static: the runs' run.learner; learners.get): its
    networks from the first half of PRNGKey(seed) (init_draw), the data key the other half; the
    stopping states and status every run has (init_rest)."""
    return init_rest(cfg, seed, hyper, init_draw(cfg.net, seed, draw_scalars(cfg, hyper), learner), learner)


def draw_scalars(cfg: TrainConfig, hyper: Hyper) -> jax.Array:
    """(actor_out_gain, log_std_init) of a run (its traced values or cfg's) as float32 (2,): what
    the draw of its networks reads beside cfg.net (init_draw)."""
    h = run.resolve(cfg, jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), hyper))
    return jnp.stack([jnp.asarray(h.actor_out_gain, jnp.float32), jnp.asarray(h.log_std_init, jnp.float32)])


def init_draw(net, seed: jax.Array, scalars: jax.Array, learner: str = "pg") -> dict:
    """A run's networks {'actor', 'critic'} from the first half of PRNGKey(seed), with the scalars
    of draw_scalars: a function of the networks' configuration `net` (networks.NetConfig) alone, so
    one compiled draw serves every training of those networks (schedule.init_host_state)."""
    k_init, _ = jax.random.split(jax.random.PRNGKey(seed))
    gain, log_std = scalars[0], scalars[1]
    return learners.get(learner).draw(k_init, net, types.SimpleNamespace(actor_out_gain=gain, log_std_init=log_std))


def init_rest(cfg: TrainConfig, seed: jax.Array, hyper: Hyper, params: dict, learner: str = "pg"):
    """A fresh run's state around its drawn networks `params` (init_draw): the learner's own fields
    (optimiser states, ...), the data key (the second half of PRNGKey(seed)), the stopping states
    and status every run has."""
    _, k_data = jax.random.split(jax.random.PRNGKey(seed))
    hyper = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), hyper)
    h = run.resolve(cfg, hyper)
    common = dict(stop=stopping.init(cfg.stop), stop_eval=stopping.init(eval_rule(cfg)), key=k_data,
                  reason=jnp.asarray(RUNNING, jnp.int32), hyper=hyper)
    return learners.get(learner).init(cfg, params, h, common)


def init_params(cfg: TrainConfig, key: jax.Array, learner: str = "pg") -> dict:
    """One run's {'actor', 'critic'} networks as init_state draws them from `key` with cfg's
    scalars (the layout of params.npz)."""
    return learners.get(learner).draw(key, cfg.net)


def episode_rule(cfg: TrainConfig, h: Hyper | None = None) -> tuple[stopping.StopRule, object, object]:
    """(rule, patience, mode) applied to every training episode's return: cfg.stop with the run's
    patience h.patience and delta's unit h.delta_mode, or (stop_return = "eval") a one-episode
    window whose patience exceeds the budget h.episodes: it only counts episodes, never fires
    (mode None: the rule's own). h: the run's resolved scalars (default cfg's; inside a program
    the RUNTIME values are data, run.with_numbers)."""
    h = run.resolve(cfg, h)
    if cfg.stop_return == "eval":
        return stopping.StopRule(window=1, patience=1), h.episodes + 1, None
    return cfg.stop, h.patience, h.delta_mode


def eval_rule(cfg: TrainConfig) -> stopping.StopRule:
    """The rule applied to the periodic evaluations (stop_return = "eval"): cfg.stop with window and
    patience counted in evaluations, W / eval_every and P / eval_every (a one-sample placeholder
    for the other readings). Inside a program the patience is eval_patience's."""
    if cfg.stop_return != "eval" or not cfg.eval_every:
        return stopping.StopRule(1, 1)
    return dataclasses.replace(cfg.stop, window=max(1, cfg.stop.window // cfg.eval_every),
                               patience=max(1, cfg.stop.patience // cfg.eval_every))


def eval_patience(cfg: TrainConfig, h: Hyper | None = None):
    """The patience of eval_rule in evaluations, max(1, P / eval_every), from the run's patience
    h.patience (a program's datum, run.RUNTIME)."""
    if cfg.stop_return != "eval" or not cfg.eval_every:
        return 1
    return jnp.maximum(1, run.resolve(cfg, h).patience // cfg.eval_every)


def env_params(cfg: TrainConfig, h: Hyper | None = None) -> env.EnvParams:
    """The training environment of cfg with a run's scalars h: env.build (the one builder)."""
    return env.build(cfg, run.resolve(cfg, h))


def _finite(tree) -> jax.Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def decide(cfg: TrainConfig, old: object, new: object, traj: rollout.Trajectory,
           g0: jax.Array) -> object:
    """The status decision after an update: divergence (non-finite return or parameters, or
    |alpha| beyond alpha_limit: keep `old`'s parameters), the early-stopping rule, the budget."""
    h = run.resolve(cfg, old.hyper)
    alpha_max = jnp.maximum(jnp.max(jnp.abs(traj.obs[:, 0])), jnp.abs(traj.final[0]))
    ok = jnp.isfinite(g0) & _finite(new.params) & (alpha_max <= h.alpha_limit)
    seen = _seen(h.stop_return, g0, jnp.sum(traj.reward))
    rule, patience, mode = episode_rule(cfg, h)
    stop = stopping.update(rule, old.stop, jnp.where(ok, seen, 0.0), h.delta, patience, mode)
    reason = jnp.where(~ok, DIVERGED,
                       jnp.where(stop.stopped, EARLY_STOP, jnp.where(stop.n >= h.episodes, BUDGET, RUNNING)))
    stop = stop.replace(stop_episode=jnp.where(reason != RUNNING, stop.n, -1))
    reason = reason.astype(jnp.int32)
    return jax.tree.map(lambda a, b: jnp.where(ok, a, b), new.replace(stop=stop, reason=reason),
                        old.replace(stop=stop, reason=reason))


def _seen(stop_return, g0, total):
    """The return of a training episode the rule sees: G_0 with stop_return discounted, else the
    plain sum (stop_return its code in run.STOP_RETURNS: an int constant, or a program's datum)."""
    discounted = run.STOP_RETURNS.index("discounted")
    if isinstance(stop_return, int):
        return g0 if stop_return == discounted else total
    return jnp.where(stop_return == discounted, g0, total)


def summary(cfg: TrainConfig, traj: rollout.Trajectory, g0: jax.Array, s: object,
            diag: jax.Array) -> jax.Array:
    """The logged outputs of one episode, in the order of OUTPUTS: G_0, steady RMSE at the control
    instants (metrics.steady_rmse with t >= steady_after), log sigma after the decision, the
    undiscounted return, then the diagnostics `diag` of `update`."""
    h = run.resolve(cfg, s.hyper)
    steady_rmse = metrics.steady_rmse(rollout.control_times(cfg.spec), traj.error, h.steady_after)
    return jnp.concatenate([jnp.stack([g0, steady_rmse, s.params["actor"]["log_std"], jnp.sum(traj.reward)]), diag])


def train_episode(cfg: TrainConfig, s, critic: bool = True, learner: str = "pg") -> tuple[object, jax.Array]:
    """One training episode of one run and its learning (learners.get(learner).episode), then the
    status decision; returns (new state, outputs (len(OUTPUTS),)). A run that had already stopped
    is returned unchanged, with NaN outputs. `critic`: False for vanilla REINFORCE's programs
    (learners.pg.update). The run's scalars are those of s.hyper (run.resolve)."""
    updated, traj, g0, diag = learners.get(learner).episode(cfg, run.resolve(cfg, s.hyper), s, critic)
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

    mem = memory.of(cfg, h)

    def one(x0, key):
        state0 = env.init_state(params, x0, sensor_key=key)
        if mem is None:
            traj = rollout.episode(params, state0,
                                   lambda obs, xi: networks.d_hat_deploy(cfg.net, actor_params, obs, h), zeros)
        else:  # the compensator with memory (aerojax.memory), its integrator carried through the episode
            traj = rollout.episode(params, state0,
                                   lambda obs, xi, c: memory.act(cfg.net, mem, actor_params, obs, c, h), zeros,
                                   observer=(memory.init(mem, env.observe(state0)),
                                             lambda c, obs, v: memory.update(mem, c, obs, v)))
        g0 = returns.discounted_returns(traj.reward, h.gamma)[0]
        return jnp.stack([g0, jnp.sum(traj.reward), metrics.steady_rmse(t, traj.error, h.steady_after)])

    keys = jax.random.split(jax.random.PRNGKey(1), cfg.eval_runs)  # the sensors' noise, when modelled
    return jnp.mean(jax.vmap(one)(eval_conditions(cfg), keys), axis=0)


def eval_decide(cfg: TrainConfig, s: object, ev: jax.Array, nums: dict | None = None) -> object:
    """With stop_return = "eval": account for one periodic evaluation `ev` (EVAL_OUTPUTS) of a run
    after s.episode > 0 episodes; the rule (eval_rule) sees its G_0, and when it fires a run that is
    still running stops at this episode (EARLY_STOP). Non-finite evaluations are not counted. With
    the other readings the state is returned unchanged. nums: the RUNTIME values (run.numbers) as
    the program's data (None: cfg's own)."""
    if cfg.stop_return != "eval":
        return s
    h = run.resolve(cfg, run.with_numbers(s, nums).hyper)
    g = ev[0]
    se = stopping.update(eval_rule(cfg), s.stop_eval, jnp.where(jnp.isfinite(g), g, 0.0), h.delta,
                         eval_patience(cfg, h), h.delta_mode)
    se = jax.tree.map(lambda a, b: jnp.where(jnp.isfinite(g) & (s.reason == RUNNING), a, b), se, s.stop_eval)
    fire = se.stopped & (s.reason == RUNNING)
    stop = s.stop.replace(stopped=s.stop.stopped | fire, stop_episode=jnp.where(fire, s.stop.n, s.stop.stop_episode))
    return s.replace(stop_eval=se, stop=stop, reason=jnp.where(fire, EARLY_STOP, s.reason).astype(jnp.int32))


def run_chunk(cfg: TrainConfig, s, critic: bool = True, learner: str = "pg",
              nums: dict | None = None) -> tuple[object, jax.Array]:
    """cfg.chunk episodes of one run: (state, outputs (chunk, len(OUTPUTS))); see train_episode.
    nums: the RUNTIME values (run.numbers), data of the program, set in the run's Hyper for the
    chunk and removed from the state it returns (None: cfg's own, as constants)."""
    new, outs = jax.lax.scan(lambda st, _: train_episode(cfg, st, critic, learner), run.with_numbers(s, nums), None,
                             length=cfg.chunk)
    return (new if nums is None else run.without_numbers(new, s)), outs
