"""REPORT.md's last table: the choices the paper leaves open and aerojax's."""

from __future__ import annotations

CHOICES = [
    "| activation, input scaling | tanh hidden layers; no input scaling (the state is O(1) rad and rad/s) |",
    "| initialisation | orthogonal, gain sqrt 2; actor output gain 0.01 (initial d_hat ~ 0); log sigma = 0 (paper) |",
    "| bounded mean | mu = 10 tanh(raw / 10) in [-10, 10] rad/s^2 (`--mean-slope`, section 6) |",
    "| critic | V(s), output scale 100; critic loss = Eq. (12) / 100^2 (`--critic-time`, `--value-scale`, section 3) |",
    "| optimisers | one Adam per network, each after its own global-norm clip at 0.5; lr kappa (1 - u / 20,000) |",
    "| loss reduction | Eq. (11) summed over the 600 steps; weights normalised over the episode |",
    "| REINFORCE | Eq. (11) with normalised G_t; the critic's loss weight is 0 |",
    "| reward | r_k = -abs(eta(t_{k+1})) ln(1 + t_{k+1}), t in seconds, once per 0.1 s (`--reward-rate`, section 1) |",
    "| end of episode | the 60 s limit is terminal: V(s_T) = 0, G_T = 0 |",
    "| early stopping | W1 rule of aerojax/stopping.py on the deterministic evaluation's G_0 every 200 episodes, "
    "window 2,000, patience 2,000, relative delta 0.01 (section 1); `--preset paper`: 400, 400, absolute 500 on "
    "each episode's G_0 |",
    "| reference randomisation | A and omega uniform within +-20 % of pi/4 and pi/5, redrawn every 400 episodes |",
    "| disturbance ranges | A_d ~ U(0.1, 0.5) rad/s^2, w_d ~ U(0.5, 2.0) rad/s |",
    "| input saturation | none by default (as the paper; FL asks for up to about 40 V); `--v-max V`, and the "
    "AERO 2's +-24 V with `--plant aero2` (section 5) |",
    "| plant | Table 1 by default; `--plant aero2`: Quanser's Table 2.2 values, K_v from Table 1 (Quanser does not "
    "publish it), FL keeps Table 1's controller model |",
    "| sensors | the true state by default; `--sensor`: 2880-count pitch encoder, rate measured with 0.02 rad/s noise "
    "or (`--sensor-rate difference`) a first-order filtered difference, tau = 0.1 s (section 5) |",
    "| evaluation | deterministic mean policy, initial conditions from seed 0, nominal reference |",
]
"""One table row each: what, aerojax's choice."""


def section(doc) -> list[str]:
    """The table of choices (the same for every results.json)."""
    return ["## Choices the paper leaves open", "", "| what | aerojax's choice |", "|---|---|"] + CHOICES + [""]
