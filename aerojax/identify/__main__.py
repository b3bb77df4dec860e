"""`python -m aerojax.identify`: fit the pitch model (1) to a logged experiment, or run the
excitation experiment that makes such a log.

    python -m aerojax.identify --log LOG.csv --out plant.json [--figure fit.png] [--base aero2|paper]
    python -m aerojax.identify --excite --sim [--out LOG.csv] [--duration S] [--amplitude RAD]
    python -m aerojax.identify --excite --device aero2 [--v-max V]

Every bad value or log ends the program with status 2 and one line on stderr (`error: ...`).
"""

from __future__ import annotations

import sys

from aerojax import deploy, fields, identify, plant, plantfile
from aerojax.cli import flags
from aerojax.identify import excite, figure, fit, logs

PROG = "python -m aerojax.identify"
LAG1_WARN = 0.5
"""The residuals' lag-1 autocorrelation above which the fit warns of model error (white noise: about
0; measured -0.09 with the right model, 0.95 for Eq. (1) alone on a plant with friction and offset)."""


def parser() -> flags.Parser:
    """The command line's flags."""
    p = flags.Parser(prog=PROG, description="Identify the AERO pitch model (1) from a logged experiment "
                                            "(python -m aerojax.deploy --log), or run the excitation that logs one.")
    num, pos = flags.value_type(fields.FINITE), flags.value_type(fields.POSITIVE)
    g = p.add_argument_group("fit")
    g.add_argument("--log", default=None, help="the log: CSV with t, alpha, [alpha_dot,] voltage (the format of "
                                               "python -m aerojax.deploy --log)")
    g.add_argument("--out", default=None, help="the plant file to write (default: plant.json); with --excite the log "
                                               "(default: excitation.csv)")
    g.add_argument("--figure", default=None, help="write measured vs simulated pitch and the residuals to this PNG")
    g.add_argument("--base", default="aero2", choices=tuple(identify.BASES),
                   help="where I_p, M_b, D_t (not identified) come from: aero2 (Quanser Aero 2 User Manual) or paper "
                        "(Table 1, dynamic model); with --excite also the excitation's prior model (default: aero2)")
    g.add_argument("--v-max", type=pos, default=None, help="the amplifier limit, V (default: the --base preset's; "
                                                           "with --device the device's)")
    g.add_argument("--segment", type=pos, default=fit.FitConfig.segment,
                   help=f"multiple-shooting segment, s (default: {fit.FitConfig.segment:g})")
    g.add_argument("--no-friction", action="store_true", help="fit no viscous friction c")
    g.add_argument("--no-offset", action="store_true", help="fit no voltage offset V_0")
    g.add_argument("--no-rate", action="store_true", help="ignore the log's alpha_dot (a filtered estimate, not a "
                                                          "measurement)")
    e = p.add_argument_group("excitation")
    d = excite.Excitation()
    e.add_argument("--excite", action="store_true", help="run the excitation experiment and write its log")
    e.add_argument("--sim", action="store_true", help="on the simulated plant --plant")
    e.add_argument("--device", default=None, help="on hardware: aero2 (aerojax.deploy.open_device)")
    e.add_argument("--plant", default="aero2", help="with --sim: a preset (aero2, paper) or a plant file (default: "
                                                    "aero2)")
    e.add_argument("--duration", type=pos, default=d.duration, help=f"seconds (default: {d.duration:g})")
    e.add_argument("--centre", type=num, default=d.centre,
                   help=f"the reference's centre, rad (default: {d.centre:.4g}, pi/6)")
    e.add_argument("--amplitude", type=pos, default=d.amplitude,
                   help=f"the reference's largest excursion from the centre, rad (default: {d.amplitude:g})")
    e.add_argument("--dither", type=flags.value_type(fields.NONNEG), default=d.dither,
                   help=f"binary voltage dither, V (default: {d.dither:g})")
    e.add_argument("--seed", type=flags.value_type(fields.NONNEG_INT), default=0, help="dither and sensor noise seed "
                                                                                       "(default: 0)")
    e.add_argument("--sensor", action="store_true", help="with --sim: read through AERO 2-like sensors (2880 "
                                                         "counts/rev, rate noise 0.02 rad/s)")
    e.add_argument("--fast", action="store_true", help="with --sim: a virtual clock, as fast as the CPU "
                                                                "allows (a check, not real time)")
    e.add_argument("--pitch-limit", type=pos, default=1.5, help="safety stop beyond this |pitch|, rad (default: 1.5)")
    return p


