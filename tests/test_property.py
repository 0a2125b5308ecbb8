"""Property: the network never raises on a valid problem. Random problems across the schema's ranges (where
they mean something physically) on a small grid all end with a known status and a summary of finite
numbers or nan (never inf); a problem the schema rejects (ProblemError) is a valid rejection, not a failure.
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from solver import ProblemError, build_problem, default_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver.network.solution import STATUSES

#: A small network: about 0.2 s a solve here, so 200 problems take about a minute.
SMALL_GRID = {"dynamic.layers": 12, "dynamic.gamma_bins": 24, "dynamic.n_controls": 5, "dynamic.max_labels": 2000}
BASE = build_problem({**SMALL_GRID, "options.resimulate": False}, default_problem())
EXAMPLES = 200


def _float(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _off_or(strategy):
    """An optional field: "off", 0 (also off) or a value."""
    return st.one_of(st.just("off"), st.just(0.0), strategy)


#: (key, wide range, default): the wide range spans the schema's physically meaningful values; half the
#: problems draw from +-NEAR of the default instead, so the reachable side (goal, refinement) is exercised too.
FIELDS = (
    ("final.altitude", (60e3, 1000e3), 250e3),
    ("initial.flight_path_angle", (0.0, 90.0), 90.0),
    ("initial.launch_latitude", (-90.0, 90.0), 35.0),
    ("vehicle.upper_mass", (0.0, 2000.0), 150.0),
    ("vehicle.reference_diameter", (0.5, 4.0), 1.5),
    ("constraints.q_alpha_max", (100.0, 60000.0), 5000.0),
    ("constraints.alpha_max", (0.5, 60.0), 20.0),
    ("alpha_program.vertical_time", (0.0, 40.0), 5.0),
    ("alpha_program.alpha_max", (-20.0, 20.0), 5.0),
    ("alpha_program.time_constant", (0.5, 200.0), 20.0),
    ("alpha_program.stage2_alpha_max", (-20.0, 20.0), -5.0),
    ("stage.1.vacuum_thrust", (150e3, 1.5e6), 560e3),
    ("stage.1.vacuum_isp", (200.0, 350.0), 275.0),
    ("stage.1.propellant_mass", (3000.0, 40000.0), 17000.0),
    ("stage.1.nozzle_exit_area", (0.0, 1.5), 0.8),
    ("stage.2.vacuum_thrust", (15e3, 250e3), 70e3),
    ("stage.2.vacuum_isp", (200.0, 350.0), 295.0),
    ("stage.2.propellant_mass", (500.0, 10000.0), 4600.0),
    ("stage.2.nozzle_exit_area", (0.0, 1.5), 0.5),
)
NEAR = 0.15          # relative half-width of the near-default ranges
INERT = {1: 1600.0 / 17000.0, 2: 400.0 / 4600.0}   # the default's inert fraction of each stage's propellant


@st.composite
def problem_values(draw) -> dict:
    """{dotted key: value in the schema's unit}: the fields a user changes, each over a physical range."""
    near = draw(st.booleans())
    v = {}
    for key, (lo, hi), d in FIELDS:
        if near:
            lo, hi = max(lo, d - NEAR * max(abs(d), 1.0)), min(hi, d + NEAR * max(abs(d), 1.0))
        v[key] = draw(_float(lo, hi))
    for n in (1, 2):   # structural mass as a fraction of the propellant, about the default's
        f = INERT[n] * draw(_float(1 - NEAR, 1 + NEAR) if near else _float(0.5, 2.0))
        v[f"stage.{n}.inert_mass"] = f * v[f"stage.{n}.propellant_mass"]
    rate = _float(0.05, 30.0) if not near else _float(1.0, 4.0)
    v.update({
        "constraints.pitch_rate_max": draw(_off_or(rate)),
        "weights.W_t": draw(_float(0.0, 1.0)),
        "weights.W_V": draw(_float(0.0, 1.0)),
        "weights.W_gamma": draw(_float(0.0, 1.0)),
        "options.speed_tolerance": draw(_off_or(_float(1e-4, 0.2))),
        "options.gamma_tolerance": draw(_off_or(_float(0.01, 20.0))),
        "options.resimulate": draw(st.sampled_from([False, False, False, True])),   # on in about a quarter
        "dynamic.refine_arcs": draw(st.integers(0, 3)),
        "dynamic.vertical_rise": draw(st.booleans()),
        "dynamic.control_set": draw(st.sampled_from(["absolute", "program_offset"])),
    })
    return v


def _finite_or_nan(x) -> bool:
    if isinstance(x, dict):
        return all(_finite_or_nan(y) for y in x.values())
    if isinstance(x, (bool, np.bool_, str)) or x is None:
        return True
    if isinstance(x, (int, float, np.integer, np.floating)):
        return not math.isinf(float(x))
    if isinstance(x, (list, tuple, np.ndarray)):
        return all(_finite_or_nan(y) for y in np.ravel(np.asarray(x, dtype=object)))
    return True


#: Found by this test (shrunk): an unreachable problem with a pitch-rate limit above 22.5 deg/s, whose verdict
#: relaxes the limit x4 past the schema's 90 deg/s.
FOUND_RATE_RELAXED = {
    "final.altitude": 60000.0, "initial.flight_path_angle": 0.0, "initial.launch_latitude": 0.0,
    "vehicle.upper_mass": 0.0, "vehicle.reference_diameter": 1.0, "constraints.q_alpha_max": 100.0,
    "constraints.alpha_max": 1.0, "constraints.pitch_rate_max": 23.0, "alpha_program.vertical_time": 0.0,
    "alpha_program.alpha_max": 0.0, "alpha_program.time_constant": 1.0, "alpha_program.stage2_alpha_max": 0.0,
    "weights.W_t": 0.0, "weights.W_V": 0.0, "weights.W_gamma": 1.0, "options.speed_tolerance": "off",
    "options.gamma_tolerance": "off", "options.resimulate": False, "dynamic.refine_arcs": 0,
    "dynamic.vertical_rise": False, "dynamic.control_set": "absolute", "stage.1.vacuum_thrust": 150000.0,
    "stage.1.vacuum_isp": 200.0, "stage.1.propellant_mass": 3000.0, "stage.1.inert_mass": 375.0,
    "stage.1.nozzle_exit_area": 0.0, "stage.2.vacuum_thrust": 15000.0, "stage.2.vacuum_isp": 200.0,
    "stage.2.propellant_mass": 500.0, "stage.2.inert_mass": 62.5, "stage.2.nozzle_exit_area": 0.0
}


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])
@given(problem_values())
@example(FOUND_RATE_RELAXED)
def test_solve_never_raises(values):
    try:
        prob = build_problem(values, BASE)
    except ProblemError:
        assume(False)      # outside the schema: the loader's clear error is the right answer
    sol = solve(prob)
    assert sol.status in STATUSES, sol.status
    assert isinstance(sol.message, str) and sol.message
    bad = {k: v for k, v in sol.summary.items() if not _finite_or_nan(v)}
    assert not bad, f"infinite summary values: {bad}"


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None)
@given(st.tuples(_float(0.0, 1.0), _float(0.0, 1.0), _float(0.0, 1.0)).filter(lambda w: sum(w) > 0))
@example((0.5, 0.125, 0.0))     # found by this test: W_gamma came out -5.6e-17
def test_any_nonnegative_weights_are_accepted(w):
    """The file, CLI and GUI take weights >= 0, not all 0, and scale them to sum 1 (rounding must not reject them)."""
    prob = build_problem(dict(zip(("weights.W_t", "weights.W_V", "weights.W_gamma"), w)), BASE)
    ws = prob.weights
    assert min(ws.W_t, ws.W_V, ws.W_gamma) >= 0 and math.isclose(ws.W_t + ws.W_V + ws.W_gamma, 1.0)
