"""`python -m aerojax`: the commands of aerojax, one line each; `python -m aerojax NAME ARGS` runs
one (the same as `python -m aerojax.NAME ARGS`). Imports nothing heavy until a command runs."""

from __future__ import annotations

import importlib.metadata
import runpy
import sys

COMMANDS = {
    "train": "train runs in parallel (one REINFORCE-with-baseline run by default)",
    "sweep": "the paper's learning-rate sweep (and --grid, --sample) as one program",
    "evaluate": "evaluate FL, the learned compensator and the classical baselines on the same conditions",
    "export": "export a trained compensator to one portable policy file",
    "deploy": "run an exported controller in real time (NumPy alone) on a simulated AERO or an AERO 2",
    "online": "keep training a SAC run's compensator while it controls in real time",
    "identify": "fit the pitch model (1) to a logged experiment (or run the excitation that logs one)",
    "launch": "run a multi-process sweep on this machine",
}
"""Every command (`python -m aerojax.NAME`) and what it does."""


def usage() -> str:
    """The list of commands, one per line."""
    width = max(map(len, COMMANDS))
    return "\n".join(["usage: python -m aerojax COMMAND [ARGS]  (or python -m aerojax.COMMAND [ARGS])", "",
                      *(f"  {name:{width}s}  {text}  (python -m aerojax.{name} --help)"
                        for name, text in COMMANDS.items())])


def main(argv: list[str] | None = None) -> int:
    """List the commands, or run the one named first with the other arguments."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    if argv[0] == "--version":
        print(f"aerojax {importlib.metadata.version('aerojax')}")  # the installed package's, as pip says
        return 0
    if argv[0] not in COMMANDS:
        print(f"error: command: got {argv[0]!r}; expected one of {', '.join(COMMANDS)} (python -m aerojax lists them)",
              file=sys.stderr)
        return 2
    name = argv[0]
    sys.argv = [f"python -m aerojax.{name}", *argv[1:]]
    runpy.run_module(f"aerojax.{name}", run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
