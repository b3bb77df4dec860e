"""The learners of a training, siblings behind one interface (aerojax.learners.base.Learner):

    pg    REINFORCE and REINFORCE-with-baseline (the paper's; aerojax/learners/pg.py)
    sac   soft actor-critic of the same compensator (aerojax/learners/sac.py, aerojax/replay.py)

`get(name)` gives a learner by the name run.LEARNERS maps a run's algorithm to.
"""

from __future__ import annotations

from aerojax.learners import base, pg, sac

LEARNERS = {pg.LEARNER.name: pg.LEARNER, sac.LEARNER.name: sac.LEARNER}
"""Every learner by its name."""


def get(name: str) -> base.Learner:
    """The learner called `name` ("pg" or "sac")."""
    if name not in LEARNERS:
        raise ValueError(f"learner: got {name!r}; expected one of {', '.join(LEARNERS)}")
    return LEARNERS[name]
