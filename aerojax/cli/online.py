"""`python -m aerojax.online`: learning online in the real-time loop (aerojax.online)."""

from __future__ import annotations

import math
import pathlib
import sys

from aerojax import checkpoint, online, rundir
from aerojax.cli.flags import Parser, UsageError, die
from aerojax.api import setup


def online_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.online --checkpoint DIR --sim [...]`; one line and status 2 on a bad value."""
    p = Parser(prog="python -m aerojax.online",
               description="Keep training a SAC run's compensator while it controls, in real time.")
    p.add_argument("--checkpoint", default=None, help="a SAC training directory (python -m aerojax.train --algo sac; "
                                                      "default: none, then --resume)")
    p.add_argument("--resume", default=None, help="continue the interrupted session in this directory, with its "
                                                  "plant, episode length and clock (default: a new session)")
    p.add_argument("--run", type=int, default=0, help="which run of it (default: 0)")
    p.add_argument("--sim", action="store_true", required=True, help="against the simulated plant, as aerojax.deploy "
                                                                    "(default: required)")
    p.add_argument("--episodes", type=int, default=None, help="episodes of learning in all (default: 10, or the "
                                                               "resumed session's)")
    p.add_argument("--duration", type=float, default=60.0, help="seconds per episode (default: 60)")
    p.add_argument("--param-spread", type=float, default=0.2, help="the simulated plant's parameters within +-S of "
                                                                   "the training preset's, fraction (default: 0.2)")
    p.add_argument("--plant-seed", type=int, default=1, help="the key of that draw (default: 1)")
    p.add_argument("--fast", action="store_true", help="a virtual clock, no waiting (default: real time)")
    p.add_argument("--no-learn", action="store_true", help="act with the stochastic policy, learn nothing "
                                                           "(default: learn)")
    p.add_argument("--pitch-limit", type=float, default=1.5, help="safety stop beyond this |pitch|, rad (default: 1.5)")
    p.add_argument("--out", default=None, help="output directory (default: a new runs/online/DATE-TIME)")
    a = p.parse_args(argv)
    if (a.checkpoint is None) == (a.resume is None):
        die(UsageError("--checkpoint", a.checkpoint, "a SAC training directory, or --resume DIR instead (one of them)"))
    for flag, value, ok, want in (("--episodes", a.episodes, a.episodes is None or a.episodes >= 1, "at least 1"),
                                  ("--duration", a.duration, math.isfinite(a.duration) and a.duration > 0,
                                   "a positive number of seconds"),
                                  ("--param-spread", a.param_spread, 0 <= a.param_spread < 1, "a fraction in [0, 1)"),
                                  ("--pitch-limit", a.pitch_limit, a.pitch_limit > 0, "a positive angle, rad")):
        if not ok:
            die(UsageError(flag, value, want))
    setup()
    try:
        if a.resume is not None:
            ol, previous = online.resume(a.resume)
        else:
            ol, previous = online.from_checkpoint(a.checkpoint, a.run, learn=not a.no_learn), None
    except (ValueError, checkpoint.CheckpointError) as err:
        die(err)
    if previous is not None:
        out, true = pathlib.Path(a.resume), previous["plant"]
        episodes = a.episodes or previous["planned"]
        duration, fast, limit = previous["duration"], previous["fast"], previous["pitch_limit"]
    else:
        out = pathlib.Path(a.out) if a.out else rundir.fresh.unique(pathlib.Path("runs") / "online")
        true, episodes = online.sim_plant(ol, a.param_spread, a.plant_seed), a.episodes or 10
        duration, fast, limit = a.duration, a.fast, a.pitch_limit
    print(f"[online] output directory {out}", flush=True)
    try:
        online.learn_online(ol, true, episodes, duration, out, fast, limit, previous=previous)
    except KeyboardInterrupt:
        print(f"[online] interrupted: 0 V written; the last completed episode is saved; continue with "
              f"--resume {out}", file=sys.stderr)
        return 130
    print(f"wrote {out}/policy.npz, learner.npz, online.json, log.npz, online.png")
    return 0
