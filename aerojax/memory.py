"""Memory for the learned compensator, and the hybrid FL + PI + learned term (issue 34).

The paper's actor sees s = (alpha, alpha_dot, alpha_d, alpha_d_dot) alone: it cannot integrate an
unseen constant or slow disturbance, which is what integral action does. Two options add the
integral of eta to the learned compensator, each a static field of the run's configuration:

- `net.integral_input` (`--integral-input`): I, the integral of eta (rad), divided by
  `net.integral_scale` (1 rad), is a fifth input of the actor (and the critic):
  d_hat = mu_theta(s, I / scale);
- `base = "fl_int"` (`--base fl_int`): the compensator is learned on top of FL + PI,
  d_hat = k_p eta + k_i I + mu_theta(...), the PI designed for the run's environment by the rule of
  aerojax/baselines.py (integral_for: lambda, the control period, the voltage limit and what else
  the rule accounts for); the learned term starts at ~0, so an untrained run is FL + PI.

Both use ONE integrator, the PI's: I <- I + dt eta once per control period (forward Euler), with
eta = (alpha_dot - alpha_d_dot) + lam (alpha - alpha_d) from the measured state and, under a voltage
limit, the PI's conditional integration (I held while the applied voltage sits at +-v_max and
integrating would push it further; baselines.integral_update); I = 0 at the start of every episode.
The learner's Gaussian (13) is over the learned term u = mu + sigma xi alone; d_hat = base + u.

The memory's integrator (gains, lambda, period, limit) belongs to the trained controller: it is
designed from the run's own environment (env.build of its configuration) and carried unchanged
into `evaluate --checkpoint`, the export file and `deploy` (whose NumPy controller integrates the
same way). Without either option `of` returns None and every program is the plain one (nothing
carried: the default results are unchanged bit for bit).

Measured (REPORT.md section 5b, REINFORCE-with-baseline at lr 1e-4, 10,000 episodes): the hybrid
learns on top of the PI (better than FL + PI under the filtered-difference sensor and on the AERO
2 preset, on a par elsewhere); the integral input does not learn at that budget (0.047 rad on
Table 1 against 0.003 without it). With integral_scale 1e6 (the input ~0) it learns as the
paper's compensator does, with 10 it fails as with 1: the signal, not the code path, is what the
learner cannot use (I wanders with the exploration noise; 3,000-episode runs, 2 seeds).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from aerojax import baselines, env, networks

BASES = ("fl", "fl_int")
"""What the learned term is added to: feedback linearisation alone (the paper), or FL + PI."""


@struct.dataclass
class Memory:
    """The learned compensator's structure: the integrator (baselines.IntegralAction: k_p (1/s),
    k_i (1/s^2), lam (1/s), v_max (V), dt (s)), whether I is an input of the networks and its
    divisor (rad), and the base ("fl" or "fl_int")."""

    integrator: baselines.IntegralAction
    integral_input: bool = struct.field(pytree_node=False, default=False)
    integral_scale: float = struct.field(pytree_node=False, default=1.0)
    base: str = struct.field(pytree_node=False, default="fl")


def enabled(cfg) -> bool:
    """Whether a run (a run.TrainConfig) has memory: integral_input or base fl_int."""
    return bool(cfg.net.integral_input) or cfg.base != "fl"


def of(cfg, scalars=None) -> Memory | None:
    """The Memory of a run (None without one): its integrator designed for env.build(cfg), with the
    run's lambda (`scalars`, a resolved run.Hyper; default cfg's). A traced lambda (a grid over
    lam) is allowed with the integral input alone (its gains are not used); the PI of base fl_int
    is designed from a value: ValueError in one line for a traced one."""
    if not enabled(cfg):
        return None
    lam = cfg.lam if scalars is None else scalars.lam
    concrete = isinstance(lam, (int, float))
    if cfg.base == "fl_int" and not concrete:
        raise ValueError("lam: a grid over lam with base fl_int; expected lam fixed per training (the PI of "
                         "the base is designed from its value)")
    params = env.build(cfg)
    pi = baselines.integral_for(params.replace(controller=params.controller.replace(lam=lam)) if concrete
                                else params)
    if not concrete:
        pi = pi.replace(lam=lam)
    return Memory(integrator=pi, integral_input=bool(cfg.net.integral_input),
                  integral_scale=float(cfg.net.integral_scale), base=cfg.base)


def at_limit(mem: Memory, v_max) -> Memory:
    """`mem` with its integrator's anti-windup at the amplifier limit v_max (V; None: none), the limit
    the voltage is clipped to where the compensator runs. It is the training's limit unless the
    compensator runs under another (an evaluation under another condition, `export --v-max`):
    integrating on at a limit the integrator does not know is wind-up (a hybrid trained at +-24 V and
    run at +-18 V left 134 rad steady RMSE with its training's limit: issue 34's generalisation matrix)."""
    return mem.replace(integrator=mem.integrator.replace(v_max=float("inf") if v_max is None else float(v_max)))


def deployed(policy_params, v_max):
    """A learned compensator's params as they run under the limit v_max (V; None: none): with memory
    ((actor params, Memory)) its integrator at_limit(v_max), without memory unchanged."""
    if isinstance(policy_params, tuple) and len(policy_params) == 2 and isinstance(policy_params[1], Memory):
        return policy_params[0], at_limit(policy_params[1], v_max)
    return policy_params


def init(mem: Memory, obs0: jax.Array) -> jax.Array:
    """I = 0 at the start of an episode (rad)."""
    return baselines.integral_init(mem.integrator, obs0)


def update(mem: Memory, c: jax.Array, obs: jax.Array, voltage: jax.Array) -> jax.Array:
    """One control period of the integrator with the period's observation and applied voltage."""
    return baselines.integral_update(mem.integrator, c, obs, voltage)


def features(mem: Memory, obs: jax.Array, c: jax.Array) -> jax.Array:
    """The networks' input: s, and with the integral input I (the networks divide it by its scale)."""
    if not mem.integral_input:
        return obs
    return jnp.concatenate([obs, jnp.broadcast_to(c, obs.shape[:-1])[..., None].astype(obs.dtype)], axis=-1)


def base_term(mem: Memory, obs: jax.Array, c: jax.Array) -> jax.Array:
    """What the learned term is added to: 0 (base fl) or the PI's k_p eta + k_i I (rad/s^2)."""
    if mem.base == "fl":
        return jnp.zeros(obs.shape[:-1], obs.dtype)
    return baselines.integral_d_hat(mem.integrator, obs, c)


def act(net: networks.NetConfig, mem: Memory, actor_params, obs: jax.Array, c: jax.Array,
        scalars=None) -> jax.Array:
    """The deployed compensator with memory: base + mu_theta(features), Eq. (14) (rad/s^2)."""
    return base_term(mem, obs, c) + networks.d_hat_deploy(net, actor_params, features(mem, obs, c), scalars)
