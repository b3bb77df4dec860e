"""Every study's trainings, as data (launch.Training), in one place: what `make reproduce` and
`make sensitivity` train into experiments/runs/NAME. The fields are TrainConfig fields by dotted
path (aerojax/run.py); `stop.patience = 20000` is the budget, so the stopping rule never fires.

PAPER (reproduce; 5 seeds each):
- paper: the paper's protocol read literally (preset "paper": window 400, patience 400, absolute
  delta 500 on each training episode's G_0), both algorithms x lr {1e-3, 1e-4, 1e-5};
- full: the same 30 runs for all 20,000 episodes, evaluated deterministically every 100 episodes.
  A run is identical up to the episode where it stops, so applying any stopping rule afterwards to
  these returns or evaluations gives the exact stop episode of that rule;
- full_substeps: as full with the reward summed over the 10 RK4 substeps;
- the collapse and slope studies, REINFORCE-with-baseline for 20,000 episodes without stopping
  (aerojax's default rule on the evaluations every 100 episodes, which never fires): slope10 and
  slope3 (mu = 10 tanh(slope raw / 10)), critic_time (the critic sees t / duration) and
  value_scale (critic output scale 1000); the specification (slope 1) is `full`;
- for the controller comparison (experiments/controllers.py), REINFORCE-with-baseline at lr 1e-4
  on the AERO 2 preset (aero2) and on Table 1's plant with the +-24 V limit (sat24).

CONTROL (experiments/control_study.py; into experiments/runs/control/):
- robust: REINFORCE-with-baseline, lr 1e-4, 5 seeds, 20,000 episodes, one program over
  param_spread {0, 0.2}: each training episode's true plant drawn within +-20 % of Table 1 beside
  the nominal training, the same seeds;
- scale_deg, scale_steps, scale_both: the literal protocol, 2 seeds, with eta in deg/s in the
  reward (15), t counted in control steps (reward_time_unit 0.1 s), or both;
- dt005, dt02: REINFORCE-with-baseline, lr 1e-4, 3 seeds, control periods 0.05 s and 0.2 s (the
  plant still integrated at 100 Hz);
- collapse_vs, collapse_vst: REINFORCE-with-baseline at lr 1e-3, 20 seeds, 20,000 episodes, the
  paper's V(s) and V(s, t), evaluated every 100 episodes.

SENSITIVITY (experiments/sensitivity.py, `make sensitivity`): REINFORCE-with-baseline on gamma
GAMMAS x GAE beta BETAS x lr SENSITIVITY_LRS x SENSITIVITY_SEEDS seeds in one program, with
aerojax's default protocol (20,000 episodes, the default stopping rule on the evaluations every
200 episodes).
"""

from __future__ import annotations

from experiments.launch import Training

FULL = {"stop.patience": 20000, "eval_every": 100}
"""The full horizon: patience = the budget (no stop), an evaluation every 100 episodes."""
CONTROL_BASE = {"stop.patience": 20000, "eval_every": 1000}
"""The control study's full-horizon trainings: evaluated every 1,000 episodes."""

PAPER = [
    Training("paper", preset="paper"),
    Training("full", preset="paper", fields=FULL),
    Training("full_substeps", preset="paper", fields={**FULL, "reward_rate": "substeps"}),
    Training("slope10", fields={**FULL, "net.mean_slope": 10.0}, algos=("baseline",)),
    Training("critic_time", fields={**FULL, "net.critic_time": True}, algos=("baseline",), lrs=(1e-3, 1e-4)),
    Training("value_scale", fields={**FULL, "net.value_scale": 1000.0}, algos=("baseline",), lrs=(1e-3, 1e-4)),
    Training("slope3", fields={**FULL, "net.mean_slope": 3.0}, algos=("baseline",)),
    Training("aero2", fields={**FULL, "plant": "aero2"}, algos=("baseline",), lrs=(1e-4,)),
    Training("sat24", fields={**FULL, "v_max": 24.0}, algos=("baseline",), lrs=(1e-4,)),
]

CONTROL = [
    Training("control/robust", fields=CONTROL_BASE, algos=("baseline",), lrs=(1e-4,), seeds=5,
             grid={"param_spread": (0.0, 0.2)}),
    Training("control/scale_deg", preset="paper", fields={"reward_eta_unit": "deg"}, seeds=2),
    Training("control/scale_steps", preset="paper", fields={"reward_time_unit": 0.1}, seeds=2),
    Training("control/scale_both", preset="paper", fields={"reward_eta_unit": "deg", "reward_time_unit": 0.1},
             seeds=2),
    Training("control/dt005", fields={**CONTROL_BASE, "spec.control_dt": 0.05, "spec.substeps": 5},
             algos=("baseline",), lrs=(1e-4,), seeds=3),
    Training("control/dt02", fields={**CONTROL_BASE, "spec.control_dt": 0.2, "spec.substeps": 20},
             algos=("baseline",), lrs=(1e-4,), seeds=3),
    Training("control/collapse_vs", fields=FULL, algos=("baseline",), lrs=(1e-3,), seeds=20),
    Training("control/collapse_vst", fields={**FULL, "net.critic_time": True}, algos=("baseline",), lrs=(1e-3,),
             seeds=20),
]

GAMMAS = (0.99, 0.995, 0.999)
BETAS = (0.9, 0.95, 0.98)
SENSITIVITY_LRS = (1e-3, 1e-4, 1e-5)
SENSITIVITY_SEEDS = 5
SENSITIVITY = Training("sensitivity", algos=("baseline",), lrs=SENSITIVITY_LRS, seeds=SENSITIVITY_SEEDS,
                       grid={"gamma": GAMMAS, "gae_beta": BETAS})

FRESH_SEED0 = 1000
COLLAPSE_FRESH = {
    "V(s)": Training("control/collapse_fresh_vs", fields=FULL, algos=("baseline",), lrs=(1e-3,), seeds=40,
                     seed0=FRESH_SEED0),
    "V(s, t)": Training("control/collapse_fresh_vst", fields={**FULL, "net.critic_time": True}, algos=("baseline",),
                        lrs=(1e-3,), seeds=40, seed0=FRESH_SEED0),
}
"""The confirmatory collapse test (issue 34), arm name -> training: control/collapse_vs and
collapse_vst again (the paper's V(s) and V(s, t), REINFORCE-with-baseline at lr 1e-3, 20,000
episodes, evaluated every 100), on 40 fresh seeds 1000-1039, disjoint from every seed of PAPER,
CONTROL and SENSITIVITY (which run seeds 0-19) and shared by both arms, so that the exact McNemar
test of the paired outcomes applies. Trained by `python -m experiments.collapse --fresh`, not part
of `make reproduce`."""
