"""Deterministic evaluation over many initial conditions; `python -m aerojax.evaluate`.

Feedback linearisation alone ("fl", d_hat = 0) and, given a checkpoint, FL plus the learned
compensator ("fl_rl", d_hat = mu_theta(s), Eq. (14)) are simulated from the same initial conditions
(and the same injected disturbances with `--disturbance`, and the same perturbed plants with
`--param-spread S`: each run's true I_p, M_b, D_m, K_v, D_t drawn within +-S of Table 1 while the
controller keeps its nominal model) as one vmapped program each. Initial
conditions come from the paper's rho_0 with a fixed seed, unless pinned by --alpha0 / --omega0.
The reference is the paper's nominal alpha_d = pi/4 sin(pi t / 5).

The environment is env.build of a run description (`environment`): with a checkpoint, the one
the run was trained in (plant: a preset or the plant file's recorded values, lambda, voltage
limit, sensor model, timing), each value overridden only where given explicitly (ENV_PATHS);
without one, the paper's set-up with cfg's values. The classical compensators are designed for
that same environment (aerojax.compensators).

Memory is bounded for any number of runs: runs are simulated in batches of `batch` (the last one
padded, so one program serves all), every run's metrics are kept, the figure's mean and std bands
are accumulated over all runs batch by batch, and full trajectories are kept for the first
`keep_traces` runs only. Writes DIR/metrics.json, DIR/trajectories.npz and DIR/response.png
(see `write_outputs`).

Per run, besides the tracking and effort metrics (aerojax.metrics): the transient metrics of
aerojax.transients (overshoot and overshoot_beyond_steady as fractions of |e0|, rise_time,
settling_time_2/_5 with their settled_2/_5 flags, as a censored time equals the duration,
steady_band_entry, peak_voltage; in s and V), at the top level of each controller's
metrics.json entry; and the evidence for the Lyapunov bound (16)-(18) of aerojax.stability
(epsilon = sup |d_tilde|, eta_max_steady, eta_bound_ratio = eta_max_steady lam / epsilon, <= 1
inside epsilon/lam, inside_bound, corr_d_hat_d (NaN where d_hat is constant, as FL alone),
d_tilde_rms_steady; over t >= steady_after), under its "stability" key. The lumped disturbance
d = (f - f_hat)(alpha) + (b - b_hat) V + d_ext and d_tilde = d - d_hat of the kept runs go into
trajectories.npz (`<controller>/d_lumped`, `<controller>/d_tilde`, fine grid, rad/s^2).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from aerojax import atomic, baselines, compensators, plant, plantfile
from aerojax import disturbance as dist_mod
from aerojax import env, fields, memory, metrics, networks, plots, rundir, rollout, run, sensors, stability, transients
from aerojax import reference as ref_mod
from aerojax.fields import FINITE, FRACTION, NONNEG, NONNEG_INT, POSITIVE, POSITIVE_INT, param, validated

MeanFn = Callable[[object, jax.Array], jax.Array]
TRACES = ("alpha", "alpha_d", "error", "voltage", "d_hat", "d_ext", *stability.TRACES)
"""Per-run traces: on the fine grid `time` except voltage and d_hat (control instants)."""
RUN_METRICS = (*metrics.METRIC_NAMES, *transients.NAMES, *stability.NAMES)
"""Every per-run metric `evaluate` collects: tracking and effort, transients, stability evidence."""


@validated
@dataclasses.dataclass(frozen=True)
class EvalConfig(plantfile.Bound):
    """What to evaluate and how; every field with a help text is a flag of the evaluate CLI."""

    runs: int = param(100, "number of simulations (paper: 100)", POSITIVE_INT)
    seed: int = param(0, "seed of the initial conditions and disturbances (default 0)", NONNEG_INT)
    alpha0: float | None = param(None, "pin alpha(0) (rad) for every run (default: drawn from rho_0)", FINITE)
    omega0: float | None = param(None, "pin alpha_dot(0) (rad/s) for every run (default: drawn from rho_0)", FINITE)
    disturbance: bool = param(False, "inject a random d(t) per run")
    param_spread: float = param(0.0, "draw each run's true I_p, M_b, D_m, K_v, D_t uniformly within +-S "
                                     "(a fraction) of the --plant preset's; the controller keeps its nominal model "
                                     "(default 0, the preset itself)", FRACTION)
    spread_sigmas: float = plantfile.sigmas_param("each run's")
    disturbance_range: dist_mod.DisturbanceRange = dataclasses.field(default=dist_mod.DisturbanceRange())
    steady_after: float = param(metrics.STEADY_AFTER, "start of the steady window of the metrics, s (default 10)",
                                NONNEG)
    v_max: float | None = plant.v_max_param()
    plant: str = plant.preset_param()
    plant_file: plantfile.Record | None = plantfile.record_field()  # a plant file's values (plantfile.Bound)
    lam: float = param(run.TrainConfig().lam, "controller gain lambda of the law (4), 1/s (default: the "
                                              "checkpoint's, else 3 as the paper)", POSITIVE)
    sensor: sensors.SensorModel = dataclasses.field(default=sensors.SensorModel())
    batch: int = param(500, "simulations per vmapped batch: bounds the memory (default 500)", POSITIVE_INT)
    keep_traces: int = param(1000, "runs whose full trajectories go into trajectories.npz (default 1000)",
                             NONNEG_INT)
    spec: env.EpisodeSpec = dataclasses.field(default=env.EpisodeSpec())


ENV_PATHS = ("plant", "v_max", "lam", *(f"sensor.{f.name}" for f in dataclasses.fields(sensors.SensorModel)),
             *(f"spec.{f.name}" for f in dataclasses.fields(env.EpisodeSpec)))
"""The EvalConfig fields that describe the environment (the same paths in run.TrainConfig): with a
checkpoint each comes from the run's own description unless given explicitly."""


