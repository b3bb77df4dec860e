"""The start of a training episode: its keys, its plant, its reference, its initial state and its
exploration noise, as functions of the run's key and the episode's number only (so results do not
depend on how episodes are grouped into chunks or runs into programs). Every learner's episode
begins here (aerojax/learners).

`cfg` is the run's run.TrainConfig and `h` its resolved scalars (run.resolve: every field set);
this module reads h.ref_every, cfg.spec and cfg.disturbance and builds the environment with
env.build.
"""

from __future__ import annotations

import jax

from aerojax import disturbance as dist_mod
from aerojax import env, plant, plantfile
from aerojax import reference as ref_mod


def episode_keys(key: jax.Array, n: jax.Array, ref_every: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(reference, initial-state, noise) keys of episode n: functions of the run key and n only."""
    k_ep, k_ref = jax.random.split(key)
    k_x0, k_noise = jax.random.split(jax.random.fold_in(k_ep, n))
    return jax.random.fold_in(k_ref, n // ref_every), k_x0, k_noise


def episode_start(cfg, h, key: jax.Array, n: jax.Array) -> tuple[env.EnvParams, env.EnvState, jax.Array]:
    """(environment, initial state, exploration noise xi (T,)) of episode n of a run with resolved
    scalars h. With a param_spread S (traced by a grid, or a non-zero constant) the episode's true
    plant is drawn within +-S of the preset from the episode's own key (plant.perturbed_plant), with
    spread_sigmas k from the plant file's rel_std (plantfile.spread, the same key); at the constant
    0 and k = 0 the program is the plain one (the plant as a constant). With
    cfg.disturbance the episode's injected d(t) is drawn from disturbance.DisturbanceRange() with
    its own key (none otherwise)."""
    k_ref, k_x0, k_noise = episode_keys(key, n, h.ref_every)
    params = env.build(cfg, h)
    spread = plantfile.spread(cfg, h.param_spread)
    if spread is not None:  # robust training: this episode's plant
        params = params.replace(plant=plant.perturbed_plant(jax.random.fold_in(k_x0, 2), spread, params.plant))
    ref = ref_mod.sample_reference(k_ref, h.ref_spread)
    dist = dist_mod.sample_disturbance(jax.random.fold_in(k_x0, 3)) if cfg.disturbance else None
    state0 = env.init_state(params, env.initial_state(k_x0), ref, dist, sensor_key=jax.random.fold_in(k_x0, 1))
    return params, state0, jax.random.normal(k_noise, (cfg.spec.steps,))
