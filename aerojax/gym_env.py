"""A Gymnasium interface to the AERO pitch environment (optional extra: pip install -e '.[gym]').

`AeroPitchEnv` wraps the same pure `env.reset` / `env.step` that aerojax's trainer scans, jitted
once per process, so a Stable-Baselines3 (or any Gymnasium) agent sees exactly the closed loop
of the paper: feedback linearisation (4) with the agent's action as the compensator d_hat.

- Action: Box([-1, 1], shape (1,)), scaled to d_hat = action * action_bound (rad/s^2), with
  action_bound = 10 as the paper's actor; actions outside [-1, 1] are clipped.
- Observation: (alpha, alpha_dot, alpha_d, alpha_d_dot, t), float32, in rad, rad/s and s. The
  time is included because the reward (15), r = -|eta| ln(1 + t), depends on it explicitly: without
  t the same state is worth a different reward at different times, so the problem would not be
  Markov in the observation (the paper's state omits it; aerojax's own trainer follows the paper).
  Bounds: |alpha| <= pi (beyond is divergence), |alpha_dot| <= 100 rad/s (clipped, far beyond
  anything the closed loop reaches), |alpha_d| and |alpha_d_dot| from the largest reference the
  parameters can draw (+1 % for float32 rounding), 0 <= t <= duration.
- reset(seed=..., options=...): x0 ~ rho_0, the reference and the injected disturbance drawn by
  `env.reset` from a JAX key taken from `self.np_random`; options may pin "alpha0" (rad) and
  "alpha_dot0" (rad/s).
- The 60 s limit is `truncated`; |alpha| > alpha_limit (pi) or a non-finite state is `terminated`.
- info: "voltage" (V), "eta" (rad/s, at t_{k+1}), "t" (s), "d_hat" (rad/s^2).
- render_mode "rgb_array": `render()` returns a (RENDER_SIZE, RENDER_SIZE, 3) uint8 picture drawn
  with NumPy alone: the pitch arm (black), the reference alpha_d (red) and a bar of the voltage
  last applied (blue, full width at 40 V), so `gymnasium.make(id, render_mode="rgb_array")` works
  with video recorders.

Registered as "aerojax/AeroPitch-v0" (600 steps, the 60 s episode) by `import aerojax`, so
`gymnasium.make("aerojax/AeroPitch-v0")` works after importing aerojax, and
`gymnasium.make("aerojax.gym_env:aerojax/AeroPitch-v0")` (Gymnasium imports the module before the id)
without it; `register(other_id, max_episode_steps)` adds more ids. Registering again is a no-op.

Stepping this environment gives, bit for bit, the trajectory `rollout.episode` computes for the
same initial state and actions (tests/test_gym_env.py).
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

import aerojax
from aerojax import env

ALPHA_DOT_BOUND = 100.0  # rad/s
RENDER_SIZE = 160  # pixels
RENDER_VOLTS = 40.0  # V at the full width of the voltage bar


def _segment(img: np.ndarray, angle: float, length: float, colour, width: int = 2) -> None:
    """A line from the centre of img at `angle` (rad, 0 = level, positive up) of `length` pixels."""
    n = img.shape[0]
    c = n / 2.0
    s = np.linspace(0.0, length, int(length) * 2 + 2)
    x, y = c + s * math.cos(angle), c - s * math.sin(angle)
    for dx in range(-(width // 2), width - width // 2):
        for dy in range(-(width // 2), width - width // 2):
            xi, yi = np.clip((x + dx).astype(int), 0, n - 1), np.clip((y + dy).astype(int), 0, n - 1)
            img[yi, xi] = colour


def frame(alpha: float, alpha_d: float, voltage: float, size: int = RENDER_SIZE) -> np.ndarray:
    """The picture render() returns: pitch arm, reference and voltage bar, (size, size, 3) uint8."""
    img = np.full((size, size, 3), 255, np.uint8)
    length = 0.42 * size
    _segment(img, float(alpha_d), length, (220, 40, 40), width=1)
    _segment(img, float(alpha), length, (0, 0, 0), width=3)
    v = float(np.clip(voltage / RENDER_VOLTS, -1.0, 1.0)) if math.isfinite(voltage) else 0.0
    mid, w = size // 2, int(abs(v) * (size // 2 - 4))
    lo, hi = (mid, mid + w) if v >= 0 else (mid - w, mid)
    img[size - 10:size - 4, lo:hi + 1] = (40, 80, 220)
    img[size - 12:size - 2, mid] = (0, 0, 0)
    return img


def observation_bounds(params: env.EnvParams) -> np.ndarray:
    """Upper bounds of |obs| for `params` (the lower bounds are their negatives, t >= 0)."""
    spread = float(params.ref_spread)
    amp = abs(float(params.reference.amplitude)) * (1.0 + spread)
    omega = abs(float(params.reference.omega)) * (1.0 + spread)
    return np.array([math.pi, ALPHA_DOT_BOUND, 1.01 * amp, 1.01 * amp * omega, params.timing.duration],
                    np.float32)


class AeroPitchEnv(gym.Env):
    """The paper's closed loop as a Gymnasium environment; `params` default to env.paper_params()
    (nominal reference, no injected disturbance): pass e.g. env.paper_params(ref_spread=0.2,
    disturbance=DisturbanceRange()) for randomised references and disturbances."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, params: env.EnvParams | None = None, action_bound: float = 10.0,
                 render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: got {render_mode!r}; expected None or one of "
                             f"{', '.join(self.metadata['render_modes'])}")
        self.render_mode = render_mode
        self._voltage = 0.0
        self.params = env.paper_params() if params is None else params
        self.action_bound = float(action_bound)
        high = observation_bounds(self.params)
        low = -high.copy()
        low[4] = 0.0
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._high, self._low = high, low
        self._state = None
        # the parameters are constants of the compiled functions, as in aerojax's own rollouts:
        # the same values give the same compiled arithmetic (see env.step), one compilation per env
        self._reset = jax.jit(functools.partial(env.reset, params=self.params))
        self._step = jax.jit(functools.partial(env.step, params=self.params))

    def _obs(self, obs4, t) -> np.ndarray:
        o = np.concatenate([np.asarray(obs4, np.float32), np.asarray([t], np.float32)])
        return np.clip(o, self._low, self._high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(0, 2**31 - 1)))
        obs, state = self._reset(key)
        options = options or {}
        if "alpha0" in options or "alpha_dot0" in options:
            x0 = jnp.stack([jnp.float32(options.get("alpha0", state.alpha)),
                            jnp.float32(options.get("alpha_dot0", state.alpha_dot))])
            state = env.init_state(self.params, x0, state.reference, state.disturbance)
            obs = env.observe(state)
        self._state, self._voltage = state, 0.0
        return self._obs(obs, 0.0), {"t": 0.0}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = float(np.clip(np.asarray(action, np.float32).reshape(-1)[0], -1.0, 1.0))
        d_hat = jnp.float32(a * self.action_bound)
        obs, self._state, r, _, info = self._step(jax.random.PRNGKey(0), self._state, d_hat)
        terminated = bool(info["diverged"])
        truncated = bool(info["truncated"]) and not terminated
        t = float(info["t"])
        out_info = {"voltage": float(info["voltage"]), "eta": float(info["eta"]), "t": t,
                    "d_hat": float(info["d_hat"])}
        self._voltage = out_info["voltage"]
        return self._obs(obs, t), float(r), terminated, truncated, out_info

    def render(self):
        """With render_mode "rgb_array": the picture of the current state (`frame`); else None."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        obs = np.asarray(env.observe(self._state))
        return frame(float(self._state.alpha), float(obs[2]), self._voltage)


def register(env_id: str = aerojax.GYM_ENV_ID, max_episode_steps: int | None = None) -> str:
    """Register AeroPitchEnv with Gymnasium's registry as `env_id` (aerojax.register_gym: idempotent),
    so `gymnasium.make(env_id)` works, with its time limit max_episode_steps (default: the paper's
    episode, 600 control periods of 0.1 s); returns the id. The default id needs no call: importing
    aerojax (and so this module) registers it."""
    steps = env.EpisodeSpec().steps if max_episode_steps is None else max_episode_steps
    return aerojax.register_gym(env_id, steps)


register()  # already done by `import aerojax`; here too, so importing this module always registers
