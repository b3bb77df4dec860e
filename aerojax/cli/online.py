"""`python -m aerojax.online`: learning online in the real-time loop (aerojax.online)."""

from __future__ import annotations

import math
import pathlib

from aerojax import online, rundir
from aerojax.cli.flags import Parser, UsageError, die, setup_jax


def online_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.online --checkpoint DIR --sim [...]`; one line and status 2 on a bad value."""
    p = Parser(prog="python -m aerojax.online",
               description="Keep training a SAC run's compensator while it controls, in real time.")
    p.add_argument("--checkpoint", required=True, help="a SAC training directory (python -m aerojax.train --algo sac)")
    p.add_argument("--run", type=int, default=0, help="which run of it (default: 0)")
    p.add_argument("--sim", action="store_true", required=True, help="against the simulated plant, as aerojax.deploy "
                                                                    "(default: required)")
    p.add_argument("--episodes", type=int, default=10, help="episodes of learning (default: 10)")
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
    for flag, value, ok, want in (("--episodes", a.episodes, a.episodes >= 1, "at least 1"),
                                  ("--duration", a.duration, math.isfinite(a.duration) and a.duration > 0,
                                   "a positive number of seconds"),
                                  ("--param-spread", a.param_spread, 0 <= a.param_spread < 1, "a fraction in [0, 1)"),
                                  ("--pitch-limit", a.pitch_limit, a.pitch_limit > 0, "a positive angle, rad")):
        if not ok:
            die(UsageError(flag, value, want))
    setup_jax()
    try:
        ol = online.from_checkpoint(a.checkpoint, a.run, learn=not a.no_learn)
    except ValueError as err:
        die(err)
    out = pathlib.Path(a.out) if a.out else rundir.fresh.unique(pathlib.Path("runs") / "online")
    print(f"[online] output directory {out}", flush=True)
    online.learn_online(ol, online.sim_plant(ol, a.param_spread, a.plant_seed), a.episodes, a.duration, out, a.fast,
                        a.pitch_limit)
    print(f"wrote {out}/policy.npz, online.json, log.npz, online.png")
    return 0
