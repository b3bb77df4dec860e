"""Many training runs as one sharded program, and the host loop around it.

Runs (algorithm x learning rate x seed) are stacked on a leading run axis; one jitted call
advances all of them by `cfg.chunk` episodes: `vmap` over the runs of a device, `shard_map` over
a 1-D mesh of CPU devices (the run axis is padded with frozen dummy runs to a multiple of the
device count). Seeds are shared across settings (seed s of REINFORCE at 1e-3 starts from the same
networks and sees the same initial conditions as seed s of the baseline at 1e-5): a paired
comparison.

The host loop (`run`) is three pieces, brax style: the loop itself calls the jitted chunk until
every run has stopped; `InterruptGuard` turns the first Ctrl-C into "finish this chunk, save,
stop" (a second one aborts); a `Recorder` gets every chunk's outputs (history, progress line,
metrics.csv, TensorBoard, checkpoints). The loop knows nothing of files: the recorder writes the
run directory through aerojax.rundir. `python -m aerojax.sweep` is the paper's protocol
(aerojax/sweep/__main__.py).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
import signal
import sys
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from aerojax import rundir, train
from aerojax.fields import NONNEG_INT, POSITIVE_INT, param, validated
from aerojax.progress import Progress

PAPER_LRS = (1e-3, 1e-4, 1e-5)
DEFAULT_GROUP = 16
"""Runs per device in one program call when HostConfig.group is None and nothing was measured."""


@validated
@dataclasses.dataclass(frozen=True)
class HostConfig:
    """How the host loop runs a training; none of it changes the results."""

    devices: int | None = param(None, "CPU devices to shard runs over (default: the number of cores, at most "
                                      "the number of runs)", POSITIVE_INT)
    checkpoint_every: int = param(1000, "save the full training state every N episodes, rounded up to whole "
                                        "chunks (0: only at the end; default 1000)", NONNEG_INT)
    progress: bool = param(True, "show the progress line")
    tensorboard: str | None = param(None, "also write TensorBoard event files (return, steady RMSE, log sigma "
                                          "of every run) into DIR", metavar="DIR")
    repack: bool = param(True, "repack the runs still training into each algorithm's own program at every chunk "
                               "(stopped runs cost nothing, REINFORCE runs skip the critic); results agree with "
                               "one program over all runs to float32 rounding")
    group: int | None = param(None, "most runs per device in one program call; larger sweeps make several calls "
                                    "per chunk (default: the fastest size on this machine, measured once and "
                                    "cached by the entry points, aerojax/calibrate.py; 16 where not measured)",
                              POSITIVE_INT)


def grid(algos, lrs, seeds: int, seed0: int = 0, settings: list[dict] | None = None) -> list[dict]:
    """One dict {algo, lr, [hyperparameters,] seed} per run, algorithm-major, then learning rate,
    then setting (each a dict of train.HYPER values, from --grid or --sample), then seed."""
    return [{"algo": a, "lr": float(lr), **st, "seed": seed0 + s}
            for a in algos for lr in lrs for st in (settings or [{}]) for s in range(seeds)]


def factorial(values: dict[str, list], cast=float) -> list[dict]:
    """Every combination of the values (full factorial), the first name varying slowest; each value
    passed through `cast` (None: as it is)."""
    out = [{}]
    for name, vs in values.items():
        out = [{**o, name: v if cast is None else cast(v)} for o in out for v in vs]
    return out


def sample(n: int, ranges: dict[str, tuple[float, float, bool]], seed: int) -> list[dict]:
    """n settings drawn uniformly (log-uniformly where the flag is set) within each (lo, hi),
    from numpy's default generator seeded with `seed`."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        st = {}
        for name, (lo, hi, log) in ranges.items():
            u = rng.uniform()
            st[name] = float(np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))) if log else float(lo + u * (hi - lo))
        out.append(st)
    return out


