"""Two compile budgets of the test suite side by side (issue 37): per test file, the XLA
compilations, their seconds and the persistent-cache hits of `pytest --compile-report PATH`
(tests/compile_budget.py), before and after, the files with the most compile seconds first.

    .venv/bin/python -m pytest -q -n 2 --compile-report before.json   # ... change the tests ...
    .venv/bin/python -m pytest -q -n 2 --compile-report after.json
    .venv/bin/python benchmarks/compile_report.py before.json after.json [--top 15]
"""

import argparse
import json


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--top", type=int, default=15, help="files shown (default 15)")
    args = ap.parse_args(argv)
    before, after = (json.loads(open(p).read()) for p in (args.before, args.after))
    zero = {"compiled": 0, "compile_s": 0.0, "hits": 0}
    files = sorted(set(before["files"]) | set(after["files"]),
                   key=lambda f: -max(before["files"].get(f, zero)["compile_s"], after["files"].get(f, zero)["compile_s"]))
    print(f"{'file':42s} {'compile s':>17s} {'compiled':>13s} {'hits':>11s}")
    rows = [("total", before["total"], after["total"])]
    rows += [(f, before["files"].get(f, zero), after["files"].get(f, zero)) for f in files[:args.top]]
    for name, b, a in rows:
        print(f"{name.removeprefix('tests/'):42s} {b['compile_s']:8.1f} {a['compile_s']:8.1f} "
              f"{b['compiled']:6d} {a['compiled']:6d} {b['hits']:5d} {a['hits']:5d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