def environment(cfg: EvalConfig, trained: run.TrainConfig | None = None,
                explicit=None) -> tuple[run.TrainConfig, dict[str, dict]]:
    """The description whose env.build is the evaluation's environment, and where each of its
    ENV_PATHS values came from ({path: {"value", "from"}}, "from" one of "flag", "checkpoint",
    "default"). Without `trained` (a checkpoint's run.config_of) the base is run.TrainConfig();
    `explicit` names the ENV_PATHS given explicitly (the CLI's flags; default: those where cfg
    differs from EvalConfig()), which override the base."""
    if explicit is None:
        explicit = {p for p in ENV_PATHS if fields.get(cfg, p) != fields.get(EvalConfig(), p)}
    out = run.TrainConfig() if trained is None else trained
    for p in ENV_PATHS:  # a plant given explicitly with its values as cfg read them (a plant file's now)
        if p in explicit:
            out = fields.replace(out, p, fields.get(cfg, p)) if p != "plant" else \
                dataclasses.replace(out, plant=cfg.plant, plant_file=cfg.plant_file)
    source = {p: {"value": fields.get(out, p),
                  "from": "flag" if p in explicit else "checkpoint" if trained is not None else "default"}
              for p in ENV_PATHS}
    return out, source


def env_params(cfg: EvalConfig, trained: run.TrainConfig | None = None, explicit=None) -> env.EnvParams:
    """The evaluation environment: env.build of `environment(cfg, trained, explicit)` (the plant
    preset, lambda, the voltage limit, the sensor model and the timing; the nominal reference)."""
    return env.build(environment(cfg, trained, explicit)[0])


def draw_conditions(cfg: EvalConfig, base: plant.PlantParams | None = None
                    ) -> tuple[jax.Array, dist_mod.Disturbance | None, plant.PlantParams | None]:
    """Initial states (runs, 2), with cfg.disturbance a batched Disturbance (runs,), and with
    cfg.param_spread > 0 (or cfg.spread_sigmas > 0: plantfile.spread) a batched true PlantParams
    (runs,) drawn around `base` (default: cfg.plant's); None where not drawn. The three draws use
    independent keys of the seed (adding one leaves the others unchanged)."""
    k_x0, k_d = jax.random.split(jax.random.PRNGKey(cfg.seed))
    k_p = jax.random.fold_in(jax.random.PRNGKey(cfg.seed), 1)
    x0s = jax.vmap(env.initial_state)(jax.random.split(k_x0, cfg.runs))
    if cfg.alpha0 is not None:
        x0s = x0s.at[:, 0].set(cfg.alpha0)
    if cfg.omega0 is not None:
        x0s = x0s.at[:, 1].set(cfg.omega0)
    dists, plants, spread = None, None, plantfile.spread(cfg, cfg.param_spread)
    if cfg.disturbance:
        sample = functools.partial(dist_mod.sample_disturbance, rng=cfg.disturbance_range)
        dists = jax.vmap(sample)(jax.random.split(k_d, cfg.runs))
    if spread is not None:
        base = plantfile.of(cfg).params() if base is None else base
        plants = jax.vmap(lambda k: plant.perturbed_plant(k, spread, base))(jax.random.split(k_p, cfg.runs))
    return x0s, dists, plants


