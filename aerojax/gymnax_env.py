"""The AERO pitch task as a gymnax `Environment` (optional extra: pip install -e '.[gymnax]').

gymnax-based trainers (PureJaxRL, rejax, Stoix: anything written against gymnax's
`env.reset(key, params)` / `env.step(key, state, action, params)` with auto-reset,
`env.default_params`, `env.action_space(params)` and `env.observation_space(params)`) train on the
paper's closed loop unchanged: `AeroPitchGymnax` subclasses gymnax 0.0.9's Environment, whose own
`step` (jitted, auto-resetting) calls the `step_env` and `reset_env` below, which are aerojax's
pure `env.step` and `env.reset`.

    from aerojax import gymnax_env
    env, params = gymnax_env.make("AeroPitch-v0")   # as gymnax.make(env_id): the env, its default_params
    # or AeroPitchGymnax(params, action_bound), AeroPitchGymnax.from_config(cfg): a run's environment
    obs, state = env.reset(key, params)
    obs, state, reward, done, info = env.step(key, state, env.action_space(params).sample(key), params)

The spaces and the observation are the Gymnasium wrapper's (aerojax.gym_env): action Box([-1, 1],
(1,)) scaled to d_hat = action * action_bound (rad/s^2; clipped to [-1, 1] first); observation
(alpha, alpha_dot, alpha_d, alpha_d_dot, t) in rad, rad/s and s (t because the reward (15)
depends on it). Unlike the Gymnasium wrapper the observation is not clipped to the box (a jitted
step cannot branch on it; only a diverged state, replaced by the reset, leaves it). `done` is the
60 s limit or divergence (|alpha| > alpha_limit, non-finite); info holds `voltage`, `eta`, `t`,
`d_hat`, `truncated`, `diverged` and `discount` (0 at divergence, 1 otherwise: the time limit is
not a terminal state).

`GymnaxParams` carries env.EnvParams, so a batch of plants is a batched `params` under vmap. With
`params=None` gymnax uses `default_params` as constants of the compiled step, exactly as aerojax's
own rollouts do: the steps equal `env.step`'s bit for bit (tests/test_gymnax_env.py); params given
as a traced argument agree with `env.step` given them the same way.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import environment, spaces

from aerojax import env as env_mod
from aerojax.gym_env import observation_bounds


@struct.dataclass
class GymnaxParams:
    """gymnax's EnvParams for the AERO task: the closed loop's env.EnvParams, the action scale
    (rad/s^2 per unit action) and the episode's number of control periods."""

    env: env_mod.EnvParams
    action_bound: float = 10.0
    max_steps_in_episode: int = struct.field(pytree_node=False, default=600)


