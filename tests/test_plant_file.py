"""An identified plant everywhere (issue 35, part 3): `--plant PATH.json` wherever `--plant NAME` is,
resolved in one place (aerojax.plantfile.resolve), recorded in config.json with its values (so resume,
evaluate --checkpoint, export and online learning use what the run was trained on), and its
uncertainty as a spread of the training plants (spread_sigmas)."""

import dataclasses
import json
import math
import types

import jax
import numpy as np
import pytest

from aerojax import api, cli, compensators, configio, env, evaluate, export, online, plant, plantfile, run, rundir
from aerojax import session, sweep

QUIET = sweep.HostConfig(progress=False, devices=1)
SHORT = {"episodes": 4, "chunk": 2, "eval_every": 2, "stop__window": 2, "stop__patience": 2, "spec__duration": 6.0}
"""A training of two chunks of two 6 s episodes (api.config's fields)."""
REL_STD = {"D_m": 0.05, "K_v": 0.02}


def _write(path, params=None, v_max=24.0, rel_std=REL_STD):
    """A plant file (default: the aero2 preset's values, its +-24 V and REL_STD); returns its path as a string."""
    pf = plantfile.PlantFile(params=params or plant.aero2_plant(), v_max=v_max, fixed={"I_p": "manual"},
                             identified={"omega0_sq": {"value": 1.09, "std": 0.01, "unit": "1/s^2"}},
                             rel_std=rel_std, source={"method": "test"})
    return str(plantfile.save(path, pf))


def _message(build) -> str:
    with pytest.raises(ValueError) as exc:
        build()
    return str(exc.value)


def test_a_plant_file_resolves_as_its_preset_and_its_limit_is_the_default(tmp_path):
    path = _write(tmp_path / "aero2.json")
    assert plantfile.resolve(path).params() == plant.aero2_plant() and plantfile.resolve(path).v_max == 24.0
    assert plantfile.resolve("aero2") is plant.PRESETS["aero2"]
    for cfg in (run.TrainConfig(plant=path), evaluate.EvalConfig(plant=path)):
        assert cfg.plant_file is not None and cfg.plant_file.path == path
    assert env.build(run.TrainConfig(plant=path)) == env.build(run.TrainConfig(plant="aero2"))
    assert env.build(run.TrainConfig(plant=path, v_max=18.0)).v_max == 18.0  # --v-max overrides
    assert env.build(run.TrainConfig(plant=_write(tmp_path / "none.json", v_max=None))).v_max is None
    assert evaluate.env_params(evaluate.EvalConfig(plant=path)) == evaluate.env_params(evaluate.EvalConfig(plant="aero2"))
    assert run.TrainConfig(plant="aero2").plant_file is None
    # another path re-reads; back to a preset forgets the values
    other = _write(tmp_path / "other.json", plant.aero2_plant().replace(K_v=6e-3))
    cfg = run.TrainConfig(plant=path)
    assert api.config(plant=other).plant_file.plant["K_v"] == 6e-3
    assert dataclasses.replace(cfg, plant=other).plant_file.plant["K_v"] == 6e-3
    assert dataclasses.replace(cfg, plant="paper").plant_file is None
    assert hash(cfg) == hash(run.TrainConfig(plant=path)) and cfg == run.TrainConfig(plant=path)


