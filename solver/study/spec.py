"""The study spec (TOML): a base vehicle, a full-factorial trade ([[vary]]) and a Monte Carlo dispersion
([[disperse]]), checked field by field, and the list of samples it names.

    [study]
    vehicle = "assets/vehicles/default.toml"   # the base problem (default: the packaged default vehicle)
    seed = 7
    samples = 20                                # Monte Carlo samples per trade point (with [[disperse]])
    overrides = {"dynamic.layers" = 50}         # optional: schema values applied to the base first
    [[vary]]
    key = "vehicle.upper_mass"
    values = [140.0, 160.0]
    [[disperse]]
    key = "stage.2.vacuum_isp"
    distribution = "normal"                     # or "uniform"
    sigma_rel = 0.005                           # or sigma; uniform: half_width_rel or half_width

Every sample's draw comes from numpy's generator seeded by (study seed, trade index, Monte Carlo index), so
the table depends on the spec alone, never on the worker or the order the samples ran in.
"""
from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model import schema
from ..model.files import FileError, parse_toml, read_text, toml_line, where as file_where
from ..model.problem import Problem, ProblemError, build_problem, flat_values, load_problem
from ..model.schema import shown
from ..model.resources import ASSETS, DEFAULT_VEHICLE

DISTRIBUTIONS = ("normal", "uniform")
#: The spread fields each distribution takes: (relative, absolute).
SPREADS = {"normal": ("sigma_rel", "sigma"), "uniform": ("half_width_rel", "half_width")}
STUDY_KEYS = ("name", "vehicle", "seed", "samples", "batch_size", "verdict", "overrides")
TABLES = ("study", "vary", "disperse")
MAX_SAMPLES = 10_000_000
MAX_BATCH = 100_000


class StudyError(ValueError):
    """A bad study spec or output folder: the message names the field, what it must be and what it got (a
    number as it is, text by its length: a spec's text is never quoted). `where` locates it in the spec."""

    def __init__(self, message: str, where: str | None = None):
        super().__init__(message)
        self.where = where


@dataclass(frozen=True)
class Vary:
    key: str
    values: tuple


@dataclass(frozen=True)
class Disperse:
    key: str
    distribution: str       #: "normal" or "uniform"
    spread: float           #: sigma or half width, in the field's unit or relative (a fraction)
    relative: bool

    def draw(self, u: float, base: float) -> float:
        """The perturbed value from a standard draw u (normal: N(0, 1); uniform: U(-1, 1)) around base."""
        d = self.spread * u
        return base * (1.0 + d) if self.relative else base + d

    def describe(self) -> str:
        name = SPREADS[self.distribution][0 if self.relative else 1]
        unit = schema.spec(self.key).unit
        return f"{self.distribution}, {name} = {self.spread:g}" + ("" if self.relative or unit == "-" else f" {unit}")


@dataclass(frozen=True)
class Sample:
    """One solve of the study: its id (the row order), trade point, Monte Carlo index and input values."""
    id: int
    trade_index: int
    mc_index: int
    values: dict            #: {dotted key: value in the schema's unit}, the varied and dispersed keys
    invalid: str = ""       #: the schema's error for a drawn value outside its field's range ("" when valid)