def make_mesh(devices: int) -> Mesh:
    """1-D mesh 'runs' over the first `devices` devices (in a multi-process sweep, jax.devices() is
    every process's devices, process by process: aerojax.distributed)."""
    avail = jax.devices()
    if devices > len(avail):
        raise ValueError(f"{devices} devices requested, {len(avail)} available")
    return Mesh(np.array(avail[:devices]), ("runs",))


@functools.lru_cache(maxsize=16)
def chunk_program(cfg: train.TrainConfig, devices: int, critic: bool = True):
    """The jitted chunk over a batch of runs: state -> (state, outputs (runs, chunk, len(OUTPUTS)));
    critic = False: the program of REINFORCE runs, without the critic (train.update)."""
    mesh = make_mesh(devices)
    body = jax.vmap(functools.partial(train.run_chunk, cfg, critic=critic))
    sharded = jax.shard_map(body, mesh=mesh, in_specs=P("runs"), out_specs=P("runs"), check_vma=False)
    return jax.jit(sharded, donate_argnums=0), mesh


@functools.lru_cache(maxsize=8)
def eval_program(cfg: train.TrainConfig, devices: int):
    """The jitted periodic evaluation of all runs: (state, decide) -> (state, (runs,
    len(EVAL_OUTPUTS))); with decide true (any evaluation after training episodes) the state has
    seen the evaluation through train.eval_decide (a no-op unless stop_return = "eval")."""
    mesh = make_mesh(devices)

    def one(s, decide):
        ev = train.evaluate_policy(cfg, s.params["actor"], s.hyper)
        new = train.eval_decide(cfg, s, ev)
        return jax.tree.map(lambda a, b: jnp.where(decide, a, b), new, s), ev

    body = jax.vmap(one, in_axes=(0, None))
    return jax.jit(jax.shard_map(body, mesh=mesh, in_specs=(P("runs"), P()), out_specs=P("runs"),
                                 check_vma=False), donate_argnums=0)


@functools.lru_cache(maxsize=8)
def _init_program(cfg: train.TrainConfig):
    return jax.jit(functools.partial(train.init_state, cfg))


def shard(state: train.TrainState, cfg: train.TrainConfig, devices: int, processes: int = 1) -> train.TrainState:
    """Place a (host) batched state on the mesh of the chunk program, run axis sharded; with
    several processes `state` is this process's part (its devices' blocks)."""
    _, mesh = chunk_program(cfg, devices * processes)
    return place(state, mesh, processes)


def place(tree, mesh: Mesh, processes: int = 1):
    """Put a host batch on `mesh`, run axis sharded. One process: the whole batch (device_put);
    several: this process's rows, for its own devices (the other processes give theirs)."""
    sharding = NamedSharding(mesh, P("runs"))
    if processes == 1:
        return jax.device_put(tree, sharding)
    return jax.tree.map(lambda x: jax.make_array_from_process_local_data(
        sharding, np.asarray(x), (np.shape(x)[0] * processes,) + np.shape(x)[1:]), tree)


def local(x) -> np.ndarray:
    """This process's rows of a run-sharded array as numpy (all of them with one process)."""
    if getattr(x, "is_fully_addressable", True):
        return np.asarray(x)
    shards = sorted(x.addressable_shards, key=lambda s: s.index[0].start or 0)
    return np.concatenate([np.asarray(s.data) for s in shards])


def init_host_state(cfg: train.TrainConfig, runs: list[dict], devices: int,
                    pad_to: int | None = None) -> train.TrainState:
    """Initial batched state as numpy arrays, padded to a multiple of the devices or to `pad_to`
    (pads frozen)."""
    n = pad_to or train.padded_size(len(runs), devices)
    seeds, hyper, pad = train.run_specs(runs, n, cfg)
    # One jitted init per run, stacked on the host: a vmapped init hangs in XLA:CPU (jax 0.10.2)
    # when a program holds eight or more batched QR decompositions (the orthogonal initialisers).
    # Each run's state is copied into the preallocated batch at once (the device copies of all runs
    # are never alive together: a 1,000-run sweep would hold its state twice).
    init_one = _init_program(cfg)
    state = None
    for i in range(n):
        one = init_one(seeds[i], jax.tree.map(lambda x: x[i], hyper))
        if state is None:
            state = jax.tree.map(lambda x: np.empty((n,) + x.shape, x.dtype), one)
        for dst, src in zip(jax.tree.leaves(state), jax.tree.leaves(one)):
            dst[i] = np.asarray(src)
    return state.replace(reason=np.where(pad, train.BUDGET, state.reason).astype(np.int32))


