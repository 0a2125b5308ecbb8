"""The schema is the one definition of every field: the vehicle file, the CLI and the GUI accept the same keys,
units and ranges, and every Problem field has a spec."""
from __future__ import annotations

import dataclasses
import math
import shutil

import pytest

from explorer.cli import build_parser
from explorer.controls import Controls
from explorer.problem_args import problem_from_args
from solver import ProblemError, default_problem, flat_values, load_problem
from solver.model import schema
from solver.model.problem import _SECTIONS, Booster, Stage
from solver.model.resources import DEFAULT_ATMOSPHERE, DEFAULT_AXIAL, DEFAULT_NORMAL_SLOPE, DEFAULT_VEHICLE
from solver.network.modes import MODES, choices

SPECS = schema.all_specs(schema.DEFAULT_STAGES, schema.DEFAULT_BOOSTERS)   # the default vehicle's fields
#: fields that cannot take any other value alone: a fairing's mass needs its jettison time; stage 1 has no coast
#: before it; an elliptic orbit takes two keys and moves the flight-path angle (tests/test_vehicle_phases.py checks
#: these errors)
#: auto fields whose range is far wider than a vehicle that still lifts off: a value near the default's instead
NEAR_DEFAULT = {"constants.mu": 1.001 * 9.80665 * 6378137.0 ** 2}
NOT_ALONE = {"vehicle.fairing_mass", "stage.1.coast_before", "final.perigee_altitude", "final.apogee_altitude",
             "final.semi_major_axis", "final.eccentricity",
             # a motor takes one of Isp / mass flow and one of exit area / sea-level thrust
             *(f"stage.{n}.{k}" for n in (1, 2) for k in ("mass_flow", "sea_level_thrust"))}
DATA = {"data.aero_axial": DEFAULT_AXIAL, "data.aero_normal_slope": DEFAULT_NORMAL_SLOPE,
        "data.atmosphere": DEFAULT_ATMOSPHERE}


def test_every_problem_field_has_one_spec():
    for section, cls in _SECTIONS.items():
        attrs = {f.name for f in dataclasses.fields(cls)} - ({"stages", "boosters"} if section == "vehicle" else set())
        assert attrs == {s.attr for s in schema.section_specs(section)}, section
    for array, cls in ((schema.STAGE, Stage), (schema.BOOSTER, Booster)):
        assert {f.name for f in dataclasses.fields(cls)} == {s.attr for s in schema.section_specs(array)}, array
    keys = [s.key for s in SPECS]
    assert len(keys) == len(set(keys))


def new_value(s: schema.Spec, current, tmp_path):
    """A valid value of field s, different from `current` (in the field's unit)."""
    if s.kind == "bool":
        return not current
    if s.kind == "choice":
        return next(c for c in choices(s) if c != current)
    if s.kind == "str":
        return "renamed"
    if s.kind == "path":
        p = tmp_path / f"{s.attr}.csv"
        shutil.copy(DATA[s.key], p)
        return str(p)
    lo, hi = s.lo, s.hi
    if s.key in NEAR_DEFAULT:
        return NEAR_DEFAULT[s.key]
    if current is None:
        x = lo + 0.013 * (hi - lo)
    else:
        x = current * 1.1 if current else lo + 0.01 * (hi - lo)
        if not (lo < x < hi):
            x = current * 0.9
    return int(round(x)) if s.kind == "int" else float(x)


def expected(key: str, v, base: dict, tmp_path):
    """What the Problem holds after setting key = v: paths resolved, weights scaled to sum 1."""
    s = schema.spec(key)
    if s.kind == "path":
        return str((tmp_path / f"{s.attr}.csv").resolve())
    if key.startswith("weights."):
        w = {k: base[k] for k in ("weights.W_t", "weights.W_V", "weights.W_gamma")}
        w[key] = v
        return v / sum(w.values())
    return v


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12)
    return a == b


def toml_literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\") + '"'
    return repr(v)


def toml_with_key(tmp_path, key: str, v) -> object:
    """The default vehicle file with one key set (added to its table, or a new table)."""
    text = DEFAULT_VEHICLE.read_text()
    n = schema.stage_number(key)
    table, name = key.split(".")[0], key.split(".")[-1]
    lines = text.splitlines()
    if n is not None:
        starts = [i for i, ln in enumerate(lines) if ln.strip() == "[[stage]]"]
        at = starts[n - 1] + 1
        lines.insert(at, f"{name} = {toml_literal(v)}")
        for i in range(at + 1, len(lines)):     # drop the stage's own line for that key
            if lines[i].startswith("["):
                break
            if lines[i].split("=")[0].strip() == name:
                del lines[i]
                break
    else:
        head = f"[{table}]"
        idx = next((i for i, ln in enumerate(lines) if ln.split("#")[0].strip() == head), None)
        if idx is None:
            lines += ["", head, f"{name} = {toml_literal(v)}"]
        else:
            end = next((i for i in range(idx + 1, len(lines)) if lines[i].startswith("[")), len(lines))
            lines = [ln for i, ln in enumerate(lines) if not (idx < i < end and ln.split("=")[0].strip() == name)]
            lines.insert(idx + 1, f"{name} = {toml_literal(v)}")
    path = tmp_path / "vehicle.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def base():
    return flat_values(default_problem())


