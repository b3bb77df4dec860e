"""The confirmatory collapse test on fresh seeds (issue 34): experiments/studies.py COLLAPSE_FRESH's
seeds are disjoint from every other study's (computed from the definitions) and shared by both
arms; experiments/collapse.py's analysis on small synthetic training directories; the report's
paired (McNemar) verdict on fresh seeds only, on a synthetic results document and on the
committed results."""

import copy
import dataclasses
import json
import pathlib

import pytest

from experiments import collapse, launch, studies
from experiments.report import collapse as report_collapse
from experiments.report import document

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"


def _every_other_training():
    """Every launch.Training the studies module defines (alone or in a list), the fresh study's arms
    left out: whatever study is added there is checked too."""
    fresh = set(map(id, studies.COLLAPSE_FRESH.values()))
    out = []
    for value in vars(studies).values():
        items = value if isinstance(value, (list, tuple)) else [value]
        out += [t for t in items if isinstance(t, launch.Training) and id(t) not in fresh]
    return out


def test_the_fresh_study_is_disjoint_from_every_other_study_and_paired():
    arms = collapse.fresh_seeds()
    assert set(arms) == {"V(s)", "V(s, t)"}
    first = next(iter(arms.values()))
    assert all(s == first for s in arms.values()) and len(first) >= 40  # the same seeds in both arms
    others = _every_other_training()
    assert {t.name for t in others} >= {"full", "critic_time", "control/collapse_vs", "control/collapse_vst",
                                        "sensitivity"}
    for t in others:
        assert not first & collapse.study_seeds(t), t.name
    assert collapse.other_seeds() == set().union(*(collapse.study_seeds(t) for t in others))
    collapse.check_fresh()


def test_the_fresh_arms_are_the_20_seed_study_on_other_seeds():
    control = {t.name: t for t in studies.CONTROL}
    for (name, arm), old in zip(studies.COLLAPSE_FRESH.items(), ("control/collapse_vs", "control/collapse_vst")):
        assert launch.config(arm) == launch.config(control[old])
        runs = launch.runs(arm)
        assert [r.seed for r in runs] == sorted(collapse.fresh_seeds()[name])
        assert {(r.algo, r.lr) for r in runs} == {("baseline", 1e-3)}


def test_check_fresh_refuses_used_or_unshared_seeds():
    arms = studies.COLLAPSE_FRESH
    with pytest.raises(ValueError, match="other studies use"):
        collapse.check_fresh({k: dataclasses.replace(t, seed0=10) for k, t in arms.items()})
    uneven = {"V(s)": arms["V(s)"], "V(s, t)": dataclasses.replace(arms["V(s, t)"], seeds=39)}
    with pytest.raises(ValueError, match="same seeds"):
        collapse.check_fresh(uneven)


def _small_study():
    return {name: dataclasses.replace(t, seeds=6) for name, t in studies.COLLAPSE_FRESH.items()}


def test_analyse_fresh_on_synthetic_directories(tmp_path, fake_training):
    st = _small_study()
    vs, vst = (tmp_path / t.name for t in st.values())
    fake_training(vs, [True, True, False, True, True, False], seed0=1000, collapse_at=12)
    fake_training(vst, [True, False, False, False, False, False], critic_time=True, seed0=1000, collapse_at=12)
    doc = collapse.analyse_fresh(st, tmp_path, exclude={1000})
    p = doc["paired"]
    assert p["seeds"] == [1001, 1002, 1003, 1004, 1005] and p["excluded"] == [1000]
    assert (p["variants"]["V(s)"]["collapsed"], p["variants"]["V(s, t)"]["collapsed"]) == (3, 0)
    m = p["mcnemar"]
    assert (m["a_only"], m["b_only"], m["both"], m["neither"]) == (3, 0, 0, 2) and m["p"] == pytest.approx(0.25)
    assert p["variants"]["V(s)"]["ci"] == pytest.approx([0.147, 0.947], abs=5e-4)
    assert doc["arms"]["V(s, t)"]["critic_time"] and not doc["arms"]["V(s)"]["critic_time"]
    assert doc["missing"] == [] and doc["seed0"] == 1000
    json.dumps(doc)  # plain JSON
    half = collapse.analyse_fresh(st, tmp_path / "nothing")
    assert half["paired"] is None and len(half["missing"]) == 2
    assert half["exploratory_seeds"] == sorted(collapse.other_seeds())


