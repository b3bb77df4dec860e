"""aerojax: feedback linearisation plus a learned disturbance compensator for the Quanser AERO
pitch axis, as pure JAX functions (plant -> rollout -> returns -> losses -> train -> sweep ->
evaluate -> plots).

Where Gymnasium is installed (optional extra `gym`), `import aerojax` registers the environment
aerojax.gym_env.AeroPitchEnv as GYM_ENV_ID ("aerojax/AeroPitch-v0"), so `gymnasium.make` finds it
after `import aerojax`, and as "aerojax.gym_env:aerojax/AeroPitch-v0" (Gymnasium's module:id form,
which rl-zoo's --gym-packages relies on) without it. The registration stores only the class's
import path: it imports neither JAX nor aerojax.gym_env (Gymnasium 1.x has no entry-point plugin
discovery, so registering at import is the mechanism). Without Gymnasium nothing is registered.
"""

try:
    import gymnasium as _gymnasium
except ImportError:  # the optional extra `gym` is not installed (or is hidden): nothing to register
    _gymnasium = None

__version__ = "0.1.0"

GYM_ENV_ID = "aerojax/AeroPitch-v0"
GYM_ENTRY_POINT = "aerojax.gym_env:AeroPitchEnv"
GYM_MAX_EPISODE_STEPS = 600
"""The time limit of the registered id: the paper's 60 s episode of 0.1 s control periods
(env.EpisodeSpec().steps, which tests/test_gym_env.py checks; not imported here: env imports JAX)."""


def register_gym(env_id: str = GYM_ENV_ID, max_episode_steps: int = GYM_MAX_EPISODE_STEPS) -> str:
    """Register aerojax.gym_env.AeroPitchEnv with Gymnasium's registry as `env_id` with the time
    limit `max_episode_steps`; returns env_id. Idempotent: an id already registered with the same
    entry point, time limit and no kwargs is left as it is (Gymnasium would warn "Overriding
    environment"). Raises ModuleNotFoundError without Gymnasium."""
    if _gymnasium is None:
        raise ModuleNotFoundError("gymnasium is not installed: pip install -e '.[gym]'", name="gymnasium")
    spec = _gymnasium.registry.get(env_id)
    if (spec is not None and spec.entry_point == GYM_ENTRY_POINT and spec.max_episode_steps == max_episode_steps
            and not spec.kwargs):
        return env_id
    _gymnasium.register(id=env_id, entry_point=GYM_ENTRY_POINT, max_episode_steps=max_episode_steps)
    return env_id


if _gymnasium is not None:
    register_gym()
