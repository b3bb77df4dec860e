"""aerojax: feedback linearisation plus a learned disturbance compensator for the Quanser AERO
pitch axis, as pure JAX functions (plant -> rollout -> returns -> losses -> train -> sweep ->
evaluate -> plots)."""

__version__ = "0.1.0"
