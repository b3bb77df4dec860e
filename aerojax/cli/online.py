"""`python -m aerojax.online`: learning online in the real-time loop (aerojax.online)."""

from __future__ import annotations

import math
import pathlib
import sys

from aerojax import checkpoint, deploy, online, plantfile, rundir, stopsignals
from aerojax.cli.flags import Parser, UsageError, die
from aerojax.api import setup


def online_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.online --checkpoint DIR (--sim | --device aero2) [...]`; one line and status 2
    on a bad value."""
    p = Parser(prog="python -m aerojax.online",
               description="Keep training a SAC run's compensator while it controls, in real time.")
    p.add_argument("--checkpoint", default=None, help="a SAC training directory (python -m aerojax.train --algo sac; "
                                                      "default: none, then --resume)")
    p.add_argument("--resume", default=None, help="continue the interrupted session in this directory, with its "
                                                  "plant, episode length and clock (default: a new session)")
    p.add_argument("--run", type=int, default=0, help="which run of it (default: 0)")
    plant = p.add_mutually_exclusive_group(required=True)
    plant.add_argument("--sim", action="store_true", help="against the simulated plant, as aerojax.deploy (one of "
                                                          "--sim, --device: required)")
    plant.add_argument("--device", default=None, help="against hardware, as aerojax.deploy: aero2 (Quanser's HIL "
                                                      "API; docs/aero2.md, not run on a device here)")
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
    if a.device is not None and a.fast:
        die(UsageError("--fast", True, "real time with --device (a virtual clock cannot drive hardware)"))
    try:
        io = None if a.device is None else deploy.open_device(a.device)  # no HIL API: one line before any work
    except ValueError as err:
        die(err)
    setup()
    try:
        if a.resume is not None:
            ol, previous = online.resume(a.resume)
        else:
            ol, previous = online.from_checkpoint(a.checkpoint, a.run, learn=not a.no_learn), None
    except (ValueError, checkpoint.CheckpointError) as err:
        die(err)
    if note := plantfile.changed(ol.own.plant_file):
        print(f"[online] {note}", file=sys.stderr)
    if previous is not None:
        out, true = pathlib.Path(a.resume), previous["plant"]
        episodes = a.episodes or previous["planned"]
        duration, fast, limit = previous["duration"], previous["fast"], previous["pitch_limit"]
    else:
        out = pathlib.Path(a.out) if a.out else rundir.fresh.unique(pathlib.Path("runs") / "online")
        spread = a.param_spread if io is None else 0.0  # on a device: the run's own plant, for the model RMSE
        true, episodes = online.sim_plant(ol, spread, a.plant_seed), a.episodes or 10
        duration, fast, limit = a.duration, a.fast, a.pitch_limit
    if io is not None:  # the device clips at the run's limit (18 V without one), and so does the law
        if fast:
            die(UsageError("--resume", str(out), "a session in real time with --device (this one ran with --fast)"))
        try:
            io = deploy.open_device(a.device, ol.ctrl.v_max)
        except ValueError as err:
            die(err)
        ol.ctrl.v_max = io.v_max
    print(f"[online] output directory {out}", flush=True)
    try:
        with stopsignals.raised():  # SIGTERM and SIGHUP stop the loop at 0 V too, as Ctrl-C
            online.learn_online(ol, true, episodes, duration, out, fast, limit, previous=previous, io=io)
    except KeyboardInterrupt as exc:
        print(f"[online] interrupted: 0 V written; the last completed episode is saved; continue with "
              f"--resume {out}", file=sys.stderr)
        return stopsignals.exit_status(exc)
    print(f"wrote {out}/policy.npz, learner.npz, online.json, log.npz, online.png")
    return 0
