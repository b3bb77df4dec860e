"""A plant file (`--plant plant.json`): a pitch-axis plant written by `python -m aerojax.identify`
(or by hand), usable wherever a preset name is (issue 35).

    {"format": "aerojax-plant", "version": 1,
     "plant":      {"I_p": 0.0232, "M_b": 1.07, "D_m": 0.00242, "K_v": 0.005, "D_t": 0.168, "g": 9.81},
     "v_max":      24.0,                                  # the amplifier's limit (V), or null: none
     "fixed":      {"I_p": "datasheet ...", ...},         # the fields NOT identified, and where from
     "identified": {"omega0_sq": {"value": 1.09, "std": 0.01, "unit": "1/s^2"}, "b": {...}, ...},
     "rel_std":    {"D_m": 0.009, "K_v": 0.004},          # 1-sigma relative uncertainty per field
     "source":     {...}}                                 # free-form provenance (log, samples, method)

`plant` holds every PlantParams field in SI units (the simulation uses those alone); `identified`
the lumped terms a fit estimated with their standard deviations (what the data determine: with the
pitch alone, omega0_sq = M_b g D_m / I_p and b = 2 K_v D_t / I_p, plus any term of the fitted
model the simulator does not have, which is then stated there and not simulated); `rel_std` the
relative 1-sigma uncertainty it implies for the PlantParams fields it moves (the others are exact
by assumption). Every bad file gets one line (PlantFileError) naming the file and what to fix.

Where it is used (issue 35): `resolve` is the one place a `--plant` value becomes a plant.Preset
(its PlantParams, its v_max: the default limit, `--v-max` overrides). A configuration with a plant
file holds its `Record` beside the path (TrainConfig.plant_file, EvalConfig.plant_file, through
the `Bound` mixin: read once, when the configuration is built, so a missing or bad file is one
line before anything compiles and nothing reads a file inside a program). config.json records
both, so resume, `evaluate --checkpoint`, export and online learning use the recorded values
whatever the file holds later; when the file at the path now differs (or is gone) they go on with
the recorded values and say so in one line (`changed`): a resumed run must continue the training
it was, bit for bit, and an evaluation of a checkpoint is of the plant it was trained on (give
`--plant PATH` to evaluate on the file as it is now).

`spread_sigmas` k (TrainConfig, EvalConfig; `spread`): the plants of the training episodes (or
evaluation runs) drawn from the file's uncertainty, field f with rel_std r_f multiplied by an
independent U(1 - k sqrt(3) r_f, 1 + k sqrt(3) r_f) factor, the uniform whose standard deviation is
k r_f (bounded, so every drawn plant stays physical; the fields without rel_std, and g, stay
fixed). It goes through plant.perturbed_plant, as `param_spread`'s equal half-width for every
field does, and not together with it.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import pathlib

from aerojax import atomic, plant
from aerojax.fields import NONNEG, param

FORMAT = "aerojax-plant"
VERSION = 1
FIELDS = ("I_p", "M_b", "D_m", "K_v", "D_t", "g")


class PlantFileError(ValueError):
    """A plant file that cannot be used (one line: the file, what is wrong, what to do)."""


@dataclasses.dataclass(frozen=True)
class PlantFile:
    """A loaded plant file: `params` (PlantParams, SI), `v_max` (V or None), `fixed` (field -> where
    its value comes from), `identified` (term -> {"value", "std", "unit", ...}), `rel_std` (field ->
    relative 1-sigma uncertainty), `source` (provenance), `path` (where it was read)."""

    params: plant.PlantParams
    v_max: float | None
    fixed: dict
    identified: dict
    rel_std: dict
    source: dict
    path: str = ""

    def to_dict(self) -> dict:
        """The file's content as plain JSON values (what save writes)."""
        return {"format": FORMAT, "version": VERSION,
                "plant": {f: float(getattr(self.params, f)) for f in FIELDS},
                "v_max": None if self.v_max is None else float(self.v_max), "fixed": dict(self.fixed),
                "identified": dict(self.identified), "rel_std": {k: float(v) for k, v in self.rel_std.items()},
                "source": dict(self.source)}


def is_plant_file(name: str) -> bool:
    """Whether a `--plant` value names a file (ends in .json) rather than a preset."""
    return isinstance(name, str) and name.lower().endswith(".json")


def save(path, pf: PlantFile) -> pathlib.Path:
    """Write `pf` to `path` (atomically); returns the path."""
    out = pathlib.Path(path)
    _check(pf.to_dict(), str(out))
    atomic.write_text(out, json.dumps(pf.to_dict(), indent=1) + "\n")
    return out


def from_dict(doc, where: str = "plant file") -> PlantFile:
    """The PlantFile of a parsed document (PlantFileError, one line, when it is not one)."""
    _check(doc, where)
    p = doc["plant"]
    params = plant.PlantParams(**{f: float(p[f]) for f in FIELDS if f in p})
    return PlantFile(params=params, v_max=None if doc.get("v_max") is None else float(doc["v_max"]),
                     fixed=dict(doc.get("fixed", {})), identified=dict(doc.get("identified", {})),
                     rel_std={k: float(v) for k, v in doc.get("rel_std", {}).items()},
                     source=dict(doc.get("source", {})), path=where)


