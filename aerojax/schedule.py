"""The compiled programs of a training and the scheduler that feeds them.

Runs are stacked on a leading run axis; one jitted call advances a batch of them by `cfg.chunk`
episodes: `vmap` over the runs of a device, `shard_map` over a 1-D mesh of CPU devices (the batch
is padded with frozen dummy runs to a multiple of the device count). `Packed` is the repacking
scheduler: every chunk, each algorithm's still-running runs are gathered into bucketed batches
(`calls`), trained by that algorithm's program, and scattered back, so stopped runs cost nothing.
Nothing here knows a file.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from aerojax import reuse, run, train


def make_mesh(devices: int) -> Mesh:
    """1-D mesh 'runs' over the first `devices` devices (in a multi-process sweep, jax.devices() is
    every process's devices, process by process: aerojax.distributed)."""
    avail = jax.devices()
    if devices > len(avail):
        raise ValueError(f"{devices} devices requested, {len(avail)} available")
    return Mesh(np.array(avail[:devices]), ("runs",))


def chunk_program(cfg: run.TrainConfig, devices: int, critic: bool = True, learner: str = "pg"):
    """The jitted chunk over a batch of runs of `learner` (learners.get): (state, numbers) ->
    (state, outputs (runs, chunk, len(OUTPUTS))), numbers = run.numbers(cfg) (the budget, the
    patience, the reference cadence: data, so every configuration with the same
    run.program_config shares the program); critic = False: the program of vanilla REINFORCE
    runs, without the critic (learners.pg.update). Keyed by run.train_program_config (what a chunk
    reads: not eval_runs, nor a policy-gradient run's SAC settings)."""
    return _chunk_program(run.train_program_config(cfg, learner), devices, critic, learner)


@functools.lru_cache(maxsize=16)
def _chunk_program(cfg: run.TrainConfig, devices: int, critic: bool, learner: str):
    mesh = make_mesh(devices)
    body = jax.vmap(lambda s, nums: train.run_chunk(cfg, s, critic, learner, nums), in_axes=(0, None))
    sharded = jax.shard_map(body, mesh=mesh, in_specs=(P("runs"), P()), out_specs=P("runs"), check_vma=False)
    return jax.jit(sharded, donate_argnums=0), mesh


def eval_program(cfg: run.TrainConfig, devices: int):
    """The jitted periodic evaluation of all runs: (state, decide, numbers) -> (state, (runs,
    len(EVAL_OUTPUTS))); with decide true (any evaluation after training episodes) the state has
    seen the evaluation through train.eval_decide (stop_return = "eval"); numbers = run.numbers(cfg),
    as for chunk_program. With the other readings the evaluation leaves the state as it is and reads
    only the actors and their scalars (EvalOnly). Both are keyed by run.eval_program_config: every
    training of the same evaluation (episode, plant, networks, eval_runs; with stop_return eval
    the stopping window and eval_every), whatever its chunk or learner, shares it."""
    if cfg.stop_return == "eval":
        return _eval_program(run.eval_program_config(cfg), devices)
    return _eval_only(run.eval_program_config(cfg), devices)


@functools.lru_cache(maxsize=8)
def _eval_program(cfg: run.TrainConfig, devices: int):
    mesh = make_mesh(devices)

    def one(s, decide, nums):
        ev = train.evaluate_policy(cfg, s.params["actor"], s.hyper)
        new = train.eval_decide(cfg, s, ev, nums)
        return jax.tree.map(lambda a, b: jnp.where(decide, a, b), new, s), ev

    body = jax.vmap(one, in_axes=(0, None, None))
    return jax.jit(jax.shard_map(body, mesh=mesh, in_specs=(P("runs"), P(), P()), out_specs=P("runs"),
                                 check_vma=False), donate_argnums=0)


@dataclasses.dataclass(frozen=True)
class EvalOnly:
    """eval_program's calling convention over `jitted`, the evaluation of the actors alone:
    (actor params, hyper) -> (runs, len(EVAL_OUTPUTS)); the state comes back as it went in."""

    jitted: object

    def __call__(self, s, decide, nums):
        return s, self.jitted(s.params["actor"], s.hyper)


@functools.lru_cache(maxsize=8)
def _eval_only(cfg: run.TrainConfig, devices: int) -> EvalOnly:
    body = jax.vmap(functools.partial(train.evaluate_policy, cfg))
    return EvalOnly(jax.jit(jax.shard_map(body, mesh=make_mesh(devices), in_specs=(P("runs"), P("runs")),
                                          out_specs=P("runs"), check_vma=False)))


def _init_program(cfg: run.TrainConfig, learner: str = "pg"):
    """One run's jitted init (train.init_state) as two programs: the draw of its networks
    (train.init_draw), shared by every configuration of the same networks (cfg.net; the draw of
    eight orthogonal layers is most of an init's compile time, about 3.5 s), and the rest
    (train.init_rest), shared by the configurations of one train_program_config."""
    draw, rest = _draw_jitted(cfg.net, learner), _rest_jitted(run.train_program_config(cfg, learner), learner)
    return lambda seed, hyper: rest(seed, hyper, draw(seed, train.draw_scalars(cfg, hyper)))


@functools.lru_cache(maxsize=8)
def _draw_jitted(net, learner: str):
    return jax.jit(functools.partial(train.init_draw, net, learner=learner))


@functools.lru_cache(maxsize=8)
def _rest_jitted(cfg: run.TrainConfig, learner: str):
    return jax.jit(functools.partial(train.init_rest, cfg, learner=learner))


def shard(state: object, cfg: run.TrainConfig, devices: int, processes: int = 1) -> object:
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


def init_host_state(cfg: run.TrainConfig, runs: list[dict], devices: int,
                    pad_to: int | None = None) -> object:
    """Initial batched state as numpy arrays, padded to a multiple of the devices or to `pad_to`
    (pads frozen)."""
    n = pad_to or train.padded_size(len(runs), devices)
    seeds, hyper, pad = train.run_specs(runs, n, cfg)
    # One jitted init per run, stacked on the host: a vmapped init hangs in XLA:CPU (jax 0.10.2)
    # when a program holds eight or more batched QR decompositions (the orthogonal initialisers).
    # Each run's state is copied into the preallocated batch at once (the device copies of all runs
    # are never alive together: a 1,000-run sweep would hold its state twice).
    init_one = _init_program(cfg, run.learner(runs))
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

    def __init__(self, cfg: run.TrainConfig, runs: list[dict], devices: int, group: int, processes: int = 1,
                 reuse_programs: bool = True):
        runs = run.as_runs(runs)
        self.cfg, self.runs, self.devices, self.group, self.processes = cfg, runs, devices, group, processes
        self.reuse_programs = reuse_programs
        self.by_algo = {a: [i for i, r in enumerate(runs) if r.algo == a] for a in run.ALGOS}
        self.mesh = make_mesh(devices * processes)
        self.numbers = run.numbers(cfg)
        """The programs' data (run.numbers): the budget, the patience, the reference cadence."""
        self._reused: dict[str, reuse.Reused] = {}
        self.last_calls: list[tuple[int, int]] = []
        """(runs, batch size) of every program call of the last chunk."""

    def _program(self, algo: str):
        """The algorithm's chunk program (its learner's, run.LEARNERS), exported and reused across
        processes (aerojax.reuse, keyed by the learner) in a single-process training with the
        persistent compilation cache on and reuse switched on (HostConfig.reuse; $AEROJAX_REUSE
        overrides)."""
        if algo not in self._reused:
            critic, learner = algo == "baseline", run.LEARNERS[algo]
            jitted = chunk_program(self.cfg, self.devices * self.processes, critic, learner)[0]
            on = self.processes == 1 and reuse.reuse_enabled(self.reuse_programs)
            key = ("chunk", run.train_program_config(self.cfg, learner), critic, self.devices, learner)
            self._reused[algo] = reuse.Reused(jitted, key,
                                              reuse.default_dir() if on else None)
        return self._reused[algo]

    def _gather(self, state, take: list[int], n: int):
        sub = jax.tree.map(lambda x: x[take], state)
        sub = sub.replace(reason=np.where(np.arange(len(take)) < n, sub.reason, train.BUDGET).astype(np.int32))
        return place(sub, self.mesh, self.processes)

    @staticmethod
    def _scatter(state, new, part: list[int]):
        for dst, src in zip(jax.tree.leaves(state), jax.tree.leaves(new)):
            dst[part] = local(src)[: len(part)]

    def chunk(self, state: object) -> tuple[object, np.ndarray]:
        """One chunk of every running run: (state, outputs (padded runs, chunk, len(OUTPUTS)))."""
        running = np.asarray(state.reason) == train.RUNNING
        outs = np.full((state.reason.shape[0], self.cfg.chunk, len(train.OUTPUTS)), np.nan, np.float32)
        work = [(self._program(algo), part, size)
                for algo, members in self.by_algo.items()
                for part, size in calls([i for i in members if running[i]], self.devices, self.group)]

        def read(part, result):
            new, o = result
            self._scatter(state, new, part)
            outs[part] = local(o)[: len(part)]

        self.last_calls = [(len(part), size) for _, part, size in work]
        self._pipeline(work, state, read, (self.numbers,))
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

    def evaluate(self, state: object, active: np.ndarray, decide: bool) -> tuple[object, np.ndarray]:
        """The periodic evaluation of the `active` runs: (state, evaluations (padded runs, len(EVAL_OUTPUTS)),
        NaN for the others). Every call has the batch size of the first evaluation (all runs, at most
        `group` per device), so a training compiles one evaluation program, not one per bucket: an
        evaluation is one episode per run, padding costs little, and a run's evaluation is the same
        bit for bit in any batch (tested)."""
        ev = np.full((state.reason.shape[0], len(train.EVAL_OUTPUTS)), np.nan, np.float32)
        program = eval_program(self.cfg, self.devices * self.processes)
        size = bucket(min(len(self.runs), self.devices * self.group), self.devices, self.group)
        work = [(program, part, size) for part, _ in calls([int(i) for i in np.nonzero(active)[0]],
                                                           self.devices, self.group)]

        def read(part, result):
            new, e = result
            self._scatter(state, new, part)
            ev[part] = local(e)[: len(part)]

        self._pipeline(work, state, read, (np.asarray(decide), self.numbers))
        return state, ev
