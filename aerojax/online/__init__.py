"""Learning online in the real-time loop: a SAC run keeps training its compensator while it controls.

    python -m aerojax.online --checkpoint DIR [--run I] (--sim | --device aero2) [--episodes 10] [--duration 60]
                             [--param-spread 0.2] [--plant-seed 1] [--fast] [--out DIR]
    python -m aerojax.online --resume OUT --sim [--episodes N]

The loop is aerojax.deploy's (`run_loop`: wait for the period, read, the safety checks, the law
(4), write) with an `Online` controller in place of the deployed one. At every control period k:
1. the previous transition is completed, (s_{k-1}, d_hat_{k-1}, r_{k-1}, s_k) with r_{k-1} =
   -|eta(t_k)| ln(1 + t_k / unit) (Eq. (15), eta from the reading and the reference);
2. the stochastic policy acts, d_hat_k = mu(s_k) + sigma xi_k (13), clipped to +-mean_bound;
3. after the voltage is written (run_loop's `after_write`), the transition is stored and the SAC
   updates of the run's own settings run (learners.sac.updates: sac_updates per step once sac_warmup
   transitions are stored), one jitted call, timed: the rest of the 0.1 s period is theirs.
Safety envelope: deploy's pitch limit and stop on a non-finite reading (0 V, amplifier off), the
d_hat bound above, and on a non-finite action or learner a fallback to FL alone (d_hat = 0) with
learning stopped for the rest of the run (said in the report). The learner starts from the SAC
run's checkpoint (state.npz: actor, twin critics and targets, temperature, Adam states and its
replay buffer); a policy-gradient run has no critics or temperature to continue and is refused.

With --sim the plant is the run's training preset with I_p, M_b, D_m, K_v, D_t each multiplied by
an independent U(1 - S, 1 + S) factor (plant.perturbed_plant from PRNGKey(plant_seed)): a plant the
run was not trained on. Episode e starts from x0 ~ rho_0 drawn from PRNGKey(e), at t = 0 of the
reference. After every episode (atomically): policy.npz (the deterministic mean (14), for
aerojax.deploy), online.json (per episode: the acting policy's steady RMSE, the deterministic
mean's steady RMSE from alpha(0) = pi/4 on the same plant (deploy.simulate), deadline misses,
lateness and update time per period), log.npz, online.png and learner.npz (with online.json's
counters and noise state, what `resume` continues from, transition for transition). --fast replaces the wall clock by a virtual
one (no waiting): what is learned is what real time learns when no deadline is missed (the same
reads, writes and updates in the same order); timing figures are then not measured.

With --device aero2 (deploy.open_device, aerojax.aero2_hil; not run on a device here) the loop runs
on the AERO 2 in real time (--fast refused), each episode from wherever the body is, clipped at
the run's v_max (18 V without one); the deterministic steady RMSE is then simulated on the run's
own plant without spread, not measured. SIGTERM and SIGHUP stop it at 0 V as Ctrl-C does.
"""

from __future__ import annotations

import functools
import json
import math
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from aerojax import atomic, checkpoint, deploy, env, export, memory, networks, plant, plots, replay, rundir, run
from aerojax.learners import sac