def _params(p: plant.PlantParams) -> dict:
    return {f: float(getattr(p, f)) for f in plantfile.FIELDS}


def fit_main(args) -> int:
    """Fit the log and write the plant file (and the figure)."""
    if args.log is None:
        raise logs.IdentifyError("--log: got nothing; expected a CSV log (python -m aerojax.deploy --log, or make one "
                                 "with --excite --sim)")
    config = fit.FitConfig(segment=args.segment, friction=not args.no_friction, offset=not args.no_offset,
                           use_rate=not args.no_rate)
    pf, result, log = identify.identify(args.log, args.base, args.v_max, config)
    out = args.out or "plant.json"
    plantfile.save(out, pf)
    if args.figure:
        figure.fit_figure(log, result, args.figure, f"{log.path}: {log.samples} samples, {log.duration:.1f} s")
    terms = ", ".join(f"{k} = {v['value']:.5g} +- {v['std']:.2g} {v['unit']}" for k, v in pf.identified.items())
    print(f"{terms}; D_m = {pf.params.D_m:.5g} m, K_v = {pf.params.K_v:.5g} N/V (I_p, M_b, D_t from {args.base}); "
          f"residual RMS {result.rms_alpha:.3g} rad; wrote {out}" + (f" and {args.figure}" if args.figure else ""))
    if result.lag1 > LAG1_WARN:
        print(f"warning: the pitch residuals are correlated (lag-1 autocorrelation {result.lag1:.2f} > {LAG1_WARN:g}): "
              "the model misses something and the std covers the measurement noise only", file=sys.stderr)
    return 0


def excite_main(args) -> int:
    """Run the excitation on the simulator or the device and write its log."""
    if args.sim == (args.device is not None):
        raise logs.IdentifyError("--excite: got " + ("both --sim and --device" if args.sim else "neither --sim nor "
                                 "--device") + "; expected one of them")
    design = excite.Excitation(duration=args.duration, centre=args.centre, amplitude=args.amplitude,
                               dither=args.dither, seed=args.seed).check()
    nominal = _params(plant.PRESETS[args.base].params())
    if args.sim:
        if plantfile.is_plant_file(args.plant):
            pf = plantfile.load(args.plant)
            true, v_max = _params(pf.params), pf.v_max if args.v_max is None else args.v_max
        elif args.plant in plant.PRESETS:
            true, v_max = _params(plant.PRESETS[args.plant].params()), plant.preset_v_max(args.plant, args.v_max)
        else:
            raise logs.IdentifyError(f"--plant: got {args.plant!r}; expected a preset ({', '.join(plant.PRESETS)}) or "
                                     "a plant file (.json)")
        res = excite.simulate(design, true, nominal, v_max, sensor=args.sensor, seed=args.seed,
                              virtual=args.fast, pitch_limit=args.pitch_limit)
    else:
        try:
            io = deploy.open_device(args.device, v_max=args.v_max)
        except ValueError as err:  # an unknown device, a bad limit, no HIL API: one line
            print(f"error: {err}", file=sys.stderr)
            return 2
        try:  # the device's clip is the log's: the controller clips at the same limit
            res = excite.run(design, io, nominal, getattr(io, "v_max", args.v_max), args.pitch_limit)
        except ValueError as err:  # the device failed (aero2_hil.DeviceError): 0 V written, disabled
            print(f"error: {err}", file=sys.stderr)
            return 1
    out = args.out or "excitation.csv"
    logs.write(out, res)
    log = res["log"]
    ranges = (f"pitch {log[:, 1].min():.3f} to {log[:, 1].max():.3f} rad, |V| <= {abs(log[:, 4]).max():.2f} V"
              if len(log) else "no periods")
    print(f"{res['periods']} periods, stopped: {res['stopped']}; {ranges}; deadline misses {res['deadline_misses']}; "
          f"wrote {out} (next: {PROG} --log {out} --out plant.json)")
    if res["stopped"] != "done":
        print(f"error: the excitation stopped early ({res['stopped']}); 0 V written, amplifier disabled",
              file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit status (2: a bad flag or log, one line on stderr)."""
    args = parser().parse_args(argv)
    try:
        return excite_main(args) if args.excite else fit_main(args)
    except (logs.IdentifyError, plantfile.PlantFileError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("stopped by Ctrl-C: 0 V written, amplifier disabled", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
