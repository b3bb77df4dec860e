"""Per-run hyperparameters (issue 14): a grid over gamma, beta, the clip norm, lambda, the reward's
time unit, delta, the reference spread and the networks' scalars trains in one program; a run
inside a mixed grid learns what the same run learns with those values as static configuration."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import api, cli, evaluate, fields, networks, run, rundir, stopping, sweep, train
from aerojax import grid as grid_mod
from aerojax.rundir import tables

PLAIN = sweep.HostConfig(progress=False, repack=False)
CFG = run.TrainConfig(episodes=60, chunk=20, eval_every=20, stop=stopping.StopRule(window=20, patience=20))
SETTINGS = [{"gamma": 0.99, "gae_beta": 0.9, "max_grad_norm": 0.25, "mean_bound": 5.0, "log_std_init": -0.5},
            {"gamma": 0.999, "gae_beta": 0.98, "max_grad_norm": 0.5, "value_scale": 30.0, "mean_slope": 3.0},
            {"gamma": 0.995, "gae_beta": 0.95, "max_grad_norm": 1.0, "lam": 2.0, "actor_out_gain": 0.1,
             "alpha_limit": 3.0},
            {"gamma": 0.999, "gae_beta": 0.98, "max_grad_norm": 0.5, "reward_time_unit": 2.0, "delta": 0.05,
             "ref_spread": 0.05, "steady_after": 20.0}]


def _static(setting: dict) -> run.TrainConfig:
    """The setting written into the configuration by hand (not through a traced run.Hyper)."""
    stop = dataclasses.replace(CFG.stop, delta=setting.get("delta", CFG.stop.delta))
    net_names = {f.name for f in dataclasses.fields(networks.NetConfig)}
    net = dataclasses.replace(CFG.net, **{k: v for k, v in setting.items() if k in net_names})
    rest = {k: v for k, v in setting.items() if k != "delta" and k not in net_names}
    return dataclasses.replace(CFG, stop=stop, net=net, **rest)


@pytest.mark.slow
def test_a_run_in_a_mixed_grid_learns_what_it_learns_with_static_values():
    runs = grid_mod.grid(["baseline"], [1e-3], 1, settings=SETTINGS)  # 4 runs: one per setting, seed 0
    _, mixed, _ = sweep.run(CFG, runs, 1, host=PLAIN)
    worst = 0.0
    for k, st in enumerate(SETTINGS):
        # the same run with the values as static config, in a program of the same per-device batch (4)
        static_runs = grid_mod.grid(["baseline"], [1e-3], 4)
        _, ref, _ = sweep.run(_static(st), static_runs, 1, host=PLAIN)
        a, b = mixed.history[k], ref.history[0]
        # float32 rounding (XLA folds the static constants, not the traced values), compounded
        # over 60 episodes; measured: returns 1.6e-6 relative at most, the critic's gradient norm 4.7e-5
        for col in ("return", "return_sum", "steady_rmse"):
            j = train.OUTPUTS.index(col)
            np.testing.assert_allclose(a[:, j], b[:, j], rtol=1e-5, err_msg=col)
        np.testing.assert_allclose(a, b, rtol=2e-4, atol=1e-5)
        np.testing.assert_allclose(mixed.evals[k], ref.evals[0], rtol=1e-5)
        ok = np.isfinite(b[:, 0])
        worst = max(worst, float(np.max(np.abs(a[ok, 0] - b[ok, 0]) / np.abs(b[ok, 0]))))
    print(f"largest relative difference of the return, traced vs static: {worst:.2e}")
    # the settings do matter: different gammas give different returns; the initial log sigma is the run's
    assert np.nanmax(np.abs(mixed.history[0, :, 0] - mixed.history[1, :, 0])) > 1.0
    log_std = train.OUTPUTS.index("log_std")
    assert abs(mixed.history[0, 0, log_std] + 0.5) < 0.01 and abs(mixed.history[1, 0, log_std]) < 0.01


def test_without_a_grid_the_values_stay_constants():
    _, hyper, _ = train.run_specs(grid_mod.grid(["baseline"], [1e-4], 2), 2, CFG)
    assert hyper.traced() == ()  # only the learning rate and the algorithm's weight are traced
    np.testing.assert_allclose(hyper.kappa, [1e-4, 1e-4])
    np.testing.assert_array_equal(hyper.w_baseline, [1.0, 1.0])
    assert run.resolve(CFG, hyper).gamma == CFG.gamma  # a Python constant of the program
    # only what some run sets is traced, for every run (cfg's value where a run does not set it)
    _, hyper, _ = train.run_specs(grid_mod.grid(["baseline"], [1e-4], 1, settings=[{"gamma": 0.9}, {"mean_bound": 5.0}]),
                                  2, CFG)
    assert hyper.traced() == ("gamma", "mean_bound")
    np.testing.assert_allclose(hyper.gamma, [0.9, CFG.gamma])
    np.testing.assert_allclose(hyper.mean_bound, [CFG.net.mean_bound, 5.0])


def test_every_hyper_name_is_a_scalar_field_of_the_config():
    for name, path in run.HYPER_PATHS.items():
        assert path.rsplit(".", 1)[-1] == name or (name, path) == ("delta", "stop.delta")
        assert isinstance(fields.get(CFG, path), float)
    cfg = run.config_of(CFG, {"algo": "baseline", "lr": 1e-4, "seed": 0, "mean_bound": 4.0, "delta": 0.2,
                                    "gamma": 0.9})
    assert (cfg.net.mean_bound, cfg.stop.delta, cfg.gamma, cfg.gae_beta) == (4.0, 0.2, 0.9, CFG.gae_beta)
    hash(cfg)  # still a static configuration


def test_factorial_and_seeded_sample():
    f = grid_mod.factorial({"gamma": [0.99, 0.999], "gae_beta": [0.9, 0.95, 0.98]})
    assert len(f) == 6 and f[0] == {"gamma": 0.99, "gae_beta": 0.9} and f[-1] == {"gamma": 0.999, "gae_beta": 0.98}
    a = grid_mod.sample(50, {"gamma": (0.9, 0.999, False), "max_grad_norm": (0.1, 10.0, True)}, 3)
    assert a == grid_mod.sample(50, {"gamma": (0.9, 0.999, False), "max_grad_norm": (0.1, 10.0, True)}, 3)
    g, c = np.array([s["gamma"] for s in a]), np.array([s["max_grad_norm"] for s in a])
    assert g.min() >= 0.9 and g.max() <= 0.999 and c.min() >= 0.1 and c.max() <= 10.0
    assert abs(np.mean(np.log10(c))) < 0.4  # log-uniform on [-1, 1] decades: mean near 0


@pytest.mark.parametrize("args,field", [
    (["--grid", "gama=0.9"], "--grid"),
    (["--grid", "gamma=1.5"], "--grid"),
    (["--grid", "gamma=0.9,x"], "--grid"),
    (["--grid", "max_grad_norm=0"], "--grid"),
    (["--sample", "0", "gamma=0.9:0.99"], "--sample"),
    (["--sample", "4", "gamma=0.99:0.9"], "--sample"),
    (["--sample", "4", "lam=-1:2:log"], "--sample"),
    (["--grid", "gamma=0.9", "--sample", "2", "lam=1:2"], "--sample"),
])
def test_bad_grids_are_one_line_errors(args, field, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        cli.sweep_main([*args, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and err[0].startswith(f"error: {field}: got")


@pytest.mark.slow
def test_the_cli_grid_writes_its_hyperparameters_and_ranks_the_settings(tmp_path, capsys):
    out = tmp_path / "g"
    assert cli.sweep_main(["--algos", "baseline", "--lrs", "1e-3", "--seeds", "2", "--grid", "gamma=0.99,0.999",
                           "mean_bound=5", "mean_slope=2", "lam=2.5", "--episodes", "40", "--chunk", "20", "--eval-every", "20", "--window", "20",
                           "--patience", "20", "--no-progress", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "rank" in printed and "gamma" in printed
    runs = json.loads((out / "runs.json").read_text())
    assert [r["gamma"] for r in runs] == [0.99, 0.99, 0.999, 0.999]
    cfg, saved, _, _ = rundir.read_config(out)
    assert saved[2]["gamma"] == 0.999  # config.json, hence --resume, carries them
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("rank,algo,lr,gamma") and len(lines) == 3
    table = tables.settings_table(runs, cfg)
    assert sorted(r["rank"] for r in table) == [1, 2] and {r["seeds"] for r in table} == {2}
    assert table[0]["final_mean_return"] >= table[1]["final_mean_return"]
    # a run's own network scalars and lambda reach its exported controller
    policy = tmp_path / "p.npz"
    api.export_policy(out, policy, index=0)
    meta = json.loads(str(np.load(policy)["meta"]))
    assert (meta["network"]["mean_bound"], meta["network"]["mean_slope"], meta["lam"]) == (5.0, 2.0, 2.5)
    assert (meta["source"]["gamma"], meta["source"]["mean_bound"]) == (0.99, 5.0)  # the file says what it was trained with
    mean_fn, actor, _ = evaluate.load_policy(out, 0)
    s = jnp.array([0.0, 0.0, 0.0, 0.0])
    big = jax.tree.map(lambda x: 1e3 * x, actor)  # a saturated mean: the bound is the run's 5 rad/s^2
    assert abs(float(mean_fn(big, s + 0.3))) == pytest.approx(5.0, rel=1e-3)


@pytest.mark.slow
def test_a_grid_resumes_bit_for_bit(tmp_path):
    runs = grid_mod.grid(["baseline", "reinforce"], [1e-3], 1, settings=SETTINGS[:2])
    _, whole, _ = sweep.run(CFG, runs, 1, tmp_path / "a", host=PLAIN)
    sweep.run(CFG, runs, 1, tmp_path / "b", host=PLAIN, max_chunks=1)  # stopped after one chunk, saved
    cfg, saved, devices, _ = rundir.read_config(tmp_path / "b")
    assert saved == runs
    _, resumed, _ = sweep.run(cfg, saved, devices, tmp_path / "b", host=PLAIN, resume=True)
    np.testing.assert_array_equal(resumed.history, whole.history)
    np.testing.assert_array_equal(resumed.evals, whole.evals)


SHAPE_FLAGS = ["--algos", "baseline", "--lrs", "1e-3", "--seeds", "1", "--episodes", "40", "--chunk", "20",
               "--eval-every", "20", "--window", "20", "--patience", "20", "--no-progress", "--devices", "1"]
SHAPE_CFG = {"episodes": 40, "chunk": 20, "eval_every": 20, "stop__window": 20, "stop__patience": 20}
"""SHAPE_FLAGS' training fields (api.config); its runs: api.runs(["baseline"], [1e-3], 1), on one device."""
WIDTHS = ["hidden=8,16x16", "gamma=0.99,0.999"]
"""The grid of the tests over widths: two programs of two runs each (the same programs in every
such test, so that the compilation cache has them after the first)."""


