"""The shape of the package: imports flow one way, every flag comes from one config field."""

import ast
import dataclasses
import functools
import pathlib
import subprocess
import sys

import pytest

import aerojax
from aerojax import cli, evaluate, fields, run, stopping, sweep
from aerojax.cli import flags
from aerojax.cli import training as cli_training

ROOT = pathlib.Path(aerojax.__file__).parent
LAZY_ALLOWED = {("aerojax.tblog", "tensorboardX"), ("aerojax.aero2_hil", "quanser")}
"""Function-level imports that must stay lazy: tensorboardX is an optional extra, Quanser's HIL API
(quanser.hardware) is there only where an AERO 2 is."""


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: pathlib.Path, name: str):
    """(imported aerojax module or external top-level name, at function level?) for every import."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []

    def visit(node, nested):
        for child in ast.iter_child_nodes(node):
            inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                out.extend((a.name, inner) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    base = ".".join(package.split(".")[: len(package.split(".")) - child.level + 1] + ([base] if base else []))
                for a in child.names:
                    full = f"{base}.{a.name}"
                    out.append((full if full in MODULES else base, inner))
            visit(child, inner)

    visit(tree, False)
    return out


FILES = {_module_name(p): p for p in ROOT.rglob("*.py")}
MODULES = set(FILES)


def _graph():
    return {m: {i for i, _ in _imports(p, m) if i in MODULES and i != m} for m, p in FILES.items()}


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the directed graph as a path [m, ..., m], or None (depth-first search)."""
    state: dict[str, str] = {}

    def dfs(m, stack):
        state[m] = "open"
        for n in sorted(graph.get(m, ())):
            if state.get(n) == "open":
                return stack[stack.index(n):] + [n]
            if n not in state and (found := dfs(n, stack + [n])):
                return found
        state[m] = "done"
        return None

    for m in sorted(graph):
        if m not in state and (found := dfs(m, [m])):
            return found
    return None


def test_the_import_graph_of_aerojax_has_no_cycle():
    graph = _graph()
    assert len(graph) > 20 and graph["aerojax.sweep"] >= {"aerojax.train", "aerojax.rundir"}
    assert _find_cycle(graph) is None, " -> ".join(_find_cycle(graph))


def test_the_cycle_detector_finds_the_old_cycle(tmp_path):
    """The cycle this issue removed: train -> cli -> sweep -> train (function-level imports)."""
    old = {"aerojax.train": {"aerojax.cli"}, "aerojax.cli": {"aerojax.sweep"}, "aerojax.sweep": {"aerojax.train"},
           "aerojax.plant": set()}
    assert _find_cycle(old) == ["aerojax.cli", "aerojax.sweep", "aerojax.train", "aerojax.cli"]
    src = "def main():\n    from aerojax import cli\n"
    f = tmp_path / "probe.py"
    f.write_text(src)
    assert _imports(f, "aerojax.probe") == [("aerojax.cli", True)]


def test_no_function_level_imports_except_the_lazy_optional_ones():
    lazy = {(m, i.split(".")[0] if not i.startswith("aerojax") else i)
            for m, p in FILES.items() for i, inner in _imports(p, m) if inner}
    assert lazy <= LAZY_ALLOWED, lazy - LAZY_ALLOWED


def _is_cli(m: str) -> bool:
    return m == "aerojax.cli" or m.startswith("aerojax.cli.")


def test_library_modules_never_import_the_entry_points():
    graph = _graph()
    assert {"aerojax.cli", "aerojax.cli.flags", "aerojax.cli.training", "aerojax.cli.evaluation"} <= set(graph)
    for m, deps in graph.items():
        if m.endswith("__main__") or _is_cli(m):
            continue
        assert not any(_is_cli(d) or d.endswith("__main__") for d in deps), (m, deps)
    for cmd in ("train", "sweep", "evaluate", "export"):
        assert graph[f"aerojax.{cmd}.__main__"] == {"aerojax.cli"}
    assert graph["aerojax.__main__"] == set()  # the list of commands imports nothing heavy


