"""The callbacks of a training (aerojax.callbacks): what a user's recorder hears, in which order,
and the timing of each phase; the configuration is checked once at the front door."""

import math
import pathlib
import re

import numpy as np
import pytest
from trainings import PG_FLAGS

from aerojax import api, callbacks, run, stopping, train

ROOT = pathlib.Path(__file__).resolve().parents[1]
CFG = run.TrainConfig(episodes=6, chunk=2, eval_every=2, eval_runs=2, stop=stopping.StopRule(window=2, patience=50))


class Recorder(callbacks.Callback):
    """Every event, in order (a timing event as it was when it arrived)."""

    def __init__(self):
        self.events = []

    def start(self, state, prog, resume):
        self.events.append(("start", resume))

    def chunk(self, e0, outs, state, prog):
        self.events.append(("chunk", e0, outs.shape, int(np.isfinite(outs[:, :, 0]).sum())))

    def evaluation(self, episode, evals, prog):
        self.events.append(("evaluation", episode, evals.shape))

    def checkpoint(self, episode, path):
        self.events.append(("checkpoint", episode, pathlib.Path(path).is_file()))

    def timing(self, event):
        self.events.append(("timing", callbacks.Timing(event.phase, event.name, event.seconds, event.chunk,
                                                       dict(event.detail))))

    def interrupted(self, state, prog):
        self.events.append(("interrupted",))

    def finish(self, state, prog):
        self.events.append(("finish",))


class FakeTime:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_the_clock_subtracts_compilation_and_names_the_host_work():
    rec = Recorder()
    now = FakeTime()
    clock = callbacks.Clock(rec, clock=now)
    now.t = 0.5  # host work before the first call
    with clock.execute("chunk", 0) as detail:
        now.t = 3.0
        clock._listener("/jax/core/compile/jaxpr_trace_duration", 0.25)
        clock._listener("/jax/core/compile/backend_compile_duration", 1.0)
        clock._listener("/jax/some/other_event", 9.0)  # not a compile event: ignored
        detail["episodes"] = 4
    now.t = 3.5  # the callbacks' work after chunk 0
    with clock.execute("evaluation", 0):
        now.t = 4.0
    clock.host("finish")
    timings = [e[1] for e in rec.events]
    assert [(t.phase, t.name, t.chunk) for t in timings] == [
        ("host", "start", None), ("trace", "/jax/core/compile/jaxpr_trace_duration", None),
        ("compile", "/jax/core/compile/backend_compile_duration", None), ("execute", "chunk", 0),
        ("host", "chunk", 0), ("execute", "evaluation", 0)]
    seconds = [t.seconds for t in timings]
    assert seconds == [0.5, 0.25, 1.0, 3.0 - 0.5 - 1.25, 0.5, 0.5]
    assert timings[3].detail == {"episodes": 4}
    assert math.isclose(sum(seconds), 4.0)  # every second of the wall time is in exactly one piece


@pytest.mark.slow
def test_a_users_callback_hears_every_chunk_evaluation_checkpoint_and_timing(tmp_path):
    rec = Recorder()
    runs = api.runs(["baseline", "reinforce"], lrs=[1e-3], seeds=1)
    done = api.train(CFG, runs, tmp_path / "t", host=api.HostConfig(checkpoint_every=4, progress=False),
                     callbacks=[rec], log=lambda line: None)
    kinds = [e[0] for e in rec.events if e[0] != "timing"]
    assert kinds[0] == "start" and kinds[-2:] == ["checkpoint", "finish"] and "interrupted" not in kinds
    assert rec.events[[e[0] for e in rec.events].index("start")] == ("start", False)
    chunks = [e for e in rec.events if e[0] == "chunk"]
    assert [c[1] for c in chunks] == [0, 2, 4] and all(c[2] == (2, 2, len(train.OUTPUTS)) for c in chunks)
    evals = [e[1] for e in rec.events if e[0] == "evaluation"]
    assert evals == list(train.eval_episodes(CFG)) == [0, 2, 4, 6]
    # each evaluation after training episodes comes before the chunk that ends at it
    order = [(e[0], e[1]) for e in rec.events if e[0] in ("chunk", "evaluation")]
    assert order == [("evaluation", 0), ("evaluation", 2), ("chunk", 0), ("evaluation", 4), ("chunk", 2),
                     ("evaluation", 6), ("chunk", 4)]
    saved = [e for e in rec.events if e[0] == "checkpoint"]
    assert [s[1] for s in saved] == [4, 6] and all(s[2] for s in saved)  # every 2 chunks, and at the end
    timings = [e[1] for e in rec.events if e[0] == "timing"]
    assert {t.phase for t in timings} <= set(callbacks.PHASES) and all(t.seconds >= 0 for t in timings)
    executed = [t for t in timings if t.phase == "execute" and t.name == "chunk"]
    assert [t.chunk for t in executed] == [0, 1, 2]
    assert [t.detail["active"] for t in executed] == [2, 2, 2]
    assert sum(t.detail["episodes"] for t in executed) == sum(c[3] for c in chunks) == 2 * 6
    assert all(t.detail["calls"] for t in executed)  # the repacking scheduler's calls: (runs, batch size)
    assert {t.name for t in timings if t.phase == "execute"} == {"initial_state", "fl_alone", "evaluation", "chunk"}
    assert len(done.summaries) == 2 and [s["episodes"] for s in done.summaries] == [6, 6]


def test_the_readme_callback_example_is_the_interface():
    """The README's callback example overrides methods that Callback has, with their arguments."""
    import inspect

    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- callback-api -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README.md has a callback example after <!-- callback-api -->"
    for name, args in re.findall(r"def (\w+)\(self, ([^)]*)\)", block.group(1)):
        if name == "__init__":
            continue
        want = list(inspect.signature(getattr(callbacks.Callback, name)).parameters)[1:]
        assert [a.strip() for a in args.split(",")] == want, (name, args, want)


@pytest.mark.slow
def test_the_readme_callback_example_runs(tmp_path, monkeypatch, capsys):
    text = (ROOT / "README.md").read_text()
    python = re.search(r"<!-- python-api -->\s*```python\n(.*?)```", text, re.S).group(1)
    block = re.search(r"<!-- callback-api -->\s*```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    setup = "\n".join(line for line in python.splitlines() if line.startswith(("from ", "import ", "cfg =", "runs =")))
    exec(compile(setup + "\n" + block, "README.md", "exec"), scope)  # noqa: S102
    printed = capsys.readouterr().out
    assert re.findall(r"episode (\d+): best steady RMSE [0-9.]+ rad", printed) == ["0", "50", "100"]
    seconds = scope["log"].seconds
    assert seconds["execute"] > 0 and seconds["host"] > 0 and set(seconds) <= set(callbacks.PHASES)


@pytest.mark.slow
def test_a_command_line_training_checks_its_configuration_once(tmp_path, monkeypatch):
    from aerojax import cli

    calls = []
    real = run.validate
    monkeypatch.setattr(run, "validate", lambda cfg: (calls.append(cfg), real(cfg))[1])
    assert cli.train_main([*PG_FLAGS, "--seeds", "2", "--no-progress", "--out", str(tmp_path / "t")]) == 0  # pg_run's
    assert len(calls) == 1 and calls[0].episodes == 20
