"""One writer per run directory: an OS lock on DIR/.lock, released by the kernel when the holding
process ends however it ends (kill -9 included), so nothing is left to clean up.

    with rundir.lock.held(out):      # a second writer: LockedError naming the holder's process id
        ... write the run directory ...

The lock file holds the holder's process id (for the message); its presence alone means nothing.
On POSIX the lock is fcntl.flock of the whole file; where there is no fcntl (Windows) it is
msvcrt.locking of one byte at offset LOCK_BYTE, past the process id: Windows' byte-range locks are
mandatory, so a lock on the id would keep a second writer from reading whose it is. Both are owned
by the open file (a second `held` in the same process is refused too) and released by the OS when
the holder exits; the Windows one is also unlocked explicitly before the file is closed.
"""

from __future__ import annotations

import contextlib
import errno
import os
import pathlib

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None
try:
    import msvcrt
except ImportError:  # POSIX
    msvcrt = None

LOCK = ".lock"
HOLDER_BYTES = 32
"""The process id is read from the first HOLDER_BYTES bytes of the lock file."""
LOCK_BYTE = 64
"""The byte msvcrt.locking locks (>= HOLDER_BYTES: outside the process id; past the end of the file
is allowed)."""


class LockedError(ValueError):
    """Another process is writing the run directory (one line, as every bad input)."""


BUSY = (errno.EAGAIN, errno.EACCES, getattr(errno, "EDEADLOCK", errno.EDEADLK))
"""The errors of a lock another holder has: flock's EWOULDBLOCK (EAGAIN) and EACCES, msvcrt's
EACCES (and EDEADLOCK, which Windows gives after retrying)."""


def _lock(fd: int) -> None:
    """Lock the open lock file `fd` without waiting (OSError with an errno of BUSY when held)."""
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    elif msvcrt is not None:
        os.lseek(fd, LOCK_BYTE, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    else:
        raise OSError(errno.ENOSYS, "rundir.lock: got a platform with neither fcntl nor msvcrt; expected POSIX "
                                    "or Windows to lock a run directory")


def _acquire(fd: int) -> bool:
    """Lock `fd` without waiting: True, or False when another holder has it."""
    try:
        _lock(fd)
    except OSError as exc:
        if exc.errno not in BUSY:
            raise
        return False
    return True


def _release(fd: int) -> None:
    """Unlock `fd` before it is closed: msvcrt's lock explicitly (Windows frees it on close only
    "eventually"); flock's goes with the close."""
    if fcntl is None:
        os.lseek(fd, LOCK_BYTE, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)


def _holder(fd: int) -> str:
    """The process id the holder wrote, or "unknown"."""
    os.lseek(fd, 0, os.SEEK_SET)
    return os.read(fd, HOLDER_BYTES).decode(errors="replace").strip() or "unknown"


@contextlib.contextmanager
def held(out, flag: str = "--out"):
    """Hold the run directory `out`'s lock (created if needed) for the block; LockedError
    `--out: got 'DIR'; expected a run directory no other training is writing (process N holds it)`
    when another process holds it."""
    d = pathlib.Path(out)
    d.mkdir(parents=True, exist_ok=True)
    fd = os.open(d / LOCK, os.O_RDWR | os.O_CREAT | getattr(os, "O_BINARY", 0), 0o644)
    try:
        if not _acquire(fd):
            raise LockedError(f"{flag}: got {str(out)!r}; expected a run directory no other training is writing "
                              f"(process {_holder(fd)} holds it)")
        try:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, f"{os.getpid()}\n".encode())
            yield
        finally:
            _release(fd)
    finally:
        os.close(fd)  # releases the lock (flock; the Windows one is already unlocked)


def probe(out, flag: str = "--out") -> None:
    """LockedError now, before any work, when another process writes `out` (the command lines'
    early check; the training itself holds the lock with `held`)."""
    with held(out, flag):
        pass
