"""One closed-loop episode as a `lax.scan` over control steps, and the paper's reward.

Timing (section 4): the controller runs at 10 Hz, the plant is integrated by RK4 at 100 Hz, and
the voltage is held between control instants. A 60 s episode is T = 600 control steps. At control
instant t_k = k * control_dt the controller observes s_k = (alpha, alpha_dot, alpha_d,
alpha_d_dot), picks d_hat_k and V_m,k; the plant then moves to t_{k+1}.

Reward convention (Eq. 17, r = -|eta| ln(1 + t)): the reward of action k is measured where the
action has acted, r_k = -|eta(t_{k+1})| ln(1 + t_{k+1} / time_unit), with t in seconds
(time_unit = 1 s is the paper's reading; it is a parameter). Step k therefore owns (s_k, a_k, r_k)
and the episode has T rewards, the last at t = 60 s.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from aerojax import controller as ctl
from aerojax import disturbance as dist_mod
from aerojax import plant
from aerojax import reference as ref_mod

DHatFn = Callable[[jax.Array, jax.Array], jax.Array]
"""d_hat_fn(obs, xi) -> d_hat: obs is s_k (shape (4,)), xi the k-th row of the per-step input."""


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """Static timing of an episode: duration (s), control period (s), RK4 substeps per period."""

    duration: float = 60.0
    control_dt: float = 0.1
    substeps: int = 10

    @property
    def steps(self) -> int:
        """Number of control steps T."""
        return int(round(self.duration / self.control_dt))

    @property
    def plant_dt(self) -> float:
        """RK4 step (s)."""
        return self.control_dt / self.substeps


@struct.dataclass
class Scenario:
    """Everything physical about one episode; any leaf may be batched under vmap.

    `disturbance=None` means no injected disturbance (and no cost for evaluating one).
    """

    plant: plant.PlantParams
    controller: ctl.Controller
    reference: ref_mod.Reference
    disturbance: dist_mod.Disturbance | None = None


def paper_scenario(reference: ref_mod.Reference | None = None,
                   disturbance: dist_mod.Disturbance | None = None) -> Scenario:
    """True plant and controller from Table 1, lam = 3, nominal reference unless given."""
    return Scenario(plant=plant.true_plant(), controller=ctl.default_controller(),
                    reference=ref_mod.Reference() if reference is None else reference,
                    disturbance=disturbance)


@struct.dataclass
class Trajectory:
    """Per-control-step record of one episode (leading axis T).

    obs: s_k (T, 4); d_hat: compensator (T,) rad/s^2; voltage: V_m (T,) V; eta_next: eta(t_{k+1})
    (T,) rad/s; final: state at t_T (2,); substates: (T, substeps, 2) plant states after every RK4
    step, or None when not recorded.
    """

    obs: jax.Array
    d_hat: jax.Array
    voltage: jax.Array
    eta_next: jax.Array
    final: jax.Array
    substates: jax.Array | None = None

    @property
    def error(self) -> jax.Array:
        """Tracking error e_k = alpha - alpha_d at the control instants (T,), rad."""
        return self.obs[:, 0] - self.obs[:, 2]


def control_times(spec: EpisodeSpec) -> jax.Array:
    """t_k = k * control_dt for k = 0..T-1 (s)."""
    return jnp.arange(spec.steps, dtype=jnp.float32) * spec.control_dt


def reward(eta_next: jax.Array, t_next: jax.Array, time_unit: float | jax.Array = 1.0) -> jax.Array:
    """r = -|eta| ln(1 + t / time_unit) (Eq. 17); eta in rad/s, t in s."""
    return -jnp.abs(eta_next) * jnp.log1p(t_next / time_unit)


def episode(
    scn: Scenario,
    x0: jax.Array,
    d_hat_fn: DHatFn,
    xi: jax.Array,
    spec: EpisodeSpec = EpisodeSpec(),
    record_substeps: bool = False,
) -> Trajectory:
    """Simulate one episode from x0 = [alpha(0), alpha_dot(0)].

    `xi` has leading axis T (for example the exploration noise of Eq. 13); row k is handed to
    `d_hat_fn` at step k. For feedback linearisation alone use `d_hat_fn = lambda obs, xi: 0.0`.
    """
    times = control_times(spec)
    ctrl, ref = scn.controller, scn.reference

    if scn.disturbance is None:
        def d_ext(tau):
            return jnp.zeros((), x0.dtype)
    else:
        def d_ext(tau):
            return dist_mod.disturbance(scn.disturbance, tau)

    def step(x, inp):
        t, xi_k = inp
        des = ref_mod.desired(ref, t)
        obs = jnp.stack([x[0], x[1], des[0], des[1]])
        d_hat = jnp.asarray(d_hat_fn(obs, xi_k), x0.dtype)
        v = ctl.voltage(ctrl, x, des, d_hat)
        x_next, sub = plant.hold_step(scn.plant, x, t, v, d_ext, spec.plant_dt, spec.substeps, record_substeps)
        des_next = ref_mod.desired(ref, t + spec.control_dt)
        e, e_dot = ctl.tracking_error(x_next, des_next[0], des_next[1])
        eta_next = ctl.combined_error(ctrl.lam, e, e_dot)
        packed = jnp.concatenate([obs, jnp.stack([d_hat, v, eta_next])])
        return x_next, (packed, sub) if record_substeps else packed

    # the carry is a tuple of two scalars, not a stacked array (see plant.py)
    final, out = jax.lax.scan(step, (x0[0], x0[1]), (times, xi))
    packed, sub = out if record_substeps else (out, None)
    return Trajectory(obs=packed[:, :4], d_hat=packed[:, 4], voltage=packed[:, 5],
                      eta_next=packed[:, 6], final=jnp.stack(final), substates=sub)


def initial_state(key: jax.Array, alpha_range=(jnp.pi / 6, jnp.pi / 3), rate_range=(-0.1, 0.1)) -> jax.Array:
    """Draw x0 from the paper's rho_0: alpha(0) ~ U(pi/6, pi/3) rad, alpha_dot(0) ~ U(-0.1, 0.1) rad/s."""
    k1, k2 = jax.random.split(key)
    alpha = jax.random.uniform(k1, (), minval=alpha_range[0], maxval=alpha_range[1])
    rate = jax.random.uniform(k2, (), minval=rate_range[0], maxval=rate_range[1])
    return jnp.stack([alpha, rate])