class AeroPitchGymnax(environment.Environment):
    """The paper's closed loop (feedback linearisation (4), the action as d_hat) as a gymnax
    environment; `params` default to env.paper_params() (nominal reference, no disturbance)."""

    def __init__(self, params: env_mod.EnvParams | None = None, action_bound: float = 10.0):
        super().__init__()
        self.params = env_mod.paper_params() if params is None else params
        self.action_bound = float(action_bound)

    @classmethod
    def from_config(cls, cfg, scalars=None, action_bound: float | None = None) -> "AeroPitchGymnax":
        """The environment a training with TrainConfig `cfg` (and a run's `scalars`) uses (env.build);
        the action bound defaults to the configuration's actor bound (cfg.net.mean_bound)."""
        bound = cfg.net.mean_bound if action_bound is None else action_bound
        return cls(env_mod.build(cfg, scalars), bound)

    @property
    def default_params(self) -> GymnaxParams:  # noqa: D102
        return GymnaxParams(env=self.params, action_bound=self.action_bound,
                            max_steps_in_episode=self.params.timing.steps)

    def d_hat(self, action, params: GymnaxParams) -> jax.Array:
        """The compensator d_hat (rad/s^2) of an action in [-1, 1] (clipped)."""
        a = jnp.clip(jnp.reshape(jnp.asarray(action, jnp.float32), (-1,))[0], -1.0, 1.0)
        return a * jnp.float32(params.action_bound)

    def step_env(self, key: jax.Array, state: env_mod.EnvState, action, params: GymnaxParams):
        """One control period of env.step with d_hat = action * action_bound."""
        _, new, reward, done, info = env_mod.step(key, state, self.d_hat(action, params), params.env)
        info = {k: info[k] for k in ("voltage", "eta", "t", "d_hat", "truncated", "diverged")}
        info["discount"] = self.discount(new, params)
        return self.get_obs(new), new, reward, done, info

    def reset_env(self, key: jax.Array, params: GymnaxParams):
        """env.reset: x0 ~ rho_0, the reference and disturbance drawn from `key`."""
        _, state = env_mod.reset(key, params.env)
        return self.get_obs(state), state

    def get_obs(self, state: env_mod.EnvState, params: GymnaxParams | None = None, key=None) -> jax.Array:
        """(alpha, alpha_dot, alpha_d, alpha_d_dot, t) as the controller sees them, float32."""
        return jnp.concatenate([env_mod.observe(state), jnp.reshape(state.t, (1,))]).astype(jnp.float32)

    def is_terminal(self, state: env_mod.EnvState, params: GymnaxParams) -> jax.Array:
        """The time limit or divergence."""
        return (state.k >= params.env.timing.steps) | self._diverged(state, params)

    def _diverged(self, state, params) -> jax.Array:
        return ~(jnp.abs(state.alpha) <= params.env.alpha_limit) | ~jnp.isfinite(state.alpha_dot)

    def discount(self, state: env_mod.EnvState, params: GymnaxParams) -> jax.Array:
        """0 after divergence (a terminal state), else 1 (the time limit truncates)."""
        return jnp.where(self._diverged(state, params), 0.0, 1.0)

    @property
    def name(self) -> str:  # noqa: D102
        return "AeroPitch-v0"

    @property
    def num_actions(self) -> int:  # noqa: D102
        return 1

    def action_space(self, params: GymnaxParams | None = None) -> spaces.Box:
        """Box([-1, 1], (1,)): d_hat = action * action_bound."""
        return spaces.Box(-1.0, 1.0, (1,), jnp.float32)

    def observation_space(self, params: GymnaxParams | None = None) -> spaces.Box:
        """The Gymnasium wrapper's box (gym_env.observation_bounds), t in [0, duration]."""
        high = observation_bounds((params or self.default_params).env)
        low = -high.copy()
        low[4] = 0.0
        return spaces.Box(jnp.asarray(low), jnp.asarray(high), (5,), jnp.float32)

    def state_space(self, params: GymnaxParams | None = None) -> spaces.Dict:
        """alpha (rad), alpha_dot (rad/s) and the step index k."""
        p = (params or self.default_params).env
        return spaces.Dict({"alpha": spaces.Box(-float(p.alpha_limit), float(p.alpha_limit), (), jnp.float32),
                            "alpha_dot": spaces.Box(-np.inf, np.inf, (), jnp.float32),
                            "k": spaces.Discrete(p.timing.steps + 1)})


registered_envs = ("AeroPitch-v0",)
"""The ids `make` knows, as gymnax.registered_envs lists gymnax's own."""


def make(env_id: str, **env_kwargs) -> tuple[AeroPitchGymnax, GymnaxParams]:
    """The environment `env_id` and its default parameters, as gymnax.make(env_id, **env_kwargs)
    returns them; env_kwargs go to AeroPitchGymnax (params: env.EnvParams, action_bound)."""
    if env_id not in registered_envs:
        raise ValueError(f"env_id: got {env_id!r}; expected one of {', '.join(registered_envs)}")
    env = AeroPitchGymnax(**env_kwargs)
    return env, env.default_params
