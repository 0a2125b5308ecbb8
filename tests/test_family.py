"""The problem family (assets/vehicles/family/): every member loads and validates, carries no grid settings,
says what it varies and where it comes from, and the folder's README table matches the files."""
from __future__ import annotations

import fnmatch
import functools
import math
import re
import tomllib
from pathlib import Path

import pytest

from solver import flat_values, load_problem
from solver.model.resources import DEFAULT_VEHICLE

FAMILY = Path(__file__).resolve().parent.parent / "assets" / "vehicles" / "family"
FILES = sorted(FAMILY.glob("*.toml"))
DEFAULT = flat_values(load_problem(DEFAULT_VEHICLE))
MIN_MEMBERS = 15
G0_M_S2 = 9.80665


@functools.cache
def load(path: Path):
    """The member's Problem, read once for all the tests (each read parses the aero and atmosphere tables)."""
    return load_problem(path)


def readme_rows() -> dict[str, list[str]]:
    """README table: file name -> the key patterns of its "keys" column."""
    rows = {}
    for line in (FAMILY / "README.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0].startswith("`") and cells[0].endswith(".toml`"):
            rows[cells[0].strip("`")] = re.findall(r"`([^`]+)`", cells[2])
    return rows


def changed_keys(path: Path) -> set[str]:
    """The fields (schema keys) whose value differs from the default file's; the vehicle's name aside."""
    values = flat_values(load(path))
    return {k for k, v in values.items() if k != "vehicle.name" and v != DEFAULT[k]
            and not (isinstance(v, float) and isinstance(DEFAULT[k], float) and math.isclose(v, DEFAULT[k]))}


def test_family_size_and_names():
    assert len(FILES) >= MIN_MEMBERS
    assert [f.name for f in FILES] == sorted(readme_rows()), "README table and files differ"
    assert all(re.fullmatch(r"\d\d_[A-Za-z0-9_]+\.toml", f.name) for f in FILES)


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_member_loads_without_grid_settings(path):
    prob = load(path)                    # every section validates on construction
    assert prob.source == str(path)
    doc = tomllib.loads(path.read_text())
    assert not {"dynamic", "grid"} & set(doc), "a member must not carry its own grid settings"
    head = path.read_text().split("\n\n", 1)[0]
    assert head.startswith("#") and "Varies:" in head and "Source: derived from default.toml" in head


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_readme_keys_are_what_changes(path):
    patterns = readme_rows()[path.name]
    keys = changed_keys(path)
    for k in keys:
        assert any(fnmatch.fnmatch(k, p) for p in patterns), f"{k} changes but is not in the README row"
    for p in patterns:
        assert any(fnmatch.fnmatch(k, p) for k in keys), f"README names {p} but it does not change"


def test_family_has_a_default_copy_and_a_sane_second_vehicle():
    assert any(not changed_keys(f) for f in FILES), "no member is the default problem"
    base = load_problem(DEFAULT_VEHICLE).vehicle
    sizes = {f.stem: load(f).vehicle for f in FILES}
    big = [v for v in sizes.values() if v.liftoff_mass > 2 * base.liftoff_mass]
    assert big, "no second vehicle of a different size"

    def twr(v):
        return v.stages[0].vacuum_thrust / (v.liftoff_mass * G0_M_S2)
    for v in big:   # the larger vehicle is scaled, not a different design: same lift-off thrust-to-weight
        assert twr(v) == pytest.approx(twr(base), rel=0.05)
        assert v.t2 == pytest.approx(base.t2, rel=0.05)
