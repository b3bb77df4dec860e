"""The exported controller with NumPy alone: feedback linearisation (4) plus the deterministic
learned compensator d_hat = mu_theta(s) (14), for a real AERO 2 or a simulation. No JAX here.

    policy = deploy.load("policy.npz")          # written by python -m aerojax.export
    ctrl = deploy.Controller(policy)
    v = ctrl.step(alpha, alpha_dot, t)          # once per control period (0.1 s), volts

`python -m aerojax.deploy --policy FILE --sim` runs the controller in real time (10 Hz of wall-clock
time) against a simulated plant behind `PlantIO` (read pitch and rate, write a voltage, enable,
disable), `--device aero2` against an AERO 2 (`open_device`: aerojax.aero2_hil), with a safety stop
that writes 0 V when the pitch leaves its limit or anything fails (SIGTERM too: aerojax.stopsignals);
it logs t, alpha, alpha_dot, d_hat and V and reports deadline misses and jitter (`run_loop`).

A compensator with memory (aerojax.memory: the integral of eta as an input, or learned on top of
FL + PI) carries its integrator here: `Controller.step` integrates I once per period from the
measured state with the file's lambda, period and limit (conditional integration at the limit,
the applied voltage), and `reset` sets I = 0 (simulate and run_loop call it at the start).

The policy file (format "aerojax-policy", FORMAT_VERSION) is an .npz holding the actor's layers
(`layer{i}/kernel`, `layer{i}/bias`, float32) and `meta`, a JSON document with the network's
shape and bound, the nominal model and lambda of the control law, the reference, the control
period, the voltage limit used in training and evaluation (v_max, null for none), the units and
where the weights came from. `load` checks all of it and raises PolicyError with one line that
says what is wrong. The network runs in float32 as trained, the law (4) and the reference in
float64: over whole episodes the voltage agrees with the JAX controller's (float32) to 1e-5
relative on the same states, to 1e-4 V from time alone (float32 reference; tests/test_deploy.py).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
import zipfile
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from aerojax import __version__, aero2_hil, npmodel, stopsignals

FORMAT = "aerojax-policy"
FORMAT_VERSION = 2
VERSIONS = (1, 2)
"""The versions `load` reads: 1 (no memory) and 2 (meta["memory"]: null, or the integrator of a
compensator with memory, aerojax.memory)."""


TABLE1_PLANT = {"I_p": 2.15e-2, "M_b": 1.075, "D_m": 7.95e-3, "K_v": 5e-3, "D_t": 158e-3, "g": 9.81}
"""Table 1's dynamic model (as aerojax.plant.true_plant): what `--sim` simulates for a file without
`trained_on` (files exported before the --plant presets)."""


class PolicyError(ValueError):
    """A policy file that cannot be used: missing, corrupt, another format or version."""


@dataclass(frozen=True)
class Policy:
    """The loaded file: layers [(kernel (in, out), bias (out,))] and the meta document."""

    layers: tuple
    meta: dict

    @property
    def memory(self) -> dict | None:
        """The compensator's memory (base, integral_input, integral_scale and the integrator's k_p,
        k_i, lam, dt, v_max), or None: the paper's compensator of s alone."""
        return self.meta.get("memory")

    def d_hat(self, obs: np.ndarray) -> np.ndarray:
        """mu_theta(x) for x = s = (alpha, alpha_dot, alpha_d, alpha_d_dot) of shape (..., 4), or with
        the integral input (alpha, alpha_dot, alpha_d, alpha_d_dot, I) (..., 5), rad/s^2."""
        net = self.meta["network"]
        scale = list(net["obs_scale"]) + ([net["integral_scale"]] if (self.memory or {}).get("integral_input") else [])
        x = np.asarray(obs, np.float32) / np.asarray(scale, np.float32)
        for w, b in self.layers[:-1]:
            x = np.tanh(x @ w + b)
        w, b = self.layers[-1]
        raw = (x @ w + b)[..., 0]
        bound, slope = np.float32(net["mean_bound"]), np.float32(net["mean_slope"])
        return bound * np.tanh(slope * raw / bound)