def test_config_json_records_the_path_and_the_values_and_keeps_them_when_the_file_changes(tmp_path):
    path = _write(tmp_path / "p.json")
    cfg = run.TrainConfig(plant=path)
    rundir.write_config(tmp_path, cfg, [{"algo": "baseline", "lr": 1e-4, "seed": 0}], 1, 0)
    doc = json.loads((tmp_path / "config.json").read_text())["train"]
    assert doc["plant"] == path and doc["plant_file"]["path"] == path
    assert doc["plant_file"]["plant"]["D_m"] == 2.42e-3 and doc["plant_file"]["rel_std"] == REL_STD
    assert doc["plant_file"]["source"] == {"method": "test"} and doc["plant_file"]["v_max"] == 24.0
    assert plantfile.changed(cfg.plant_file) is None
    _write(path, plant.aero2_plant().replace(K_v=7e-3), v_max=18.0)  # the file changes after the run
    back = rundir.read_config(tmp_path)[0]
    assert back == cfg and env.build(back).plant == plant.aero2_plant() and env.build(back).v_max == 24.0
    note = plantfile.changed(back.plant_file)
    assert "\n" not in note and path in note and "K_v" in note and "v_max" in note and "recorded" in note
    (tmp_path / "p.json").unlink()  # ... or moves
    assert env.build(rundir.read_config(tmp_path)[0]).plant == plant.aero2_plant()
    assert "cannot be read now" in plantfile.changed(back.plant_file)
    # the configuration file read back (--config) keeps the values too
    assert configio.read_file(run.TrainConfig, tmp_path).plant_file == cfg.plant_file


def _printed(capsys, argv) -> tuple[run.TrainConfig, str]:
    with pytest.raises(SystemExit) as exc:
        cli.train_main([*argv, "--print-config"])
    cap = capsys.readouterr()
    assert exc.value.code == 0, cap.err
    return configio.from_dict(run.TrainConfig, json.loads(cap.out)["train"]), cap.err


def test_the_command_lines_take_a_plant_file_and_config_keeps_its_recorded_values(tmp_path, capsys):
    path = _write(tmp_path / "p.json")
    cfg, _ = _printed(capsys, ["--plant", path, "--spread-sigmas", "1.5"])
    assert cfg.plant == path and cfg.plant_file == plantfile.record(path) and cfg.spread_sigmas == 1.5
    (tmp_path / "run").mkdir()
    rundir.write_config(tmp_path / "run", cfg, [{"algo": "baseline", "lr": 1e-4, "seed": 0}], 1, 0)
    _write(path, plant.aero2_plant().replace(K_v=7e-3))
    again, err = _printed(capsys, ["--config", str(tmp_path / "run"), "--gamma", "0.99"])
    assert again.plant_file == cfg.plant_file and again.gamma == 0.99  # the recorded values, and it says so
    assert err.startswith("[config] plant:") and "K_v" in err and err.count("\n") == 1
    now, err = _printed(capsys, ["--config", str(tmp_path / "run"), "--plant", path])  # --plant: the file now
    assert now.plant_file.plant["K_v"] == 7e-3 and err == ""


def test_a_bad_plant_file_is_one_line_naming_it_before_anything(tmp_path, capsys):
    missing, text, other = tmp_path / "missing.json", tmp_path / "text.json", tmp_path / "other.json"
    text.write_text("not json")
    other.write_text(json.dumps({"format": "something-else"}))
    for bad in (missing, text, other):
        for build in (lambda: run.TrainConfig(plant=str(bad)), lambda: evaluate.EvalConfig(plant=str(bad)),
                      lambda: api.config(plant=str(bad))):
            msg = _message(build)
            assert "\n" not in msg and str(bad) in msg and msg.startswith("--plant: "), msg
        for main, out in ((cli.train_main, tmp_path / "t"), (cli.sweep_main, tmp_path / "s"),
                          (cli.evaluate_main, tmp_path / "e")):
            with pytest.raises(SystemExit) as exc:
                main(["--plant", str(bad), "--out", str(out)])
            err = capsys.readouterr().err.strip().splitlines()
            assert exc.value.code == 2 and len(err) == 1 and err[0].startswith("error: --plant: "), err
            assert str(bad) in err[0] and not out.exists()
    assert _message(lambda: run.TrainConfig(plant="mars")) == ("plant: got 'mars'; expected one of paper, aero2, or "
                                                               "a file PATH.json")