@pytest.mark.parametrize("key", [s.key for s in SPECS if s.key not in NOT_ALONE])
def test_each_field_is_settable_from_toml_and_cli_alike(key, base, tmp_path):
    s = schema.spec(key)
    v = new_value(s, base[key], tmp_path)
    from_file = flat_values(load_problem(toml_with_key(tmp_path, key, v)))[key]
    args = build_parser().parse_args(["solve", s.flag(), str(v) if not isinstance(v, bool) else str(v).lower()])
    from_cli = flat_values(problem_from_args(args))[key]
    want = expected(key, v, base, tmp_path)
    assert same(from_file, want), (key, from_file, want)
    assert same(from_cli, want), (key, from_cli, want)


def test_weights_are_scaled_and_a_negative_one_is_refused_alike(tmp_path):
    args = build_parser().parse_args(["solve", "--weights", "3", "1", "0"])
    w = problem_from_args(args).weights
    assert (w.W_t, w.W_V, w.W_gamma) == pytest.approx((0.75, 0.25, 0.0))
    with pytest.raises(ProblemError, match=r"^weights.W_V: must be a finite number in \[0, inf\]"):
        load_problem(toml_with_key(tmp_path, "weights.W_V", -1.0))
    with pytest.raises(ProblemError, match=r"^weights.W_V: must be a finite number in \[0, inf\]"):
        problem_from_args(build_parser().parse_args(["solve", "--weights.W_V", "-1"]))


@pytest.mark.parametrize("key", [s.key for s in SPECS if s.kind in ("float", "int") and s.section != "weights"])
def test_out_of_range_is_the_same_error_everywhere(key, tmp_path, capsys):
    s = schema.spec(key)
    bad = s.hi * 2 + 1
    with pytest.raises(ProblemError) as e_file:
        load_problem(toml_with_key(tmp_path, key, bad))
    args = build_parser().parse_args(["solve", s.flag(), repr(bad)])
    with pytest.raises(ProblemError) as e_cli:
        problem_from_args(args)
    for e in (e_file.value, e_cli.value):
        assert str(e).startswith(f"{key}: must be {s.range_text()}, got "), str(e)
        assert float(e.got) == bad


@pytest.fixture(scope="module")
def gui():
    import viser
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server.gui
    server.stop()


def test_gui_has_every_field_with_the_schema_unit_and_range_and_sets_it(gui, base, tmp_path):
    for s in SPECS:   # the data files the GUI offers: in a --data-dir folder (new_value copies them there)
        if s.kind == "path":
            new_value(s, base[s.key], tmp_path)
    c = Controls(gui, default_problem(), data_dirs=(tmp_path,))
    c.build_problem()
    assert set(c.fields) == {s.key for s in SPECS}
    for s in SPECS:
        f = c.fields[s.key]
        if s.kind in ("float", "int"):
            assert f.handle.label.endswith(f"({s.unit})"), f.handle.label
            assert (f.handle.min, f.handle.max) == (s.lo, s.hi), s.key
            assert f"[{s.key}]" in f.handle.hint
        if s.kind == "choice":
            assert tuple(f.handle.options) == choices(s)
    for s in SPECS:
        if s.key in NOT_ALONE:
            continue
        v = new_value(s, base[s.key], tmp_path)
        before = c.problem()
        c.set_values({s.key: v})
        got = flat_values(c.problem())[s.key]
        want = expected(s.key, v, flat_values(before), tmp_path)
        assert same(got, want), (s.key, got, want)
        c.set_values({s.key: flat_values(before)[s.key]})
    c.set_values({"grid.K": 5000})
    with pytest.raises(ProblemError, match=r"^grid.K: must be an integer in \[1, 4000\]"):
        c.problem()


def test_modes_come_from_the_registry():
    assert choices(schema.spec("options.mode")) == tuple(MODES)


@pytest.mark.parametrize("command", ["solve", "explore", "compare", "study"])
def test_every_command_prints_its_help(command, capsys):
    """--help lists every schema field; a "%" in a field's text (e.g. the speed bin's "0.58 % of V_f") is
    printed, not taken for a format directive (it was a TypeError traceback)."""
    from explorer.cli import build_parser
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([command, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "usage:" in out
    if command != "study":
        assert "0.58 % of" in " ".join(out.split())   # wherever argparse wraps the line