def load(path) -> PlantFile:
    """The PlantFile at `path` (PlantFileError, one line, when missing, unreadable or invalid)."""
    where = str(path)
    try:
        text = pathlib.Path(path).read_text()
    except OSError as exc:
        raise PlantFileError(f"--plant: cannot read {where!r} ({exc.strerror or exc}); expected a plant file "
                             "written by python -m aerojax.identify, or a preset name: "
                             f"{', '.join(plant.PRESETS)}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlantFileError(f"--plant: {where!r} is not JSON ({exc.msg}, line {exc.lineno}); expected a plant "
                             "file written by python -m aerojax.identify") from None
    return from_dict(doc, where)


def _check(doc, where: str) -> None:
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise PlantFileError(f"--plant: {where!r} is not a plant file (format {FORMAT!r} expected); write one with "
                             "python -m aerojax.identify --log LOG.csv --out plant.json")
    if doc.get("version") != VERSION:
        raise PlantFileError(f"--plant: {where!r} has version {doc.get('version')!r}; this aerojax reads version "
                             f"{VERSION}")
    p = doc.get("plant")
    if not isinstance(p, dict):
        raise PlantFileError(f"--plant: {where!r} has no 'plant' object; expected the fields {', '.join(FIELDS)}")
    missing = [f for f in FIELDS[:5] if f not in p]
    if missing:
        raise PlantFileError(f"--plant: {where!r} lacks {', '.join(missing)} under 'plant'; expected every field "
                             f"of {', '.join(FIELDS[:5])} in SI units")
    unknown = sorted(set(p) - set(FIELDS))
    if unknown:
        raise PlantFileError(f"--plant: {where!r} has unknown fields {', '.join(unknown)} under 'plant'; expected "
                             f"{', '.join(FIELDS)}")
    for f in FIELDS:
        if f in p and not (isinstance(p[f], (int, float)) and math.isfinite(p[f]) and p[f] > 0):
            raise PlantFileError(f"--plant: {where!r}: plant.{f} = {p[f]!r}; expected a finite positive number (SI)")
    v = doc.get("v_max")
    if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise PlantFileError(f"--plant: {where!r}: v_max = {v!r}; expected a positive voltage or null (no limit)")
    for k, s in doc.get("rel_std", {}).items():
        if k not in FIELDS or not (isinstance(s, (int, float)) and math.isfinite(s) and s >= 0):
            raise PlantFileError(f"--plant: {where!r}: rel_std.{k} = {s!r}; expected a PlantParams field with a "
                                 "finite relative standard deviation >= 0")


@dataclasses.dataclass(frozen=True)
class Record:
    """A plant file as a configuration records it (TrainConfig.plant_file, EvalConfig.plant_file,
    config.json's "plant_file"): `path` as given to --plant and the file's content as it was read
    (PlantFile.to_dict's keys, SI units). Hashable (by its canonical JSON) and JSON-able as it is,
    so a configuration that carries it stays a static value; checked like a file when built."""

    path: str
    format: str = FORMAT
    version: int = VERSION
    plant: dict = dataclasses.field(default_factory=dict)
    v_max: float | None = None
    fixed: dict = dataclasses.field(default_factory=dict)
    identified: dict = dataclasses.field(default_factory=dict)
    rel_std: dict = dataclasses.field(default_factory=dict)
    source: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        _check(self.content(), self.path)

    def __hash__(self) -> int:
        return hash((self.path, json.dumps(self.content(), sort_keys=True)))

    def content(self) -> dict:
        """The file's document as it was read (what `save` writes)."""
        return {"format": self.format, "version": self.version, "plant": dict(self.plant), "v_max": self.v_max,
                "fixed": dict(self.fixed), "identified": dict(self.identified), "rel_std": dict(self.rel_std),
                "source": dict(self.source)}

    def preset(self) -> plant.Preset:
        """The recorded plant as a plant.Preset (PlantParams in SI units, v_max in V or None)."""
        params = from_dict(self.content(), self.path).params
        return plant.Preset(functools.partial(plant.PlantParams, **{f: getattr(params, f) for f in FIELDS}),
                            self.v_max, f"plant file {self.path}")


def record(path) -> Record:
    """The Record of the plant file at `path` (PlantFileError, one line, when it cannot be used)."""
    return Record(path=str(path), **load(path).to_dict())


def bind(name, recorded: Record | dict | None = None) -> Record | None:
    """The Record a configuration with `--plant name` holds: None for a preset (or any value that is
    not a plant file's path: the field's check reports it), `recorded` when it is that path's
    (a configuration read back from config.json: its values, not the file's now), else the file
    read now."""
    if not is_plant_file(name):
        return None
    if isinstance(recorded, dict):
        recorded = Record(**recorded)
    return recorded if recorded is not None and recorded.path == name else record(name)


