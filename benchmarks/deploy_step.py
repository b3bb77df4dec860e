"""Microseconds per `deploy.Controller.step` (issue 12): the exported controller in NumPy alone.

`python benchmarks/deploy_step.py [--calls 20000]` exports an actor of the paper's shape (initial
weights; the cost does not depend on their values) to a temporary file, loads it with
aerojax.deploy and times `step(alpha, alpha_dot, t)` (reference, FL law (4), the 4-64-64-64-1
network, the clip) over many calls in one thread; prints one JSON line with the median and the
99th percentile of blocks of 1,000 calls. The 10 Hz loop leaves 100,000 us per period.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile
import time

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=20000)
    args = p.parse_args(argv)
    import jax

    from aerojax import deploy, export, networks, run

    cfg = run.TrainConfig()
    actor = networks.init_params(jax.random.PRNGKey(0), cfg.net)["actor"]
    with tempfile.TemporaryDirectory() as tmp:
        meta, arrays = export.document(cfg, actor, {"benchmark": True})
        ctrl = deploy.Controller(deploy.load(export.write(pathlib.Path(tmp) / "p.npz", meta, arrays)))
    block, per = 1000, []
    rng = np.random.default_rng(0)
    states = rng.uniform(-1, 1, (block, 2))
    for _ in range(max(1, args.calls // block)):
        t0 = time.perf_counter()
        for i in range(block):
            ctrl.step(states[i, 0], states[i, 1], 0.1 * i)
        per.append((time.perf_counter() - t0) / block * 1e6)
    out = {"calls": len(per) * block, "us_per_step_median": float(np.median(per)),
           "us_per_step_p99": float(np.percentile(per, 99)), "numpy": np.__version__}
    print(f"deploy.Controller.step: {out['us_per_step_median']:.1f} us median, {out['us_per_step_p99']:.1f} us p99",
          file=sys.stderr)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
