"""Problem construction and validation: every bad input gets a ProblemError naming field, allowed range and value."""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver import ProblemError, Weights, default_problem, load_problem, mode_of
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.model.constants import DEG
from solver.model.resources import DEFAULT_VEHICLE

REPO = Path(__file__).resolve().parent.parent
NAN = float("nan")


@pytest.fixture(scope="module")
def prob():
    return default_problem()


def expect(fn, field: str, allowed: str, got: str) -> ProblemError:
    """fn() raises a ProblemError whose message is 'field: must be ...allowed..., got ...got...'."""
    with pytest.raises(ProblemError) as ei:
        fn()
    msg = str(ei.value)
    assert msg.startswith(f"{field}: must be "), msg
    assert allowed in msg, msg
    assert f", got {got}" in msg, msg
    assert ei.value.field == field
    return ei.value


def toml_with(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    """A copy of the default vehicle file with textual (old, new) line edits applied."""
    text = DEFAULT_VEHICLE.read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "vehicle.toml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------------------------------- the default problem

def test_default_problem_numbers(prob):
    """The values the default vehicle file documents in its comments."""
    assert prob.vehicle.liftoff_mass == pytest.approx(23750.0)
    assert prob.vehicle.t1 == pytest.approx(81.87, abs=0.01)
    assert prob.vehicle.t2 == pytest.approx(271.98, abs=0.01)
    assert prob.mission.v_f == pytest.approx(7758.2, abs=0.1)
    assert prob.mission.initial_speed == pytest.approx(381.0, abs=0.1)
    assert prob.vehicle.reference_area == pytest.approx(math.pi * 0.75 ** 2)
    assert prob.constraints.alpha_max == pytest.approx(20 * DEG)
    assert prob.alpha_program.stage2_amplitude == pytest.approx(-5 * DEG)
    assert (prob.grid.m, prob.grid.n, prob.grid.K) == (4000, 200, 300)


def test_replace_updates_and_keeps_the_rest(prob):
    p2 = prob.replace(grid={"m": 50, "n": 10, "K": 5}, weights=Weights.normalised(1, 1, 2))
    assert (p2.grid.m, p2.grid.n, p2.grid.K) == (50, 10, 5)
    assert p2.grid.beta_max == prob.grid.beta_max
    assert (p2.weights.W_t, p2.weights.W_V, p2.weights.W_gamma) == pytest.approx((0.25, 0.25, 0.5))
    assert prob.grid.m == 4000                      # the original is untouched (frozen)


# ------------------------------------------------------------------------------------------- bad values

def with_stage(prob, i: int, **changes):
    """The vehicle with stage i (0-based) changed: a Stage is checked by the Vehicle that holds it."""
    st = list(prob.vehicle.stages)
    st[i] = dataclasses.replace(st[i], **changes)
    return dataclasses.replace(prob.vehicle, stages=tuple(st))


def test_negative_propellant_mass(prob):
    expect(lambda: with_stage(prob, 0, propellant_mass=-5.0), "stage.1.propellant_mass", "in (0, 1e+07] kg", "-5.0")


def test_negative_inert_and_upper_mass(prob):
    expect(lambda: with_stage(prob, 1, inert_mass=-1.0), "stage.2.inert_mass", "in [0, 1e+07] kg", "-1.0")
    expect(lambda: dataclasses.replace(prob.vehicle, upper_mass=-150.0), "vehicle.upper_mass", "in [0, 1e+06] kg",
           "-150.0")


def test_negative_mass_in_the_vehicle_file(tmp_path):
    path = toml_with(tmp_path, ("propellant_mass = 4600.0", "propellant_mass = -4600.0"))
    expect(lambda: load_problem(path), "stage.2.propellant_mass", "in (0, 1e+07] kg", "-4600.0")


def test_weights_must_sum_to_one(prob):
    expect(lambda: Weights(0.5, 0.5, 0.5), "weights", "W_t + W_V + W_gamma = 1", "1.5")
    expect(lambda: prob.replace(weights=dict(W_t=0.3, W_V=0.5, W_gamma=0.5)), "weights", "= 1", "1.3")
    expect(lambda: Weights(-0.2, 0.6, 0.6), "weights.W_t", "in [0, 1]", "-0.2")
    expect(lambda: Weights.normalised(0, 0, 0), "weights", "at least one weight > 0", "(0, 0, 0)")


def test_K_larger_than_m(prob):
    with pytest.raises(ProblemError) as ei:
        prob.replace(grid={"K": 5000})
    assert str(ei.value) == "grid.K: must be an integer in [1, 4000] (K <= grid.m), got 5000"   # the API.md example
    expect(lambda: prob.replace(grid={"m": 100}), "grid.K", "an integer in [1, 100]", "300")


def test_the_vertical_rise_ends_before_stage_1_separation(prob):
    """A rise held up to or past stage-1 separation is refused: the integrators would cross the separation in a
    step cut at the rise's end and never drop the stage-1 inert mass (1600 kg of the default)."""
    t1 = prob.vehicle.t1
    for bad in (t1, t1 + 0.1, 200.0):
        expect(lambda: prob.replace(alpha_program={"vertical_time": bad}), "alpha_program.vertical_time",
               f"below stage 1's burn time ({t1:.2f} s)", f"{bad!r}")
    assert prob.replace(alpha_program={"vertical_time": t1 - 0.1}).alpha_program.vertical_time == t1 - 0.1


def test_m_below_two(prob):
    expect(lambda: prob.replace(grid={"m": 1, "K": 1}), "grid.m", "an integer in [2, 100000]", "1")
    expect(lambda: prob.replace(grid={"n": 1}), "grid.n", "an integer in [2, 10000]", "1")
    expect(lambda: prob.replace(grid={"K": 0}), "grid.K", "[1, 100000]", "0")
    expect(lambda: prob.replace(grid={"m": 10.5, "K": 5}), "grid.m", "an integer", "10.5")


def test_unknown_mode_and_choices(prob):
    # The registry of modes belongs to the network: an unknown mode is refused where a mode is looked up.
    expect(lambda: mode_of(prob.replace(options={"mode": "fast"})), "options.mode", "one of 'dynamic', 'paper'",
           "'fast'")
    expect(lambda: solve(prob.replace(options={"mode": "fast"})), "options.mode", "one of 'dynamic', 'paper'", "'fast'")
    expect(lambda: prob.replace(options={"paper_cost": "cheap"}), "options.paper_cost", "one of", "'cheap'")
    expect(lambda: prob.replace(grid={"beta_spacing": "cubic"}), "grid.beta_spacing", "'quadratic', 'linear'",
           "'cubic'")
    expect(lambda: prob.replace(options={"enforce_trim": 1}), "options.enforce_trim", "true or false", "1")


def test_unknown_field_and_section(prob):
    with pytest.raises(ProblemError, match=r"^grid.mm: unknown key \(did you mean 'grid.m'\?\)$"):
        prob.replace(grid={"mm": 3})
    with pytest.raises(ProblemError, match=r"^gird: unknown Problem section \(did you mean 'grid'\?\)$"):
        prob.replace(gird={"m": 3})


def test_non_number_where_a_number_is_expected(prob):
    expect(lambda: prob.replace(constraints={"q_alpha_max": "5000"}), "constraints.q_alpha_max",
           "a finite number in (0, 1e+06]", "'5000'")
    expect(lambda: prob.replace(grid={"m": "many"}), "grid.m", "an integer in [2, 100000]", "'many'")
    expect(lambda: prob.replace(options={"speed_tolerance": True}), "options.speed_tolerance", "a finite number",
           "True")


# ------------------------------------------------------------------------------------------- NaN anywhere numeric


def _numeric_fields():
    p = default_problem()
    out = []
    for sec in ("mission", "constraints", "alpha_program", "weights", "grid", "dynamic", "options"):
        cur = getattr(p, sec)
        for f in dataclasses.fields(cur):
            v = getattr(cur, f.name)
            if isinstance(v, (bool, str)):
                continue
            for bad in (NAN, math.inf):
                out.append(pytest.param(sec, f.name, bad, id=f"{sec}.{f.name}={bad}"))
    return out


@pytest.mark.parametrize("sec,name,bad", _numeric_fields())
def test_nan_or_inf_in_any_numeric_field(prob, sec, name, bad):
    try:
        prob.replace(**{sec: {name: bad}})
    except ProblemError as e:
        assert str(e).startswith((sec, "initial.", "final.", "constants.", "alpha_program.")), str(e)
        assert ("finite" in str(e) or "an integer" in str(e)) and f"got {bad!r}" in str(e), str(e)
        return
    except Exception as e:  # noqa: BLE001 -- any other exception type is the failure this test looks for
        raise AssertionError(f"{sec}.{name} = {bad}: {type(e).__name__}: {e} instead of ProblemError") from e
    raise AssertionError(f"{sec}.{name} = {bad} was accepted")


@pytest.mark.parametrize("name", ["propellant_mass", "inert_mass", "vacuum_thrust", "vacuum_isp", "nozzle_exit_area"])
def test_nan_in_a_stage(prob, name):
    expect(lambda: with_stage(prob, 0, **{name: NAN}), f"stage.1.{name}", "finite", "nan")


def test_nan_in_the_vehicle(prob):
    expect(lambda: dataclasses.replace(prob.vehicle, reference_diameter=NAN), "vehicle.reference_diameter", "finite",
           "nan")


def test_nan_in_the_vehicle_file(tmp_path):
    path = toml_with(tmp_path, ("reference_diameter = 1.5", "reference_diameter = nan"))
    expect(lambda: load_problem(path), "vehicle.reference_diameter", "finite", "nan")
    path = toml_with(tmp_path, ("launch_latitude = 35.0", "launch_latitude = nan"))
    expect(lambda: load_problem(path), "initial.launch_latitude", "finite", "nan")


@pytest.mark.parametrize("table,name", [
    ("aero", "alpha"), ("aero", "mach"), ("aero", "cl"), ("aero", "cd"),
    ("atmosphere", "altitude"),
    ("atmosphere", "temperature"), ("atmosphere", "pressure"), ("atmosphere", "density")])
def test_nan_in_a_table(prob, table, name):
    tbl = getattr(prob, table)
    arr = np.array(getattr(tbl, name), float)
    arr.flat[arr.size // 2] = NAN
    with pytest.raises(ProblemError) as ei:
        dataclasses.replace(tbl, **{name: arr})
    assert str(ei.value).startswith(f"{table}.{name}: must be "), str(ei.value)


# ------------------------------------------------------------------------------------------- the vehicle file

def test_missing_vehicle_file(tmp_path):
    missing = tmp_path / "nope.toml"
    expect(lambda: load_problem(missing), "vehicle file", "an existing TOML file", repr(str(missing)))


def test_garbled_vehicle_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[vehicle\nname = 'x'\n")
    with pytest.raises(ProblemError) as ei:
        load_problem(path)
    assert str(ei.value) == (f"{path}, line 1, column 9: must be a vehicle TOML file (valid TOML), got a parse error "
                             f"(Expected ']' at the end of a table declaration)")


def test_vehicle_file_missing_a_required_key(tmp_path):
    path = toml_with(tmp_path, ("reference_diameter = 1.5", ""))
    expect(lambda: load_problem(path), "vehicle.reference_diameter", "present in the vehicle file", "'missing'")
    path = toml_with(tmp_path, ("vacuum_isp = 295.0", ""))
    expect(lambda: load_problem(path), "stage.2.vacuum_isp", "present in the vehicle file", "'missing'")


def test_vehicle_file_missing_a_table(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text("[initial]\ntime = 0.0\n")
    expect(lambda: load_problem(path), "vehicle", "a [vehicle] table", "'missing'")


def test_vehicle_file_non_number(tmp_path):
    """A text value of the file is described, not quoted, and the message says where it is."""
    path = toml_with(tmp_path, ("reference_diameter = 1.5", 'reference_diameter = "wide"'))
    e = expect(lambda: load_problem(path), "vehicle.reference_diameter", "a finite number in (0, 20] m",
               "a string of 4 characters")
    line = next(i for i, ln in enumerate(path.read_text().split("\n"), 1) if ln.startswith("reference_diameter"))
    assert str(e).endswith(f"({path}, line {line})"), str(e)
    path = toml_with(tmp_path, ("alpha_max = 20.0", 'alpha_max = "twenty"'))
    expect(lambda: load_problem(path), "constraints.alpha_max", "a finite number", "a string of 6 characters")
    path = toml_with(tmp_path, ("[constants]", '[grid]\nm = "many"\n\n[constants]'))
    expect(lambda: load_problem(path), "grid.m", "an integer", "a string of 4 characters")


def test_vehicle_file_sections_override(tmp_path):
    path = toml_with(tmp_path, ("[constants]", '[grid]\nm = 40\nK = 7\nbeta_max = 2.0\n\n[options]\n'
                                              'mode = "paper"\ngamma_tolerance = 1.5\n\n[constants]'))
    p = load_problem(path)
    assert (p.grid.m, p.grid.K) == (40, 7)
    assert p.grid.beta_max == pytest.approx(2.0 * DEG)
    assert p.options.gamma_tolerance == pytest.approx(1.5 * DEG)
    path = toml_with(tmp_path, ("[constants]", '[options]\nmode = "warp"\n\n[constants]'))
    expect(lambda: mode_of(load_problem(path)), "options.mode", "one of", "'warp'")


# ------------------------------------------------------------------------------------------- the CLI

def test_cli_reports_a_bad_input_in_one_line(tmp_path):
    r = subprocess.run([sys.executable, "launch.py", "solve", "--grid.K", "5000", "--out", str(tmp_path / "out")],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert lines == ["error: grid.K: must be an integer in [1, 4000] (K <= grid.m), got 5000"], r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    assert not (tmp_path / "out").exists()