def load(path) -> Policy:
    """Read and check a policy file written by aerojax.export; PolicyError on any problem."""
    try:
        with np.load(path, allow_pickle=False) as f:
            files = dict(f)
    except FileNotFoundError:
        raise PolicyError(f"{path}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise PolicyError(f"{path}: not a readable policy file ({type(exc).__name__})") from None
    try:
        meta = json.loads(str(files.pop("meta")))
    except (KeyError, ValueError):
        raise PolicyError(f"{path}: no readable meta document; not a file written by aerojax.export") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyError(f"{path}: format {meta.get('format') if isinstance(meta, dict) else None!r}; "
                          f"expected {FORMAT!r}")
    if meta.get("version") not in VERSIONS:
        raise PolicyError(f"{path}: policy format version {meta.get('version')!r}; this aerojax reads versions "
                          f"{', '.join(map(str, VERSIONS))} (export it again with this aerojax)")
    try:
        n = len(meta["network"]["hidden"]) + 1
        layers = tuple((np.asarray(files[f"layer{i}/kernel"], np.float32), np.asarray(files[f"layer{i}/bias"], np.float32))
                       for i in range(n))
        mem = meta.get("memory")
        if mem is not None:
            for key in ("base", "integral_input", "k_p", "k_i", "lam", "dt", "v_max"):
                if key not in mem:
                    raise PolicyError(f"{path}: memory has no {key!r}")
            if mem["integral_input"]:
                meta["network"]["integral_scale"]  # noqa: B018 (presence check)
        sizes = [4 + int(bool(mem and mem["integral_input"])), *meta["network"]["hidden"], 1]
        for i, (w, b) in enumerate(layers):
            if w.shape != (sizes[i], sizes[i + 1]) or b.shape != (sizes[i + 1],):
                raise PolicyError(f"{path}: layer {i} has shape {w.shape}, {b.shape}; expected "
                                  f"{(sizes[i], sizes[i + 1])}, {(sizes[i + 1],)}")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise PolicyError(f"{path}: layer {i} has non-finite weights")
        for key in ("nominal", "lam", "reference", "control_dt", "v_max"):
            meta[key]  # noqa: B018 (presence check)
    except KeyError as exc:
        raise PolicyError(f"{path}: missing {exc.args[0]!r}") from None
    return Policy(layers=layers, meta=meta)


class Controller:
    """Feedback linearisation (4) with the nominal model of the file plus d_hat = mu_theta(s),
    clipped to +-v_max when the file has one (or when `v_max` is given here)."""

    def __init__(self, policy: Policy, v_max: float | None = None, compensate: bool = True):
        m = policy.meta
        nom = m["nominal"]
        self.policy, self.compensate = policy, compensate
        self.lam = float(m["lam"])
        self.omega0_sq = nom["M_b"] * nom["g"] * nom["D_m"] / nom["I_p"]
        self.b_hat = 2.0 * nom["K_v"] * nom["D_t"] / nom["I_p"]
        self.amplitude, self.omega = float(m["reference"]["amplitude"]), float(m["reference"]["omega"])
        self.v_max = m["v_max"] if v_max is None else v_max
        self.memory = policy.memory
        self.integral = 0.0  # I, the integral of eta (rad), for a compensator with memory

    def reset(self) -> None:
        """A new episode: the integrator of a compensator with memory back to 0."""
        self.integral = 0.0

    def desired(self, t):
        """(alpha_d, alpha_d_dot, alpha_d_ddot) of the file's reference A sin(omega t) at t (s), float64."""
        wt = self.omega * np.asarray(t, np.float64)
        s, c = np.sin(wt), np.cos(wt)
        return self.amplitude * s, self.amplitude * self.omega * c, -self.amplitude * self.omega ** 2 * s

    def step(self, alpha: float, alpha_dot: float, t: float) -> float:
        """The voltage (V) to hold for the next control period, from the measured pitch (rad), its
        rate (rad/s) and the time since the start (s)."""
        return self.law(alpha, alpha_dot, *self.desired(t))

    def law(self, alpha: float, alpha_dot: float, alpha_d: float, alpha_d_dot: float, alpha_d_ddot: float,
            d_hat: float | None = None) -> float:
        """Eq. (4) with d_hat = mu_theta(s) (or the `d_hat` given, rad/s^2: an online learner's
        action), clipped to +-v_max: the law in float64, the network in float32 as trained."""
        alpha, alpha_dot, a_d, ad_d = float(alpha), float(alpha_dot), float(alpha_d), float(alpha_d_dot)
        e, e_dot = alpha - a_d, alpha_dot - ad_d
        eta = e_dot + self.lam * e
        mem = self.memory if self.compensate else None
        if d_hat is None:
            d_hat = self._d_hat(alpha, alpha_dot, a_d, ad_d) if self.compensate else 0.0
        self.last_d_hat = d_hat
        f_hat = -self.omega0_sq * math.sin(alpha)
        v = (-f_hat - d_hat + float(alpha_d_ddot) - self.lam * e_dot - self.lam * eta) / self.b_hat
        if self.v_max is not None:
            v = min(max(v, -self.v_max), self.v_max)
        if mem is not None:
            self._integrate(mem, e_dot + float(mem["lam"]) * e, v)
        return v

    def _d_hat(self, alpha: float, alpha_dot: float, a_d: float, ad_d: float) -> float:
        """The learned compensator: mu_theta(s) or, with memory, base + mu_theta(s, I) (rad/s^2)."""
        mem, s = self.memory, [alpha, alpha_dot, a_d, ad_d]
        if mem is None:
            return float(self.policy.d_hat(np.array(s)))
        x = np.array(s + ([self.integral] if mem["integral_input"] else []))
        d_hat = float(self.policy.d_hat(x))
        if mem["base"] == "fl_int":  # FL + PI underneath: k_p eta + k_i I with the integrator's lambda
            d_hat += float(mem["k_p"]) * ((alpha_dot - ad_d) + float(mem["lam"]) * (alpha - a_d)) \
                + float(mem["k_i"]) * self.integral
        return d_hat

    def _integrate(self, mem: dict, eta: float, v: float) -> None:
        """I <- I + dt eta, held while v sits at the limit it is clipped to (this controller's v_max,
        the file's unless given: aerojax.memory.at_limit) and eta would push it further (the
        conditional integration of aerojax.baselines.integral_update)."""
        limit = math.inf if self.v_max is None else float(self.v_max)
        windup = abs(v) >= limit * (1.0 - 1e-6) and math.copysign(1.0, v) * eta < 0
        if not windup:
            self.integral += float(mem["dt"]) * eta


def simulate(ctrl: Controller, x0: tuple[float, float], plant: dict, duration: float = 60.0,
             substeps: int = 10) -> dict[str, np.ndarray]:
    """A closed loop of `ctrl` with the pitch-axis model (1) of `plant` ({I_p, M_b, D_m, K_v, D_t,
    g}, SI) integrated by RK4 under the held voltage, in float64: the states at the control
    instants and after the last period, the voltages. A check of the exported controller without
    JAX (tests compare it with aerojax.evaluate)."""
    dt_c = float(ctrl.policy.meta["control_dt"])
    dt = dt_c / substeps
    w0, b = npmodel.coefficients(plant)
    x = np.array(x0, np.float64)
    fine, volts = [x.copy()], []
    ctrl.reset()
    for k in range(int(round(duration / dt_c))):
        v = ctrl.step(x[0], x[1], k * dt_c)
        volts.append(v)
        for _ in range(substeps):
            x = npmodel.rk4_hold(x, v, w0, b, dt)
            fine.append(x.copy())
    return {"states": np.array(fine), "voltage": np.array(volts), "time": np.arange(len(fine)) * dt}


class PlantIO(Protocol):
    """What the real-time loop needs from a plant (SimulatedPlant, aero2_hil.Aero2HIL; docs/aero2.md)."""

    def enable(self) -> None:
        """Power the amplifier (after this, write() moves the rotors)."""

    def read(self) -> tuple[float, float]:
        """The pitch (rad, 0 = level) and its rate (rad/s) now."""

    def write(self, volts: float) -> None:
        """Command the pitch voltage (V), held until the next write."""

    def disable(self) -> None:
        """Write 0 V and power the amplifier down."""


class SimulatedPlant:
    """PlantIO of the pitch-axis model (1) integrated by RK4 (steps of at most `plant_dt`) under the
    held voltage up to `clock()` whenever it is read or written: wall-clock time with the default
    clock, or any other clock (the tests use a virtual one)."""

    def __init__(self, plant: dict, x0=(0.5, 0.0), clock: Callable[[], float] = time.monotonic,
                 plant_dt: float = 0.01):
        self.w0, self.b = npmodel.coefficients(plant)
        self.x, self.clock, self.plant_dt = np.array(x0, np.float64), clock, plant_dt
        self.t, self.v, self.enabled = None, 0.0, False

    def _advance(self) -> None:
        now = self.clock()
        if self.t is not None:
            left = now - self.t
            while left > 1e-12:
                h = min(self.plant_dt, left)
                self.x = npmodel.rk4_hold(self.x, self.v if self.enabled else 0.0, self.w0, self.b, h)
                left -= h
        self.t = now

    def enable(self) -> None:
        self._advance()
        self.enabled = True

    def read(self) -> tuple[float, float]:
        self._advance()
        return float(self.x[0]), float(self.x[1])

    def write(self, volts: float) -> None:
        self._advance()
        self.v = float(volts)

    def disable(self) -> None:
        self.write(0.0)
        self.enabled = False


def run_loop(ctrl: Controller, io: PlantIO, duration: float = 60.0, pitch_limit: float = 1.5,
             clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> dict:
    """Run `ctrl` on `io` every control period of the policy for `duration` s of `clock` time.

    Each period k: wait for t0 + k dt, read, check the safety limits (|alpha| <= pitch_limit rad and
    finite readings; else write 0 V and stop), compute and write the voltage, log the row, then
    (a controller with `after_write`, aerojax.online) let it learn until the next period. On any
    exception 0 V is written and the amplifier disabled before it propagates; at the end too.
    Returns the log (t, alpha, alpha_dot, d_hat, voltage, lateness), the number of deadline misses
    (a period that started more than one period late is skipped and counted), the jitter of the
    period starts (mean, p99, max lateness, ms) and why the loop ended ("done", "pitch limit",
    "non-finite reading")."""
    dt = float(ctrl.policy.meta["control_dt"])
    steps = int(round(duration / dt))
    rows, misses, reason = [], 0, "done"
    if isinstance(ctrl, Controller):  # the integrator of a compensator with memory starts at 0
        ctrl.reset()
    try:
        io.enable()
        t0 = clock()
        k = 0
        while k < steps:
            target = t0 + k * dt
            now = clock()
            if now < target:
                sleep(target - now)
                now = clock()
            late = now - target
            if late > dt:  # a whole period lost: skip to the current one
                skipped = int(late // dt)
                misses += skipped
                k += skipped
                continue
            alpha, alpha_dot = io.read()
            if not (math.isfinite(alpha) and math.isfinite(alpha_dot)):
                reason = "non-finite reading"
                break
            if abs(alpha) > pitch_limit:
                reason = "pitch limit"
                break
            v = ctrl.step(alpha, alpha_dot, k * dt)
            io.write(v)
            rows.append((k * dt, alpha, alpha_dot, getattr(ctrl, "last_d_hat", 0.0), v, late))
            if hasattr(ctrl, "after_write"):  # an online learner's updates, in the rest of the period
                ctrl.after_write()
            k += 1
    finally:  # 0 V and the amplifier off however the loop ends (disable even if the write fails)
        try:
            io.write(0.0)
        finally:
            io.disable()
    lateness = np.array([r[5] for r in rows]) * 1e3 if rows else np.zeros(1)
    return {"log": np.array(rows, np.float64).reshape(-1, 6), "columns": ("t", "alpha", "alpha_dot", "d_hat",
                                                                          "voltage", "lateness"),
            "deadline_misses": misses, "periods": len(rows), "stopped": reason,
            "jitter_ms": {"mean": float(np.mean(lateness)), "p99": float(np.percentile(lateness, 99)),
                          "max": float(np.max(lateness))}}


DEVICES = ("aero2",)  # the Quanser AERO 2 on USB (aerojax.aero2_hil)


def open_device(name: str, v_max: float | None = None, **kw) -> PlantIO:
    """The PlantIO of hardware `name` (DEVICES) clipping at +-v_max (V; None: its default), opened by the
    loop's enable(); aero2_hil.DeviceError (a ValueError) in one line for a bad name or limit, or no HIL API."""
    if name not in DEVICES:
        raise aero2_hil.DeviceError(f"--device: got {name!r}; expected one of {', '.join(DEVICES)} (or --sim)")
    return aero2_hil.Aero2HIL(v_max, **kw)


def main(argv: list[str] | None = None) -> int:
    """`python -m aerojax.deploy --policy FILE (--sim | --device aero2) [--duration S] [--log FILE.csv]`."""
    p = argparse.ArgumentParser(prog="python -m aerojax.deploy", description="Run an exported controller in real time.")
    p.add_argument("--version", action="version", version=f"aerojax {__version__}")
    p.add_argument("--policy", required=True, help="policy file written by python -m aerojax.export")
    plant = p.add_mutually_exclusive_group(required=True)
    plant.add_argument("--sim", action="store_true", help="against the simulated plant the policy was trained on")
    plant.add_argument("--device", help="against hardware: aero2 (Quanser's HIL API; docs/aero2.md, untested here)")
    p.add_argument("--v-max", type=float, help="clip to +-V (default: the policy's; --device: 18 V if none, 24 max)")
    p.add_argument("--duration", type=float, default=60.0, help="seconds of wall-clock time (default 60)")
    p.add_argument("--alpha0", type=float, default=0.8, help="initial pitch of the simulated plant, rad (default 0.8)")
    p.add_argument("--pitch-limit", type=float, default=1.5, help="safety stop beyond this |pitch|, rad (default 1.5)")
    p.add_argument("--log", default=None, help="write the log as CSV to this file")
    args = p.parse_args(argv)
    for flag, value, unit in (("--duration", args.duration, "seconds"), ("--v-max", args.v_max, "volts")):
        if value is not None and not (math.isfinite(value) and value > 0):
            print(f"error: {flag}: got {value!r}; expected a positive number of {unit}", file=sys.stderr)
            return 2
    try:
        policy = load(args.policy)
    except PolicyError as err:
        print(f"error: --policy: {err}", file=sys.stderr)
        return 2
    v_max = policy.meta["v_max"] if args.v_max is None else args.v_max
    true = {k: v for k, v in policy.meta.get("trained_on", TABLE1_PLANT).items() if k != "preset"}
    try:
        io = SimulatedPlant(true, (args.alpha0, 0.0)) if args.device is None else open_device(args.device, v_max)
        ctrl = Controller(policy, getattr(io, "v_max", v_max))  # the device's clip: the log holds the applied V
        with stopsignals.raised():
            res = run_loop(ctrl, io, args.duration, args.pitch_limit)
    except KeyboardInterrupt as exc:
        print(f"stopped by {exc.args[0] if exc.args else 'Ctrl-C'}: 0 V written, amplifier disabled", file=sys.stderr)
        return stopsignals.exit_status(exc)
    except aero2_hil.DeviceError as err:  # no HIL API or board, a bad limit or voltage: one line
        print(f"error: {err}", file=sys.stderr)
        return 2
    log = res["log"]
    if args.log:
        with open(args.log, "w", newline="") as fh:
            csv.writer(fh).writerows([res["columns"], *log.tolist()])
    j = res["jitter_ms"]
    err = log[:, 1] - np.array([ctrl.desired(t)[0] for t in log[:, 0]]) if len(log) else np.zeros(1)
    steady = log[:, 0] >= 10.0 if len(log) else np.zeros(1, bool)
    rmse = f"{np.sqrt(np.mean(err[steady] ** 2)):.4f} rad" if steady.any() else "n/a (shorter than 10 s)"
    print(f"{res['periods']} periods, stopped: {res['stopped']}; deadline misses {res['deadline_misses']}; "
          f"lateness mean {j['mean']:.2f} ms, p99 {j['p99']:.2f} ms, max {j['max']:.2f} ms; steady RMSE {rmse}"
          + (f"; log {args.log}" if args.log else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
