"""The learner interface: what the trainer, the scheduler, the program cache and the run
directory know of an algorithm.

A learner is a `Learner` value (each learner module defines one, LEARNER) of four parts:
- name: "pg" or "sac", what run.LEARNERS maps a run's algorithm to; it keys the chunk programs
  (aerojax.schedule) and their reuse across processes (aerojax.reuse);
- draw(key, net, scalars=None) -> {"actor", "critic"}: a fresh run's networks drawn from its
  initialisation key; they depend on the networks' configuration (networks.NetConfig) and the
  scalars log_std_init and actor_out_gain (default net's; a run's resolved values) alone, so their
  program is shared by every training of those networks (aerojax.schedule); also the layout of
  params.npz, read back by evaluation and export;
- init(cfg, params, h, common) -> state: a fresh run from its drawn networks, its resolved
  scalars h (run.resolve) and the fields every run has (`common`: stop, stop_eval, key, reason,
  hyper), which the state carries beside its own;
- episode(cfg, h, state, critic) -> (state, trajectory, G_0, diagnostics): one training episode
  of one run and its learning (one update after it, or updates within it), with the episode's
  rollout.Trajectory (obs, d_hat, reward, final pitch, ...), its discounted return G_0 (gamma
  h.gamma) and the diagnostics of train.OUTPUTS[4:] (len 5). `critic` (static) is False only for
  vanilla REINFORCE programs (the policy-gradient learner then skips the critic).

Every state is a frozen pytree with the common fields and params {"actor", "critic"}: the
evaluation, export and deploy read params["actor"] (the paper's actor: Eq. (13), (14)) of any
learner alike. `cfg` is the run's run.TrainConfig; learners import no run description.
"""

from __future__ import annotations

import dataclasses
from typing import Callable


@dataclasses.dataclass(frozen=True)
class Learner:
    """One learner behind the interface (see the module's docstring)."""

    name: str
    draw: Callable
    init: Callable
    episode: Callable