def sensor_keys(cfg: EvalConfig) -> jax.Array | None:
    """The per-run keys of the sensor noise (runs,), independent of the other draws (None: no sensor)."""
    if not cfg.sensor.enabled:
        return None
    return jax.random.split(jax.random.fold_in(jax.random.PRNGKey(cfg.seed), 2), cfg.runs)


@functools.partial(jax.jit, static_argnames=("mean_fn", "steady_after", "tune"))
def simulate(params: env.EnvParams, x0s: jax.Array, dists, policy_params, mean_fn: MeanFn,
             steady_after: float = metrics.STEADY_AFTER, plants=None, keys=None,
             tune: Callable | None = None) -> dict[str, jax.Array]:
    """Run len(x0s) deterministic episodes of `params` (one per initial state, disturbance and,
    when given, true plant and sensor-noise key) with d_hat = mean_fn(policy_params, obs); `tune`
    (hashable, static): a change of each run's environment after its true plant is set (the
    controller's own model or gain: baselines.OracleFL, baselines.SetLam). Returns arrays with a
    leading run axis: `alpha`, `alpha_d`, `error` on the fine grid `time` (100 Hz incl. t = 0),
    `voltage` and `d_hat` at the control instants `time_control`, the injected `d_ext` on the fine
    grid, the lumped disturbance `d_lumped` and `d_tilde` on the fine grid (stability.evidence,
    with the run's tuned environment), and every metric of RUN_METRICS."""
    spec = params.timing
    dt, n = spec.plant_dt, spec.steps * spec.substeps
    time = jnp.arange(n + 1, dtype=jnp.float32) * dt

    def one(x0, dist, true_plant, key):
        p = params if true_plant is None else params.replace(plant=true_plant)
        p = p if tune is None else tune(p)
        state0 = env.init_state(p, x0, disturbance=dist, sensor_key=key)
        if isinstance(mean_fn, baselines.Stateful):  # an observer: its state is carried through the episode
            c0 = mean_fn.init(policy_params, env.observe(state0))
            traj = rollout.episode(p, state0, lambda obs, xi, c: mean_fn.d_hat(policy_params, obs, c),
                                   jnp.zeros(spec.steps), record_substeps=True,
                                   observer=(c0, lambda c, obs, v: mean_fn.update(policy_params, c, obs, v)))
        else:
            traj = rollout.episode(p, state0, lambda obs, xi: mean_fn(policy_params, obs), jnp.zeros(spec.steps),
                                   record_substeps=True)
        states = jnp.concatenate([x0[None], traj.substates.reshape(n, 2)])
        alpha_d, alpha_d_dot, alpha_d_ddot = ref_mod.desired(state0.reference, time)
        error = states[:, 0] - alpha_d
        d_ext = jnp.zeros_like(time) if dist is None else dist_mod.disturbance(dist, time)
        out = {"alpha": states[:, 0], "alpha_dot": states[:, 1], "alpha_d": alpha_d, "error": error,
               "voltage": traj.voltage, "d_hat": traj.d_hat, "d_ext": d_ext}
        out.update(metrics.episode_metrics(time, error, traj.voltage, steady_after, params.v_max))
        out.update(transients.transient_metrics(time, error, traj.voltage, steady_after))
        out.update(stability.evidence(p, time, states[:, 0], states[:, 1], alpha_d, alpha_d_dot, traj.voltage,
                                      traj.d_hat, d_ext, steady_after, alpha_d_ddot=alpha_d_ddot))
        return out

    out = jax.vmap(one)(x0s, dists, plants, keys)
    out["time"] = time
    out["time_control"] = rollout.control_times(spec)
    return out


class _Moments:
    """Running mean and (population) std over runs of arrays (runs, T), in float64."""

    def __init__(self):
        self.n, self.s1, self.s2 = 0, None, None

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        s1, s2 = x.sum(axis=0), (x * x).sum(axis=0)
        self.s1 = s1 if self.s1 is None else self.s1 + s1
        self.s2 = s2 if self.s2 is None else self.s2 + s2
        self.n += x.shape[0]

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.s1 / self.n
        return m, np.sqrt(np.maximum(self.s2 / self.n - m * m, 0.0))


