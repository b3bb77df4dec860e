"""System identification of the AERO pitch axis from a logged experiment (issue 35).

    log = logs.load("run.csv", v_max=24.0)          # deploy's CSV, checked (logs.IdentifyError)
    result = fit.fit(log, fit.FitConfig())           # omega0_sq, b (+ friction c, offset V_0) +- std
    pf = identify.plant_file(log, result, base="aero2")
    plantfile.save("plant.json", pf)                 # --plant plant.json in train, sweep, evaluate

With the pitch alone the data determine the lumped terms of aerojax.plant.Model, omega0_sq =
M_b g D_m / I_p and b = 2 K_v D_t / I_p; the plant file holds every PlantParams field, so I_p,
M_b, D_t and g are fixed from a base preset (`BASES`: where each value comes from) and D_m and
K_v are derived from the identified terms. The modules, one idea each:

    logs    the log's format, reading, checking (one-line IdentifyError) and writing
    fit     the simulation-error fit: the model, multiple shooting, Levenberg-Marquardt, covariance
    excite  the excitation experiment (FL tracking a multisine) in deploy's real-time loop
    figure  measured vs simulated pitch and the residuals (matplotlib, no pyplot)

`python -m aerojax.identify --log LOG.csv --out plant.json` and `python -m aerojax.identify
--excite --sim` are the command lines (docs/identify.md).
"""

from __future__ import annotations

import datetime

from aerojax import plant, plantfile
from aerojax.identify import fit, logs

MANUAL = "Quanser Aero 2 User Manual, Table 2.2"
BASES = {
    "aero2": {"I_p": f"{MANUAL}: pitch inertia J_p", "M_b": f"{MANUAL}: mass of body",
              "D_t": f"{MANUAL}: thrust displacement", "g": "9.81 m/s^2, the paper's value"},
    "paper": {"I_p": "the paper's Table 1, dynamic model column", "M_b": "the paper's Table 1, dynamic model column",
              "D_t": "the paper's Table 1, dynamic model column", "g": "9.81 m/s^2, the paper's value"},
}
"""The base presets of `--base` (aerojax.plant.PRESETS) and where each fixed field comes from."""
NOTES = {"c": "viscous friction of the fitted model, alpha'' gets - c alpha_dot; not simulated (the simulator's "
              "model (1) has none)",
         "V_0": "voltage offset of the fitted model, the torque is 2 K_v D_t (V - V_0); not simulated (the simulator's "
                "model (1) has none)"}
DEFINITIONS = {"omega0_sq": "M_b g D_m / I_p", "b": "2 K_v D_t / I_p"}
METHOD = ("simulation error of the pitch (and the measured rate) under the logged held voltages, RK4; multiple "
          "shooting (each segment's initial state free); Levenberg-Marquardt, the noise levels re-estimated "
          "once; std: Gauss-Newton covariance scaled by the residual variance (white noise, model right)")


def derived(base: plant.PlantParams, omega0_sq: float, b: float) -> plant.PlantParams:
    """`base` with D_m = omega0_sq I_p / (M_b g) and K_v = b I_p / (2 D_t) (m, N/V)."""
    return base.replace(D_m=omega0_sq * base.I_p / (base.M_b * base.g), K_v=b * base.I_p / (2.0 * base.D_t))


def identified(result: fit.Fit) -> dict:
    """The plant file's `identified`: each fitted term {value, std, unit} (with its definition, or
    for c and V_0 a note that they are not simulated)."""
    out = {}
    for i, name in enumerate(fit.TERMS):
        if not result.free[i]:
            continue
        value, std = result.term(name)
        entry = {"value": value, "std": std, "unit": fit.UNITS[name]}
        entry |= {"definition": DEFINITIONS[name]} if name in DEFINITIONS else {"simulated": False,
                                                                                "note": NOTES[name]}
        out[name] = entry
    return out


def plant_file(log: logs.Log, result: fit.Fit, base: str = "aero2", v_max: float | None = None,
               config: fit.FitConfig | None = None) -> plantfile.PlantFile:
    """The PlantFile of a fit: PlantParams with I_p, M_b, D_t, g of the `base` preset and D_m, K_v
    derived (`derived`), `v_max` (V; None: the preset's), the identified terms, the relative
    1-sigma of D_m and K_v, and the provenance. IdentifyError when omega0_sq or b is not positive
    (a sign convention other than aerojax's)."""
    w0, w0_std = result.term("omega0_sq")
    b, b_std = result.term("b")
    if not (w0 > 0 and b > 0):
        raise logs.IdentifyError(f"--log: got omega0_sq = {w0:.4g} 1/s^2 and b = {b:.4g} rad/s^2/V from the fit; "
                                 "expected both positive (alpha in rad, 0 level, rising with V > 0)")
    params = derived(plant.PRESETS[base].params(), w0, b)
    use = [i for i, f in enumerate(result.free) if f]
    corr = result.correlation[use][:, use]
    source = {"log": log.path, "samples": log.samples, "duration_s": log.duration, "method": METHOD,
              "model": "alpha'' = -omega0_sq sin(alpha) - c alpha_dot + b (V - V_0)",
              "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "base": base, "rate_used": result.sigma_rate is not None,
              "segments": result.segments, "segment_samples": result.segment_samples, "substeps": result.substeps,
              "noise": {"alpha_rad": result.sigma_alpha, "alpha_dot_rad_s": result.sigma_rate},
              "rms_residual": {"alpha_rad": result.rms_alpha, "alpha_dot_rad_s": result.rms_rate},
              "residual_lag1": result.lag1,
              "iterations": result.iterations, "converged": result.converged,
              "correlation": {"terms": [t for t, f in zip(fit.TERMS, result.free) if f], "matrix": corr.tolist()}}
    if config is not None:
        source["segment_s"] = config.segment
    return plantfile.PlantFile(params=params, v_max=plant.preset_v_max(base, v_max),
                               fixed=dict(BASES[base]), identified=identified(result),
                               rel_std={"D_m": w0_std / w0, "K_v": b_std / b}, source=source)


def identify(path, base: str = "aero2", v_max: float | None = None,
             config: fit.FitConfig = fit.FitConfig()) -> tuple[plantfile.PlantFile, fit.Fit, logs.Log]:
    """Read and check the log at `path`, fit it, and make its plant file: (PlantFile, Fit, Log)."""
    log = logs.load(path, plant.preset_v_max(base, v_max))
    result = fit.fit(log, config)
    return plant_file(log, result, base, v_max, config), result, log
