"""Sample efficiency and speed of the off-policy learner (`--algo sac`) against REINFORCE-with-baseline.

    python benchmarks/sac.py [--seeds 5] [--sac-episodes 40] [--pg-episodes 20000] [--sac-every K] [--no-pg]
                             [--quick]

In one sitting, each part in this process (2 CPU devices):
1. SAC, `--seeds` runs (seeds 0..N-1) in one training, lr 3e-4, the preset `sac` (a new reference
   every episode) with a periodic evaluation after every episode (chunk 1);
2. REINFORCE-with-baseline, the same seeds, lr 1e-4, the paper's other settings, early stopping
   off (patience beyond the budget), evaluated every 100 episodes;
3. the steady throughput of SAC runs at 1, 5 and 30 runs (the sweep's scheduler, median of 3
   chunk calls of 2 episodes after one of warm-up; compilation excluded), and the wall time of one
   SAC run of 20 episodes, compilation included.

Criterion, stated before the figures: a run reaches an X % cut at the first periodic evaluation
whose steady RMSE (t >= 10 s, the mean of the evaluation's 8 episodes from fixed initial
conditions, nominal reference, d_hat = mu) is at most (1 - X/100) times feedback linearisation
alone's in the same evaluation; runs that never reach it within the budget count as not reached.
Reported per algorithm: the median over seeds and the range (5 seeds are too few for an
interval that means more), and the wall time of the training. Prints one JSON line last.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np


def first_cut(evals: np.ndarray, eval_episodes, fl: np.ndarray, cut: float) -> list[int | None]:
    """Per run the episodes trained at the first evaluation with steady RMSE <= (1 - cut) x FL's."""
    out = []
    for i in range(evals.shape[0]):
        ok = np.nonzero(evals[i, :, 2] <= (1.0 - cut) * fl[i, 2])[0]
        out.append(int(eval_episodes[ok[0]]) if len(ok) else None)
    return out


def _summary(name: str, reached: dict, wall: float, episodes: int) -> dict:
    row = {"algo": name, "wall_s": wall, "budget": episodes}
    for cut, eps in reached.items():
        got = [e for e in eps if e is not None]
        row[f"episodes_to_{cut}"] = eps
        row[f"median_to_{cut}"] = float(np.median(got)) if len(got) == len(eps) else None
        print(f"  {name}: {cut} % cut after {eps} episodes (median "
              f"{'not reached by every seed' if row[f'median_to_{cut}'] is None else row[f'median_to_{cut}']:}, "
              f"range {min(got) if got else '-'}-{max(got) if got else '-'}); training {wall:.0f} s", flush=True)
    return row


def trainings(seeds: int, sac_episodes: int, pg_episodes: int, every: int = 1, pg: bool = True) -> list[dict]:
    from aerojax import api, run, stopping, train

    class Last(api.Callback):
        """The host-side record at the end (periodic evaluations, FL alone's)."""

        def finish(self, state, prog):
            self.prog = prog

    rows = []
    sac_cfg = dataclasses.replace(run.preset("sac"), episodes=sac_episodes, chunk=1, eval_every=1,
                                  stop=stopping.StopRule(window=sac_episodes, patience=sac_episodes + 1),
                                  sac=dataclasses.replace(run.preset("sac").sac, sac_every=every))
    pg_cfg = run.TrainConfig(episodes=pg_episodes, chunk=100, eval_every=100,
                               stop=stopping.StopRule(window=100, patience=pg_episodes + 100))
    for name, cfg, lr in (("sac", sac_cfg, 3e-4), ("baseline", pg_cfg, 1e-4))[: 2 if pg else 1]:
        last = Last()
        t0 = time.perf_counter()
        api.train(cfg, api.runs([name], [lr], seeds), devices=2, progress=False, callbacks=[last])
        wall = time.perf_counter() - t0
        prog = last.prog
        reached = {c: first_cut(prog.evals, train.eval_episodes(cfg), prog.fl, c / 100) for c in (90, 95)}
        rows.append(_summary(name, reached, wall, cfg.episodes))
    return rows


def throughput(runs_list: list[int], every: int = 1) -> dict:
    import jax

    from aerojax import api, run, schedule, stopping
    from aerojax import grid as grid_mod

    sac = dataclasses.replace(run.preset("sac").sac, sac_every=every)
    cfg = dataclasses.replace(run.preset("sac"), chunk=2, eval_every=0, stop_return="discounted",
                              stop=stopping.StopRule(10, 10 ** 6, 0.0, "absolute"), sac=sac)
    out = {}
    for runs in runs_list:
        grid = grid_mod.grid(["sac"], [3e-4], runs)
        state = schedule.init_host_state(cfg, grid, 2)
        step = schedule.Packed(cfg, grid, 2, 16).chunk
        state, o = step(state)  # compilation and the first (slower) execution
        jax.block_until_ready(o)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            state, o = step(state)
            jax.block_until_ready(o)
            times.append(time.perf_counter() - t0)
        out[runs] = runs * cfg.chunk / float(np.median(times))
        print(f"  SAC, {runs:2d} runs: {out[runs]:.2f} episodes/s ({out[runs] / runs:.2f} per run)", flush=True)
    cfg20 = dataclasses.replace(run.preset("sac"), episodes=20, chunk=5, eval_every=0, stop_return="discounted",
                                stop=stopping.StopRule(10, 10 ** 6, 0.0, "absolute"),
                                sac=dataclasses.replace(sac, sac_warmup=101))  # a new program
    t0 = time.perf_counter()
    api.train(cfg20, api.runs(["sac"], [3e-4], 1), devices=2, progress=False)
    one20 = time.perf_counter() - t0
    print(f"  one SAC run of 20 episodes: {one20:.1f} s (compilation included)", flush=True)
    return {"episodes_per_s": out, "one_run_20_episodes_s": one20}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=5, help="runs per algorithm (default: 5)")
    p.add_argument("--sac-episodes", type=int, default=40, help="SAC's budget (default: 40)")
    p.add_argument("--pg-episodes", type=int, default=20000, help="REINFORCE-with-baseline's budget (default: 20000)")
    p.add_argument("--sac-every", type=int, default=1, help="SAC's control steps per round of updates (default: 1)")
    p.add_argument("--no-pg", action="store_true", help="skip REINFORCE-with-baseline (default: run it)")
    p.add_argument("--quick", action="store_true", help="2 seeds, 6 SAC and 300 REINFORCE episodes, 1 and 5 runs "
                                                        "(checks this script; default: off)")
    a = p.parse_args(argv)
    from aerojax import api

    api.setup(devices=2, cache_dir="")
    import jax

    if a.quick:
        a.seeds, a.sac_episodes, a.pg_episodes = 2, 6, 300
    rows = trainings(a.seeds, a.sac_episodes, a.pg_episodes, a.sac_every, not a.no_pg)
    tp = throughput([1, 5] if a.quick else [1, 5, 30], a.sac_every)
    print(json.dumps({"sac_benchmark": rows, "throughput": tp, "seeds": a.seeds, "sac_every": a.sac_every,
                      "jax": jax.__version__}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
