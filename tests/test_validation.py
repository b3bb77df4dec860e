"""Config values are checked by the library, not only by the command line: a config dataclass
built with a value outside a field's domain raises ValueError with the one-line
`NAME: got VALUE; expected WHAT` (aerojax.fields.check / fields.validated), and the checks across
fields (run.validate) name the field they blame. No training, no compilation."""

import ast
import dataclasses
import importlib

import jax.numpy as jnp
import numpy as np
import pytest

from aerojax import cli, distributed, env, evaluate, fields, networks, sensors, stopping, sweep, train
from aerojax import run as run_mod

run = importlib.import_module("aerojax.run")


def _message(build) -> str:
    with pytest.raises(ValueError) as exc:
        build()
    return str(exc.value)


def test_a_bad_value_raises_the_one_line_message():
    assert _message(lambda: run_mod.TrainConfig(gamma=1.5)) == "gamma: got 1.5; expected a finite float in [0, 1]"
    assert _message(lambda: run_mod.TrainConfig(episodes=-3)) == "episodes: got -3; expected an int >= 1"
    assert _message(lambda: run_mod.TrainConfig(chunk=0)) == "chunk: got 0; expected an int >= 1"
    assert (_message(lambda: run_mod.TrainConfig(stop_return="x"))
            == "stop_return: got 'x'; expected one of discounted, undiscounted, eval")


def test_nested_configs_are_checked_when_built():
    assert _message(lambda: stopping.StopRule(window=0)) == "window: got 0; expected an int >= 1"
    assert _message(lambda: networks.NetConfig(hidden=(64, 0))) == "hidden: got 0; expected an int >= 1"
    assert _message(lambda: env.EpisodeSpec(control_dt=0.0)) == "control_dt: got 0.0; expected a finite float > 0"
    assert _message(lambda: evaluate.EvalConfig(runs=0)) == "runs: got 0; expected an int >= 1"
    assert _message(lambda: sensors.SensorModel(rate="x")) == "rate: got 'x'; expected one of measured, difference"
    assert _message(lambda: sweep.HostConfig(group=0)) == "group: got 0; expected an int >= 1"
    assert _message(lambda: distributed.ProcessConfig(process_id=-1)) == "process_id: got -1; expected an int >= 0"
    # through dataclasses.replace and the dotted-path setter too
    assert _message(lambda: dataclasses.replace(run_mod.TrainConfig(), gamma=2.0)).startswith("gamma: got 2.0;")
    assert _message(lambda: fields.replace(run_mod.TrainConfig(), "stop.patience", 0)).startswith("patience: got 0;")


def test_non_finite_and_non_numbers_are_rejected():
    assert _message(lambda: run_mod.TrainConfig(gamma=float("nan"))) == "gamma: got nan; expected a finite float in [0, 1]"
    assert _message(lambda: run_mod.TrainConfig(lam=float("inf"))).startswith("lam: got inf;")
    assert _message(lambda: run_mod.TrainConfig(gamma="0.5")).startswith("gamma: got '0.5';")
    assert _message(lambda: run_mod.TrainConfig(gamma=None)).startswith("gamma: got None;")
    assert _message(lambda: run_mod.TrainConfig(gamma=np.array(0.5))).startswith("gamma: got array(0.5);")
    assert _message(lambda: run_mod.TrainConfig(episodes=10.0)) == "episodes: got 10.0; expected an int >= 1"
    assert _message(lambda: run_mod.TrainConfig(episodes=True)) == "episodes: got True; expected an int >= 1"
    assert (_message(lambda: run_mod.TrainConfig(plant=1))
            == "plant: got 1; expected one of paper, aero2, or a file PATH.json")


def test_tuple_and_bool_fields():
    assert (_message(lambda: networks.NetConfig(hidden=()))
            == "hidden: got (); expected a non-empty tuple, each an int >= 1")
    assert (_message(lambda: networks.NetConfig(hidden=64))
            == "hidden: got 64; expected a non-empty tuple, each an int >= 1")
    assert (_message(lambda: networks.NetConfig(obs_scale=(1.0, 2.0)))
            == "obs_scale: got (1.0, 2.0); expected a tuple of 4 values, each a finite float > 0")
    assert (_message(lambda: networks.NetConfig(obs_scale=(1.0, 1.0, -1.0, 1.0)))
            == "obs_scale: got -1.0; expected a finite float > 0")
    assert _message(lambda: networks.NetConfig(critic_time=1)) == "critic_time: got 1; expected a bool"
    assert _message(lambda: sweep.HostConfig(progress="no")) == "progress: got 'no'; expected a bool"
    assert networks.NetConfig(hidden=[32, 16]).hidden == (32, 16)  # a list is stored as the tuple (hashable)


def test_valid_configs_are_accepted():
    for cls in (run_mod.TrainConfig, stopping.StopRule, networks.NetConfig, env.EpisodeSpec, evaluate.EvalConfig,
                sensors.SensorModel, sweep.HostConfig, distributed.ProcessConfig):
        fields.check(cls())
    cfg = run_mod.TrainConfig(lam=3)  # an int where a float is expected
    assert cfg.lam == 3
    run_mod.TrainConfig(episodes=4, chunk=2, eval_every=0, stop_return="discounted")
    run_mod.TrainConfig(v_max=None, gamma=0, gae_beta=1)
    evaluate.EvalConfig(alpha0=None, omega0=0.5)
    sweep.HostConfig(devices=None, group=None, tensorboard=None)
    stopping.StopRule(1, 1)
    assert stopping.PAPER == stopping.StopRule(400, 400, 500.0, "absolute")