def test_only_the_command_lines_parse_flags():
    """The library (grid, session, programs, processes, ...) is called without argparse."""
    parsing = {m for m, p in FILES.items() for i, _ in _imports(p, m) if i == "argparse"}
    assert {m for m in parsing if not _is_cli(m)} <= {"aerojax.launch", "aerojax.deploy"}, parsing


def test_python_m_aerojax_lists_the_commands():
    res = subprocess.run([sys.executable, "-m", "aerojax"], capture_output=True, text=True, timeout=60,
                         cwd=ROOT.parent)
    assert res.returncode == 0, res.stderr
    for cmd in ("train", "sweep", "evaluate", "export", "deploy", "launch", "online"):
        line = next(line for line in res.stdout.splitlines() if line.split()[:1] == [cmd])
        assert f"python -m aerojax.{cmd} --help" in line, line
        assert (ROOT / cmd / "__main__.py").is_file() or (ROOT / f"{cmd}.py").is_file()


MAX_LINES = 400


def test_no_module_is_longer_than_400_lines():
    long = {m: n for m, p in FILES.items() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, long


def test_data_flows_one_way_through_the_core():
    graph = _graph()
    order = ["aerojax.plant", "aerojax.controller", "aerojax.env", "aerojax.rollout", "aerojax.returns",
             "aerojax.losses", "aerojax.train", "aerojax.sweep", "aerojax.evaluate"]
    for i, m in enumerate(order):
        later = set(order[i + 1:])
        assert not graph[m] & later, (m, graph[m] & later)


def _documented_defaults(cls):
    return {p: f.default for p, f in fields.documented(cls)}


@pytest.mark.parametrize("main_parser", ["train", "sweep"])
def test_every_training_flag_defaults_to_its_config_field(main_parser):
    p = cli_training.training_parser("x", "x", "runs/x")
    args = p.parse_args([])
    assert flags.config_from_args(run.TrainConfig, args, "train") == run.TrainConfig()
    assert flags.config_from_args(sweep.HostConfig, args, "host") == sweep.HostConfig()
    actions = {a.dest: a for a in p._actions}
    for path, default in _documented_defaults(run.TrainConfig).items():
        assert actions["train__" + path.replace(".", "__")].default == default


def test_flags_set_nested_fields():
    args = cli_training.training_parser("x", "x", "runs/x").parse_args(
        ["--window", "30", "--gamma", "0.9", "--hidden", "32", "16", "--duration", "20", "--no-progress"])
    cfg = flags.config_from_args(run.TrainConfig, args, "train")
    assert cfg.stop == stopping.StopRule(window=30) and cfg.gamma == 0.9 and cfg.net.hidden == (32, 16)
    assert cfg.spec.duration == 20.0 and not flags.config_from_args(sweep.HostConfig, args, "host").progress


def test_evaluate_flags_default_to_eval_config():
    p = flags.Parser()
    flags.add_config_flags(p, evaluate.EvalConfig, "eval")
    assert flags.config_from_args(evaluate.EvalConfig, p.parse_args([]), "eval") == evaluate.EvalConfig()


def test_lam_and_steady_after_are_defined_once():
    from aerojax import controller, metrics
    assert run.TrainConfig().lam == controller.Controller(nominal=None).lam == controller.LAM
    assert run.TrainConfig().steady_after == evaluate.EvalConfig().steady_after == metrics.STEADY_AFTER


@pytest.mark.parametrize("args,line", [
    (["--gamma", "1.5"], "error: --gamma: got '1.5'; expected a finite float in [0, 1]"),
    (["--lr", "nan"], "error: --lr: got 'nan'; expected a finite float > 0"),
    (["--episodes", "2.5"], "error: --episodes: got '2.5'; expected an int >= 1"),
    (["--ref-spread", "1"], "error: --ref-spread: got '1'; expected a finite float in [0, 1)"),
])
def test_number_errors_say_once_what_is_expected(args, line, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        cli.train_main([*args, "--out", str(tmp_path)])
    assert exc.value.code == 2 and capsys.readouterr().err.strip() == line


def test_evaluate_number_error_wording(capsys, tmp_path):
    with pytest.raises(SystemExit):
        cli.evaluate_main(["--alpha0", "abc", "--out", str(tmp_path)])
    assert capsys.readouterr().err.strip() == "error: --alpha0: got 'abc'; expected a finite float"


def test_domains_describe_and_check():
    assert fields.UNIT.contains(1.0) and not fields.UNIT.contains(1.01) and not fields.UNIT.contains(float("nan"))
    assert not fields.POSITIVE_INT.contains(0) and not fields.POSITIVE_INT.contains(True)
    assert fields.FRACTION.describe() == "a finite float in [0, 1)"
    assert dataclasses.is_dataclass(run.TrainConfig)


@pytest.mark.slow
def test_console_scripts_are_the_command_lines():
    """pyproject.toml's scripts name the functions `python -m aerojax.NAME` runs, and every
    pinned version of constraints.txt lies within pyproject.toml's range."""
    import importlib
    import tomllib

    root = ROOT.parent
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    scripts = project["scripts"]
    assert {"aerojax", "aerojax-train", "aerojax-sweep", "aerojax-evaluate", "aerojax-export", "aerojax-deploy",
            "aerojax-launch"} <= set(scripts)
    for target in scripts.values():
        module, _, name = target.partition(":")
        assert callable(getattr(importlib.import_module(module), name)), target
    pins = dict(line.split("==") for line in (root / "constraints.txt").read_text().splitlines()
                if line and not line.startswith("#"))
    reqs = project["dependencies"] + [r for extra in project["optional-dependencies"].values() for r in extra]
    for req in reqs:
        name, _, spec = req.partition(">=")
        lo, _, hi = spec.partition(",<")
        version = tuple(int(x) for x in pins[name].split("."))
        assert version >= tuple(int(x) for x in lo.split(".")), req
        assert not hi or version < tuple(int(x) for x in hi.split(".")), req
    # installed by pip (make install), the scripts exist and run
    import importlib.metadata
    import subprocess
    import sys

    installed = {e.name for e in importlib.metadata.entry_points(group="console_scripts")}
    if "aerojax-train" in installed:
        exe = pathlib.Path(sys.executable).parent / "aerojax-train"
        res = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0 and "--episodes" in res.stdout


def _parser_of(main, argv=("--help",)):
    """The argparse parser a command line builds (captured when it parses)."""
    import argparse
    from unittest import mock

    seen = []

    def spy(self, *a, **k):
        seen.append(self)
        raise SystemExit(0)

    with mock.patch.object(argparse.ArgumentParser, "parse_known_args", spy), pytest.raises(SystemExit):
        main(list(argv))
    return seen[0]


@pytest.mark.parametrize("main", [cli.train_main, cli.sweep_main, cli.evaluate_main])
def test_every_default_is_written_one_way(main):
    """At most one default note per flag, at its end: (default: X), (default: X, as the paper) or
    (default: X; paper: Y); the paper's value never elsewhere."""
    import re

    note = re.compile(r"\(default: (?:[^;()]|\([^()]*\))+(?:; paper: [^()]+| as the paper)?\)$")
    for a in _parser_of(main)._actions:
        h = a.help or ""
        assert h.count("(default") <= 1 and h.count("paper:") <= 1, (a.dest, h)
        if "(default" in h:
            assert note.search(h), (a.dest, h)
            assert "paper:" not in h[:h.index("(default")], (a.dest, h)
        assert "(paper:" not in h, (a.dest, h)
    assert flags.with_default("gain, 1/s (paper: 3)", 3.0) == "gain, 1/s (default: 3, as the paper)"
    assert flags.with_default("W (default 2000; paper: 400)") == "W (default: 2000; paper: 400)"
    assert flags.with_default("episodes per call", 100) == "episodes per call (default: 100)"


@pytest.mark.parametrize("main", [cli.train_main, cli.sweep_main])
def test_training_help_is_in_sections(main):
    p = _parser_of(main)
    groups = [g for g in p._action_groups if g.title in flags.GROUPS]
    assert [g.title for g in groups] == list(flags.GROUPS)
    placed = {a.dest for g in groups for a in g._group_actions}
    assert {a.dest for a in p._actions} - placed == {"help", "version"}  # argparse's own two, as every tool has
    section = {a.option_strings[0]: g.title for g in groups for a in g._group_actions}
    assert section["--lam"] == "episode" and section["--window"] == "stopping" and section["--hidden"] == "network"
    assert section["--gamma"] == "algorithm" and section["--eval-every"] == "evaluation"
    assert section["--tensorboard"] == "output" and section["--num-processes"] == "multi-process"


def test_the_citation_file_names_the_paper_and_the_software():
    yaml = pytest.importorskip("yaml")  # PyYAML comes with flax
    doc = yaml.safe_load((ROOT.parent / "CITATION.cff").read_text())
    assert doc["cff-version"] == "1.2.0" and doc["type"] == "software" and doc["version"] == aerojax.__version__
    paper = doc["preferred-citation"]
    assert paper["title"] == "Learning-based control of a single-DOF Aero system"
    assert [a["family-names"] for a in paper["authors"]] == ["da Silva Lima", "Bessa"]
    readme = (ROOT.parent / "README.md").read_text()
    assert "Gabriel da Silva Lima and Wallace Moreira Bessa" in readme and len(readme.splitlines()) <= 200


@functools.lru_cache(maxsize=None)
def _defined_and_imported(path: pathlib.Path):
    """(names a module defines itself, names it only imports or re-binds from another module) at its
    top level (each file parsed once per test run: the re-export check asks for every attribute use)."""
    tree = ast.parse(path.read_text())
    defined, imported, modules = set(), set(), set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("aerojax"):
            imported.update(a.asname or a.name for a in node.names)  # names from aerojax: modules or not
            modules.update(a.asname or a.name for a in node.names)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]
            value = node.value
            values = value.elts if isinstance(value, ast.Tuple) else [value]
            rebinding = value is not None and all(isinstance(v, ast.Attribute) and isinstance(v.value, ast.Name)
                                                  and v.value.id in modules for v in values)
            (imported if rebinding else defined).update(names)
    return frozenset(defined), frozenset(imported - defined)


FRONT_DOORS = {"aerojax.api", "aerojax.cli"}
"""Namespaces that gather names from their homes on purpose: the library's front door, and the
command lines' entry points (each `python -m aerojax.X` calls cli.X_main)."""


def _uses_through_reexports(path: pathlib.Path, name: str | None = None):
    """(alias.name, home module) for every attribute use in `path` of a name that the aliased aerojax
    module only imports (a re-export)."""
    tree = ast.parse(path.read_text())
    alias = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for a in node.names:
                if f"{node.module}.{a.name}" in MODULES:
                    alias[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES and a.asname:
                    alias[a.asname] = a.name
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in alias:
            mod = alias[node.value.id]
            if mod in FRONT_DOORS or mod == name:
                continue
            _, only_imported = _defined_and_imported(FILES[mod])
            if node.attr in only_imported and f"{mod}.{node.attr}" not in MODULES:
                bad.append((f"{node.value.id}.{node.attr}", mod))
    return bad


def _python_files():
    top = ROOT.parent
    return [p for d in ("aerojax", "tests", "benchmarks", "experiments") for p in (top / d).rglob("*.py")]


def test_every_name_is_used_from_its_home():
    """No re-export shims: `mod.NAME` is used only where mod defines NAME itself (api and cli,
    the front doors, gather names on purpose)."""
    bad = {str(p.relative_to(ROOT.parent)): b for p in _python_files()
           if (b := _uses_through_reexports(p, _module_name(p) if p.is_relative_to(ROOT) else None))}
    assert not bad, bad


def test_the_reexport_detector_finds_a_shim(tmp_path):
    f = tmp_path / "user.py"
    f.write_text("from aerojax import sweep\nsweep.Packed\nsweep.HostConfig\n")
    found = _uses_through_reexports(f)
    assert ("sweep.HostConfig", "aerojax.sweep") not in found
    defined, imported = _defined_and_imported(FILES["aerojax.sweep"])
    assert "HostConfig" in defined and "Packed" in imported
    assert found == [("sweep.Packed", "aerojax.sweep")]


def _imports_of_file(path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.update({node.module} | {f"{node.module}.{a.name}" for a in node.names})
    return out


def test_experiments_and_benchmarks_call_the_api_not_the_command_lines():
    """Studies and benchmarks go through aerojax.api: none imports aerojax.cli (nor runs its mains)."""
    top = ROOT.parent
    offenders = {}
    for d in ("experiments", "benchmarks"):
        for p in (top / d).rglob("*.py"):
            text = p.read_text()
            cli = {m for m in _imports_of_file(p) if m == "aerojax.cli" or m.startswith("aerojax.cli.")}
            if cli or "cli.train_main" in text or "cli.sweep_main" in text:
                offenders[str(p.relative_to(top))] = sorted(cli)
    assert not offenders, offenders


LAYERS = {
    "core": ["trig", "fields", "atomic", "configio", "metrics", "returns", "losses", "plant", "disturbance",
             "reference", "sensors", "controller", "networks", "stopping", "replay", "stability", "transients",
             "curves", "plots", "progress", "checkpoint", "npmodel", "stopsignals", "aero2_hil", "deploy", "feasibility",
             "margins", "plantfile", "provenance"],
    "environment": ["env", "episodes", "rollout", "gym_env", "gymnax_env", "baselines", "retune", "compensators",
                    "memory"],
    "run description": ["run", "grid"],
    "learners": ["learners", "learners.base", "learners.pg", "learners.sac"],
    "engine": ["callbacks", "train", "schedule", "reuse", "tblog", "rundir", "rundir.tables", "rundir.fresh",
               "rundir.lock", "calibrate", "sweep", "sweep.interrupt", "session", "programs", "processes",
               "distributed", "evaluate", "export", "online", "identify", "identify.logs", "identify.fit",
               "identify.excite", "identify.figure"],
    "api": ["api"],
    "cli": ["cli", "cli.flags", "cli.printing", "cli.training", "cli.runfile", "cli.evaluation", "cli.online", "launch",
            "__main__", "train.__main__", "sweep.__main__", "evaluate.__main__", "export.__main__", "online.__main__",
            "identify.__main__"],
}
"""The package's layers, lowest first: each module imports only from its own layer or those below
(docs/layout.md). The run description imports no learner; the entry points' `__main__` stubs sit in
their packages (python -m aerojax.train) but are command lines."""
MAX_LAYERS = 7
MAX_FLOORS = 17
"""The longest chain of imports in the package (measured: 17 before and after the front door; a
new module on top of the engine must not make it longer)."""


def _layer_of() -> dict[str, int]:
    return {f"aerojax.{m}" if m != "aerojax" else m: i for i, (_, ms) in enumerate(LAYERS.items()) for m in ms}


def test_every_module_has_a_layer_and_imports_run_down():
    layer = _layer_of()
    layer["aerojax"] = 0
    graph = _graph()
    assert set(graph) - set(layer) == set(), f"modules without a layer in LAYERS: {sorted(set(graph) - set(layer))}"
    up = [(m, d) for m, deps in graph.items() for d in deps if layer[d] > layer[m]]
    assert not up, up
    assert len(LAYERS) <= MAX_LAYERS
    run_deps = graph["aerojax.run"] | graph["aerojax.grid"]
    assert not any(d.startswith("aerojax.learners") for d in run_deps), run_deps


def test_the_longest_import_chain_does_not_grow():
    graph = _graph()
    depth: dict[str, int] = {}

    def floors(m):
        if m not in depth:
            depth[m] = 1 + max((floors(d) for d in graph[m]), default=0)
        return depth[m]

    assert max(floors(m) for m in graph) <= MAX_FLOORS
