"""Learning online in the real-time loop (aerojax/online): the compensator's error falls episode
after episode on a plant the run was not trained on; the safety envelope stays in force."""

import json

import numpy as np
import pytest

from aerojax import cli, deploy, online

pytestmark = pytest.mark.slow  # every test needs a training: the shared sac_run or pg_run (tests/trainings.py)


def test_the_error_falls_episode_after_episode_on_a_perturbed_plant(sac_run, tmp_path):
    ol = online.from_checkpoint(sac_run)
    true = online.sim_plant(ol, 0.2, 1)
    nominal = online.sim_plant(ol, 0.0, 1)
    assert any(abs(true[k] / nominal[k] - 1) > 0.05 for k in ("I_p", "M_b", "D_m", "K_v", "D_t"))
    report = online.learn_online(ol, true, 8, 60.0, tmp_path / "o", fast=True, say=lambda s: None)
    eps = report["episodes"]
    acting = np.array([r["acting_steady_rmse"] for r in eps[1:]])
    assert len(acting) == 8 and all(r["stopped"] == "done" and r["fallback"] is None for r in eps[1:])
    # measured (Intel Xeon): 0.0205, 0.0219, 0.0184, 0.0186, 0.0180, 0.0150, 0.0139, 0.0111 rad
    assert acting[-2:].mean() <= 0.75 * acting[:2].mean(), acting
    slope = np.polyfit(np.arange(8), np.log(acting), 1)[0]
    assert slope < 0, acting
    det = [r["deterministic_steady_rmse"] for r in eps]
    assert min(det[-3:]) < det[0] < report["fl_deterministic_steady_rmse"], det
    assert eps[-1]["transitions"] == eps[-1]["update_rounds"] == 8 * 599  # a round per transition (599 an episode)
    files = {p.name for p in (tmp_path / "o").iterdir()}
    assert {"policy.npz", "online.json", "log.npz", "online.png"} <= files
    saved = deploy.load(tmp_path / "o" / "policy.npz")  # the learned mean, for aerojax.deploy
    assert saved.meta["source"]["online_update_rounds"] == 8 * 599
    assert json.loads((tmp_path / "o" / "online.json").read_text())["episodes"][-1]["episode"] == 8


def _broken(ol, value):
    last = f"layer_{len(ol.own.net.hidden)}"
    actor = ol.lr.params["actor"]
    actor = {**actor, last: {**actor[last], "bias": actor[last]["bias"] + value}}
    ol.lr = ol.lr.replace(params={**ol.lr.params, "actor": actor})
    return ol


def test_a_non_finite_action_falls_back_to_fl_alone_and_stops_learning(sac_run):
    ol = _broken(online.from_checkpoint(sac_run), float("nan"))
    clock = online.VirtualClock()
    res = deploy.run_loop(ol, deploy.SimulatedPlant(online.sim_plant(ol, 0.0, 1), (0.6, 0.0), clock=clock), 3.0,
                          clock=clock, sleep=clock.sleep)
    assert res["stopped"] == "done" and res["periods"] == 30
    assert ol.fallback is not None and "FL alone" in ol.fallback
    assert np.all(res["log"][:, 3] == 0.0) and ol.n == ol.rounds == 0
    fl = deploy.Controller(ol.policy, compensate=False)
    for t, a, ad, _, v, _ in res["log"][:5]:
        assert v == pytest.approx(fl.step(a, ad, t), rel=1e-12)


def test_the_action_stays_within_its_bound_and_the_pitch_limit_stops(sac_run):
    ol = _broken(online.from_checkpoint(sac_run, learn=False), 1e3)  # mu at +10, noise beyond
    clock = online.VirtualClock()
    res = deploy.run_loop(ol, deploy.SimulatedPlant(online.sim_plant(ol, 0.0, 1), (0.6, 0.0), clock=clock), 2.0,
                          clock=clock, sleep=clock.sleep)
    assert np.all(np.abs(res["log"][:, 3]) <= ol.own.net.mean_bound) and np.any(res["log"][:, 3] == 10.0)
    clock = online.VirtualClock()
    res = deploy.run_loop(online.from_checkpoint(sac_run), deploy.SimulatedPlant(online.sim_plant(ol, 0.0, 1),
                                                                                 (1.6, 0.0), clock=clock),
                          2.0, pitch_limit=1.5, clock=clock, sleep=clock.sleep)
    assert res["stopped"] == "pitch limit" and res["periods"] == 0


def test_real_time_updates_are_timed_between_periods(sac_run):
    ol = online.from_checkpoint(sac_run)
    report = online.learn_online(ol, online.sim_plant(ol, 0.2, 1), 1, 1.5, None, fast=False, say=lambda s: None)
    r = report["episodes"][1]
    # a stalled machine may miss periods (a late start skips to the current one, possibly past the
    # last), but none is lost silently
    assert r["periods"] >= 2 and r["periods"] + r["deadline_misses"] >= 15
    assert r["update_ms"]["mean"] > 0 and r["lateness_ms"]["max"] >= 0
    assert ol.n == len(ol.update_s) >= 1


def test_a_policy_gradient_run_is_refused_in_one_line(pg_run, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.online_main(["--checkpoint", str(pg_run), "--sim", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "expected a SAC run directory" in err[0]
    assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit) as exc:
        cli.online_main(["--checkpoint", str(tmp_path), "--sim", "--episodes", "0"])
    assert exc.value.code == 2 and "--episodes: got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.online_main(["--sim"])  # neither --checkpoint nor --resume
    assert exc.value.code == 2 and "--resume DIR instead" in capsys.readouterr().err


def test_an_interrupted_session_resumes_to_the_uninterrupted_one(sac_run, tmp_path):
    quiet = dict(fast=True, say=lambda s: None)
    ol = online.from_checkpoint(sac_run)
    true = online.sim_plant(ol, 0.2, 1)
    whole = online.learn_online(ol, true, 3, 20.0, tmp_path / "whole", **quiet)
    online.learn_online(online.from_checkpoint(sac_run), true, 1, 20.0, tmp_path / "part", **quiet)  # stopped after 1
    again, previous = online.resume(tmp_path / "part")
    assert previous["episodes"][-1]["episode"] == 1 and again.n == 199
    resumed = online.learn_online(again, true, 3, 20.0, tmp_path / "part", previous=previous, **quiet)
    def learned(rows):  # everything but the update times (wall clock even with --fast)
        return [{k: v for k, v in r.items() if k != "update_ms"} for r in rows]
    assert learned(resumed["episodes"]) == learned(whole["episodes"]) and len(whole["episodes"]) == 4
    for name in ("learner.npz", "log.npz"):
        with np.load(tmp_path / "whole" / name) as a, np.load(tmp_path / "part" / name) as b:
            assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)
    with pytest.raises(ValueError, match="expected the directory of a session"):
        online.resume(tmp_path)
