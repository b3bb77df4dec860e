"""A configuration file that describes runs: everything a training command line can say, as data
(`--config FILE|DIR`, and what `--print-config` prints).

A document (aerojax.configio reads JSON, or TOML for a file ending in .toml) holds
- the training configuration: its "train" table, or TrainConfig's fields at the top level;
- the runs, in one of two forms:
  - generated as the flags generate them: `algos` (or `algo`), `lrs` (or `lr`), `seeds`, `seed` (the
    first seed), `grid` and `sample` (their flags' items, e.g. grid = ["gamma=0.9,0.99",
    "hidden=32x32,64x64"]); what `--print-config` writes;
  - listed: `runs` ([{algo, lr, seed, NAME...}], config.json's and programs.json's records) and
    `programs` (the compile-time values of each program of a grid, programs.json's);
- the host: `host` (HostConfig's fields), and config.json's `devices` and `checkpoint_every`.
A run directory's config.json is such a document, and so is the top of a grid over compile-time
values (programs.json with the first program's config.json): `--config DIR` trains that run again,
all of it. Flags override the file: a training or host flag replaces its value; a run flag (--algo,
--lr, --seeds, --seed, --grid, --sample) replaces the generated value it names, the listed runs
read as the generators that produce them (a list that is no full factorial takes no run flag).
"""

from __future__ import annotations

import dataclasses
import itertools
import pathlib

from aerojax import configio, fields, grid, rundir, run, sweep
from aerojax.cli.flags import UsageError, die, flag_error

GENERATORS = ("algos", "lrs", "seeds", "seed", "grid", "sample")
"""The keys of the runs in the generated form, each a run flag's value (with aliases algo, lr)."""
_ALIASES = {"algo": "algos", "lr": "lrs"}


@dataclasses.dataclass(frozen=True)
class Document:
    """A configuration file read: its TrainConfig, its runs as generators (GENERATORS -> the
    flag's value; None where the file lists runs that are no factorial), the runs and programs it
    lists (None where it generates them) and its HostConfig fields (name -> value)."""

    cfg: run.TrainConfig
    generators: dict | None
    runs: list[dict] | None
    programs: list[dict] | None
    host: dict


def _fail(given: str, what: str):
    die(UsageError("--config", given, what))


def _programs_document(top: pathlib.Path) -> dict:
    """The top of a grid over compile-time values as one document (its first program's
    config.json, the runs and programs of programs.json)."""
    programs, runs = rundir.read_programs(top)
    doc = configio.read_document(top / grid.program_dir(programs[0]))
    return {**doc, "runs": runs, "programs": programs}


def read(path: str) -> Document:
    """The document at `path` (module docstring); a bad file ends the program with one line."""
    try:
        top = pathlib.Path(path)
        data = _programs_document(top) if top.is_dir() and rundir.is_programs_dir(top) else configio.read_document(path)
        cfg = configio.from_document(run.TrainConfig, data, path)
    except (ValueError, KeyError, IndexError, OSError) as err:
        die(flag_error(err))
    unknown = set(data) - {"train", *configio.RUN_KEYS} if isinstance(data.get("train"), dict) else set()
    if unknown:
        _fail(path, f"a train table and the keys of runs and host (unknown: {', '.join(sorted(unknown))})")
    gens = {_ALIASES.get(k, k): data[k] for k in (*GENERATORS, *_ALIASES) if k in data}
    if "runs" in data and gens:
        _fail(path, f"either the runs listed (runs) or generated ({', '.join(sorted(gens))}), not both")
    for key in ("algos", "lrs", "grid", "sample"):
        if key in gens and not isinstance(gens[key], list):
            gens[key] = [gens[key]]
    host = dict(data.get("host") or {})
    host.update({k: data[k] for k in ("devices", "checkpoint_every") if k in data})
    names = {f.name for f in dataclasses.fields(sweep.HostConfig)}
    if set(host) - names:
        _fail(path, f"host fields of {', '.join(sorted(names))} (unknown: {', '.join(sorted(set(host) - names))})")
    runs, programs = data.get("runs"), data.get("programs")
    if runs is not None and (not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs)):
        _fail(path, "runs as a list of tables {algo, lr, seed, NAME...}")
    if runs is not None:
        try:
            runs = [run.Run.from_dict(r).to_dict() for r in runs]
        except (KeyError, TypeError, ValueError) as err:
            _fail(path, f"runs as a list of tables {{algo, lr, seed, NAME...}} ({err})")
        gens = as_generators(runs, programs)
    return Document(cfg, gens, runs, programs, host)