def _synthetic_fresh(n=40, v_only=9, vt_only=0, both=1, seed0=1000, extra_seed=None):
    """A collapse_fresh.json of n seeds: V(s) collapses alone in v_only, V(s, t) alone in vt_only."""
    flags_v = [k < both + v_only for k in range(n)]
    flags_t = [k < both or both + v_only <= k < both + v_only + vt_only for k in range(n)]
    arms = {}
    for name, fl in (("V(s)", flags_v), ("V(s, t)", flags_t)):
        per = [{"seed": seed0 + k, "collapsed": c, "onset_episode": 6000 if c else None, "fl_eval_rmse": 0.06,
                "final_eval_rmse": 0.9 if c else 0.002} for k, c in enumerate(fl)]
        if extra_seed is not None:
            per.append({"seed": extra_seed, "collapsed": name == "V(s)", "onset_episode": None, "fl_eval_rmse": 0.06,
                        "final_eval_rmse": 0.002})
        arms[name] = {"critic_time": name == "V(s, t)", "per_seed": per}
    return {"seed0": seed0, "arms": arms, "paired": {"placeholder": True}, "exploratory_seeds": [], "missing": []}


def _render_fresh(cf):
    doc = copy.deepcopy(document.load())
    doc["collapse_fresh"] = cf
    return "\n".join(report_collapse.section(doc))


def test_the_report_tests_the_fresh_seeds_only_with_mcnemar():
    text = _render_fresh(_synthetic_fresh())
    part = text.split("### The confirmatory test")[1].split("### Remedies")[0]
    assert "Criterion, fixed before it runs" in part.split("| critic |")[0]  # the criterion precedes the verdict
    assert "| V(s) | 40 | 10 | 0.25 [0.13, 0.41] |" in part and "| V(s, t) | 40 | 1 |" in part
    assert "exact McNemar p = 0.00391: 9 seeds collapse with V(s) only, 0 with V(s, t) only, of 40 shared" in part
    assert "p < 0.05: the critic's input matters: V(s, t) collapses in fewer seeds" in part
    # a seed an earlier study ran (seed 3 of the paper study) is left out of the test, whatever the file says
    text = _render_fresh(_synthetic_fresh(extra_seed=3))
    part = text.split("### The confirmatory test")[1]
    assert "of 40 shared" in part and "seeds an earlier study used (3)" in part
    # no difference: said so, never "matters"
    part = _render_fresh(_synthetic_fresh(v_only=2, vt_only=1)).split("### The confirmatory test")[1]
    assert "p >= 0.05: the test does not show at the 5 % level" in part.split("### Remedies")[0]


def test_the_committed_results_keep_the_collapse_tests_seeds_apart():
    """On the results files: the 20-seed study is tested on the seeds no exploratory run used, and
    the fresh study (collapse_fresh.json once trained, else its definition) on seeds none of them used."""
    doc = document.load()
    explored = report_collapse.exploratory_seeds(doc)
    assert explored == set(range(doc["seeds"]))  # the paper study's seeds 0-4
    s20 = doc["collapse"]["seeds20"]
    used = explored | {p["seed"] for v in s20["variants"].values() for p in v["per_seed"]}
    text = "\n".join(report_collapse.section(doc))
    assert "on the 15 fresh seeds, exact McNemar p = 0.125" in text  # seeds 5-19 of 20
    cf = doc.get("collapse_fresh")
    if cf is None:
        assert "Not run yet. Command: `python -m experiments.collapse --fresh`" in text
        assert "1,600,000 episodes" in text
        fresh = next(iter(collapse.fresh_seeds().values()))
    else:
        fresh = {p["seed"] for a in cf["arms"].values() for p in a["per_seed"]}
    assert fresh and not fresh & used