@dataclass(frozen=True)
class StudySpec:
    """A parsed, checked study. `base` is the vehicle file's problem with `overrides` applied."""
    path: Path | None
    name: str
    vehicle: Path
    seed: int
    samples: int                        #: Monte Carlo samples per trade point (1 without [[disperse]])
    vary: tuple[Vary, ...]
    disperse: tuple[Disperse, ...]
    overrides: dict = field(default_factory=dict)
    batch_size: int | None = None       #: samples per task; None: sized to about 10 s
    verdict: bool = True                #: settle a missed goal and certify the answer by collocation, as `solve` does
    base: Problem | None = field(default=None, repr=False, compare=False)

    @property
    def input_keys(self) -> list[str]:
        """The columns of the varied, then the dispersed keys (each once)."""
        return list(dict.fromkeys([v.key for v in self.vary] + [d.key for d in self.disperse]))

    @property
    def trade_points(self) -> list[dict]:
        """The full-factorial trade points, the last [[vary]] key changing fastest ([{}] without [[vary]])."""
        keys = [v.key for v in self.vary]
        return [dict(zip(keys, combo)) for combo in itertools.product(*(v.values for v in self.vary))]

    @property
    def n_samples(self) -> int:
        return len(self.trade_points) * self.samples

    def build_samples(self) -> list[Sample]:
        """Every sample, ordered by id = trade_index * samples + mc_index."""
        base = flat_values(self.base)
        out = []
        for t, point in enumerate(self.trade_points):
            for k in range(self.samples):
                values, invalid = dict(point), ""
                if self.disperse:
                    rng = np.random.default_rng([self.seed, t, k])
                    for d in self.disperse:
                        u = rng.standard_normal() if d.distribution == "normal" else rng.uniform(-1.0, 1.0)
                        v = d.draw(float(u), float(point.get(d.key, base[d.key])))
                        values[d.key] = v
                        if not invalid:
                            try:
                                schema.spec(d.key).check(v)
                            except ProblemError as e:
                                invalid = str(e)
                out.append(Sample(len(out), t, k, values, invalid))
        return out

    def problem(self, sample: Sample) -> Problem:
        """The sample's Problem (a ProblemError when a value breaks a field's range or a cross-field rule)."""
        return build_problem(sample.values, base=self.base)

    def to_dict(self) -> dict:
        """The spec as JSON values (written next to the results; the fingerprint hashes it)."""
        return dict(name=self.name, vehicle=str(self.vehicle), seed=self.seed, samples=self.samples,
                    overrides=self.overrides, verdict=self.verdict,
                    vary=[dict(key=v.key, values=list(v.values)) for v in self.vary],
                    disperse=[dict(key=d.key, distribution=d.distribution, spread=d.spread, relative=d.relative)
                              for d in self.disperse])

    def fingerprint(self) -> str:
        """A hash of everything that decides the table: the base problem's values, the trade, the dispersion,
        the seed and the sample count (not the batch size or the spec's file name)."""
        d = self.to_dict()
        d.pop("name")
        d.pop("vehicle")
        d["base"] = {k: v for k, v in flat_values(self.base).items()}
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------------------------
# Parsing

def _fail(where: str, message: str):
    raise StudyError(f"{where}: {message}", where)