def test_a_per_field_spread_equal_for_every_field_is_the_scalar_draw_bit_for_bit():
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    for s in (0.1, 0.2, 0.3, 1.0 / 3.0):
        for base in (plant.true_plant(), plant.aero2_plant()):
            a = jax.vmap(lambda k: plant.perturbed_plant(k, s, base))(keys)
            b = jax.vmap(lambda k: plant.perturbed_plant(k, (s,) * 5, base))(keys)
            for f in plant.PERTURBED:
                np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), err_msg=f)


@pytest.mark.slow
def test_spread_sigmas_draws_the_stated_standard_deviation_only_on_fields_with_rel_std(tmp_path):
    path, k, n = _write(tmp_path / "p.json"), 2.0, 20_000
    cfg = evaluate.EvalConfig(runs=n, plant=path, spread_sigmas=k)
    widths = plantfile.spread(cfg, cfg.param_spread)
    assert widths == pytest.approx((0.0, 0.0, k * math.sqrt(3) * 0.05, k * math.sqrt(3) * 0.02, 0.0))
    plants = evaluate.draw_conditions(cfg)[2]
    base = plant.aero2_plant()
    for f, w in zip(plant.PERTURBED, widths):
        ratio = np.asarray(getattr(plants, f), np.float64) / getattr(base, f)
        if f in REL_STD:  # std k r (the sample std's own spread is 0.3 % here), mean 1, within 1 +- k sqrt(3) r
            assert ratio.std() == pytest.approx(k * REL_STD[f], rel=0.025), f
            assert abs(ratio.mean() - 1.0) < 5 * k * REL_STD[f] / math.sqrt(n), f
            assert ratio.min() >= 1 - w - 1e-6 and ratio.max() <= 1 + w + 1e-6 and w == pytest.approx(
                k * math.sqrt(3) * REL_STD[f])
        else:  # no rel_std: exactly the file's value in every run
            np.testing.assert_array_equal(np.asarray(getattr(plants, f)), np.float32(getattr(base, f)), err_msg=f)
    np.testing.assert_array_equal(np.asarray(plants.g), np.float32(base.g))
    assert evaluate.draw_conditions(evaluate.EvalConfig(runs=4, plant=path))[2] is None  # k = 0: off


