"""Deterministic evaluation over many initial conditions; `python -m aerojax.evaluate`.

Feedback linearisation alone ("fl", d_hat = 0) and, given a checkpoint, FL plus the learned
compensator ("fl_rl", d_hat = mu_theta(s), Eq. 14) are simulated from the same initial conditions
(and the same injected disturbances with `--disturbance`) as one vmapped program each. Initial
conditions come from the paper's rho_0 with a fixed seed, unless pinned by --alpha0 / --omega0.
The reference is the paper's nominal alpha_d = pi/4 sin(pi t / 5).

Writes DIR/metrics.json, DIR/trajectories.npz and DIR/response.png (see `write_outputs`).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from aerojax import checkpoint, networks
from aerojax import disturbance as dist_mod
from aerojax import metrics as met
from aerojax import reference as ref_mod
from aerojax import rollout

MeanFn = Callable[[object, jax.Array], jax.Array]


def zero_compensator(params, obs: jax.Array) -> jax.Array:
    """d_hat = 0: feedback linearisation alone."""
    return jnp.zeros((), obs.dtype)


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """What to evaluate: `runs` episodes from seed `seed`; `alpha0` (rad) / `omega0` (rad/s) pin
    alpha(0) / alpha_dot(0) for every run; `disturbance` injects a random d(t) per run drawn from
    `disturbance_range`; metrics' steady window starts at `steady_after` seconds."""

    runs: int = 100
    seed: int = 0
    alpha0: float | None = None
    omega0: float | None = None
    disturbance: bool = False
    disturbance_range: dist_mod.DisturbanceRange = dist_mod.DisturbanceRange()
    steady_after: float = 10.0
    spec: rollout.EpisodeSpec = rollout.EpisodeSpec()


def draw_conditions(cfg: EvalConfig) -> tuple[jax.Array, dist_mod.Disturbance | None]:
    """Initial states (runs, 2) and, with cfg.disturbance, a batched Disturbance (runs,)."""
    k_x0, k_d = jax.random.split(jax.random.PRNGKey(cfg.seed))
    x0s = jax.vmap(rollout.initial_state)(jax.random.split(k_x0, cfg.runs))
    if cfg.alpha0 is not None:
        x0s = x0s.at[:, 0].set(cfg.alpha0)
    if cfg.omega0 is not None:
        x0s = x0s.at[:, 1].set(cfg.omega0)
    dists = None
    if cfg.disturbance:
        sample = functools.partial(dist_mod.sample_disturbance, rng=cfg.disturbance_range)
        dists = jax.vmap(sample)(jax.random.split(k_d, cfg.runs))
    return x0s, dists


@functools.partial(jax.jit, static_argnames=("mean_fn", "spec", "steady_after"))
def simulate(scn: rollout.Scenario, x0s: jax.Array, dists, params, mean_fn: MeanFn,
             spec: rollout.EpisodeSpec, steady_after: float = 10.0) -> dict[str, jax.Array]:
    """Run len(x0s) deterministic episodes of `scn` (one per initial state and disturbance) with
    d_hat = mean_fn(params, obs). Returns arrays with a leading run axis: `alpha`, `alpha_d`,
    `error` on the fine grid `time` (100 Hz incl. t = 0), `voltage` and `d_hat` at the control
    instants `time_control`, the injected `d_ext` on the fine grid, and every metric."""
    dt, n = spec.plant_dt, spec.steps * spec.substeps
    time = jnp.arange(n + 1, dtype=jnp.float32) * dt

    def one(x0, dist):
        s = scn.replace(disturbance=dist)
        traj = rollout.episode(s, x0, lambda obs, xi: mean_fn(params, obs), jnp.zeros(spec.steps), spec,
                               record_substeps=True)
        states = jnp.concatenate([x0[None], traj.substates.reshape(n, 2)])
        alpha_d = ref_mod.desired(s.reference, time)[0]
        error = states[:, 0] - alpha_d
        d_ext = jnp.zeros_like(time) if dist is None else dist_mod.disturbance(dist, time)
        out = {"alpha": states[:, 0], "alpha_dot": states[:, 1], "alpha_d": alpha_d, "error": error,
               "voltage": traj.voltage, "d_hat": traj.d_hat, "d_ext": d_ext}
        out.update(met.episode_metrics(time, error, traj.voltage, steady_after))
        return out

    out = jax.vmap(one)(x0s, dists)
    out["time"] = time
    out["time_control"] = rollout.control_times(spec)
    return out


