"""Many training runs as one sharded program, and the host loop around it.

Runs (algorithm x learning rate x seed) are stacked on a leading run axis; one jitted call
advances all of them by `cfg.chunk` episodes: `vmap` over the runs of a device, `shard_map` over
a 1-D mesh of CPU devices (the run axis is padded with frozen dummy runs to a multiple of the
device count). Between chunks the host copies the per-episode summaries, shows progress, writes
checkpoints and ends the loop when every run has stopped. Seeds are shared across settings
(seed s of REINFORCE at 1e-3 starts from the same networks and sees the same initial conditions
as seed s of the baseline at 1e-5): a paired comparison.

`python -m aerojax.sweep` runs the paper's protocol: both algorithms x kappa in {1e-3, 1e-4, 1e-5}
x --seeds seeds.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import pathlib
import signal
import sys

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from aerojax import checkpoint, configio, train
from aerojax.progress import Progress

ALGOS = {"baseline": 1.0, "reinforce": 0.0}
PAPER_LRS = (1e-3, 1e-4, 1e-5)


def grid(algos, lrs, seeds: int, seed0: int = 0) -> list[dict]:
    """One dict {algo, lr, seed} per run, algorithm-major then learning rate then seed."""
    return [{"algo": a, "lr": float(lr), "seed": seed0 + s} for a in algos for lr in lrs for s in range(seeds)]


def run_specs(runs: list[dict], pad_to: int) -> tuple[train.RunSpec, np.ndarray]:
    """Stacked RunSpec of the runs padded (by repeating the last) to `pad_to`, and the pad mask."""
    padded = runs + [runs[-1]] * (pad_to - len(runs))
    spec = train.RunSpec(kappa=jnp.asarray([r["lr"] for r in padded], jnp.float32),
                         w_baseline=jnp.asarray([ALGOS[r["algo"]] for r in padded], jnp.float32),
                         seed=jnp.asarray([r["seed"] for r in padded], jnp.uint32))
    return spec, np.arange(pad_to) >= len(runs)


def make_mesh(devices: int) -> Mesh:
    """1-D mesh 'runs' over the first `devices` devices."""
    avail = jax.devices()
    if devices > len(avail):
        raise ValueError(f"{devices} devices requested, {len(avail)} available")
    return Mesh(np.array(avail[:devices]), ("runs",))


@functools.lru_cache(maxsize=8)
def chunk_program(cfg: train.TrainConfig, devices: int):
    """The jitted chunk over all runs: state -> (state, outputs (runs, chunk, len(OUTPUTS)))."""
    mesh = make_mesh(devices)
    body = jax.vmap(functools.partial(train.run_chunk, cfg))
    sharded = jax.shard_map(body, mesh=mesh, in_specs=P("runs"), out_specs=P("runs"), check_vma=False)
    return jax.jit(sharded, donate_argnums=0), mesh


@functools.lru_cache(maxsize=8)
def _init_program(cfg: train.TrainConfig):
    return jax.jit(functools.partial(train.init_state, cfg))


def init_states(cfg: train.TrainConfig, runs: list[dict], devices: int) -> tuple[train.TrainState, int]:
    """Initial batched state (padded runs frozen), sharded over the mesh; returns (state, padded size)."""
    n = math.ceil(len(runs) / devices) * devices
    spec, pad = run_specs(runs, n)
    # One jitted init per run, stacked on the host: a vmapped init hangs in XLA:CPU (jax 0.10.2)
    # when a program holds eight or more batched QR decompositions (the orthogonal initialisers).
    init_one = _init_program(cfg)
    states = [init_one(jax.tree.map(lambda x: x[i], spec)) for i in range(n)]
    state = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *states)
    state = state.replace(reason=np.where(pad, train.BUDGET, state.reason).astype(np.int32))
    _, mesh = chunk_program(cfg, devices)
    return jax.device_put(state, NamedSharding(mesh, P("runs"))), n


@dataclasses.dataclass
class Progressed:
    """Host-side record of a sweep: per-episode outputs (runs, episodes, len(OUTPUTS)), NaN where
    a run did not train, and the index of the next chunk."""

    history: np.ndarray
    next_chunk: int = 0


def _summaries(cfg, runs, state, hist) -> list[dict]:
    reason = np.asarray(state.reason)[: len(runs)]
    stop_ep = np.asarray(state.stop.stop_episode)[: len(runs)]
    done = np.asarray(state.episode)[: len(runs)]
    out = []
    for i, r in enumerate(runs):
        ret = hist[i, :, 0]
        valid = ret[np.isfinite(ret)]
        last = valid[-100:]
        out.append({
            "index": i, "algo": r["algo"], "lr": r["lr"], "seed": r["seed"],
            "episodes": int(done[i]),
            "stop_episode": int(stop_ep[i]) if reason[i] != train.RUNNING else None,
            "stop_reason": train.REASONS[int(reason[i])],
            "final_mean_return": float(last.mean()) if last.size else None,
            "final_steady_rmse": float(np.nanmean(hist[i, :, 1][np.isfinite(ret)][-100:])) if last.size else None,
            "non_finite": bool(reason[i] == train.DIVERGED),
        })
    return out


def _best_recent_mean(recent: np.ndarray) -> float:
    """Best over runs of the mean of the finite returns in `recent` (runs, episodes); NaN if none."""
    ok = np.isfinite(recent)
    cnt = ok.sum(axis=1)
    if not cnt.any():
        return float("nan")
    means = np.where(ok, recent, 0.0).sum(axis=1) / np.maximum(cnt, 1)
    return float(means[cnt > 0].max())


def _last_finite(x: np.ndarray, n: int) -> np.ndarray:
    """The last n finite values of x, NaN-padded in front to length n."""
    v = x[np.isfinite(x)][-n:]
    return np.concatenate([np.full(n - v.size, np.nan, x.dtype), v])


def write_outputs(out: pathlib.Path, cfg, runs, state, prog: Progressed, figure: bool = True) -> list[dict]:
    """returns.npy, history.npz, runs.json, params.npz and (optionally) returns.png."""
    hist = prog.history
    np.save(out / "returns.npy", hist[:, :, 0])
    np.savez(out / "history.npz", **{k: hist[:, :, i] for i, k in enumerate(train.OUTPUTS)})
    summaries = _summaries(cfg, runs, state, hist)
    (out / "runs.json").write_text(json.dumps(summaries, indent=2))
    params = jax.tree.map(lambda x: np.asarray(x)[: len(runs)], state.params)
    checkpoint.save_tree(out / "params.npz", params)
    if figure:
        from aerojax import plots
        plots.returns_figure(hist[:, :, 0], runs, out / "returns.png")
    return summaries


def save_state(out: pathlib.Path, state, prog: Progressed) -> None:
    """The complete training state, for --resume (atomic)."""
    checkpoint.save_tree(out / "state.npz", {"state": state, "history": prog.history,
                                             "next_chunk": np.asarray(prog.next_chunk)})


def state_template(cfg, runs, devices) -> dict:
    """Shapes and dtypes of what `save_state` writes, from tracing alone (no compilation)."""
    n = math.ceil(len(runs) / devices) * devices
    spec, _ = run_specs(runs, n)
    state = jax.eval_shape(jax.vmap(functools.partial(train.init_state, cfg)), spec)
    return {"state": state,
            "history": jax.ShapeDtypeStruct((len(runs), cfg.episodes, len(train.OUTPUTS)), np.float32),
            "next_chunk": jax.ShapeDtypeStruct((), np.asarray(0).dtype)}


def load_state(out: pathlib.Path, cfg, runs, devices):
    """(state, Progressed) from out/state.npz, checked against the configuration."""
    data = checkpoint.load_tree(out / "state.npz", state_template(cfg, runs, devices))
    _, mesh = chunk_program(cfg, devices)
    st = jax.device_put(data["state"], NamedSharding(mesh, P("runs")))
    return st, Progressed(history=data["history"], next_chunk=int(data["next_chunk"]))


def write_config(out: pathlib.Path, cfg, runs, devices, checkpoint_every) -> None:
    doc = {"train": configio.to_dict(cfg), "runs": runs, "devices": devices,
           "checkpoint_every": checkpoint_every, "jax": jax.__version__}
    (out / "config.json").write_text(json.dumps(doc, indent=2))


def read_config(out: pathlib.Path):
    """(cfg, runs, devices, checkpoint_every) from out/config.json."""
    doc = json.loads((out / "config.json").read_text())
    return configio.from_dict(train.TrainConfig, doc["train"]), doc["runs"], doc["devices"], doc["checkpoint_every"]


def run(cfg: train.TrainConfig, runs: list[dict], devices: int, out_dir=None, *, resume: bool = False,
        checkpoint_every: int = 1000, progress: bool = True, label: str = "train",
        max_chunks: int | None = None) -> tuple[train.TrainState, Progressed, list[dict]]:
    """Train `runs` together until every run has stopped; write outputs into out_dir if given.

    checkpoint_every (episodes, rounded up to whole chunks; 0 disables) sets how often the
    complete state is saved. max_chunks stops the loop early (tests, benchmarks).
    """
    out = pathlib.Path(out_dir) if out_dir is not None else None
    program, _ = chunk_program(cfg, devices)
    if resume:
        state, prog = load_state(out, cfg, runs, devices)
    else:
        state, _ = init_states(cfg, runs, devices)
        prog = Progressed(history=np.full((len(runs), cfg.episodes, len(train.OUTPUTS)), np.nan, np.float32))
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            write_config(out, cfg, runs, devices, checkpoint_every)
    n_chunks = math.ceil(cfg.episodes / cfg.chunk)
    ckpt_chunks = max(1, math.ceil(checkpoint_every / cfg.chunk)) if checkpoint_every else 0
    bar = Progress(cfg.episodes, len(runs), label=label, enabled=progress)
    interrupted = []

    def on_sigint(signum, frame):  # first Ctrl-C: finish the chunk, save, stop; second: stop now
        if interrupted:
            raise KeyboardInterrupt
        interrupted.append(True)
        print(f"\n[{label}] Ctrl-C: saving after this chunk (again to abort without saving)", file=sys.stderr)

    old_handler = signal.signal(signal.SIGINT, on_sigint)
    run_eps = 0
    try:
        chunks_done = 0
        while prog.next_chunk < n_chunks and not interrupted:
            if max_chunks is not None and chunks_done >= max_chunks:
                break
            active_before = np.asarray(state.reason)[: len(runs)] == train.RUNNING
            if not active_before.any():
                break
            state, outs = program(state)
            outs = np.asarray(outs)[: len(runs)]
            e0 = prog.next_chunk * cfg.chunk
            e1 = min(e0 + cfg.chunk, cfg.episodes)
            prog.history[:, e0:e1] = outs[:, : e1 - e0]
            prog.next_chunk += 1
            chunks_done += 1
            run_eps += int(np.isfinite(outs[:, :, 0]).sum())
            active = int((np.asarray(state.reason)[: len(runs)] == train.RUNNING).sum())
            recent = prog.history[:, max(0, e1 - 100):e1, 0]
            best = _best_recent_mean(recent)
            bar.update(e1, active, run_eps, best)
            if out is not None and ckpt_chunks and prog.next_chunk % ckpt_chunks == 0 and active:
                save_state(out, state, prog)
        if interrupted and out is not None:
            save_state(out, state, prog)
    finally:
        signal.signal(signal.SIGINT, old_handler)
    active = int((np.asarray(state.reason)[: len(runs)] == train.RUNNING).sum())
    last = np.stack([_last_finite(h, 100) for h in prog.history[:, :, 0]])
    bar.update(min(prog.next_chunk * cfg.chunk, cfg.episodes), active, run_eps, _best_recent_mean(last), final=True)
    summaries = _summaries(cfg, runs, state, prog.history)
    if out is not None:
        save_state(out, state, prog)
        summaries = write_outputs(out, cfg, runs, state, prog)
    if interrupted:
        raise KeyboardInterrupt
    return state, prog, summaries


def main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.sweep`: the paper's protocol (both algorithms x 3 learning rates x seeds)."""
    from aerojax import cli

    p = cli.Parser(prog="python -m aerojax.sweep", description="The paper's learning-rate sweep as one program.")
    p.add_argument("--algos", choices=sorted(ALGOS), nargs="+", default=["baseline", "reinforce"],
                   help="algorithms (default both)")
    p.add_argument("--lrs", type=cli.positive_float, nargs="+", default=list(PAPER_LRS),
                   help="initial learning rates (default 1e-3 1e-4 1e-5)")
    p.add_argument("--seeds", type=cli.positive_int, default=3, help="seeds per setting (default 3)")
    cli.add_training_flags(p, "runs/sweep")
    args = p.parse_args(argv)
    return cli.run_training(args, grid(args.algos, args.lrs, args.seeds, args.seed), "sweep")


if __name__ == "__main__":
    raise SystemExit(main())