def _unique(values) -> list:
    out = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def _items(values: dict[str, list]) -> list[str]:
    return [f"{name}={','.join(str(grid.file_text(v)) for v in vs)}" for name, vs in values.items()]


def as_generators(runs: list[dict], programs: list[dict] | None) -> dict | None:
    """The generators (algos, lrs, seeds, seed, grid) that produce exactly `runs` and `programs`
    (grid.grid's order; the programs' factorial), None where none do."""
    if not runs:
        return None
    hyper = _unique(k for r in runs for k in r if k not in ("algo", "lr", "seed"))
    seeds = sorted({r["seed"] for r in runs})
    if seeds != list(range(seeds[0], seeds[0] + len(seeds))):
        return None
    algos, lrs = _unique(r["algo"] for r in runs), _unique(r["lr"] for r in runs)

    def ordered(records: list[dict], names: list[str], produces) -> dict | None:
        """The values per name, the names in the order the grid gave them (a record may hold them
        in another), where `produces` finds them; else None."""
        for order in itertools.permutations(names):
            values = {k: _unique(r.get(k) for r in records) for k in order}
            if produces(values):
                return values
        return None

    traced = ordered(runs, hyper, lambda v: grid.grid(algos, lrs, len(seeds), seeds[0],
                                                      grid.factorial(v) if v else None) == runs)
    static = ordered(programs, _unique(k for p in programs for k in p),
                     lambda v: grid.factorial(v, cast=None) == programs) if programs else {}
    if traced is None or static is None:
        return None
    items = _items(traced) + _items(static)
    return {"algos": algos, "lrs": lrs, "seeds": len(seeds), "seed": seeds[0], **({"grid": items} if items else {})}


def flag_defaults(doc: Document, dests: dict[str, str]) -> dict:
    """argparse defaults from a document: its generators under the command's run-flag dests
    (`dests`: generator key -> dest) and its host fields under host__NAME."""
    out = {f"host__{k}": v for k, v in doc.host.items()}
    for key, value in (doc.generators or {}).items():
        if key in dests:
            out[dests[key]] = value
    return out


def document(cfg: run.TrainConfig, gens: dict | None, runs: list[dict], programs: list[dict] | None,
             host: sweep.HostConfig) -> dict:
    """What --print-config prints: the configuration, the runs (generated where flags or the file
    generate them, listed otherwise) and the host settings; `--config` reads it back."""
    doc = {"train": configio.to_dict(cfg)}
    if gens is not None:
        doc.update({k: v for k, v in gens.items() if v is not None})
    else:
        doc["runs"] = [run.Run.from_dict(r).to_dict() for r in runs]
        if programs:
            doc["programs"] = [{k: configio.jsonable(v) for k, v in p.items()} for p in programs]
    doc["host"] = configio.to_dict(host)
    return doc


def preset_note(name: str, base: run.TrainConfig, given: set[str], extra: dict, why: str) -> str | None:
    """The line that says which values a preset supplied: its fields that differ from TrainConfig's
    defaults and were not given as flags (`given`: the dests), and `extra` (lr: the algorithm's)."""
    default = run.TrainConfig()
    supplied = [f"{path} {grid.value_text(fields.get(base, path))}" for path, _ in fields.documented(run.TrainConfig)
                if fields.get(base, path) != fields.get(default, path)
                and "train__" + path.replace(".", "__") not in given]
    supplied += [f"{k} {grid.value_text(v)}" for k, v in extra.items()]
    if not supplied:
        return None
    return f"[config] the {name} preset ({why}) supplies {', '.join(supplied)}; a flag or --config overrides"