def test_numpy_scalars_count_by_value():
    cfg = run_mod.TrainConfig(gamma=np.float32(0.5), episodes=np.int64(10), lam=np.int32(3))
    assert cfg == run_mod.TrainConfig(gamma=0.5, episodes=10, lam=3)
    assert type(cfg.episodes) is int and type(cfg.gamma) is float and type(cfg.lam) is int
    hash(cfg)
    assert _message(lambda: networks.NetConfig(hidden=np.array([32, 16]))).startswith("hidden: got array(")
    assert type(networks.NetConfig(hidden=(np.int64(8),)).hidden[0]) is int
    assert sensors.SensorModel(enabled=np.bool_(True)).enabled is True
    assert _message(lambda: run_mod.TrainConfig(gamma=np.float64(1.5))) == "gamma: got 1.5; expected a finite float in [0, 1]"
    assert _message(lambda: run_mod.TrainConfig(episodes=np.int64(0))) == "episodes: got 0; expected an int >= 1"
    assert _message(lambda: run_mod.TrainConfig(episodes=np.float64(3.0))) == "episodes: got 3.0; expected an int >= 1"


def test_jax_arrays_are_not_numbers():
    """A static configuration never holds a tracer (a run's traced values travel in run.Hyper)."""
    with pytest.raises(ValueError, match="^gamma: got "):
        run_mod.TrainConfig(gamma=jnp.asarray(0.5))


def test_checks_across_fields_name_the_field():
    # not at construction: a config may be built in steps
    cfg = run_mod.TrainConfig(episodes=1000, chunk=100, eval_every=150)
    assert _message(lambda: run.validate(cfg)) == "eval_every: got 150; expected a multiple of chunk (100), or 0"
    cfg = run_mod.TrainConfig(eval_every=0)
    assert (_message(lambda: run.validate(cfg))
            == "eval_every: got 0; expected a positive number of episodes with stop_return eval")
    cfg = run_mod.TrainConfig(eval_every=200, stop=stopping.StopRule(window=300, patience=400))
    assert (_message(lambda: run.validate(cfg))
            == "window: got 300; expected a multiple of eval_every (200) with stop_return eval")
    cfg = run_mod.TrainConfig(eval_every=200, stop=stopping.StopRule(window=400, patience=500))
    assert (_message(lambda: run.validate(cfg))
            == "patience: got 500; expected a multiple of eval_every (200) with stop_return eval")
    for ok in (run_mod.TrainConfig(), run_mod.TrainConfig(episodes=4, chunk=2, eval_every=0, stop_return="discounted"),
               run_mod.TrainConfig(episodes=100, chunk=30, eval_every=100, stop_return="discounted"),
               run_mod.preset("paper")):
        run.validate(ok)


def _bad(domain: fields.Domain):
    """(a value outside the domain, its command-line text)."""
    if domain.choices is not None:
        return "x", "x"
    if domain.kind is int:
        v = domain.lo - 1 if domain.lo is not None else domain.hi + 1
        return v, str(v)
    v = domain.lo - 1.0 if domain.lo is not None else domain.hi + 1.0 if domain.hi is not None else float("nan")
    return v, repr(v)


def _checked_fields(cls):
    return [(p, f) for p, f in fields.documented(cls)
            if f.metadata.get("domain") is not None and not isinstance(f.default, bool)]


@pytest.mark.parametrize("path,f", [pytest.param(p, f, id=p) for p, f in _checked_fields(run_mod.TrainConfig)])
def test_the_cli_and_the_library_say_the_same(path, f, capsys):
    domain = f.metadata["domain"]
    value, text = _bad(domain)
    n = f.metadata.get("nargs")
    count = n if isinstance(n, int) else 1
    flag = f.metadata.get("flag") or "--" + path.rsplit(".", 1)[-1].replace("_", "-")
    with pytest.raises(SystemExit) as exc:
        cli.train_main([flag, *[text] * count])
    assert exc.value.code == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith(f"error: {flag}: got "), line
    cli_got, cli_expected = line.removeprefix(f"error: {flag}: got ").split("; expected ")
    stored = (value,) * count if isinstance(f.default, tuple) else value
    lib = _message(lambda: fields.replace(run_mod.TrainConfig(), path, stored))
    name = path.rsplit(".", 1)[-1]
    assert lib.startswith(f"{name}: got "), lib
    lib_got, lib_expected = lib.removeprefix(f"{name}: got ").split("; expected ")
    assert lib_expected == cli_expected
    assert lib_got == repr(domain.kind(ast.literal_eval(cli_got)))  # the CLI quotes the text it was given


def _config_classes():
    mods = [run, train, stopping, networks, env, sensors, sweep, evaluate, distributed]
    seen = {}
    for mod in mods:
        for obj in vars(mod).values():
            if (isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == mod.__name__
                    and any(f.metadata.get("domain") is not None for f in dataclasses.fields(obj))):
                seen[obj] = None
    return list(seen)


@pytest.mark.parametrize("cls", _config_classes(), ids=lambda c: c.__qualname__)
def test_every_config_class_with_domains_is_validated(cls):
    cls()
    for f in dataclasses.fields(cls):
        domain = f.metadata.get("domain")
        if domain is None:
            continue
        value, _ = _bad(domain)
        if isinstance(f.default, tuple):
            value = (value,) * len(f.default)
        assert _message(lambda: cls(**{f.name: value})).startswith(f"{f.name}: got ")
