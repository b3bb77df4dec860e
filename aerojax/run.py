"""The description of a training: a static `TrainConfig` plus, per run, its `Run` (algorithm,
learning rate, seed and the values a grid sets), and the `Hyper` pytree of the scalars a program
traces.

    cfg (static, hashable, validated)  +  runs [Run, ...]
        -> config.json (aerojax.rundir, written once)
        -> per run: Hyper (traced: kappa, w_baseline and the HYPER names a grid varies)
        -> env.build(cfg, resolve(cfg, h)): the environment of training, of the periodic
           evaluation, of `evaluate --checkpoint`, of the classical baselines and of export.

`TrainConfig` never holds a tracer: what a program traces travels beside it as a `Hyper` (None
where the run uses the configuration's constant). `resolve` fills those in, so a traced step reads
every scalar from one place (`h.gamma`), constant or per-run. `config_of(cfg, run)` is one run's
static configuration (its grid values written in): what evaluation and export use.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np
from flax import struct

from aerojax import controller as ctl
from aerojax import env, fields, metrics, networks, plant, plantfile, sensors, stopping
from aerojax import reference as ref_mod
from aerojax.fields import FINITE, FRACTION, NONNEG_INT, POSITIVE, POSITIVE_INT, UNIT, one_of, param


@fields.validated
@dataclasses.dataclass(frozen=True)
class SacConfig:
    """SAC's settings (static; sac_gamma, sac_tau and sac_target_entropy may be traced per run); the
    learner is aerojax/learners/sac.py (the run description imports no learner)."""

    sac_gamma: float = param(0.99, "SAC's discount factor, Stable-Baselines3's default; the logged return "
                                   "keeps --gamma (default 0.99)", UNIT)
    sac_tau: float = param(0.005, "Polyak coefficient of SAC's target critics per update (default 0.005)", UNIT)
    sac_batch: int = param(256, "transitions per SAC update (default 256)", POSITIVE_INT)
    sac_buffer: int = param(60_000, "SAC replay buffer per run, transitions, 48 bytes each; a ring when full "
                                    "(default 60000 = 100 episodes of 600 steps)", POSITIVE_INT)
    sac_warmup: int = param(100, "environment steps stored before SAC's first update (default 100)", NONNEG_INT)
    sac_updates: int = param(1, "SAC gradient updates per round of updates (default 1)", POSITIVE_INT)
    sac_every: int = param(1, "control steps between SAC's rounds of updates, a divisor of the episode's steps "
                              "(Stable-Baselines3's train_freq; default 1: every step)", POSITIVE_INT)
    sac_target_entropy: float = param(-1.0, "the policy entropy SAC's temperature is tuned to, nats (default -1 "
                                            "= -dim(action))", FINITE)
    sac_alpha_init: float = param(1.0, "SAC's initial entropy temperature alpha (default 1)", POSITIVE)
    sac_q_scale: float = param(10.0, "output scale of SAC's critics, units of return (default 10)", POSITIVE)


STOP_RETURNS = ("discounted", "undiscounted", "eval")
"""The readings of TrainConfig.stop_return in the order of their codes (run.numbers)."""


@fields.validated
@dataclasses.dataclass(frozen=True)
class TrainConfig(plantfile.Bound):
    """Static training configuration (hashable; changing it compiles a new program). Every field's
    help text (units, the paper's value) is also its command-line flag's (aerojax.cli). With
    `--plant PATH.json`, `plant_file` holds the file's values, read when the configuration is built
    (plantfile.Bound; None for a preset): config.json records them, and a resumed run uses them."""

    episodes: int = param(20_000, "episode budget = horizon of the linear learning-rate decay (paper: 20000)",
                          POSITIVE_INT)
    chunk: int = param(100, "episodes per jitted call; results do not depend on it (default 100)", POSITIVE_INT)
    gamma: float = param(0.999, "discount factor gamma, Eq. (6) (paper: 0.999)", UNIT)
    gae_beta: float = param(0.98, "GAE smoothing beta, Eq. (10) (paper: 0.98)", UNIT)
    lam: float = param(ctl.LAM, "controller gain lambda, Eq. (4), 1/s (paper: 3)", POSITIVE)
    base: str = param("fl", "what the learned compensator is added to: fl (feedback linearisation alone, the "
                            "paper) or fl_int (the hybrid: FL + PI on eta by the rule of aerojax/baselines.py, "
                            "d_hat = PI + learned term; aerojax/memory.py) (default fl)", one_of("fl", "fl_int"))
    max_grad_norm: float = param(0.5, "global-norm gradient clipping (paper: 0.5)", POSITIVE)
    stop: stopping.StopRule = stopping.StopRule()
    ref_every: int = param(400, "episodes between reference re-draws (paper: 400)", POSITIVE_INT)
    ref_spread: float = param(ref_mod.SPREAD, "reference amplitude/frequency drawn within +-spread of nominal, fraction "
                                   "(default 0.2)", FRACTION)
    reward_rate: str = param("control", "how often the reward (15) is collected: control (once per 0.1 s "
                                        "period, at its end) or substeps (summed over the 10 RK4 substeps)",
                             one_of("control", "substeps"))
    stop_return: str = param("eval", "the return the early-stopping rule sees: discounted (G_0 of each "
                                           "training episode, the sum in Eq. (6)), undiscounted (the plain sum "
                                           "of its rewards) or eval (G_0 of the periodic deterministic "
                                           "evaluation; window and patience count episodes, multiples of "
                                           "--eval-every) (default eval; paper: discounted)",
                             one_of(*STOP_RETURNS))
    reward_time_unit: float = param(env.REWARD_TIME_UNIT, "r = -|eta| ln(1 + t / unit), Eq. (15), unit in s (paper: t in seconds)",
                                    POSITIVE)
    reward_eta_unit: str = param("rad", "the unit of eta in the reward (15): rad (rad/s) or deg (deg/s, x 57.3: a "
                                        "reading of the paper's reward scale; the paper does not say)",
                                 one_of("rad", "deg"))
    v_max: float | None = plant.v_max_param()
    plant: str = plant.preset_param()
    plant_file: plantfile.Record | None = plantfile.record_field()
    sensor: sensors.SensorModel = sensors.SensorModel()
    alpha_limit: float = param(env.ALPHA_LIMIT, "divergence bound on |alpha|, rad (default pi)", POSITIVE)
    param_spread: float = param(0.0, "robust training: draw each training episode's true I_p, M_b, D_m, K_v, D_t "
                                     "uniformly within +-S (a fraction) of the --plant preset's (as evaluate "
                                     "--param-spread does); the controller keeps its nominal model, the periodic "
                                     "evaluation the preset itself (default 0, the preset in every episode)",
                                FRACTION)
    spread_sigmas: float = plantfile.sigmas_param("each training episode's", "; the periodic evaluation keeps the "
                                                  "file's own values")
    disturbance: bool = param(False, "robust training against injected disturbances: each training episode draws "
                                     "its own d(t) from the family evaluate --disturbance uses (aerojax.disturbance."
                                     "DisturbanceRange), from the episode's key, never an evaluation's signal; the "
                                     "periodic evaluation has none (default: off, no disturbance, as the paper)")
    eval_every: int = param(200, "every N episodes (a multiple of --chunk; 0: never) evaluate the mean policy "
                                 "deterministically (Eq. (14)) from fixed initial conditions, nominal reference "
                                 "(default 200)", NONNEG_INT)
    eval_runs: int = param(8, "episodes of each periodic evaluation (default 8)", POSITIVE_INT)
    steady_after: float = param(metrics.STEADY_AFTER, "start of the steady window of the logged tracking error, "
                                                      "s (default 10)", POSITIVE)
    net: networks.NetConfig = networks.NetConfig()
    spec: env.EpisodeSpec = env.EpisodeSpec()
    sac: SacConfig = SacConfig()


HYPER_PATHS = {"gamma": "gamma", "gae_beta": "gae_beta", "max_grad_norm": "max_grad_norm", "lam": "lam",
               "reward_time_unit": "reward_time_unit", "delta": "stop.delta", "ref_spread": "ref_spread",
               "alpha_limit": "alpha_limit", "steady_after": "steady_after", "param_spread": "param_spread",
               "mean_bound": "net.mean_bound", "mean_slope": "net.mean_slope", "log_std_init": "net.log_std_init",
               "value_scale": "net.value_scale", "actor_out_gain": "net.actor_out_gain",
               "sac_gamma": "sac.sac_gamma", "sac_tau": "sac.sac_tau", "sac_target_entropy": "sac.sac_target_entropy"}
"""The scalar hyperparameters a sweep may vary in one program, by name (the config field's own name;
`delta` is the stopping threshold TrainConfig.stop.delta), and where each lives in TrainConfig:
gamma, GAE beta, the clip norm, lambda of (4) (1/s), the reward's time unit (s), delta, the
reference's spread, the divergence bound (rad), the start of the logged steady window (s), the
training plants' spread (robust training), the networks' scalars (the mean bound (rad/s^2) and
slope, the initial log sigma, the value scale, the last initial layer's gain) and SAC's discount,
target coefficient and entropy target. None changes an array shape (STATIC: what does)."""
HYPER = tuple(HYPER_PATHS)
STATIC = {"hidden": "net.hidden", "duration": "spec.duration", "control_dt": "spec.control_dt",
          "substeps": "spec.substeps", "window": "stop.window", "patience": "stop.patience",
          "critic_time": "net.critic_time", "integral_input": "net.integral_input", "base": "base",
          "disturbance": "disturbance", "plant": "plant", "v_max": "v_max", "reward_rate": "reward_rate",
          "delta_mode": "stop.delta_mode", "reward_eta_unit": "reward_eta_unit", "sac_batch": "sac.sac_batch",
          "sac_buffer": "sac.sac_buffer", "sac_warmup": "sac.sac_warmup", "sac_updates": "sac.sac_updates",
          "sac_every": "sac.sac_every"}
"""The values a sweep's grid may also vary, one training (sub-directory) per combination
(aerojax.grid): they change array shapes or loop lengths (widths, the critic's inputs, the
episode's steps, the stopping window) or the program's structure (the memory and its base,
aerojax/memory.py; the plant, the voltage limit, where the reward is collected); patience and
delta's unit are data (RUNTIME), so their trainings share the programs."""

ALGOS = {"baseline": 1.0, "reinforce": 0.0, "sac": 0.0}
"""w_baseline of each algorithm: REINFORCE-with-baseline and vanilla REINFORCE; SAC (aerojax/learners/sac.py,
an off-policy learner with a state of its own) does not use it. SAC runs train in a training of
their own (`learner`)."""

LEARNERS = {"baseline": "pg", "reinforce": "pg", "sac": "sac"}
"""The learner of each algorithm (aerojax.learners.get): the policy-gradient runs share one state
layout (learners.pg.State) and may train together; SAC's state (learners.sac.SacState) is another."""


def validate_runs(cfg: TrainConfig, runs) -> str:
    """The checks of a training's runs against its configuration (one-line ValueErrors): one learner
    family (`learner`, returned), no grid over param_spread with spread_sigmas and, with base
    fl_int, no run's lambda set by a grid (the PI of the base is designed from a value,
    aerojax.memory)."""
    kind = learner(runs)
    if cfg.spread_sigmas and any(k == "param_spread" for r in as_runs(runs) for k, _ in r.settings):
        raise ValueError(f"spread_sigmas: got {cfg.spread_sigmas!r} with a grid over param_spread; expected one "
                         "spread of the training plants: spread_sigmas 0 or no param_spread in the grid")
    if cfg.base == "fl_int" and any(k == "lam" for r in as_runs(runs) for k, _ in r.settings):
        raise ValueError("lam: got a grid over lam with base fl_int; expected lam fixed per training (the PI of "
                         "the base is designed from its value): train each lambda in a training of its own")
    return kind


def learner(runs) -> str:
    """The learner family ("pg" or "sac") of a training's runs (Run objects or dicts); ValueError
    in one line when they mix SAC with the policy-gradient algorithms."""
    kinds = {LEARNERS[r.algo] for r in as_runs(runs)}
    if len(kinds) > 1:
        raise ValueError("algo: got sac with baseline or reinforce runs; expected SAC runs in a training of their "
                         "own (the policy-gradient runs in another)")
    return kinds.pop() if kinds else "pg"

PRESETS = {"paper": {"stop": stopping.PAPER, "stop_return": "discounted"},
           "sac": {"episodes": 40, "chunk": 5, "eval_every": 5, "ref_every": 1}}
"""Named sets of TrainConfig values (`--preset NAME`). "paper": the stopping rule read literally
(window 400, patience 400, absolute delta 500 on every training episode's discounted G_0); with
our reward scale it stops every run at episode 800 (REPORT.md). "sac": a budget for the off-policy
learner (`--algo sac`): 40 episodes in chunks of 5, evaluated every 5, a new reference every
episode (a SAC episode costs some 600 updates, a REINFORCE one a single update)."""


ALGO_DEFAULTS = {"sac": ("sac", 3e-4)}
"""Per algorithm, the preset and the learning rate its runs start from unless a flag, --preset or
--config says otherwise (rl-zoo keeps such defaults in its hyperparameter files): SAC's episode
is some 600 updates, so TrainConfig's 20,000-episode budget would take hours; the sac preset and
lr 3e-4 are what docs/sac.md measured (90 % of the way to the oracle in 4 episodes). The
command lines apply them when every algorithm asked for is one of these (aerojax.cli.training)."""


def preset(name: str) -> TrainConfig:
    """TrainConfig with the values of PRESETS[name] (KeyError for an unknown name)."""
    return dataclasses.replace(TrainConfig(), **PRESETS[name])


@struct.dataclass
class Hyper:
    """The traced scalars of one run (a pytree; every leaf gains the run axis when batched):
    kappa, the initial learning rate; w_baseline, 1.0 for REINFORCE-with-baseline and 0.0 for
    vanilla REINFORCE; and the HYPER names (units as their TrainConfig fields), None where the run
    uses TrainConfig's compile-time constant. `resolve(cfg, h)` fills the None fields in. The
    RUNTIME names are never stored (delta only where a grid sets it): a program receives them as
    data (`numbers`), in its runs' Hyper for the length of the call."""

    kappa: Any
    w_baseline: Any
    gamma: Any = None
    gae_beta: Any = None
    max_grad_norm: Any = None
    lam: Any = None
    reward_time_unit: Any = None
    delta: Any = None
    ref_spread: Any = None
    alpha_limit: Any = None
    steady_after: Any = None
    param_spread: Any = None
    mean_bound: Any = None
    mean_slope: Any = None
    log_std_init: Any = None
    value_scale: Any = None
    actor_out_gain: Any = None
    sac_gamma: Any = None
    sac_tau: Any = None
    sac_target_entropy: Any = None
    episodes: Any = None
    patience: Any = None
    ref_every: Any = None
    delta_mode: Any = None
    stop_return: Any = None

    def traced(self) -> tuple[str, ...]:
        """The HYPER names this Hyper carries (the others are the configuration's constants)."""
        return tuple(k for k in HYPER if getattr(self, k) is not None)


RUNTIME_PATHS = {"episodes": "episodes", "patience": "stop.patience", "ref_every": "ref_every",
                 "delta": "stop.delta", "delta_mode": "stop.delta_mode", "stop_return": "stop_return"}
"""The values that set no array shape, data of the compiled programs (issue 37): the budget, the
patience, the reference cadence, delta (a grid's delta stays the run's), its unit and the return
the rule reads (codes; "eval" sizes a buffer and stays in the key). Configurations that differ
only in them (or in eval_every, read only by "eval") share every program (program_config)."""
RUNTIME = tuple(RUNTIME_PATHS)


CODES = {"delta_mode": stopping.MODES, "stop_return": STOP_RETURNS}  # string values: their codes' order


def _value(cfg: TrainConfig, name: str, path: str):
    """cfg's value of a HYPER or RUNTIME name; a string of CODES as its code (an int)."""
    v = fields.get(cfg, path)
    return CODES[name].index(v) if name in CODES else v


def numbers(cfg: TrainConfig) -> dict:
    """cfg's RUNTIME values, the scalars a program takes: int32 (CODES' names as codes), delta float32."""
    return {k: np.asarray(_value(cfg, k, p), np.float32 if k == "delta" else np.int32) for k, p in RUNTIME_PATHS.items()}


def program_config(cfg: TrainConfig) -> TrainConfig:
    """The configuration a compiled program of cfg is keyed and traced by: the RUNTIME values at a
    placeholder (1; delta and its unit StopRule's; stop_return discounted) and, unless the stopping
    rule reads the periodic evaluations (stop_return "eval": W / eval_every sizes a buffer, and
    both stay), eval_every at 0. A program
    reads those values from the run's resolved Hyper (`with_numbers`), never from this."""
    ev = cfg.stop_return == "eval"
    rule = stopping.StopRule(window=cfg.stop.window, patience=1)  # delta and its unit at a placeholder
    return dataclasses.replace(cfg, episodes=1, ref_every=1, eval_every=cfg.eval_every if ev else 0, stop=rule,
                               stop_return="eval" if ev else "discounted")


def train_program_config(cfg: TrainConfig, learner: str = "pg") -> TrainConfig:
    """The key of the training programs (the chunk, the init's rest): program_config with what they
    do not read at its default, eval_runs (the evaluation's) and a policy-gradient run's SAC settings."""
    base = dataclasses.replace(program_config(cfg), eval_runs=TrainConfig.eval_runs)
    return base if learner == "sac" else dataclasses.replace(base, sac=SacConfig())


def eval_program_config(cfg: TrainConfig) -> TrainConfig:
    """The key of the periodic evaluation's program (schedule.eval_program): program_config with
    what no evaluation reads at its default (the chunk, the SAC settings and, unless the stopping
    rule reads the evaluations, stop_return "eval", the stopping rule), so trainings that differ
    only in them share one evaluation program."""
    base = dataclasses.replace(program_config(cfg), chunk=1, sac=SacConfig())
    return base if cfg.stop_return == "eval" else dataclasses.replace(base, stop=stopping.StopRule(patience=1))


def with_numbers(s, nums: dict | None):
    """s with the RUNTIME values `nums` (numbers(cfg)) in its Hyper where it has none; None: s."""
    if nums is None:
        return s
    return s.replace(hyper=s.hyper.replace(**{k: v for k, v in nums.items() if getattr(s.hyper, k) is None}))


def without_numbers(s, before):
    """s with the Hyper of `before`, the state with_numbers was given (the stored layout)."""
    return s.replace(hyper=before.hyper)


def resolve(cfg: TrainConfig, h: Hyper | None = None) -> Hyper:
    """Every scalar of a run: h's traced values, and cfg's constants where h has None (Python
    numbers, CODES' names their codes; kappa and w_baseline NaN without h: no learning rate)."""
    h = Hyper(kappa=float("nan"), w_baseline=float("nan")) if h is None else h
    paths = {**HYPER_PATHS, **RUNTIME_PATHS}
    return h.replace(**{k: _value(cfg, k, path) for k, path in paths.items() if getattr(h, k) is None})


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a training: the algorithm ("baseline" or "reinforce"), the initial learning rate
    kappa, the integer seed and the HYPER values a grid sets (`settings`, name -> value, sorted by
    HYPER's order). In config.json a run is the dict `to_dict` writes: {algo, lr, NAME..., seed}."""

    algo: str
    lr: float
    seed: int
    settings: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise ValueError(f"algo: got {self.algo!r}; expected one of {', '.join(ALGOS)}")
        unknown = [k for k, _ in self.settings if k not in HYPER_PATHS]
        if unknown:
            raise ValueError(f"settings: got {unknown[0]!r}; expected one of {', '.join(HYPER)}")

    @staticmethod
    def make(algo: str, lr: float, seed: int, **settings: float) -> "Run":
        """Run(algo, lr, seed) with grid values given by name."""
        order = {k: i for i, k in enumerate(HYPER)}
        items = sorted(((k, float(v)) for k, v in settings.items()), key=lambda kv: order.get(kv[0], -1))
        return Run(algo=algo, lr=float(lr), seed=int(seed), settings=tuple(items))

    @staticmethod
    def from_dict(d: dict) -> "Run":  # from a config.json / runs.json record
        return Run.make(d["algo"], d["lr"], d["seed"], **{k: d[k] for k in HYPER if k in d})

    def to_dict(self) -> dict:  # {algo, lr, NAME..., seed}: the record config.json holds
        return {"algo": self.algo, "lr": self.lr, **dict(self.settings), "seed": self.seed}

    @property
    def setting(self) -> dict[str, float]:  # the grid values of this run by name
        return dict(self.settings)

    def hyper(self, cfg: TrainConfig) -> dict[str, float]:
        """This run's value of every HYPER name: its setting's where set, else cfg's."""
        return {k: float(self.setting.get(k, fields.get(cfg, path))) for k, path in HYPER_PATHS.items()}


def as_runs(runs) -> list[Run]:  # Runs from Run objects or their dicts
    return [r if isinstance(r, Run) else Run.from_dict(r) for r in runs]


def config_of(cfg: TrainConfig, run: Run | dict) -> TrainConfig:
    """The static configuration one run was trained with: cfg with the run's grid values in place
    of its own (Python floats; what evaluation and export of that run use)."""
    run = run if isinstance(run, Run) else Run.from_dict(run)
    for name, value in run.settings:
        cfg = fields.replace(cfg, HYPER_PATHS[name], float(value))
    return cfg


def traced_names(runs: list[Run]) -> tuple[str, ...]:
    """The HYPER names some run sets: what a program over these runs traces."""
    return tuple(k for k in HYPER if any(k in r.setting for r in runs))


def hyper_batch(cfg: TrainConfig, runs: list[Run]) -> Hyper:
    """The stacked Hyper of `runs` (float32, leading run axis): kappa, w_baseline, and the names some
    run sets (each run's value, or cfg's); None for the others (the configuration's constants)."""
    names = traced_names(runs)
    values = [r.hyper(cfg) for r in runs]
    return Hyper(kappa=jnp.asarray([r.lr for r in runs], jnp.float32),
                 w_baseline=jnp.asarray([ALGOS[r.algo] for r in runs], jnp.float32),
                 **{k: jnp.asarray([v[k] for v in values], jnp.float32) for k in names})


def validate(cfg: TrainConfig) -> None:
    """The checks across fields that a field's domain cannot express, with the one-line messages
    `NAME: got VALUE; expected WHAT` (the CLI prefixes the flag's dashes)."""
    plantfile.spread(cfg, cfg.param_spread)  # spread_sigmas: a plant file with rel_std, not with param_spread
    if cfg.eval_every % cfg.chunk and cfg.eval_every < cfg.episodes:
        raise ValueError(f"eval_every: got {cfg.eval_every!r}; expected a multiple of chunk ({cfg.chunk}), or 0")
    if cfg.spec.steps % cfg.sac.sac_every:
        raise ValueError(f"sac_every: got {cfg.sac.sac_every!r}; expected a divisor of the episode's "
                         f"{cfg.spec.steps} control steps")
    if cfg.stop_return == "eval":
        if not cfg.eval_every:
            raise ValueError("eval_every: got 0; expected a positive number of episodes with stop_return eval")
        for name, n in (("window", cfg.stop.window), ("patience", cfg.stop.patience)):
            if n % cfg.eval_every:
                raise ValueError(f"{name}: got {n!r}; expected a multiple of eval_every ({cfg.eval_every}) "
                                 "with stop_return eval")