class VirtualClock:
    """A clock that only moves when slept on: the loop runs as fast as it computes."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += max(dt, 0.0)


_act = jax.jit(networks.d_hat_train, static_argnums=0)
"""d_hat ~ N(mu(s), sigma^2) of Eq. (13), as mu + sigma xi: (net config, actor, obs, xi, scalars)."""


@jax.jit
def _store(lr: sac.Learner, obs, action, reward, obs_next, tau, tau_next):
    return lr.replace(buffer=replay.add(lr.buffer, obs, action, reward, obs_next, tau, tau_next))


@functools.partial(jax.jit, static_argnums=0)
def _learn(cfg, h, lr: sac.Learner, obs, action, reward, obs_next, tau, tau_next, key, n):
    buf = replay.add(lr.buffer, obs, action, reward, obs_next, tau, tau_next)
    new, diag = sac.updates(cfg, h, lr.replace(buffer=buf), jax.random.fold_in(key, n))
    ok = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(new.params)]))
    return new, diag, ok


def deploy_policy(meta: dict, arrays: dict) -> deploy.Policy:
    """The deploy.Policy of an export document (what deploy.load reads from the file)."""
    n = len(meta["network"]["hidden"]) + 1
    return deploy.Policy(tuple((arrays[f"layer{i}/kernel"], arrays[f"layer{i}/bias"]) for i in range(n)), meta)


class Online:
    """The controller of deploy.run_loop that learns: `step` acts (stochastic policy, bounded),
    `after_write` stores the transition and updates the learner (see the module's docstring)."""

    def __init__(self, cfg: run.TrainConfig, own: run.TrainConfig, h, learner: sac.Learner, source: dict,
                 seed: int = 0, learn: bool = True):
        self.cfg, self.own, self.h, self.lr, self.source, self.learn = cfg, own, h, learner, source, learn
        self.ctrl = deploy.Controller(deploy_policy(*self.document()))
        self.policy = self.ctrl.policy  # run_loop reads its control period
        self.rng, self.key, self.n, self.rounds = np.random.default_rng(seed), jax.random.PRNGKey(seed), 0, 0
        self.unit = env.ETA_UNITS[own.reward_eta_unit]
        self.update_s: list[float] = []
        self.fallback: str | None = None
        self.reset()

    def document(self) -> tuple[dict, dict]:
        """The export document (meta, arrays) of the current deterministic mean."""
        actor = jax.tree.map(np.asarray, self.lr.params["actor"])
        return export.document(self.own, actor, {**self.source, "online_update_rounds": getattr(self, "rounds", 0)})

    def warm_up(self) -> None:
        """Compile the acting and the learning programs before the first period (their results
        discarded): a compilation inside the loop would miss deadlines."""
        z = np.zeros(4, np.float32)
        _act(self.cfg.net, self.lr.params["actor"], z, np.float32(0.0), self.h).block_until_ready()
        args = (z, np.float32(0), np.float32(0), z, np.float32(0), np.float32(0))
        jax.block_until_ready(_store(self.lr, *args))
        jax.block_until_ready(_learn(self.cfg, self.h, self.lr, *args, self.key, np.int32(0)))

    def reset(self) -> None:
        """A new episode: no transition pending."""
        self.prev, self.pending = None, None

    def step(self, alpha: float, alpha_dot: float, t: float) -> float:
        a_d, ad_d, add_d = self.ctrl.desired(t)
        obs = np.array([alpha, alpha_dot, a_d, ad_d], np.float32)
        if self.prev is not None:
            eta = (alpha_dot - ad_d) + self.ctrl.lam * (alpha - a_d)
            r = -abs(eta * self.unit) * math.log1p(t / self.own.reward_time_unit)
            self.pending = (*self.prev, r, obs, t)
        d_hat = 0.0
        if self.fallback is None:
            d = float(_act(self.cfg.net, self.lr.params["actor"], obs, np.float32(self.rng.standard_normal()), self.h))
            if math.isfinite(d):
                d_hat = min(max(d, -self.own.net.mean_bound), self.own.net.mean_bound)
            else:
                self.fallback = f"non-finite action at t = {t:.1f} s: FL alone from then on"
        self.prev, self.last_d_hat = (obs, d_hat, t), d_hat
        return self.ctrl.law(alpha, alpha_dot, a_d, ad_d, add_d, d_hat=d_hat)

    def after_write(self) -> None:
        if self.pending is None or self.fallback is not None or not self.learn:
            return
        t0 = time.perf_counter()
        obs, a, t, r, obs_next, t_next = self.pending
        d = self.cfg.spec.duration
        args = (obs, np.float32(a), np.float32(r), obs_next, np.float32(t / d), np.float32(t_next / d))
        if (self.n + 1) % self.cfg.sac.sac_every:  # a round of updates every sac_every transitions
            self.lr = _store(self.lr, *args)
        else:
            new, _, ok = _learn(self.cfg, self.h, self.lr, *args, self.key, np.int32(self.n))
            if bool(ok):
                self.lr, self.rounds = new, self.rounds + 1
            else:
                self.fallback = f"non-finite learner after update {self.n}: FL alone from then on"
        self.update_s.append(time.perf_counter() - t0)
        self.pending, self.n = None, self.n + 1


def from_checkpoint(train_dir, index: int = 0, learn: bool = True, seed: int = 0) -> Online:
    """An Online controller continuing run `index` of a SAC training directory; ValueError in one
    line for a directory that holds no SAC training."""
    d = pathlib.Path(train_dir)
    if not rundir.is_finished(d):
        raise ValueError(f"--checkpoint: got {str(d)!r}; expected a finished training directory (runs.json)")
    cfg, runs, devices, _ = rundir.read_config(d)
    if run.learner(runs) != "sac":
        raise ValueError(f"--checkpoint: got {str(d)!r} (a {runs[0]['algo'] if isinstance(runs[0], dict) else runs[0].algo} "
                         "training); expected a SAC run directory (--algo sac): online learning continues its "
                         "critics and temperature")
    if memory.enabled(cfg):
        raise ValueError(f"--checkpoint: got {str(d)!r} (a compensator with memory: --integral-input or --base "
                         "fl_int); expected a SAC run of the paper's compensator (online learning carries no "
                         "integrator)")
    if not 0 <= index < len(runs):
        raise ValueError(f"--run: got {index}; expected 0..{len(runs) - 1}")
    state = rundir.load_state(d, cfg, runs, devices)[0]
    one = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[index]), state)
    r = run.as_runs(runs)[index]
    source = {"checkpoint": str(d), "index": index, "algo": r.algo, "lr": r.lr, "seed": r.seed, "online": True,
              "learn": learn}
    return Online(cfg, run.config_of(cfg, r), run.resolve(cfg, one.hyper), one.learner, source, seed, learn)


