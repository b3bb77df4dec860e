"""The one way aerojax writes a file: atomically and durably.

`replacing(path)` opens a temporary file in the target's directory; when the block ends without
an error the file is flushed and fsynced, renamed over the target (os.replace: atomic on POSIX)
and the directory is fsynced, so the rename itself survives a power cut. A kill at any moment
leaves the previous complete file or the new complete one, never a torn one; an error while
writing (a full disk: OSError ENOSPC) removes the temporary file, leaves the target as it was and
raises `WriteError`, an OSError whose message is one line naming the file and the cause.

    with atomic.replacing(path, "w") as fh:
        fh.write(text)
"""

from __future__ import annotations

import contextlib
import errno
import os
import pathlib
import tempfile

import numpy as np


class WriteError(OSError):
    """A file could not be written; the previous version (if any) is intact. str(): one line."""

    def __str__(self) -> str:
        return str(self.strerror)


def _fsync_dir(directory: pathlib.Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # a platform without directory descriptors: the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def replacing(path, mode: str = "wb", newline: str | None = None):
    """A file object whose content replaces `path` when the block ends without an error (module
    docstring); mode "wb" or "w" (text, UTF-8)."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would make run files private to their writer
        text = "b" not in mode
        with os.fdopen(fd, mode, **({"encoding": "utf-8", "newline": newline} if text else {})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            why = os.strerror(exc.errno) if exc.errno else str(exc)
            hint = " (the disk is full: free space, then --resume)" if exc.errno == errno.ENOSPC else ""
            raise WriteError(exc.errno, f"{path}: not written: {why}{hint}; the previous file is unchanged") from None
        raise
    _fsync_dir(path.parent)


def write_text(path, text: str) -> None:
    """`text` into `path`, atomically."""
    with replacing(path, "w") as fh:
        fh.write(text)


def save_npz(path, compressed: bool = False, **arrays) -> None:
    """np.savez (or savez_compressed) of `arrays` into `path`, atomically."""
    with replacing(path) as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)


def save_npy(path, array) -> None:
    """np.save of `array` into `path`, atomically."""
    with replacing(path) as fh:
        np.save(fh, array)
