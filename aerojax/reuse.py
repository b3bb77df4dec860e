"""Programs reused across processes: a chunk program traced and lowered once, exported (jax.export)
into the persistent compilation cache's directory, and in every later process deserialised
instead of traced again.

The persistent compilation cache saves XLA's work, not tracing and lowering, which is what a
warm sweep spent most of its compilation time on (about 0.5 s per chunk program, 9 programs in
the default sweep). An exported program is looked up by a key of everything it depends on: the
static configuration, the shapes, dtypes and shardings of its inputs, the jax and jaxlib versions
and a hash of this package's source (any code change misses). The first process runs the
exported program too, so a cold and a warm run execute the same module and give the same bits;
the exported program gives the traced program's outputs bit for bit (tests/test_reuse.py).

    program = reuse.Reused(jitted, key=("chunk", cfg, critic), directory=reuse.default_dir())
    state, outs = program(state, numbers)  # (new state with the input's structure, outputs)

Only for programs whose outputs are (a pytree of the first input's structure, one array), as the
chunk program's ((state, numbers) -> (state, outputs)); the state's buffers are donated, the
other inputs (data such as run.numbers) are not; a directory of None disables the reuse (the
jitted program is called as it is).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pathlib

import jax
import jaxlib
from jax import export

from aerojax import atomic

SUBDIR = "aerojax-programs"


def default_dir() -> pathlib.Path | None:
    """The directory of exported programs: inside the persistent compilation cache's directory,
    None when that cache is off (then nothing is reused)."""
    d = jax.config.jax_compilation_cache_dir
    return pathlib.Path(d) / SUBDIR if d else None


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """sha256 of every .py file of the package (sorted by path)."""
    root = pathlib.Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def key_of(key, leaves) -> str:
    """The lookup key: `key` (its repr: frozen dataclasses and tuples), every input leaf's shape,
    dtype and sharding, the versions and the package's source."""
    parts = [repr(key), jax.__version__, jaxlib.__version__, source_hash(), str(len(jax.devices()))]
    parts += [f"{tuple(x.shape)}:{x.dtype}:{getattr(x, 'sharding', None)}" for x in leaves]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


class Reused:
    """A jitted (state, *data) -> (state, outputs) program, exported once per input shape and reused."""

    def __init__(self, jitted, key, directory: pathlib.Path | None):
        self.jitted, self.key, self.directory = jitted, key, directory
        self.calls: dict[str, object] = {}
        self.loaded = 0  # exported programs read from the directory (for tests)

    def __call__(self, state, *data):
        if self.directory is None:
            return self.jitted(state, *data)
        leaves, treedef = jax.tree.flatten((state, *data))
        n_state = len(jax.tree.leaves(state))
        k = key_of(self.key, leaves)
        if k not in self.calls:
            self.calls[k] = self._program(k, leaves, treedef, n_state)
        out = self.calls[k](*leaves)
        return jax.tree.unflatten(jax.tree.structure(state), out[:-1]), out[-1]

    def _program(self, k: str, leaves, treedef, n_state: int):
        path = self.directory / f"{k}.jaxexport"
        exp = None
        if path.is_file():
            try:
                exp = export.deserialize(bytearray(path.read_bytes()))
                self.loaded += 1
            except Exception:  # a torn or foreign file: export again  # noqa: BLE001
                exp = None
        if exp is None:
            def flat(*lv):
                new, outs = self.jitted(*jax.tree.unflatten(treedef, lv))
                return (*jax.tree.leaves(new), outs)
            exp = export.export(jax.jit(flat))(*leaves)
            try:
                self.directory.mkdir(parents=True, exist_ok=True)
                with atomic.replacing(path) as f:
                    f.write(exp.serialize())
            except (OSError, atomic.WriteError):  # a read-only or full cache: reuse is only an optimisation
                pass
        return jax.jit(exp.call, donate_argnums=tuple(range(n_state)))


def reuse_enabled(setting: bool = True) -> bool:
    """Whether programs are reused: the host's `setting` (HostConfig.reuse), unless $AEROJAX_REUSE
    says otherwise (0: off, 1: on; for comparisons)."""
    value = os.environ.get("AEROJAX_REUSE")
    return setting if value is None else value != "0"