def sim_plant(online: Online, spread: float, seed: int) -> dict:
    """The simulated plant: the run's preset with each parameter within +-spread (SI dict)."""
    base = env.build(online.own).plant  # the run's plant as it recorded it (a preset or a plant file's values)
    p = plant.perturbed_plant(jax.random.PRNGKey(seed), spread, base) if spread else base
    return {k: float(getattr(p, k)) for k in ("I_p", "M_b", "D_m", "K_v", "D_t", "g")}


def steady_rmse(ctrl: deploy.Controller, t: np.ndarray, alpha: np.ndarray, after: float) -> float:
    """RMS of alpha - alpha_d over t >= after (NaN if none)."""
    e = alpha - ctrl.desired(t)[0]
    keep = t >= after
    return float(np.sqrt(np.mean(e[keep] ** 2))) if keep.any() else float("nan")


def deterministic_rmse(policy: deploy.Policy | None, ctrl: deploy.Controller, true: dict, duration: float,
                       after: float) -> float:
    """Steady RMSE of the deterministic mean (or FL alone: policy None) from alpha(0) = pi/4 on `true`."""
    c = deploy.Controller(policy if policy is not None else ctrl.policy, compensate=policy is not None)
    sim = deploy.simulate(c, (math.pi / 4, 0.0), true, duration)
    k = np.arange(0, len(sim["time"]), 10)
    return steady_rmse(c, sim["time"][k], sim["states"][k, 0], after)


