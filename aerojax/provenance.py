"""Where a run came from: what config.json records of the command and the code that started it.

`record()` is {"command": the process's argv, "aerojax": the package's version, "git": {"commit",
"dirty"} of the checkout the package is imported from (None when it is not in a git checkout, git
is missing or does not answer within 5 s: an installed wheel), "python", "jax", "jaxlib", "devices"
(JAX's devices as "platform:id", with the CPU's model where the operating system says it)}. It
is written once, when a training starts (a resumed run keeps the record of the command that
started it) and is never read back into a configuration: two runs with the same configuration are
the same run whatever their provenance.
"""

from __future__ import annotations

import pathlib
import platform
import subprocess
import sys

import jax
import jaxlib

import aerojax


def _git(args: list[str], where: pathlib.Path) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state(where: pathlib.Path | None = None) -> dict | None:
    """{"commit": the HEAD's sha, "dirty": tracked or untracked changes outside .gitignore} of the
    checkout holding `where` (default: the aerojax package), None where there is none."""
    where = where or pathlib.Path(aerojax.__file__).resolve().parent
    commit = _git(["rev-parse", "HEAD"], where)
    status = _git(["status", "--porcelain"], where) if commit else None
    if commit is None or status is None:
        return None
    return {"commit": commit.strip(), "dirty": bool(status.strip())}


def cpu_model() -> str:
    """The processor's model name (Linux's /proc/cpuinfo; platform.processor() elsewhere)."""
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def record() -> dict:
    """The provenance of a training started now (module docstring)."""
    return {"command": list(sys.argv), "aerojax": aerojax.__version__, "git": git_state(),
            "python": platform.python_version(), "jax": jax.__version__, "jaxlib": jaxlib.__version__,
            "devices": [f"{d.platform}:{d.id}" for d in jax.devices()], "cpu": cpu_model()}