def evaluate(cfg: EvalConfig, controllers: dict[str, tuple[MeanFn, object]],
             scn: rollout.Scenario | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Simulate every named controller (name -> (mean_fn, params)) on the same conditions."""
    scn = rollout.paper_scenario() if scn is None else scn
    x0s, dists = draw_conditions(cfg)
    results = {}
    for name, (mean_fn, params) in controllers.items():
        out = simulate(scn, x0s, dists, params, mean_fn, cfg.spec, cfg.steady_after)
        results[name] = {k: np.asarray(v) for k, v in out.items()}
    return results


def metrics_json(results: dict[str, dict[str, np.ndarray]], cfg: EvalConfig) -> dict:
    """metrics.json content: per controller the run-averaged metrics with std, ci95, per_run."""
    doc = {name: met.summarise({m: r[m] for m in met.METRIC_NAMES}) for name, r in results.items()}
    conf = dataclasses.asdict(cfg)
    doc["config"] = conf
    return doc


def write_outputs(out_dir, results, cfg: EvalConfig, extra: dict | None = None) -> dict:
    """Write metrics.json, trajectories.npz (keys '<controller>/<field>' plus 'time' and
    'time_control') and response.png into out_dir; returns the metrics document."""
    import json
    import pathlib

    from aerojax import plots

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_json(results, cfg)
    if extra:
        doc["config"].update(extra)
    (out / "metrics.json").write_text(json.dumps(doc, indent=2))
    first = next(iter(results.values()))
    arrays = {"time": first["time"], "time_control": first["time_control"]}
    for name, r in results.items():
        for k in ("alpha", "alpha_d", "error", "voltage", "d_hat", "d_ext"):
            arrays[f"{name}/{k}"] = r[k]
    np.savez_compressed(out / "trajectories.npz", **arrays)
    title = "with injected disturbance" if cfg.disturbance else "random initial conditions"
    plots.response(results, out / "response.png", title=f"{first['alpha'].shape[0]} runs, {title}")
    return doc


def learned_compensator(net: networks.NetConfig, actor_params, obs: jax.Array) -> jax.Array:
    """d_hat = mu_theta(s) (Eq. 14), the deterministic deployed compensator."""
    return networks.actor_apply(net, actor_params, obs)[0]


@functools.lru_cache(maxsize=16)
def learned_mean_fn(net: networks.NetConfig) -> MeanFn:
    """The deployed compensator for one architecture, one object per NetConfig (so `simulate`
    compiles once for every policy of that architecture)."""
    return functools.partial(learned_compensator, net)


def load_policy(train_dir, run: int | None = None) -> tuple[MeanFn, object, dict]:
    """(mean_fn, actor params, run summary) of run `run` of a training output directory; by default
    the REINFORCE-with-baseline run (else any run) with the best final mean return."""
    import json
    import pathlib

    from aerojax import sweep

    d = pathlib.Path(train_dir)
    if not (d / "config.json").is_file() or not (d / "runs.json").is_file():
        raise ValueError(f"{d} has no config.json/runs.json")
    cfg, runs, _, _ = sweep.read_config(d)
    summaries = json.loads((d / "runs.json").read_text())
    if run is None:
        scored = [s for s in summaries if s["final_mean_return"] is not None and not s["non_finite"]]
        pool = [s for s in scored if s["algo"] == "baseline"] or scored
        if not pool:
            raise ValueError("no run with a finite return")
        run = max(pool, key=lambda s: s["final_mean_return"])["index"]
    if not 0 <= run < len(runs):
        raise ValueError(f"--run {run} is out of range: the checkpoint has runs 0..{len(runs) - 1}")
    one = networks.init_params(jax.random.PRNGKey(0), cfg.net)
    template = jax.tree.map(lambda x: np.zeros((len(runs),) + x.shape, x.dtype), one)
    params = checkpoint.load_tree(d / "params.npz", template)
    actor = jax.tree.map(lambda x: jnp.asarray(x[run]), params["actor"])
    return learned_mean_fn(cfg.net), actor, summaries[run]


def main(argv: list[str] | None = None) -> int:
    from aerojax import cli

    args = cli.parse_evaluate(argv)
    cli.setup_jax(devices=1)
    cfg = EvalConfig(runs=args.runs, seed=args.seed, alpha0=args.alpha0, omega0=args.omega0,
                     disturbance=args.disturbance)
    controllers: dict[str, tuple[MeanFn, object]] = {"fl": (zero_compensator, None)}
    extra = {}
    if args.checkpoint is not None:
        try:
            policy_fn, params, info = load_policy(args.checkpoint, args.run)
        except (checkpoint.CheckpointError, ValueError) as err:
            cli.die(cli.UsageError("--checkpoint", args.checkpoint, f"a training output directory ({err})"))
        controllers["fl_rl"] = (policy_fn, params)
        extra = {"checkpoint": str(args.checkpoint), "checkpoint_run": info}
    results = evaluate(cfg, controllers)
    doc = write_outputs(args.out, results, cfg, extra)
    for name in controllers:
        m = doc[name]
        print(f"{name:6s} rmse {m['rmse']:.4f} rad  rmse_steady {m['rmse_steady']:.4f} rad  "
              f"iae {m['iae']:.3f} rad s  max|e|_steady {m['max_abs_error_steady']:.4f} rad  "
              f"rms V {m['rms_voltage']:.2f} V  max|V| {m['max_abs_voltage']:.2f} V")
    print(f"wrote {args.out}/metrics.json, trajectories.npz, response.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
