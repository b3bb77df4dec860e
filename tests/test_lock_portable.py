"""The run-directory lock without fcntl (Windows, where Quanser QUARC runs): every command line
imports, and msvcrt.locking excludes a second writer as flock does.

msvcrt exists only on Windows, so it is emulated here by FAKE_MSVCRT: `locking(fd, mode, nbytes)`
with Windows' semantics for what rundir.lock uses (LK_NBLCK: lock nbytes at the file position
or fail at once with EACCES when any open file holds them, the same process included; LK_UNLCK:
unlock what this open file holds, else EACCES). What it cannot show is that Windows releases the
lock when the holder dies; that is the OS's (as the kernel's for flock, tested in test_reliability).
"""

import errno
import json
import os
import subprocess
import sys
import types

import pytest

from aerojax.rundir import lock

FAKE_MSVCRT = '''
import errno, os
LK_UNLCK, LK_LOCK, LK_NBLCK, LK_RLCK, LK_NBRLCK = 0, 1, 2, 3, 4
held = {}   # (device, inode, offset, nbytes) -> the fd holding those bytes
calls = []  # (mode, offset, nbytes, fd) of every call

def locking(fd, mode, nbytes):
    st, at = os.fstat(fd), os.lseek(fd, 0, os.SEEK_CUR)
    key = (st.st_dev, st.st_ino, at, nbytes)
    calls.append((mode, at, nbytes, fd))
    if mode == LK_NBLCK:
        if key in held:
            raise OSError(errno.EACCES, "Permission denied")
        held[key] = fd
    elif mode == LK_UNLCK:
        if held.get(key) != fd:
            raise OSError(errno.EACCES, "Permission denied")
        del held[key]
    else:
        raise OSError(errno.EINVAL, "mode not emulated")
'''

COMMAND_LINES = ("aerojax.api", "aerojax.train.__main__", "aerojax.sweep.__main__", "aerojax.evaluate.__main__",
                 "aerojax.export.__main__", "aerojax.online.__main__", "aerojax.deploy", "aerojax.launch",
                 "aerojax.__main__", "aerojax.cli")


def _fake_msvcrt() -> types.ModuleType:
    m = types.ModuleType("msvcrt")
    exec(FAKE_MSVCRT, m.__dict__)
    return m


@pytest.fixture
def windows(monkeypatch):
    """rundir.lock as on Windows: no fcntl, the fake msvcrt (returned, with its `held` and `calls`)."""
    fake = _fake_msvcrt()
    monkeypatch.setattr(lock, "fcntl", None)
    monkeypatch.setattr(lock, "msvcrt", fake)
    return fake


@pytest.mark.slow
def test_every_command_line_imports_without_fcntl_and_the_lock_excludes(tmp_path):
    """In a fresh interpreter where `import fcntl` fails (as on Windows): aerojax.api and every
    command line import; the lock module, imported again with the fake msvcrt importable (only
    then: the standard library takes an importable msvcrt for Windows), takes msvcrt, and a
    second holder is refused in one line naming the first."""
    code = f"""
import importlib, json, os, sys, types
sys.modules["fcntl"] = None  # import fcntl -> ImportError, for aerojax and everything it imports
failed = {{}}
for name in {COMMAND_LINES!r}:
    try:
        importlib.import_module(name)
    except Exception as exc:
        failed[name] = repr(exc)
from aerojax.rundir import lock
out = {{"failed": failed, "none": (lock.fcntl, lock.msvcrt) == (None, None)}}
fake = types.ModuleType("msvcrt"); exec({FAKE_MSVCRT!r}, fake.__dict__); sys.modules["msvcrt"] = fake
lock = importlib.reload(lock)
out["msvcrt"] = lock.fcntl is None and lock.msvcrt is fake
with lock.held({str(tmp_path)!r}):
    try:
        lock.probe({str(tmp_path)!r})
    except lock.LockedError as err:
        out["second"] = str(err)
lock.probe({str(tmp_path)!r})  # free again
out["left"], out["pid"] = len(fake.held), os.getpid()
print(json.dumps(out))
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["failed"] == {}, out["failed"]
    assert out["none"] and out["msvcrt"]
    assert "\n" not in out["second"] and f"(process {out['pid']} holds it)" in out["second"]
    assert out["second"].startswith(f"--out: got {str(tmp_path)!r}; expected a run directory no other training")
    assert out["left"] == 0


def test_the_windows_lock_refuses_a_second_holder_naming_the_first(windows, tmp_path):
    with lock.held(tmp_path):
        ((dev_ino_at_n, fd),) = windows.held.items()
        assert dev_ino_at_n[2:] == (lock.LOCK_BYTE, 1)
        with pytest.raises(lock.LockedError, match=f"process {os.getpid()} holds it") as exc:
            with lock.held(tmp_path, "--resume"):
                pass
        assert str(exc.value).startswith(f"--resume: got {str(tmp_path)!r}; expected a run directory")
        assert "\n" not in str(exc.value)
        assert (tmp_path / lock.LOCK).read_text() == f"{os.getpid()}\n"
    assert windows.held == {}
    with lock.held(tmp_path):  # free again
        pass


def test_the_windows_lock_is_outside_the_process_id_and_unlocked_before_close(windows, tmp_path):
    """Windows' locks are mandatory: the locked byte lies past what a second writer reads (the
    process id), and the lock is undone before the file is closed, also when the block raises."""
    assert lock.LOCK_BYTE >= lock.HOLDER_BYTES
    with pytest.raises(RuntimeError):
        with lock.held(tmp_path):
            raise RuntimeError("inside")
    modes = [(mode, at) for mode, at, _, _ in windows.calls]
    assert modes == [(windows.LK_NBLCK, lock.LOCK_BYTE), (windows.LK_UNLCK, lock.LOCK_BYTE)]
    assert windows.held == {}
    fd = windows.calls[-1][3]
    with pytest.raises(OSError):  # the file it locked through is closed
        os.fstat(fd)


def test_a_stale_lock_file_is_no_lock(windows, tmp_path):
    """The file alone means nothing: one left by a process that died (kill -9) does not block."""
    (tmp_path / lock.LOCK).write_text("999999\n")
    with lock.held(tmp_path):
        assert (tmp_path / lock.LOCK).read_text() == f"{os.getpid()}\n"


def test_another_error_of_the_windows_lock_is_not_called_held(windows, tmp_path, monkeypatch):
    def broken(fd, mode, n):
        raise OSError(errno.EBADF, "Bad file descriptor")

    monkeypatch.setattr(windows, "locking", broken)
    with pytest.raises(OSError) as exc:
        with lock.held(tmp_path):
            pass
    assert exc.value.errno == errno.EBADF and not isinstance(exc.value, lock.LockedError)


def test_neither_fcntl_nor_msvcrt_is_one_line(monkeypatch, tmp_path):
    monkeypatch.setattr(lock, "fcntl", None)
    monkeypatch.setattr(lock, "msvcrt", None)
    with pytest.raises(OSError, match="neither fcntl nor msvcrt") as exc:
        lock.probe(tmp_path)
    assert "\n" not in str(exc.value)


@pytest.mark.skipif(lock.fcntl is None, reason="POSIX only")
def test_the_posix_lock_is_unchanged(tmp_path):
    """flock as before: a second open file (here the same process) is refused naming the holder."""
    with lock.held(tmp_path):
        with pytest.raises(lock.LockedError, match=f"process {os.getpid()} holds it"):
            lock.probe(tmp_path)
        assert (tmp_path / lock.LOCK).read_text() == f"{os.getpid()}\n"
    lock.probe(tmp_path)
