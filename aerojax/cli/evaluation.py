"""`python -m aerojax.evaluate` and `python -m aerojax.export`: their flags and printing; the work
is aerojax.evaluate's, aerojax.compensators' and aerojax.export's."""

from __future__ import annotations

import pathlib
import signal
import sys

from aerojax import atomic, checkpoint, compensators, configio, evaluate, export, fields, grid, plantfile, rundir
from aerojax.sweep import interrupt
from aerojax.cli.flags import (Parser, UsageError, add_config_flags, config_from_args, die, explicit_dests,
                               flag_error, value_type, writable_dir)
from aerojax.api import setup


def evaluate_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.evaluate [--checkpoint DIR [--run I]] [--runs N] [--disturbance] ...`."""
    p = Parser(prog="python -m aerojax.evaluate", description=evaluate.__doc__.split("\n\n")[0])
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory; one that holds an evaluation is refused unless --overwrite (default: a "
                        "new runs/evaluate/DATE-TIME, runs/evaluate/latest pointing at the newest)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the evaluation already in --out (its metrics.json, trajectories.npz and "
                        "response.png are removed first)")
    p.add_argument("--checkpoint", default=None, help="training output directory: add the learned controller, "
                                                     "in the environment the run was trained in (plant, lambda, "
                                                     "voltage limit, sensors, timing) unless a flag overrides it")
    p.add_argument("--run", type=value_type(fields.NONNEG_INT), default=None,
                   help="which run of the checkpoint (default: the baseline run with the best final return)")
    p.add_argument("--controller", nargs="+", choices=compensators.NAMES, default=None,
                   help="controllers to evaluate on the same conditions: fl (feedback linearisation alone), "
                        "fl_rl (plus the learned compensator of --checkpoint), fl_smc (plus the smooth "
                        "sliding-mode term), fl_eso (plus the extended state observer's estimate), fl_int (plus "
                        "integral action: a PI on eta), fl_oracle (FL with the true plant as its model: the "
                        "floor), fl_lam (FL with lambda retuned on the simulator), all of aerojax/baselines.py "
                        "and designed by their rules for the episode's plant, lambda, control period and "
                        "voltage limit (default: fl, and fl_rl with --checkpoint)")
    add_config_flags(p, evaluate.EvalConfig, "eval")
    args = p.parse_args(argv)
    given = explicit_dests(p, argv)
    names = args.controller or (["fl"] + (["fl_rl"] if args.checkpoint is not None else []))
    try:  # its bad values end here (a --plant file that cannot be read too), before any directory
        cfg = config_from_args(evaluate.EvalConfig, args, "eval")
    except ValueError as err:
        die(flag_error(err))
    if args.checkpoint is not None and not rundir.is_finished(pathlib.Path(args.checkpoint)):
        # refused before any output directory is made or runs/evaluate/latest moves
        die(UsageError("--checkpoint", args.checkpoint, "a training output directory (with config.json and runs.json)"))
    try:
        if "fl_rl" in names and args.checkpoint is None:
            raise UsageError("--controller", "fl_rl", "fl_rl together with --checkpoint DIR")
        if args.out is None:
            args.out = str(rundir.fresh.unique("runs/evaluate"))
            print(f"[evaluate] output directory {args.out} (runs/evaluate/latest points at the newest)",
                  file=sys.stderr)
        writable_dir(args.out)
        removed = rundir.fresh.check(args.out, args.overwrite, "--out", rundir.fresh.EVAL_FILES)
        if removed:
            print(f"[evaluate] overwrite: removed {removed} file(s) of the earlier evaluation in {args.out}",
                  file=sys.stderr)
    except (UsageError, ValueError, OSError) as err:
        die(err if isinstance(err, ValueError) else UsageError("--out", args.out, f"a writable directory ({err})"))
    setup(devices=1)
    explicit = {pth for pth in evaluate.ENV_PATHS if "eval__" + pth.replace(".", "__") in given}
    try:
        with interrupt.RaiseOnSignal():  # Ctrl-C, SIGTERM, SIGHUP: stop at once, nothing written
            ev = evaluate.run_evaluation(cfg, names, args.checkpoint, args.run, explicit)
    except plantfile.SpreadError as err:  # --spread-sigmas against the plant simulated
        die(flag_error(err, names_in_text=True))
    except (checkpoint.CheckpointError, ValueError, KeyError, TypeError) as err:
        die(UsageError("--checkpoint", args.checkpoint, f"a training output directory ({err})"))
    except KeyboardInterrupt as exc:
        what = interrupt.signal_name(getattr(exc, "signum", signal.SIGINT))
        print(f"[evaluate] {what}: stopped before writing anything to {args.out}", file=sys.stderr)
        return interrupt.exit_status(exc)
    extra = {} if ev.policy is None else {"checkpoint": str(args.checkpoint), "checkpoint_run": ev.policy.info}
    extra.update(ev.designs)
    extra["environment"] = {k: {"value": configio.jsonable(v["value"]), "from": v["from"]}
                            for k, v in ev.environment.items()}
    print("environment: " + ", ".join(_source_text(k, v) for k, v in ev.environment.items()
                                       if not k.startswith("sensor.") or ev.params.sensor is not None), file=sys.stderr)
    if ev.policy is not None and ev.environment["plant"]["from"] == "checkpoint" and \
            (note := plantfile.changed(ev.policy.config.plant_file)):
        print(f"[evaluate] {note}", file=sys.stderr)
    params = ev.params
    try:
        with interrupt.InterruptGuard("evaluate") as guard:  # a signal now waits for the files to be complete
            doc = evaluate.write_outputs(args.out, ev.results, cfg, extra)
    except atomic.WriteError as err:  # a full disk: the files written before stay complete
        die(err, status=1)
    if guard.requested:
        return 128 + guard.signum
    for name in ev.results:
        m = doc[name]
        print(f"{name:6s} rmse {m['rmse']:.4f} rad  rmse_steady {m['rmse_steady']:.4f} rad  "
              f"iae {m['iae']:.3f} rad s  max|e|_steady {m['max_abs_error_steady']:.4f} rad  "
              f"rms V {m['rms_voltage']:.2f} V  max|V| {m['max_abs_voltage']:.2f} V"
              + (f"  saturated {100 * m['saturation_fraction']:.1f} % of the time" if params.v_max else ""))
        print(f"{'':6s} transient: overshoot {100 * m['overshoot']:.1f} % of |e0| "
              f"({100 * m['overshoot_beyond_steady']:.1f} % beyond the steady band)  rise {m['rise_time']:.2f} s  "
              f"settling {_settling_text(m, 2)}, {_settling_text(m, 5)}  "
              f"steady band from {m['steady_band_entry']:.2f} s  peak |V| {m['peak_voltage']:.2f} V")
        s = m["stability"]
        worst = max(s["per_run"]["eta_bound_ratio"])
        print(f"{'':6s} stability: epsilon {s['epsilon']:.3f} rad/s^2  max|eta|_steady {s['eta_max_steady']:.3f} "
              f"rad/s  max|eta| lam/epsilon {s['eta_bound_ratio']:.3f} (worst run {worst:.3f}; <= 1: inside "
              f"epsilon/lam)  inside {100 * s['inside_bound']:.1f} % of the time  corr(d_hat, d) "
              f"{s['corr_d_hat_d']:.3f}  rms d_tilde {s['d_tilde_rms_steady']:.3f} rad/s^2")
    print(f"wrote {args.out}/metrics.json, trajectories.npz, response.png")
    return 0


def _settling_text(m: dict, pct: int) -> str:
    """'2 % 3.12 s (7/10 settled)': the mean settling time over the runs that settled in the band
    (a censored time is not averaged in), 'never' when none did."""
    times, flags = m["per_run"][f"settling_time_{pct}"], m["per_run"][f"settled_{pct}"]
    done = [t for t, f in zip(times, flags) if f > 0.5]
    mean = f"{sum(done) / len(done):.2f} s" if done else "never"
    return f"{pct} % {mean} ({len(done)}/{len(flags)} settled)"


def _source_text(path: str, v: dict) -> str:
    flag = "--" + path.rsplit(".", 1)[-1].replace("_", "-")
    where = {"flag": flag, "checkpoint": "checkpoint", "default": "default"}[v["from"]]
    return f"{path.rsplit('.', 1)[-1]} {grid.file_text(v['value'])} ({where})"


def export_main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.export --checkpoint DIR [--run I] --out FILE [--v-max V]`."""
    p = Parser(prog="python -m aerojax.export", description=export.__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="training output directory")
    p.add_argument("--run", type=value_type(fields.NONNEG_INT), default=None,
                   help="which run (default: the baseline run with the best final return)")
    p.add_argument("--out", required=True, help="policy file to write (.npz)")
    p.add_argument("--v-max", type=value_type(fields.POSITIVE), default=None,
                   help="voltage limit the deployed controller applies, V (default: the training's, none if it had none)")
    args = p.parse_args(argv)
    try:
        writable_dir(str(pathlib.Path(args.out).parent or "."), "--out")
    except UsageError as err:
        die(err)
    setup(devices=1, cache_dir="")
    try:
        path, meta = export.from_checkpoint(args.checkpoint, args.out, args.run, args.v_max)
    except (checkpoint.CheckpointError, ValueError, KeyError, TypeError) as err:
        die(UsageError("--checkpoint", args.checkpoint, f"a training output directory ({err})"))
    if note := plantfile.changed(rundir.read_description(pathlib.Path(args.checkpoint))[0].plant_file):
        print(f"[export] {note}", file=sys.stderr)
    info = meta["source"]
    print(f"wrote {path}: run {info.get('index')} ({info.get('algo')}, lr {info.get('lr')}, seed {info.get('seed')}), "
          f"v_max {meta['v_max']}")
    return 0
