"""The progress line tells the truth about compilation; every controller has its own colour and
label; a short training still draws its learning curve."""

import io

import numpy as np

from aerojax import plots, run
from aerojax.progress import Progress


def test_the_first_chunk_is_reported_as_compilation_and_the_eta_comes_after_it():
    out = io.StringIO()
    bar = Progress(1000, 4, label="t", every_s=0.0, stream=out)
    bar.compiling()
    first = bar.update(100, 4, 400, -50.0)
    assert "compiling the training programs" in out.getvalue()
    assert "(incl. compilation)" in first and "ETA after the next chunk" in first and "elapsed" in first
    second = bar.update(200, 2, 600, -40.0)
    assert "(incl. compilation)" not in second and "ETA <= " in second
    assert "done in" in bar.update(1000, 0, 2000, -30.0, final=True)
    quiet = io.StringIO()
    off = Progress(10, 1, stream=quiet, enabled=False)
    off.compiling()
    off.update(5, 1, 5, 0.0)
    assert quiet.getvalue() == ""


def test_every_controller_has_its_own_colour_and_a_readable_label():
    style = plots.controller_style(["fl", "fl_rl", "fl_smc", "fl_eso", "fl_pid", "other"])
    labels = [lab for lab, _ in style.values()]
    assert labels == ["FL", "FL + RL", "FL + SMC", "FL + ESO", "FL + PID", "other"]
    assert len({c for _, c in style.values()}) == 6


def test_a_short_training_draws_its_curve_and_an_untrained_one_says_so(tmp_path):
    runs = [run.Run("baseline", 1e-4, 0), run.Run("baseline", 1e-4, 1), run.Run("reinforce", 1e-4, 0)]
    rng = np.random.default_rng(0)
    returns = -100.0 + rng.normal(size=(3, 20))
    drawn = plots.curve_labels(plots.returns_figure(returns, runs, tmp_path / "r.png"))
    assert len(drawn) == 2 and (tmp_path / "r.png").stat().st_size > 10_000
    assert plots.curve_labels(plots.returns_figure(np.full((3, 20), np.nan), runs, tmp_path / "empty.png")) == []


def test_the_progress_line_shows_the_last_periodic_evaluation():
    from aerojax import sweep

    evals = np.full((3, 4, 3), np.nan)
    prog = sweep.Progressed(history=np.zeros((3, 10, 9)), evals=evals)
    assert sweep.eval_note(prog) == ""  # nothing evaluated after episode 0 yet
    evals[:, 0, 2] = [0.06, 0.061, 0.059]
    evals[:, 1, 2] = [0.02, np.nan, 0.04]  # the second run had stopped
    assert sweep.eval_note(prog) == "eval steady RMSE best 0.0200 median 0.0300 rad (untrained 0.0600)"
    prog.fl = np.array([[0, 0, 0.05], [0, 0, 0.9], [0, 0, 0.07]])  # FL alone's, of the runs evaluated
    assert sweep.eval_note(prog) == "eval steady RMSE best 0.0200 median 0.0300 rad (FL alone 0.0600)"


def test_tensorboard_logs_are_named_by_the_run_and_its_place_in_the_grid(tmp_path):
    from aerojax import run, tblog

    made = []

    class Fake:
        def __init__(self, logdir):
            made.append(logdir)

    runs = [run.Run.make("baseline", 1e-3, 0, gamma=0.99), run.Run.make("reinforce", 1e-4, 2)]
    tblog.RunLogs(tmp_path, runs, index=[7, 12], factory=Fake)  # a part of a multi-process sweep
    assert made == [str(tmp_path / "run007_baseline_lr0.001_seed0_gamma0.99"), str(tmp_path / "run012_reinforce_lr0.0001_seed2")]
    assert tblog.hparams_of(runs[0]) == {"algo": "baseline", "lr": 1e-3, "seed": 0, "gamma": 0.99}


def test_checkpoints_redraw_the_figures_at_most_every_figures_every_seconds(tmp_path, monkeypatch):
    """Against a clock the test controls: the first checkpoint draws, the next ones only once
    `figures_every` seconds have passed, the end of the training always; every checkpoint saves."""
    import types

    from aerojax import rundir, train

    drawn, saved, now = [], [], [0.0]
    monkeypatch.setattr(rundir, "write_figures", lambda out, runs, hist, *a: drawn.append(now[0]))
    monkeypatch.setattr(rundir, "save_state", lambda out, state, hist, ev, k: saved.append(k))
    monkeypatch.setattr(rundir, "append_metrics_csv", lambda *a: None)
    cfg = run.TrainConfig(episodes=100, chunk=10, eval_every=0, stop_return="discounted")
    runs = [run.Run("baseline", 1e-4, 0)]
    w = rundir.Writer(tmp_path, cfg, runs, 1, checkpoint_every=10, figures_every=30.0, clock=lambda: now[0])
    state = types.SimpleNamespace(reason=np.array([train.RUNNING]))
    for k, t in enumerate([0.0, 10.0, 29.9, 30.0, 45.0, 61.0], start=1):
        now[0] = t
        prog = types.SimpleNamespace(next_chunk=k, history=None, evals=np.zeros((1, 0, 1)), fl=None)
        w.chunk(10 * (k - 1), np.zeros((1, 10, len(train.OUTPUTS))), state, prog)
    assert saved == [1, 2, 3, 4, 5, 6] and drawn == [0.0, 30.0, 61.0]
    now[0] = 0.0
    every = rundir.Writer(tmp_path, cfg, runs, 1, checkpoint_every=10, figures_every=0.0, clock=lambda: now[0])
    for k in (1, 2):
        every.chunk(10 * (k - 1), np.zeros((1, 10, len(train.OUTPUTS))), state,
                    types.SimpleNamespace(next_chunk=k, history=None, evals=np.zeros((1, 0, 1)), fl=None))
    assert drawn == [0.0, 30.0, 61.0, 0.0, 0.0]
