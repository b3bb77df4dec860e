"""Run a multi-process sweep on this machine: `python -m aerojax.launch --processes N [--port P] -- ARGS`.

Starts N processes of `python -m aerojax.sweep ARGS --coordinator 127.0.0.1:P --num-processes N
--process-id I --devices cores/N` (aerojax.distributed), forwards Ctrl-C, SIGTERM and SIGHUP to
all of them (each saves its part; `--resume DIR` through the launcher continues), and exits with
the worst status. Without --out (or --resume) it chooses the new runs/sweep/DATE-TIME for all. `make
sweep PROCESSES=2` uses it. On a cluster, start one process per node or task instead (README).
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys

from aerojax import __version__
from aerojax.rundir import fresh


def free_port() -> int:
    """A TCP port nobody listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def commands(processes: int, port: int, args: list[str], cores: int | None = None) -> list[list[str]]:
    """The command line of every process."""
    per = max(1, (cores or os.cpu_count() or 1) // processes)
    base = [sys.executable, "-m", "aerojax.sweep", *args, "--coordinator", f"127.0.0.1:{port}",
            "--num-processes", str(processes)]
    return [base + ["--process-id", str(i)] + ([] if "--devices" in args else ["--devices", str(per)])
            for i in range(processes)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m aerojax.launch", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"aerojax {__version__}")
    p.add_argument("--processes", type=int, default=2, help="processes to start (default 2)")
    p.add_argument("--port", type=int, default=None, help="coordinator port on 127.0.0.1 (default: a free one)")
    p.add_argument("args", nargs=argparse.REMAINDER, help="-- then the flags of python -m aerojax.sweep")
    a = p.parse_args(argv)
    if a.processes < 1:
        print(f"error: --processes: got {a.processes}; expected an int >= 1", file=sys.stderr)
        return 2
    args = a.args[1:] if a.args[:1] == ["--"] else a.args
    if not {"--out", "--resume", "--merge", "--help", "-h", "--print-config"} & set(args):
        out = fresh.unique("runs/sweep")  # every process writes the same new directory
        print(f"[launch] output directory {out} (runs/sweep/latest points at the newest)", file=sys.stderr)
        args = [*args, "--out", str(out)]
    procs = [subprocess.Popen(c) for c in commands(a.processes, a.port or free_port(), args)]

    def forward(signum, frame):
        for pr in procs:
            if pr.poll() is None:
                pr.send_signal(signum)

    signals = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # each process saves its part (issue 25)
    old = {s: signal.signal(s, forward) for s in signals}
    try:
        codes = [pr.wait() for pr in procs]
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return max(codes, key=lambda c: (c != 0, abs(c)))


if __name__ == "__main__":
    raise SystemExit(main())
