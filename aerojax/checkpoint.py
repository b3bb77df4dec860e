"""Atomic save/load of pytrees as .npz files, checked against a template on load.

Leaves are stored under their `jax.tree_util.keystr` path. `save_tree` writes through aerojax.atomic
(a temporary file in the same directory, fsynced, renamed over the target, the directory fsynced),
so a kill at any moment leaves either the previous complete file or the new complete file, and a
failing write (a full disk) leaves the previous one and raises atomic.WriteError.
"""

from __future__ import annotations

import os
import pathlib
import zipfile

import jax
import numpy as np

from aerojax import atomic


class CheckpointError(Exception):
    """A checkpoint that is missing, corrupt, or does not fit the configuration."""


def _flat(tree) -> dict[str, np.ndarray]:
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return {jax.tree_util.keystr(path): np.asarray(leaf) for path, leaf in leaves}


def save_tree(path: str | os.PathLike, tree) -> None:
    """Write `tree`'s leaves to `path` (.npz) atomically."""
    with atomic.replacing(path) as fh:
        np.savez(fh, **_flat(tree))


def load_tree(path: str | os.PathLike, template):
    """Load `path` into the structure of `template` (arrays or jax.ShapeDtypeStruct leaves);
    every leaf's path, shape and dtype must match."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path}: corrupt checkpoint (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise CheckpointError(f"{path}: corrupt checkpoint ({exc})") from None
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    out = []
    for p, leaf in leaves:
        k = jax.tree_util.keystr(p)
        if k not in stored:
            raise CheckpointError(f"{path}: lacks {k}; it was written by another configuration")
        a, shape, dtype = stored[k], tuple(np.shape(leaf)), np.dtype(leaf.dtype)
        if a.shape != shape or a.dtype != dtype:
            raise CheckpointError(f"{path}: {k} is {a.dtype}{list(a.shape)}, this configuration needs "
                                  f"{dtype}{list(shape)}: it was written by another configuration")
        out.append(a)
    if len(stored) != len(leaves):
        raise CheckpointError(f"{path}: holds {len(stored)} arrays, this configuration has {len(leaves)}")
    return jax.tree_util.tree_unflatten(treedef, out)