def test_spread_sigmas_is_checked_at_configuration_time(tmp_path, capsys):
    path, bare = _write(tmp_path / "p.json"), _write(tmp_path / "bare.json", rel_std={})
    assert _message(lambda: run.validate(run.TrainConfig(spread_sigmas=1.0))).startswith(
        "spread_sigmas: got 1.0 with plant 'paper'; expected 0 with a preset")
    assert "param_spread" in _message(lambda: run.validate(run.TrainConfig(plant=path, spread_sigmas=1.0,
                                                                           param_spread=0.1)))
    assert "has no rel_std" in _message(lambda: run.validate(run.TrainConfig(plant=bare, spread_sigmas=1.0)))
    wide = _message(lambda: run.validate(run.TrainConfig(plant=path, spread_sigmas=12.0)))
    assert wide.startswith("spread_sigmas: got 12.0; expected less than 11.55") and "D_m" in wide, wide
    run.validate(run.TrainConfig(plant=path, spread_sigmas=11.0))
    runs = api.runs(grid={"param_spread": [0.0, 0.1]})
    assert "grid over param_spread" in _message(lambda: run.validate_runs(run.TrainConfig(plant=path,
                                                                                          spread_sigmas=1.0), runs))
    assert "spread_sigmas" in _message(lambda: evaluate.draw_conditions(evaluate.EvalConfig(spread_sigmas=1.0)))
    with pytest.raises(SystemExit) as exc:
        cli.train_main(["--plant", bare, "--spread-sigmas", "1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and err[0].startswith("error: --spread-sigmas: got 1.0;"), err


def _history(cfg):
    return sweep.run(cfg, api.runs(["baseline"], [1e-3], 1), 1, host=QUIET)[1].history


@pytest.mark.slow
def test_a_plant_file_of_aero2s_values_trains_and_evaluates_as_aero2_bit_for_bit_and_another_does_not(tmp_path):
    same = _write(tmp_path / "aero2.json")
    other = _write(tmp_path / "other.json", plant.aero2_plant().replace(K_v=6e-3))
    h = {name: _history(api.config(**SHORT, plant=name)) for name in ("aero2", same, other)}
    np.testing.assert_array_equal(h["aero2"], h[same])
    assert not np.array_equal(h["aero2"][..., 0], h[other][..., 0])
    fl = {"fl": (compensators.zero_compensator, None)}
    res = {name: evaluate.evaluate(evaluate.EvalConfig(runs=2, plant=name, spec=env.EpisodeSpec(duration=6.0)), fl)
           ["fl"]["rmse"] for name in ("aero2", same, other)}
    np.testing.assert_array_equal(res["aero2"], res[same])
    assert not np.array_equal(res["aero2"], res[other])
    # the episodes' plants drawn from rel_std (robust training) change the training; the default does not
    robust = _history(api.config(**SHORT, plant=same, spread_sigmas=1.0))
    assert not np.array_equal(robust[..., 0], h[same][..., 0])


@pytest.mark.slow
def test_resume_evaluate_export_and_online_use_the_recorded_plant_after_the_file_changes(tmp_path, capsys):
    path = _write(tmp_path / "p.json", plant.aero2_plant().replace(K_v=5.5e-3), rel_std=REL_STD)
    cfg, runs = api.config(**SHORT, plant=path, spread_sigmas=1.0), api.runs(["baseline"], [1e-3], 1)
    whole = sweep.run(cfg, runs, 1, tmp_path / "whole", host=QUIET)[1]
    sweep.run(cfg, runs, 1, tmp_path / "r", host=QUIET, max_chunks=1)  # stopped after one of two chunks, saved
    recorded = plant.aero2_plant().replace(K_v=5.5e-3)
    _write(path, plant.aero2_plant().replace(K_v=9e-3), v_max=12.0, rel_std={"I_p": 0.3})  # then the file changes
    lines = []
    session.train(None, None, tmp_path / "r", resume=True, host=QUIET, log=lines.append)
    assert any("plant:" in line and path in line and "recorded" in line for line in lines), lines
    np.testing.assert_array_equal(rundir.read_history(tmp_path / "r")["return"], whole.history[..., 0])
    # evaluate --checkpoint: the recorded plant unless --plant is given (then the file as it is now)
    policy = evaluate.checkpoint_policy(tmp_path / "r", 0)
    env_cfg, source = evaluate.environment(evaluate.EvalConfig(), policy.config, set())
    assert env.build(env_cfg).plant == recorded and env.build(env_cfg).v_max == 24.0
    assert source["plant"] == {"value": path, "from": "checkpoint"}
    now, _ = evaluate.environment(evaluate.EvalConfig(plant=path), policy.config, {"plant"})
    assert env.build(now).plant.K_v == 9e-3 and env.build(now).v_max == 12.0
    # export: trained_on holds the recorded values (what deploy --sim simulates), plant_file the record
    assert cli.export_main(["--checkpoint", str(tmp_path / "r"), "--out", str(tmp_path / "p.npz")]) == 0
    assert "[export] plant:" in capsys.readouterr().err
    meta = json.loads(str(np.load(tmp_path / "p.npz")["meta"]))
    assert meta["trained_on"] == {"preset": path, **{f: float(getattr(recorded, f)) for f in plantfile.FIELDS}}
    assert meta["plant_file"]["path"] == path and meta["plant_file"]["source"] == {"method": "test"}
    assert meta["plant_file"]["rel_std"] == REL_STD and meta["v_max"] == 24.0
    # online learning simulates the run's recorded plant
    sim = online.sim_plant(types.SimpleNamespace(own=policy.config), 0.0, 1)
    assert sim == {f: float(getattr(recorded, f)) for f in plantfile.FIELDS}
    assert export.document(policy.config, policy.params, {})[0]["trained_on"]["K_v"] == 5.5e-3