def _batches(cfg: EvalConfig, *conditions):
    """(start, count, conditions of the batch...), each batch padded to min(batch, runs) runs;
    a condition may be None."""
    size = min(cfg.batch, cfg.runs)
    for start in range(0, cfg.runs, size):
        idx = np.minimum(np.arange(start, start + size), cfg.runs - 1)
        yield (start, min(size, cfg.runs - start),
               *(None if c is None else jax.tree.map(lambda a: a[idx], c) for c in conditions))


def evaluate(cfg: EvalConfig, controllers: dict[str, tuple[MeanFn, object]],
             params: env.EnvParams | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Simulate every named controller (name -> (mean_fn, policy params) or (mean_fn, policy
    params, tune), see simulate) on the same conditions, in the environment `params` (default:
    env_params(cfg), cfg's own; a checkpoint's is env_params(cfg, policy.config), as `evaluate
    --checkpoint` uses it).

    Per controller: every metric of RUN_METRICS per run (runs,); the traces of TRACES for the
    first min(runs, keep_traces) runs (kept, T); `mean/<trace>` and `std/<trace>` over all runs;
    `time` and `time_control`."""
    params = env_params(cfg) if params is None else params
    x0s, dists, plants = draw_conditions(cfg, params.plant)
    keys = sensor_keys(cfg)
    kept = min(cfg.runs, cfg.keep_traces)
    results = {}
    for name, (mean_fn, policy_params, *tune) in controllers.items():
        tune = tune[0] if tune else None
        per_run = {m: [] for m in RUN_METRICS}
        traces = {k: [] for k in TRACES}
        moments = {k: _Moments() for k in TRACES}
        for start, count, x0b, db, pb, kb in _batches(cfg, x0s, dists, plants, keys):
            out = simulate(params, x0b, db, policy_params, mean_fn, cfg.steady_after, pb, kb, tune)
            for m in RUN_METRICS:  # copies: a view would keep the batch's buffers alive
                per_run[m].append(np.asarray(out[m])[:count].copy())
            for k in TRACES:
                a = np.asarray(out[k])[:count]
                moments[k].add(a)
                if start < kept:
                    traces[k].append(np.array(a[: kept - start]))
            times = np.array(out["time"]), np.array(out["time_control"])
            del out
        r = {m: np.concatenate(v) for m, v in per_run.items()}
        r.update({k: np.concatenate(v) if v else np.zeros((0,)) for k, v in traces.items()})
        for k, mo in moments.items():
            r[f"mean/{k}"], r[f"std/{k}"] = mo.result()
        r["time"], r["time_control"] = times
        results[name] = r
    return results


def metrics_json(results: dict[str, dict[str, np.ndarray]], cfg: EvalConfig) -> dict:
    """metrics.json content: per controller metrics.summarise of the metrics of METRIC_NAMES and
    transients.NAMES (run means at the top level, with std, ci95, per_run, ...) and, under
    "stability", the same summary of stability.NAMES."""
    doc = {}
    for name, r in results.items():
        doc[name] = metrics.summarise({m: r[m] for m in (*metrics.METRIC_NAMES, *transients.NAMES)})
        doc[name]["stability"] = metrics.summarise({m: r[m] for m in stability.NAMES})
    doc["config"] = dataclasses.asdict(cfg)
    return doc


def write_outputs(out_dir, results, cfg: EvalConfig, extra: dict | None = None) -> dict:
    """Write metrics.json, trajectories.npz (keys '<controller>/<field>' for the kept runs plus
    'time' and 'time_control') and response.png (bands over all runs) into out_dir; returns the
    metrics document."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_json(results, cfg)
    if extra:
        doc["config"].update(extra)
    atomic.write_text(out / "metrics.json", json.dumps(doc, indent=2))
    first = next(iter(results.values()))
    arrays = {"time": first["time"], "time_control": first["time_control"]}
    for name, r in results.items():
        for k in TRACES:
            arrays[f"{name}/{k}"] = r[k]
    atomic.save_npz(out / "trajectories.npz", compressed=True, **arrays)
    title = "with injected disturbance" if cfg.disturbance else "random initial conditions"
    plots.response(results, out / "response.png", title=f"{cfg.runs} runs, {title}")
    return doc


@functools.lru_cache(maxsize=16)
def learned_mean_fn(net: networks.NetConfig) -> MeanFn:
    """The deployed compensator d_hat_deploy (Eq. (14)) for one architecture, one object per NetConfig
    (so `simulate` compiles once for every policy of that architecture)."""
    return functools.partial(networks.d_hat_deploy, net)


def _memory_d_hat(net, p, obs, c):
    actor_params, mem = p
    return memory.act(net, mem, actor_params, obs, c)


def _memory_init(p, obs0):
    return memory.init(p[1], obs0)


def _memory_update(p, c, obs, voltage):
    return memory.update(p[1], c, obs, voltage)


@functools.lru_cache(maxsize=16)
def learned_memory_fn(net: networks.NetConfig) -> baselines.Stateful:
    """The deployed compensator with memory (aerojax.memory: base + mu_theta(s[, I])) as a stateful
    compensator of `simulate`, its params (actor params, memory.Memory); one object per
    architecture (so `simulate` compiles once per architecture)."""
    return baselines.Stateful(_memory_init, functools.partial(_memory_d_hat, net), _memory_update)


@dataclasses.dataclass(frozen=True)
class Policy:
    """A trained compensator read back from its run directory: the deployed mean (mean_fn, actor
    params; with memory, aerojax.memory, learned_memory_fn's and (actor params, Memory)),
    the run's summary (runs.json) and `config`, the static configuration the run was
    trained with (run.config_of: its grid values included), from which its environment is built."""

    mean_fn: MeanFn
    params: object
    info: dict
    config: run.TrainConfig


def best_run(summaries: list[dict]) -> int:
    """The REINFORCE-with-baseline run (else any run) with the best final mean return."""
    scored = [s for s in summaries if s["final_mean_return"] is not None and not s["non_finite"]]
    pool = [s for s in scored if s["algo"] == "baseline"] or scored
    if not pool:
        raise ValueError("no run with a finite return")
    return max(pool, key=lambda s: s["final_mean_return"])["index"]


def checkpoint_policy(train_dir, index: int | None = None) -> Policy:
    """Run `index` (default best_run) of a training output directory as a Policy; ValueError or
    checkpoint.CheckpointError when it cannot be read."""
    d = pathlib.Path(train_dir)
    if not rundir.is_finished(d):
        raise ValueError(f"{d} has no config.json/runs.json")
    cfg, runs = rundir.read_description(d)
    summaries = rundir.read_summaries(d)
    index = best_run(summaries) if index is None else index
    if not 0 <= index < len(runs):
        raise ValueError(f"--run {index} is out of range: the checkpoint has runs 0..{len(runs) - 1}")
    own = run.config_of(cfg, runs[index])
    params = rundir.load_params(d, cfg, len(runs), run.learner(runs))
    actor = jax.tree.map(lambda x: jnp.asarray(x[index]), params["actor"])
    mem = memory.of(own)
    if mem is not None:  # the compensator with memory: a stateful one, its integrator the trained controller's
        return Policy(learned_memory_fn(own.net), (actor, mem), summaries[index], own)
    return Policy(learned_mean_fn(own.net), actor, summaries[index], own)


def load_policy(train_dir, index: int | None = None) -> tuple[MeanFn, object, dict]:
    """(mean_fn, actor params, run summary) of checkpoint_policy."""
    p = checkpoint_policy(train_dir, index)
    return p.mean_fn, p.params, p.info


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """What `run_evaluation` did: the results per controller (as `evaluate` gives them), where each
    environment value came from (`environment`), the classical designs (`designs`), the
    environment (`params`) and the checkpoint's Policy (None without one)."""

    results: dict
    environment: dict
    designs: dict
    params: env.EnvParams
    policy: Policy | None


def run_evaluation(cfg: EvalConfig, names, checkpoint=None, index: int | None = None,
                   explicit=None) -> Evaluation:
    """The evaluation `python -m aerojax.evaluate` runs: the controllers `names` (compensators.NAMES)
    on the conditions of cfg, in the environment of run `index` of the run directory `checkpoint`
    (default: best_run) when given, with the ENV_PATHS in `explicit` taken from cfg instead
    (default: those where cfg differs from EvalConfig()), spread_sigmas's plants drawn from its
    plant file. ValueError or checkpoint.CheckpointError when the checkpoint cannot be read."""
    policy = None if checkpoint is None else checkpoint_policy(checkpoint, index)
    env_cfg, source = environment(cfg, None if policy is None else policy.config, explicit)
    params = env.build(env_cfg)
    controllers, designs = compensators.build(names, params,
                                              None if policy is None else (policy.mean_fn, policy.params))
    drawn = dataclasses.replace(cfg, plant=env_cfg.plant, plant_file=env_cfg.plant_file)  # the rel_std simulated
    return Evaluation(evaluate(drawn, controllers, params), source, designs, params, policy)