def _unknown(where: str, key: str, known) -> StudyError:
    """An unknown key, named by the closest known one (the key itself is the spec's text)."""
    close = difflib.get_close_matches(str(key), list(known), n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else f" (known: {', '.join(known)})"
    return StudyError(f"{where}: unknown key{hint}", f"{where} {key}")


def _schema_key(where: str, key: Any) -> schema.Spec:
    if not isinstance(key, str) or not key:
        _fail(where, f"must be a dotted key of the vehicle file such as 'vehicle.upper_mass', got {shown(key)}")
    try:
        return schema.spec(key)
    except schema.UnknownKey as e:
        close = difflib.get_close_matches(key, schema.all_keys(), n=1, cutoff=0.6)
        text = f"unknown key (did you mean {close[0]!r}?)" if close else e.redacted()
        raise StudyError(f"{where}: {text}", where) from None


def _number(where: str, v: Any, lo: float | None = None, lo_open: bool = False, integer: bool = False):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if ok and integer:
        ok = float(v) == int(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if not ok:
        kind = "an integer" if integer else "a finite number"
        rng = "" if lo is None else f" {'>' if lo_open else '>='} {lo:g}"
        _fail(where, f"must be {kind}{rng}, got {shown(v)}")
    return int(v) if integer else float(v)


def _flatten(d: dict, prefix: str = "") -> dict:
    """{"dynamic": {"layers": 20}} and {"dynamic.layers": 20} alike as {"dynamic.layers": 20}."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def resolve_file(text: str, spec_dir: Path | None) -> Path | None:
    """A file named in a spec or on the command line: relative to the working folder, then to the spec's
    folder, then to the packaged assets (`assets/vehicles/x.toml` or `vehicles/x.toml`); None if none exists."""
    p = Path(text).expanduser()
    if p.is_absolute():
        return p if p.is_file() else None
    tries = [Path.cwd() / p]
    if spec_dir is not None:
        tries.append(spec_dir / p)
    parts = p.parts[1:] if p.parts and p.parts[0] == "assets" else p.parts
    if parts:
        tries.append(ASSETS.joinpath(*parts))
    for c in tries:
        if c.is_file():
            return c.resolve()
    return None


def parse_spec(doc: dict, path: Path | None = None, batch_size: int | None = None) -> StudySpec:
    """A StudySpec from a parsed TOML document; any bad field is a StudyError naming it."""
    for t in doc:
        if t not in TABLES:
            raise _unknown("spec", t, TABLES)
    study = doc.get("study", {})
    if not isinstance(study, dict):
        _fail("[study]", f"must be a table, got {type(study).__name__}")
    for k in study:
        if k not in STUDY_KEYS:
            raise _unknown("[study]", k, STUDY_KEYS)
    where = path.name if path is not None else "spec"
    name = study.get("name", path.stem if path is not None else "study")
    if not isinstance(name, str) or not name:
        _fail("[study] name", f"must be a non-empty string, got {shown(name)}")
    spec_dir = path.parent if path is not None else None
    if "vehicle" in study:
        v = study["vehicle"]
        if not isinstance(v, str) or not v:
            _fail("[study] vehicle", f"must be the path of a vehicle TOML file, got {shown(v)}")
        vehicle = resolve_file(v, spec_dir)
        if vehicle is None:
            _fail("[study] vehicle", f"no such file (looked in the working folder"
                  + (f", {spec_dir}" if spec_dir is not None else "") + " and the packaged assets)")
    else:
        vehicle = DEFAULT_VEHICLE
    seed = _number("[study] seed", study.get("seed", 0), lo=0, integer=True)
    verdict = study.get("verdict", True)
    if not isinstance(verdict, bool):
        _fail("[study] verdict", f"must be true or false, got {shown(verdict)}")
    bs = study.get("batch_size")
    if batch_size is not None:
        bs = batch_size
    if bs is not None:
        bs = _number("[study] batch_size", bs, lo=1, integer=True)
        if bs > MAX_BATCH:
            _fail("[study] batch_size", f"must be an integer in [1, {MAX_BATCH}], got {bs}")

    overrides = study.get("overrides", {})
    if not isinstance(overrides, dict):
        _fail("[study] overrides", f"must be a table of vehicle-file keys and values, got {shown(overrides)}")
    overrides = _flatten(overrides)
    for k, v in overrides.items():
        s = _schema_key("[study] overrides", k)
        try:
            s.check(v, choices=() if s.registry else None)
        except ProblemError as e:   # names the key: a known one by now
            _fail("[study] overrides", e.redacted())
    try:
        base = load_problem(vehicle)
    except ProblemError as e:   # names the vehicle file and its line
        raise StudyError(f"[study] vehicle: {e}", "[study] vehicle") from None
    try:
        if overrides:
            base = build_problem(overrides, base=base, relative_to=spec_dir)
    except ProblemError as e:
        raise StudyError(f"[study] overrides: {e.redacted()}", "[study] overrides") from None

    vary = _parse_vary(doc.get("vary", []))
    disperse = _parse_disperse(doc.get("disperse", []))
    base_values = flat_values(base)
    for i, d in enumerate(disperse, 1):
        around = next((v.values for v in vary if v.key == d.key), (base_values[d.key],))
        if any(x is None for x in around):
            _fail(f"[[disperse]] {i} key", f"{d.key} has no number to disperse around (it is "
                  f"{schema.spec(d.key).optional!r}); set one in [study] overrides or [[vary]]")
    if "samples" in study:
        samples = _number("[study] samples", study["samples"], lo=1, integer=True)
        if not disperse and samples != 1:
            _fail("[study] samples", f"needs [[disperse]] entries to draw from (without them each trade point is "
                  f"solved once), got {samples}")
    elif disperse:
        _fail("[study] samples", "missing: the number of Monte Carlo samples per trade point (with [[disperse]])")
    else:
        samples = 1
    if not vary and not disperse:
        _fail(where, "needs [[vary]] entries (a trade), [[disperse]] entries (a dispersion) or both")
    spec = StudySpec(path=path, name=name, vehicle=vehicle, seed=seed, samples=samples, vary=vary,
                     disperse=disperse, overrides=overrides, batch_size=bs, verdict=verdict, base=base)
    if spec.n_samples > MAX_SAMPLES:
        _fail(where, f"names {spec.n_samples:,} samples (at most {MAX_SAMPLES:,})")
    return spec


def _entries(raw: Any, table: str) -> list[dict]:
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        _fail(f"[[{table}]]", "must be an array of tables ([[" + table + "]] headers)")
    return raw


def _parse_vary(raw: Any) -> tuple[Vary, ...]:
    out, seen = [], set()
    for i, e in enumerate(_entries(raw, "vary"), 1):
        where = f"[[vary]] {i}"
        for k in e:
            if k not in ("key", "values"):
                raise _unknown(where, k, ("key", "values"))
        if "key" not in e:
            _fail(where, "missing 'key' (a dotted key of the vehicle file such as 'final.altitude')")
        s = _schema_key(f"{where} key", e["key"])
        if s.key in seen:
            _fail(f"{where} key", f"{s.key!r} is varied twice")
        seen.add(s.key)
        values = e.get("values")
        if not isinstance(values, list) or not values:
            _fail(f"{where} values", f"must be a non-empty list of values for {s.key}, got {shown(values)}")
        checked = []
        for j, v in enumerate(values):
            try:
                s.check(v, choices=() if s.registry else None)
            except ProblemError as err:
                _fail(f"{where} values[{j}]", err.redacted())
            checked.append(s.check(v, choices=() if s.registry else None))
        if len(set(map(repr, checked))) != len(checked):
            _fail(f"{where} values", f"repeat a value: {shown(values)}")
        out.append(Vary(s.key, tuple(checked)))
    return tuple(out)


def _parse_disperse(raw: Any) -> tuple[Disperse, ...]:
    out, seen = [], set()
    allowed = ("key", "distribution", *SPREADS["normal"], *SPREADS["uniform"])
    for i, e in enumerate(_entries(raw, "disperse"), 1):
        where = f"[[disperse]] {i}"
        for k in e:
            if k not in allowed:
                raise _unknown(where, k, allowed)
        if "key" not in e:
            _fail(where, "missing 'key' (a dotted key of the vehicle file such as 'stage.2.vacuum_isp')")
        s = _schema_key(f"{where} key", e["key"])
        if s.kind != "float":
            kind = {"int": "an integer", "bool": "a true/false", "choice": "a choice"}.get(s.kind, "a text")
            _fail(f"{where} key", f"{s.key!r} is {kind} field; only real-number fields can be dispersed")
        if s.key in seen:
            _fail(f"{where} key", f"{s.key!r} is dispersed twice")
        seen.add(s.key)
        dist = e.get("distribution", "normal")
        if dist not in DISTRIBUTIONS:
            _fail(f"{where} distribution", f"must be one of {', '.join(map(repr, DISTRIBUTIONS))}, got {shown(dist)}")
        rel_name, abs_name = SPREADS[dist]
        other = [k for k in e if k in allowed[2:] and k not in (rel_name, abs_name)]
        if other:
            _fail(f"{where} {other[0]}", f"does not apply to a {dist} distribution (it takes {rel_name} or "
                  f"{abs_name})")
        given = [k for k in (rel_name, abs_name) if k in e]
        if len(given) != 1:
            _fail(where, f"a {dist} distribution takes exactly one of {rel_name} (relative to the base value) or "
                  f"{abs_name} (in {s.unit}), got {', '.join(given) if given else 'neither'}")
        spread = _number(f"{where} {given[0]}", e[given[0]], lo=0, lo_open=True)
        out.append(Disperse(s.key, dist, spread, relative=given[0] == rel_name))
    return tuple(out)


_WHERE = re.compile(r"^\[\[?(\w+)\]\]?(?: (\d+))?(?: ([A-Za-z_]\w*))?")


def spec_line(text: str, where: str | None) -> int | None:
    """The spec's line of a StudyError's `where` ("[[vary]] 2 values[0]" -> the values line of the 2nd [[vary]])."""
    m = _WHERE.match(where or "")
    if m is None:
        return None
    parts = [g for g in m.groups() if g]
    while parts:
        line = toml_line(text, ".".join(parts))
        if line is not None:
            return line
        parts.pop()
    return None


def load_spec(path: str | Path, batch_size: int | None = None) -> StudySpec:
    """Read and check a study spec TOML file (resolved as `resolve_file` does); a StudyError names the file,
    the line and the field, and never quotes the file's text."""
    p = resolve_file(str(path), None)
    if p is None:
        raise StudyError(f"study spec: no such file {str(path)!r}")
    try:
        text = read_text(p, "a study spec TOML file")
        doc = parse_toml(text, p, "a study spec TOML file (valid TOML)")
    except FileError as e:
        raise StudyError(str(e)) from None
    try:
        return parse_spec(doc, p, batch_size=batch_size)
    except StudyError as e:
        raise StudyError(f"{e} ({file_where(p, spec_line(text, e.where))})", e.where) from None