def resolve(name: str, recorded: Record | None = None) -> plant.Preset:
    """THE plant of `--plant name`: a preset of plant.PRESETS, or the plant file at the path `name`
    (its Record `recorded` when given for that path, else the file read now). ValueError in one
    line for anything else."""
    if is_plant_file(name):
        return bind(name, recorded).preset()
    if name not in plant.PRESETS:
        raise ValueError(f"plant: got {name!r}; expected one of {', '.join(plant.PRESETS)}, or a plant file PATH.json")
    return plant.PRESETS[name]


def of(cfg) -> plant.Preset:
    """The plant of a configuration with the fields `plant` and (optionally) `plant_file`."""
    return resolve(cfg.plant, getattr(cfg, "plant_file", None))


class Bound:
    """Mixin of a frozen configuration dataclass with the fields `plant` (a preset name or a plant
    file's path) and `plant_file` (Record or None): building it sets plant_file to
    bind(plant, plant_file), so the file is read once, where the configuration is made, and a
    configuration read back from config.json keeps the values it recorded."""

    def __post_init__(self):
        object.__setattr__(self, "plant_file", bind(self.plant, self.plant_file))


def record_field():
    """The `plant_file` field of the configurations (no flag: set by Bound from `plant`)."""
    return dataclasses.field(default=None)


def changed(recorded: Record | None) -> str | None:
    """One line when the plant file a run recorded now differs from the file at its path, or that
    file cannot be read: the run goes on with its recorded values, and this says so; None when they
    agree (or the run's plant is a preset)."""
    if recorded is None:
        return None
    try:
        now = load(recorded.path).to_dict()
    except PlantFileError:
        return (f"plant: {recorded.path!r} cannot be read now; using the plant file's values the run recorded "
                "(its config.json)")
    then = recorded.content()
    if now == then:
        return None
    what = [f for f in FIELDS if now["plant"].get(f) != then["plant"].get(f)] + \
        [k for k in now if k != "plant" and now[k] != then.get(k)]
    return (f"plant: {recorded.path!r} has changed since the run recorded it ({', '.join(what)}); using the "
            "recorded values (its config.json), not the file's")


class SpreadError(ValueError):
    """A plant spread that does not fit the configuration (one line: `spread_sigmas: got ...`)."""


def sigmas_param(what: str, note: str = ""):
    """The `spread_sigmas` field of a configuration (`--spread-sigmas K`, in sigmas); `what`: whose
    plant is drawn; `note`: what else the help says."""
    return param(0.0, f"draw {what} true I_p, M_b, D_m, K_v, D_t from the --plant file's uncertainty: field f "
                      "with rel_std r times an independent U(1 - K sqrt(3) r, 1 + K sqrt(3) r) factor, the uniform "
                      "of standard deviation K r; a field without rel_std stays fixed; not with --param-spread"
                      f"{note} (default 0, off)", NONNEG)


def half_widths(rel_std: dict, sigmas: float) -> tuple[float, ...]:
    """The half-widths k sqrt(3) r_f of the factors of plant.PERTURBED (0 where rel_std has none)."""
    return tuple(sigmas * math.sqrt(3.0) * float(rel_std.get(f, 0.0)) for f in plant.PERTURBED)


def spread(cfg, param_spread) -> float | tuple[float, ...] | None:
    """What the true plants of cfg's training episodes or evaluation runs are drawn with
    (plant.perturbed_plant's `spread`): None (the plant itself: param_spread a number equal to 0
    and cfg.spread_sigmas 0), param_spread (a fraction, perhaps traced), or the per-field
    half_widths of cfg's plant file at cfg.spread_sigmas. SpreadError in one line when spread_sigmas
    is set with param_spread, without a plant file, without rel_std, or so wide a factor could be
    <= 0."""
    k = getattr(cfg, "spread_sigmas", 0.0)
    if not k:
        return None if isinstance(param_spread, (int, float)) and param_spread == 0 else param_spread
    if not (isinstance(param_spread, (int, float)) and param_spread == 0):
        raise SpreadError(f"spread_sigmas: got {k!r} with param_spread {param_spread!r}; expected one spread of the "
                          "plants: spread_sigmas 0 or param_spread 0")
    rec = getattr(cfg, "plant_file", None)
    if rec is None:
        raise SpreadError(f"spread_sigmas: got {k!r} with plant {cfg.plant!r}; expected 0 with a preset (it has no "
                          "uncertainty), or a plant file with rel_std")
    widths = half_widths(rec.rel_std, k)
    if not any(widths):
        raise SpreadError(f"spread_sigmas: got {k!r}; expected 0: {rec.path!r} has no rel_std for "
                          f"{', '.join(plant.PERTURBED)}")
    f = plant.PERTURBED[widths.index(max(widths))]
    if max(widths) >= 1.0:
        raise SpreadError(f"spread_sigmas: got {k!r}; expected less than {1.0 / (math.sqrt(3.0) * rec.rel_std[f]):.4g} "
                          f"with {rec.path!r} (its {f} has rel_std {rec.rel_std[f]:g}: the factor 1 - K sqrt(3) "
                          "rel_std must stay positive)")
    return widths