def learn_online(online: Online, true: dict, episodes: int, duration: float, out: pathlib.Path | None = None,
                 fast: bool = False, pitch_limit: float = 1.5, say=print, previous: dict | None = None,
                 io: deploy.PlantIO | None = None) -> dict:
    """Episodes of `duration` s of the real-time loop, learning, up to `episodes` in all; the
    report (online.json). `previous`: the report of an interrupted session in `out` (resume), whose
    episodes are kept and continued (the learner, its counters and the noise's generator restored
    by `resume`). `io`: the plant the loop runs on (deploy.open_device: hardware, each episode from
    where it is), else deploy.SimulatedPlant of `true` from x0 ~ rho_0; `true` is always the model
    the deterministic steady RMSE is simulated on."""
    after = online.own.steady_after
    if previous is None:
        fl = deterministic_rmse(None, online.ctrl, true, duration, after)
        rows = [{"episode": 0, "deterministic_steady_rmse": deterministic_rmse(online.policy, online.ctrl, true,
                                                                                duration, after)}]
        logs = []
        say(f"[online] FL alone {fl:.4f} rad, the run's compensator {rows[0]['deterministic_steady_rmse']:.4f} rad "
            f"(steady RMSE from alpha(0) = pi/4 on the simulated plant)")
    else:
        fl, rows = previous["fl_deterministic_steady_rmse"], previous["episodes"]
        with np.load(out / "log.npz") as f:
            logs = [f["log"]]
        say(f"[online] resuming after episode {rows[-1]['episode']} of {episodes}")
    report = previous
    online.warm_up()
    for e in range(rows[-1]["episode"] + 1, episodes + 1):
        clock = VirtualClock() if fast else time.monotonic
        x0 = np.asarray(env.initial_state(jax.random.PRNGKey(e)), np.float64)
        online.reset()
        first = len(online.update_s)
        plant_io = deploy.SimulatedPlant(true, tuple(x0), clock=clock) if io is None else io
        res = deploy.run_loop(online, plant_io, duration, pitch_limit, clock=clock,
                              sleep=clock.sleep if fast else time.sleep)
        log, upd = res["log"], np.asarray(online.update_s[first:]) * 1e3
        policy = deploy_policy(*online.document())
        rows.append({"episode": e, "acting_steady_rmse": steady_rmse(online.ctrl, log[:, 0], log[:, 1], after),
                     "deterministic_steady_rmse": deterministic_rmse(policy, online.ctrl, true, duration, after),
                     "periods": res["periods"], "stopped": res["stopped"], "fallback": online.fallback,
                     "deadline_misses": None if fast else res["deadline_misses"],
                     "lateness_ms": None if fast else res["jitter_ms"],
                     "update_ms": {"mean": float(upd.mean()), "p99": float(np.percentile(upd, 99)),
                                   "max": float(upd.max())} if len(upd) else None,
                     "transitions": online.n, "update_rounds": online.rounds})
        logs.append(np.column_stack([np.full(len(log), e), log]))
        r = rows[-1]
        say(f"[online] episode {e}/{episodes}: steady RMSE acting {r['acting_steady_rmse']:.4f}, deterministic "
            f"{r['deterministic_steady_rmse']:.4f} rad; stopped: {r['stopped']}"
            + ("" if fast else f"; misses {r['deadline_misses']}, lateness p99 {r['lateness_ms']['p99']:.2f} ms")
            + (f"; update {r['update_ms']['mean']:.2f} ms mean, {r['update_ms']['max']:.2f} max" if r["update_ms"] else "")
            + (f"; {online.fallback}" if online.fallback else ""))
        report = {"plant": true, "device": None if io is None else type(io).__name__,
                  "fl_deterministic_steady_rmse": fl, "episodes": rows, "planned": episodes,
                  "duration": duration,
                  "fast": fast, "pitch_limit": pitch_limit, "source": online.source,
                  "learner": {"transitions": online.n, "update_rounds": online.rounds, "fallback": online.fallback,
                              "noise": online.rng.bit_generator.state}}
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            checkpoint.save_tree(out / "learner.npz", online.lr)  # before the report that names it
            export.write(out / "policy.npz", *online.document())
            atomic.save_npz(out / "log.npz", log=np.concatenate(logs), columns=np.array(("episode",) + res["columns"]))
            plots.online_figure(rows, fl, out / "online.png")
            atomic.write_text(out / "online.json", json.dumps(report, indent=2))
        if res["stopped"] != "done":
            break
    return report


def resume(out) -> tuple[Online, dict]:
    """(the Online controller, the report) of an interrupted session in `out`: the learner of its
    last completed episode (learner.npz), its counters and the exploration noise's generator, so
    the continued session is the one that was not interrupted; ValueError in one line when `out`
    holds none."""
    out = pathlib.Path(out)
    try:
        report = json.loads((out / "online.json").read_text())
    except (OSError, ValueError):
        raise ValueError(f"--resume: got {str(out)!r}; expected the directory of a session of "
                         "python -m aerojax.online (online.json)") from None
    src, st = report["source"], report["learner"]
    online = from_checkpoint(src["checkpoint"], src["index"], learn=src.get("learn", True))
    online.lr = jax.tree.map(jnp.asarray, checkpoint.load_tree(out / "learner.npz", online.lr))
    online.n, online.rounds, online.fallback = st["transitions"], st["update_rounds"], st["fallback"]
    online.rng.bit_generator.state = st["noise"]
    return online, report