def bucket(n: int, devices: int, group: int) -> int:
    """Batch size of a call that trains n runs (n <= devices * group): per device the smallest size
    of the ladder 1, 2, 3, 4, 6, 8, 12, 16, 24, ... (2^k and 3 2^k) that holds them, at most
    `group`. At most a third of a batch is padding, and a sweep compiles at most about
    2 log2(group) programs per algorithm."""
    per = -(-n // devices)
    return devices * min(next(b for b in LADDER if b >= per) if per <= LADDER[-1] else per, group)


LADDER = tuple(sorted({2 ** i for i in range(12)} | {3 * 2 ** i for i in range(11)}))
"""Per-device batch sizes of the repacked programs: 1, 2, 3, 4, 6, 8, 12, 16, 24, ..."""


def calls(indices: list[int], devices: int, group: int) -> list[tuple[list[int], int]]:
    """Split run indices into program calls: (the runs of the call, its padded batch size)."""
    size = devices * group
    parts = [indices[k:k + size] for k in range(0, len(indices), size)]
    return [(p, bucket(len(p), devices, group)) for p in parts]


class Packed:
    """The repacking scheduler: the batched state lives on the host; every chunk, each algorithm's
    still-running runs are gathered into bucketed batches (`calls`), trained by that algorithm's
    program, and scattered back. Stopped runs are never computed."""

    def __init__(self, cfg: train.TrainConfig, runs: list[dict], devices: int, group: int, processes: int = 1):
        self.cfg, self.runs, self.devices, self.group, self.processes = cfg, runs, devices, group, processes
        self.by_algo = {a: [i for i, r in enumerate(runs) if r["algo"] == a] for a in train.ALGOS}
        self.mesh = make_mesh(devices * processes)

    def _gather(self, state, take: list[int], n: int):
        sub = jax.tree.map(lambda x: x[take], state)
        sub = sub.replace(reason=np.where(np.arange(len(take)) < n, sub.reason, train.BUDGET).astype(np.int32))
        return place(sub, self.mesh, self.processes)

    @staticmethod
    def _scatter(state, new, part: list[int]):
        for dst, src in zip(jax.tree.leaves(state), jax.tree.leaves(new)):
            dst[part] = local(src)[: len(part)]

    def chunk(self, state: train.TrainState) -> tuple[train.TrainState, np.ndarray]:
        """One chunk of every running run: (state, outputs (padded runs, chunk, len(OUTPUTS)))."""
        running = np.asarray(state.reason) == train.RUNNING
        outs = np.full((state.reason.shape[0], self.cfg.chunk, len(train.OUTPUTS)), np.nan, np.float32)
        work = [(chunk_program(self.cfg, self.devices * self.processes, critic=algo == "baseline")[0], part, size)
                for algo, members in self.by_algo.items()
                for part, size in calls([i for i in members if running[i]], self.devices, self.group)]

        def read(part, result):
            new, o = result
            self._scatter(state, new, part)
            outs[part] = local(o)[: len(part)]

        self._pipeline(work, state, read, ())
        return state, outs

    def _pipeline(self, work, state, read, extra) -> None:
        """Run the calls of `work` ((program, runs, batch size)) with the next call dispatched before
        the previous one is read back (the devices never wait for the host), at most two in flight
        (the memory of two calls, not of the whole sweep). The calls' runs are disjoint."""
        pending = None
        for program, part, size in work:
            result = program(self._gather(state, part + [part[-1]] * (size - len(part)), len(part)), *extra)
            if pending is not None:
                read(*pending)
            pending = (part, result)
        if pending is not None:
            read(*pending)

    def evaluate(self, state: train.TrainState, active: np.ndarray, decide: bool) -> tuple[train.TrainState, np.ndarray]:
        """The periodic evaluation of the `active` runs: (state, evaluations (padded runs, len(EVAL_OUTPUTS)),
        NaN for the others)."""
        ev = np.full((state.reason.shape[0], len(train.EVAL_OUTPUTS)), np.nan, np.float32)
        program = eval_program(self.cfg, self.devices * self.processes)
        work = [(program, part, size) for part, size in calls([int(i) for i in np.nonzero(active)[0]],
                                                              self.devices, self.group)]

        def read(part, result):
            new, e = result
            self._scatter(state, new, part)
            ev[part] = local(e)[: len(part)]

        self._pipeline(work, state, read, (np.asarray(decide),))
        return state, ev


def init_states(cfg: train.TrainConfig, runs: list[dict], devices: int) -> tuple[train.TrainState, int]:
    """Initial batched state (padded runs frozen), sharded over the mesh; returns (state, padded size)."""
    state = init_host_state(cfg, runs, devices)
    return shard(state, cfg, devices), int(state.reason.shape[0])


@dataclasses.dataclass
class Progressed:
    """Host-side record of a sweep: per-episode outputs (runs, episodes, len(OUTPUTS)), NaN where
    a run did not train; the periodic evaluations (runs, n_evals, len(EVAL_OUTPUTS)), evaluation
    j after train.eval_episodes(cfg)[j] episodes, NaN where the run had stopped before; the index
    of the next chunk."""

    history: np.ndarray
    evals: np.ndarray
    next_chunk: int = 0

    @staticmethod
    def empty(cfg: train.TrainConfig, n_runs: int) -> "Progressed":
        """Nothing trained yet."""
        return Progressed(history=np.full((n_runs, cfg.episodes, len(train.OUTPUTS)), np.nan, np.float32),
                          evals=np.full((n_runs, train.n_evals(cfg), len(train.EVAL_OUTPUTS)), np.nan, np.float32))


def active_runs(state: train.TrainState, n_runs: int) -> int:
    """How many of the first n_runs runs are still training."""
    return int((np.asarray(state.reason)[:n_runs] == train.RUNNING).sum())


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


class InterruptGuard:
    """Context manager: the first SIGINT sets `requested` (the loop finishes its chunk, saves and
    stops); a second raises KeyboardInterrupt at once. The previous handler is restored on exit."""

    def __init__(self, label: str):
        self.label, self.requested, self._old = label, False, None

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(f"\n[{self.label}] Ctrl-C: saving after this chunk (again to abort without saving)", file=sys.stderr)

    def __enter__(self) -> "InterruptGuard":
        self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        signal.signal(signal.SIGINT, self._old)


class Recorder:
    """Per-chunk host work: the history, the progress line and, with an output directory,
    metrics.csv, TensorBoard scalars and checkpoints every `ckpt_chunks` chunks (0: none)."""

    def __init__(self, cfg: train.TrainConfig, runs: list[dict], prog: Progressed, out: pathlib.Path | None,
                 host: HostConfig, label: str, evaluator: Callable, writer_factory: Callable | None = None):
        self.cfg, self.runs, self.prog, self.out = cfg, runs, prog, out
        self.evaluate = evaluator if cfg.eval_every else None
        self.eval_index = {e: j for j, e in enumerate(train.eval_episodes(cfg))}
        every = host.checkpoint_every
        self.ckpt_chunks = max(1, math.ceil(every / cfg.chunk)) if every else 0
        self.bar = Progress(cfg.episodes, len(runs), label=label, enabled=host.progress)
        self.run_eps = 0
        self.tb = None
        if host.tensorboard is not None:
            self.tb = (writer_factory or tensorboard_writer)(host.tensorboard)

    def evaluation(self, state: train.TrainState, episodes: int, active: np.ndarray) -> train.TrainState:
        """The periodic evaluation after `episodes` episodes, for the runs that were `active`
        (still training at the start of the chunk; a run that stopped inside it is evaluated with
        its final parameters); returns the state, which has seen the evaluation (train.eval_decide)
        when episodes > 0. A no-op when none is due."""
        if self.evaluate is None or episodes not in self.eval_index:
            return state
        pad = np.zeros(np.asarray(state.reason).shape[0] - len(self.runs), bool)
        state, ev = self.evaluate(state, np.concatenate([active, pad]), episodes > 0)
        ev = np.asarray(ev)[: len(self.runs)]
        self.prog.evals[:, self.eval_index[episodes]] = np.where(active[:, None], ev, np.nan)
        return state

    def chunk(self, state: train.TrainState, outs: np.ndarray) -> train.TrainState:
        """Record the outputs (runs, chunk, len(OUTPUTS)) of chunk prog.next_chunk, then advance it;
        returns the state after the periodic evaluation (if one was due)."""
        cfg, prog = self.cfg, self.prog
        e0 = prog.next_chunk * cfg.chunk
        e1 = min(e0 + cfg.chunk, cfg.episodes)
        outs = outs[:, : e1 - e0]
        prog.history[:, e0:e1] = outs
        state = self.evaluation(state, e1, np.isfinite(outs[:, 0, 0]))
        prog.next_chunk += 1
        self.run_eps += int(np.isfinite(outs[:, :, 0]).sum())
        active = active_runs(state, len(self.runs))
        self.bar.update(e1, active, self.run_eps, _best_recent_mean(prog.history[:, max(0, e1 - 100):e1, 0]))
        if self.out is not None:
            rundir.append_metrics_csv(self.out, self.runs, e0, outs)
            if self.ckpt_chunks and prog.next_chunk % self.ckpt_chunks == 0 and active:
                rundir.save_state(self.out, state, prog.history, prog.evals, prog.next_chunk)
        if self.tb is not None:
            self._scalars(e0, outs)
        return state

    def _scalars(self, e0: int, outs: np.ndarray) -> None:
        for i, r in enumerate(self.runs):
            tag = f"run{i:03d}_{r['algo']}_lr{r['lr']:g}_seed{r['seed']}"
            for j in range(outs.shape[1]):
                if np.isfinite(outs[i, j, 0]):
                    for k, name in enumerate(train.OUTPUTS):
                        self.tb.add_scalar(f"{name}/{tag}", float(outs[i, j, k]), e0 + j + 1)
        self.tb.flush()

    def finish(self, state: train.TrainState) -> None:
        """The final progress line; closes the TensorBoard writer."""
        last = np.stack([_last_finite(h, 100) for h in self.prog.history[:, :, 0]])
        done = min(self.prog.next_chunk * self.cfg.chunk, self.cfg.episodes)
        self.bar.update(done, active_runs(state, len(self.runs)), self.run_eps, _best_recent_mean(last), final=True)
        if self.tb is not None:
            self.tb.close()


def tensorboard_writer(logdir: str):
    """A tensorboardX SummaryWriter (the optional `tensorboard` extra: pip install -e '.[tensorboard]').
    Imported here, not at the top: it is optional, and a training without --tensorboard must not
    need it."""
    try:
        from tensorboardX import SummaryWriter  # lazy: optional dependency
    except ImportError as exc:
        raise RuntimeError("--tensorboard needs tensorboardX: pip install -e '.[tensorboard]'") from exc
    return SummaryWriter(logdir)


def run(cfg: train.TrainConfig, runs: list[dict], devices: int, out_dir=None, *, resume: bool = False,
        host: HostConfig = HostConfig(), label: str = "train",
        max_chunks: int | None = None, pad_to: int | None = None, processes: int = 1,
        layout: dict | None = None) -> tuple[train.TrainState, Progressed, list[dict]]:
    """Train `runs` together until every run has stopped; write the run directory out_dir if given.

    host.checkpoint_every (episodes, rounded up to whole chunks; 0 disables) sets how often the
    complete state is saved. max_chunks stops the loop early (tests, benchmarks). In a
    multi-process sweep (aerojax.distributed) `runs` are this process's part, `devices` its own
    devices, `processes` how many take part (the programs span all their devices), pad_to this
    part's run axis and `layout` what config.json records of the layout. Raises KeyboardInterrupt after
    saving when interrupted by Ctrl-C.
    """
    out = pathlib.Path(out_dir) if out_dir is not None else None
    if cfg.eval_every % cfg.chunk and cfg.eval_every < cfg.episodes:
        raise ValueError(f"eval_every ({cfg.eval_every}) must be a multiple of the chunk ({cfg.chunk})")
    if cfg.stop_return == "eval" and (not cfg.eval_every or cfg.stop.window % cfg.eval_every
                                      or cfg.stop.patience % cfg.eval_every):
        raise ValueError(f"stop_return 'eval' needs eval_every > 0 dividing window ({cfg.stop.window}) and "
                         f"patience ({cfg.stop.patience}); got eval_every {cfg.eval_every}")
    if host.repack:
        packed = Packed(cfg, runs, devices, host.group or DEFAULT_GROUP, processes)
        step, evaluator, put = packed.chunk, packed.evaluate, (lambda st: st)
    elif processes == 1:
        program, _ = chunk_program(cfg, devices)
        step, put = (lambda st: program(st)), (lambda st: shard(st, cfg, devices))

        def evaluator(st, active, decide):
            st, ev = eval_program(cfg, devices)(st, np.asarray(decide))
            return st, np.asarray(ev)
    else:  # the state stays on the host: this process's rows of every call
        program, _ = chunk_program(cfg, devices * processes)
        put = (lambda st: st)

        def step(st):
            new, outs = program(shard(st, cfg, devices, processes))
            return jax.tree.map(local, new), local(outs)

        def evaluator(st, active, decide):
            new, ev = eval_program(cfg, devices * processes)(shard(st, cfg, devices, processes), np.asarray(decide))
            return jax.tree.map(local, new), local(ev)
    rec = None
    if resume:
        st, history, evals, next_chunk = rundir.load_state(out, cfg, runs, devices)
        state, prog = put(st), Progressed(history=history, evals=evals, next_chunk=next_chunk)
        rundir.rewrite_metrics_csv(out, runs, history, min(next_chunk * cfg.chunk, cfg.episodes), cfg.chunk)
    else:
        state = put(init_host_state(cfg, runs, devices, pad_to))
        prog = Progressed.empty(cfg, len(runs))
        rec = Recorder(cfg, runs, prog, out, host, label, evaluator)
        state = rec.evaluation(state, 0, np.ones(len(runs), bool))  # the untrained policy: FL with d_hat ~ 0
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            rundir.write_config(out, cfg, runs, devices, host.checkpoint_every, pad_to, layout)
            (out / "metrics.csv").unlink(missing_ok=True)
    n_chunks = math.ceil(cfg.episodes / cfg.chunk)
    rec = rec or Recorder(cfg, runs, prog, out, host, label, evaluator)
    with InterruptGuard(label) as guard:
        chunks_done = 0
        while prog.next_chunk < n_chunks and not guard.requested and active_runs(state, len(runs)):
            if max_chunks is not None and chunks_done >= max_chunks:
                break
            state, outs = step(state)
            state = rec.chunk(state, np.asarray(outs)[: len(runs)])
            chunks_done += 1
        if guard.requested and out is not None:
            rundir.save_state(out, state, prog.history, prog.evals, prog.next_chunk)
    rec.finish(state)
    summaries = rundir.summaries(runs, state, prog.history, prog.evals)
    if out is not None:
        rundir.save_state(out, state, prog.history, prog.evals, prog.next_chunk)
        summaries = rundir.write_outputs(out, runs, state, prog.history, prog.evals, train.eval_episodes(cfg))
    if guard.requested:
        raise KeyboardInterrupt
    return state, prog, summaries
