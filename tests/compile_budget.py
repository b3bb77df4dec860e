"""The compile budget (issue 37): XLA compilations and their seconds, per test and per test file.

The suite is compile-bound, so what a test costs is mostly what it compiles. jax.monitoring reports
every program handed to the backend ('/jax/core/compile/backend_compile_duration', persistent-cache
hits included), every persistent-cache hit ('/jax/compilation_cache/cache_hits', with its retrieval
time) and the tracing and lowering before it. Each program is charged to the test running (setup,
call and teardown: a session fixture's training goes to the first test that asks for it) or, while
a module is imported, to its file. Under pytest-xdist each worker sends its records to the
controller in its workeroutput; the controller prints a few lines at the end (totals, the ten test
files and the ten program names with the most compile seconds: jit's name of the function, so one
name, e.g. the training's chunk `jit(call)`, covers each of its shapes) and `--compile-report PATH`
(or $AEROJAX_COMPILE_REPORT) writes every test's and every program name's record as JSON.

Not counted: what command-line subprocesses compile (python -m aerojax.train ..., the
multi-process sweeps of test_distributed.py and test_reliability.py): they compile in child
processes that load no pytest plugin, so their time shows only in --durations.
"""

import json
import os
import threading
from collections import defaultdict

import jax
import pytest

BACKEND = "/jax/core/compile/backend_compile_duration"
TRACE = "/jax/core/compile/jaxpr_trace_duration"
LOWER = "/jax/core/compile/jaxpr_to_mlir_module_duration"
HIT = "/jax/compilation_cache/cache_hits"
WRITTEN = "/jax/compilation_cache/cache_misses"
KEY = pytest.StashKey["Budget"]()
GATHERED = pytest.StashKey[list]()  # the records of this process and, on the controller, of every worker
FIELDS = ("compiled", "compile_s", "hits", "hit_s", "written", "trace_s", "lower_s")


class Budget:
    """Per-test counters fed by the jax.monitoring listeners of this process."""

    def __init__(self):
        self.current = "(outside tests)"
        self.records = defaultdict(lambda: dict.fromkeys(FIELDS, 0))
        self.programs = defaultdict(lambda: [0, 0.0])  # (test, program name): [compilations, seconds]
        self.lock = threading.Lock()
        self.local = threading.local()  # a hit is reported before its compile event, in one thread

    def event(self, name, **kwargs):
        if name == HIT:
            self.local.hit = True
        elif name == WRITTEN:
            self.add("written", 1)

    def duration(self, name, secs, **kwargs):
        if name == BACKEND:
            if getattr(self.local, "hit", False):
                self.local.hit = False
                self.add("hits", 1)
                self.add("hit_s", secs)
            else:
                self.add("compiled", 1)
                self.add("compile_s", secs)
                with self.lock:
                    program = self.programs[self.current, kwargs.get("fun_name", "?")]
                    program[0] += 1
                    program[1] += secs
        elif name == TRACE:
            self.add("trace_s", secs)
        elif name == LOWER:
            self.add("lower_s", secs)

    def add(self, field, value):
        with self.lock:
            self.records[self.current][field] += value


def pytest_addoption(parser):
    parser.addoption("--compile-report", default=os.environ.get("AEROJAX_COMPILE_REPORT"), metavar="PATH",
                     help="write the compile budget of every test as JSON to PATH")


def pytest_configure(config):
    budget = Budget()
    config.stash[KEY] = budget
    config.stash[GATHERED] = []
    jax.monitoring.register_event_listener(budget.event)
    jax.monitoring.register_event_duration_secs_listener(budget.duration)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    budget = item.config.stash[KEY]
    budget.current = item.nodeid
    try:
        return (yield)
    finally:
        budget.current = "(outside tests)"


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector):
    budget = collector.config.stash[KEY]
    if isinstance(collector, pytest.Module):
        budget.current = collector.nodeid + "::(import)"
    try:
        return (yield)
    finally:
        budget.current = "(outside tests)"


def pytest_sessionfinish(session):
    """This process's records: sent to the controller by a worker, kept by any other process."""
    config = session.config
    budget = config.stash[KEY]
    gathered = {"records": dict(budget.records), "programs": [[*k, *v] for k, v in budget.programs.items()]}
    if hasattr(config, "workeroutput"):
        config.workeroutput["compile_budget"] = json.dumps(gathered)
    else:
        config.stash[GATHERED].append(gathered)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """A worker's records, gathered by the xdist controller."""
    if "compile_budget" in getattr(node, "workeroutput", {}):
        node.config.stash[GATHERED].append(json.loads(node.workeroutput["compile_budget"]))


def _sum(records):
    total = dict.fromkeys(FIELDS, 0)
    for r in records:
        for f in FIELDS:
            total[f] += r[f]
    return total


def pytest_terminal_summary(terminalreporter, config):
    if hasattr(config, "workeroutput"):
        return
    tests, programs = {}, defaultdict(lambda: [0, 0.0, set()])  # name: compilations, seconds, tests
    for gathered in config.stash[GATHERED]:
        for nodeid, r in gathered["records"].items():
            tests[nodeid] = _sum([tests[nodeid], r]) if nodeid in tests else r
        for nodeid, name, n, secs in gathered["programs"]:
            programs[name][0] += n
            programs[name][1] += secs
            programs[name][2].add(nodeid)
    if not tests:
        return
    files = defaultdict(list)
    for nodeid, r in tests.items():
        files[nodeid.split("::")[0]].append(r)
    files = {f: _sum(rs) for f, rs in files.items()}
    total = _sum(tests.values())
    tw = terminalreporter
    tw.write_sep("-", "compile budget (in-process; command-line subprocesses not counted)")
    tw.write_line(f"{total['compiled']} XLA compilations, {total['compile_s']:.1f} s; "
                  f"{total['hits']} persistent-cache hits, {total['hit_s']:.1f} s; "
                  f"tracing and lowering {total['trace_s'] + total['lower_s']:.1f} s")
    for f, r in sorted(files.items(), key=lambda kv: -kv[1]["compile_s"])[:10]:
        tw.write_line(f"{r['compile_s']:7.1f} s {r['compiled']:5d} compiled {r['hits']:4d} hits  {f}")
    tw.write_line("the programs compiled the most seconds (by name: one name may be many programs):")
    for name, (n, secs, where) in sorted(programs.items(), key=lambda kv: -kv[1][1])[:10]:
        tw.write_line(f"{secs:7.1f} s {n:5d} compiled in {len(where):3d} tests  {name}")
    programs = {name: {"compiled": n, "compile_s": secs, "tests": sorted(where)}
                for name, (n, secs, where) in programs.items()}
    path = config.getoption("compile_report")
    if path:
        with open(path, "w") as fh:
            json.dump({"total": total, "files": files, "tests": tests, "programs": programs}, fh, indent=1,
                      sort_keys=True)
        tw.write_line(f"compile report: {path}")
