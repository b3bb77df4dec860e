"""The group size (runs per device in one program call): measured once per machine, cached,
overridable, and asked for only when it can matter."""

import json

import pytest

from aerojax import api, calibrate, cli, grid, networks, run, sweep
from trainings import PG, PG_FLAGS

CFG = run.TrainConfig()


def test_the_fastest_candidate_is_cached_and_read_back(tmp_path):
    path = tmp_path / "sub" / "group.json"
    calls = []

    def fake(cfg, devices, log):
        calls.append(devices)
        return {8: 3e-4, 12: 2e-4, 16: 2.5e-4}

    assert calibrate.group_size(CFG, 2, path, fake) == 12
    assert calibrate.group_size(CFG, 2, path, fake) == 12 and calls == [2]  # measured once
    doc = json.loads(path.read_text())
    assert doc[calibrate.machine_key(CFG, 2)]["seconds_per_run_episode"] == {"8": 3e-4, "12": 2e-4, "16": 2.5e-4}
    # another device count or another network shape is another entry
    assert calibrate.group_size(CFG, 1, path, lambda c, d, log: {8: 1.0, 16: 0.5}) == 16
    wide = run.TrainConfig(net=networks.NetConfig(hidden=(128, 128)))
    assert calibrate.machine_key(wide, 2) != calibrate.machine_key(CFG, 2)
    assert len(json.loads(path.read_text())) == 2


@pytest.mark.parametrize("content", ["{not json", "[1, 2]", '{"%s": {"group": "x"}}'])
def test_an_unreadable_cache_is_measured_again(tmp_path, content):
    path = tmp_path / "group.json"
    path.write_text(content.replace("%s", calibrate.machine_key(CFG, 2)))
    logs = []
    assert calibrate.group_size(CFG, 2, path, lambda c, d, log: {24: 1.0, 8: 2.0}, logs.append) == 24
    assert any("unreadable" in m for m in logs)
    assert calibrate.group_size(CFG, 2, path, lambda c, d, log: pytest.fail("measured twice")) == 24


def test_asked_for_only_when_some_algorithm_has_more_runs_per_device_than_the_smallest_candidate():
    assert not calibrate.needed(grid.grid(["baseline", "reinforce"], [1e-3, 1e-4, 1e-5], 5), 2)  # 15 each: 8/device
    assert calibrate.needed(grid.grid(["baseline"], [1e-4], 17), 2)
    assert calibrate.needed(grid.grid(["reinforce"], [1e-4], 9), 1)


@pytest.mark.slow
def test_the_measurement_times_real_programs(capsys):
    """Small candidates so that it stays short: every candidate gets a positive time."""
    lines = []
    table = calibrate.measure(run.TrainConfig(episodes=100), 2, candidates=(1, 2), log=lines.append)
    assert set(table) == {1, 2} and all(0 < v < 1 for v in table.values()) and len(lines) == 2


@pytest.mark.slow
def test_the_flag_overrides_and_a_large_sweep_uses_the_cache(tmp_path, monkeypatch):
    cache = tmp_path / "group.json"
    monkeypatch.setenv("AEROJAX_GROUP_CACHE", str(cache))
    cfg = api.config(**PG)  # the shared trainings' shape: 3 and 2 runs per device are test_train's programs too
    cache.write_text(json.dumps({calibrate.machine_key(cfg, 2): {"group": 3}}))
    seen = []
    real = sweep.run

    def spy(cfg, runs, devices, out, **kw):
        seen.append(kw["host"].group)
        return real(cfg, runs, devices, out, **kw)

    monkeypatch.setattr(sweep, "run", spy)
    api.train(cfg, api.runs(["baseline"], [1e-4], 17), tmp_path / "a", devices=2, progress=False, label="sweep")
    base = [*PG_FLAGS, "--no-progress", "--devices", "2", "--algos", "baseline", "--lrs", "1e-4", "--seeds", "17"]
    assert cli.sweep_main(base + ["--out", str(tmp_path / "b"), "--group", "2"]) == 0  # the flag
    assert seen == [3, 2]