@pytest.mark.slow
def test_a_grid_over_widths_compiles_one_program_per_shape_and_ranks_them_together(tmp_path, capsys):
    out = tmp_path / "s"
    assert cli.sweep_main([*SHAPE_FLAGS, "--grid", *WIDTHS, "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "2 programs, compiled and trained one after the other" in cap.err
    for sub, hidden in (("hidden-8", [8]), ("hidden-16x16", [16, 16])):
        doc = json.loads((out / sub / "config.json").read_text())
        assert doc["train"]["net"]["hidden"] == hidden
        assert [r["gamma"] for r in doc["runs"]] == [0.99, 0.999]  # the traced values: one program per shape
        params = np.load(out / sub / "params.npz")
        assert params[[k for k in params.files if "actor" in k and "layer_0" in k and "kernel" in k][0]].shape[-1] \
            == hidden[0]
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("hidden,rank,algo,lr,gamma") and len(lines) == 5
    assert sorted(line.split(",")[0] for line in lines[1:]) == ["16x16", "16x16", "8", "8"]
    assert sorted(int(line.split(",")[1]) for line in lines[1:]) == [1, 2, 3, 4]  # ranked across the shapes
    assert "hidden" in cap.out.splitlines()[-5]


@pytest.mark.slow
def test_a_grid_over_shapes_resumes_where_it_was_interrupted(tmp_path, monkeypatch):
    flags = [*SHAPE_FLAGS, "--grid", *WIDTHS, "--checkpoint-every", "20"]
    settings, fixed, combos = grid_mod.expand(grid_mod.parse_grid(WIDTHS))
    assert fixed == {} and len(combos) == 2 and len(settings) == 2
    host = sweep.HostConfig(devices=1, checkpoint_every=20, progress=False)
    api.train(api.config(**SHAPE_CFG), api.runs(["baseline"], [1e-3], 1, settings=settings), tmp_path / "a",
              static=combos, host=host, label="sweep")
    real, calls = sweep.run, []

    def interrupted(*a, **kw):  # the second shape is interrupted after its first chunk
        calls.append(1)
        if len(calls) == 2:
            real(*a, **{**kw, "max_chunks": 1})
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(sweep, "run", interrupted)
    assert cli.sweep_main([*flags, "--out", str(tmp_path / "b")]) == 130
    assert not (tmp_path / "b" / "summary.csv").exists()
    monkeypatch.setattr(sweep, "run", real)
    api.train(None, None, tmp_path / "b", resume=True, progress=False, label="sweep")
    for sub in ("hidden-8", "hidden-16x16"):
        a, b = np.load(tmp_path / "a" / sub / "history.npz"), np.load(tmp_path / "b" / sub / "history.npz")
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{sub} {k}")
    assert (tmp_path / "a" / "summary.csv").read_text() == (tmp_path / "b" / "summary.csv").read_text()


@pytest.mark.parametrize("grid", [["hidden=0"], ["hidden=8xa"], ["window=1.5"], ["substeps=0"],
                                  ["critic_time=maybe"], ["plant=mars"], ["v_max=-1"], ["reward_rate=often"]])
def test_bad_shape_values_are_one_line_errors(grid, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        cli.sweep_main([*SHAPE_FLAGS, "--grid", *grid, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and err[0].startswith("error: --grid: got")


def test_every_shape_is_checked_before_anything_trains(capsys, tmp_path):
    # window 30 is not a multiple of --eval-every 20: the second shape's flags are refused up front
    with pytest.raises(SystemExit) as exc:
        cli.sweep_main([*SHAPE_FLAGS, "--grid", "window=20,30", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and err[0].startswith("error: --window: got 30")
    assert not (tmp_path / "x" / "window-20" / "config.json").exists()


@pytest.mark.slow
def test_one_value_of_a_shape_is_the_same_as_its_flag(tmp_path):
    assert cli.sweep_main([*SHAPE_FLAGS, "--grid", "hidden=8", "gamma=0.99,0.999", "--out", str(tmp_path / "g")]) == 0
    assert cli.sweep_main([*SHAPE_FLAGS, "--grid", "gamma=0.99,0.999", "--hidden", "8", "--out", str(tmp_path / "f")]) == 0
    assert not (tmp_path / "g" / rundir.STATIC_FILE).exists()
    np.testing.assert_array_equal(np.load(tmp_path / "g" / "returns.npy"), np.load(tmp_path / "f" / "returns.npy"))


@pytest.mark.slow
def test_a_grid_over_a_flag_and_a_preset_runs_one_program_each(tmp_path, capsys):
    out = tmp_path / "c"
    assert cli.sweep_main([*SHAPE_FLAGS, "--grid", "critic_time=false,true", "v_max=none", "--out", str(out)]) == 0
    assert "2 programs" in capsys.readouterr().err
    for sub, flag in (("critic_time-False", False), ("critic_time-True", True)):
        saved = json.loads((out / sub / "config.json").read_text())["train"]
        assert saved["net"]["critic_time"] is flag and saved["v_max"] is None  # one value: as its flag
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("critic_time,rank") and sorted(x.split(",")[0] for x in lines[1:]) == ["False", "True"]
