"""One writer per run directory: an OS lock (fcntl.flock on DIR/.lock), released by the kernel when
the holding process ends however it ends (kill -9 included), so nothing is left to clean up.

    with rundir.lock.held(out):      # a second writer: LockedError naming the holder's process id
        ... write the run directory ...

The lock file holds the holder's process id (for the message); its presence alone means nothing.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import pathlib

LOCK = ".lock"


class LockedError(ValueError):
    """Another process is writing the run directory (one line, as every bad input)."""


@contextlib.contextmanager
def held(out, flag: str = "--out"):
    """Hold the run directory `out`'s lock (created if needed) for the block; LockedError
    `--out: got 'DIR'; expected a run directory no other training is writing (process N holds it)`
    when another process holds it."""
    d = pathlib.Path(out)
    d.mkdir(parents=True, exist_ok=True)
    fd = os.open(d / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise LockedError(f"{flag}: got {str(out)!r}; expected a run directory no other training is writing "
                              f"(process {holder} holds it)") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def probe(out, flag: str = "--out") -> None:
    """LockedError now, before any work, when another process writes `out` (the command lines'
    early check; the training itself holds the lock with `held`)."""
    with held(out, flag):
        pass
