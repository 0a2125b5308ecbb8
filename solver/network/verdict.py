"""A definite answer when no label meets the tolerances: a finer grid that does, or `unreachable` with evidence.

The evidence comes from the network's global search, which a local optimiser cannot give:
- the reachable envelope at the target altitude (solver.network.envelope) on the grid solved and on a
  second, coarser grid: the target outside both means it is not a matter of resolution;
- which limit binds: the problem re-solved on the coarser grid with each of q*alpha, alpha_max, the
  pitch rate and the propellant relaxed in turn, by the smallest factor of a ladder that makes the target
  reachable.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

from ..model.problem import Problem, ProblemError
from ..model.schema import spec
from .envelope import describe

#: (name, label, factors tried, smallest first). A factor scales the limit (or both stages' propellant).
RELAXATIONS = (
    ("q_alpha_max", "q*alpha limit", (1.5, 2.0, 3.0)),
    ("alpha_max", "alpha_max", (1.25, 1.5, 2.0)),
    ("pitch_rate_max", "pitch-rate limit", (2.0, 4.0)),
    ("propellant", "propellant (both stages)", (1.1, 1.25, 1.5)),
)
#: A solid motor cannot be cut off: a vehicle that reaches the target's flight-path angle too fast needs less
#: propellant, not more. The propellant factors tried then.
OFFLOAD = (0.95, 0.9, 0.8)
ALPHA_MAX_CAP_RAD = math.radians(60.0)   # a relaxed alpha_max stays inside the aero tables' span
#: The second grid against the one solved (ArcModel.rescaled factors), and the one tried when the target is inside.
COARSE = dict(layers=0.5, bins=0.375, speed=1.5, controls=0.5, labels=0.5)
FINE = dict(layers=1.5, bins=2.0, speed=0.5, labels=2.0)


def _upper(key: str, cap: float = math.inf) -> float:
    """The SI upper bound of a field's range (and cap)."""
    s = spec(key)
    return min(s.hi * s.scale, cap)


def relaxed(problem: Problem, name: str, f: float) -> Problem | None:
    """The problem with one limit relaxed by factor f (capped at its field's range), or None when it has no
    such limit or the cap leaves no room to relax it."""
    c, v = problem.constraints, problem.vehicle
    if f == 1.0:
        return None if name == "pitch_rate_max" and c.pitch_rate_max is None else problem
    if name in ("q_alpha_max", "alpha_max", "pitch_rate_max"):
        cur = getattr(c, name)
        if cur is None:
            return None
        new = min(cur * f, _upper(f"constraints.{name}", ALPHA_MAX_CAP_RAD if name == "alpha_max" else math.inf))
        return problem.replace(constraints={name: new}) if new > cur else None
    hi = _upper("stage.1.propellant_mass")
    if any(s.propellant_mass * f > hi for s in v.stages):
        return None
    stages = tuple(dataclasses.replace(s, propellant_mass=s.propellant_mass * f) for s in v.stages)
    try:
        return problem.replace(vehicle=dataclasses.replace(v, stages=stages))
    except ProblemError:   # e.g. more propellant than the lift-off thrust raises: no room to relax it
        return None


def reachable(sol, lenient: bool = False) -> bool:
    """Optimal, or the target inside the envelope (lenient: or next to it)."""
    env = sol.verdict.get("envelope", {})
    return sol.status == "optimal" or bool(env.get("inside")) or (lenient and bool(env.get("near_target")))


def ladders(too_fast: bool) -> list[tuple[str, str, tuple]]:
    """RELAXATIONS, with the propellant offloaded (OFFLOAD) when the labels reach the target too fast."""
    return [(n, lab, OFFLOAD if n == "propellant" and too_fast else f) for n, lab, f in RELAXATIONS]


def binding_limits(problem: Problem, solve_fn: Callable, mode, too_fast: bool = False,
                   lenient: bool = False) -> list[dict]:
    """Each limit's relaxation on `problem` (already the coarse grid): the smallest change that reaches the target.

    The largest change is tried first; a limit whose largest relaxation does not reach the target is not
    binding on its own (one solve). Otherwise the factors are tried from the smallest change up. too_fast:
    the propellant is offloaded instead of added. lenient: a relaxation that brings labels next to the target
    counts (when the unrelaxed coarse grid has none there: the coarse grid rarely fills the tolerance band).
    """
    out = []
    for name, label, factors in ladders(too_fast):
        factors = [f for f in factors if relaxed(problem, name, f) is not None]
        if not factors:
            note = "off" if relaxed(problem, name, 1.0) is None else "at the top of its range"
            out.append(dict(limit=name, label=label, binding=False, note=note))
            continue
        top = solve_fn(mode.evidence(relaxed(problem, name, factors[-1])))
        row = dict(limit=name, label=label, binding=False, tried=list(factors))
        if reachable(top, lenient):
            # From the smallest change up, not a bisection: reachability on a grid need not grow monotonically
            # along a ladder (a bisection named alpha_max x2 where x1.25 already reached the target).
            for f in factors:
                sol = top if f == factors[-1] else solve_fn(mode.evidence(relaxed(problem, name, f)))
                if reachable(sol, lenient):
                    row.update(binding=True, factor=f, status=sol.status, value=_value(relaxed(problem, name, f), name))
                    break
        out.append(row)
    return out


def _value(problem: Problem, name: str) -> str:
    c = problem.constraints
    if name == "q_alpha_max":
        return f"{c.q_alpha_max:.0f} Pa rad"
    if name == "alpha_max":
        return f"{math.degrees(c.alpha_max):.1f} deg"
    if name == "pitch_rate_max":
        return f"{math.degrees(c.pitch_rate_max):.2f} deg/s"
    return " / ".join(f"{s.propellant_mass:.0f}" for s in problem.vehicle.stages) + " kg"


def binding_text(rows: list[dict]) -> str:
    named = [f"{r['label']} x{r['factor']:g} ({r['value']})" for r in rows if r.get("binding")]
    if not named:
        tried = ", ".join(f"x{r['tried'][-1]:g} {r['label']}" for r in rows if r.get("tried"))
        return f"no single limit relaxed alone (up to {tried}) reaches it"
    return "reachable with " + "; or ".join(named)


def _on_other_grid(sol, grid_problem, problem, mode, why: str, **extra):
    """sol, an optimal solve on another grid, as the answer: its verdict names the grid it was settled from."""
    v = dict(sol.verdict, refined_from=mode.grid_text(problem), **extra)
    kind = "finer" if mode.layers(grid_problem) > mode.layers(problem) else "coarser"
    return dataclasses.replace(sol, verdict=v, message=f"{sol.message}; on a {kind} grid "
                               f"({mode.grid_text(grid_problem)}): {why}")


def settle(problem: Problem, sol, solve_fn: Callable, mode):
    """The final Solution for a solve whose goal missed the tolerances (status tolerance_not_met or infeasible).

    Target inside the envelope, or next to it: the finer grid's solution if it meets the tolerances; else,
    inside on either grid, sol with the finer grid named; outside on both, the coarser grid's solution if it
    meets the tolerances, else status `unreachable`. Target well outside: a second, coarser grid (a finer one,
    solved in full, when the grid has the coarsest layers already); outside there too, status `unreachable`. An unreachable verdict
    carries both grids' envelopes (the second in verdict["second_grid"], with its "kind") and the binding
    limits, found on the coarser grid. mode: the problem's ArcModel class (its rescaled, evidence and
    grid_text).
    """
    env = sol.verdict["envelope"]
    verdict = dict(sol.verdict)
    coarse = mode.rescaled(problem, **COARSE)
    if env["inside"] or env.get("near_target"):
        # Labels at or next to the target: a finer grid may fill the tolerance band.
        fine = mode.rescaled(problem, **FINE)
        fsol = solve_fn(fine)
        grid = mode.grid_text(fine)
        if fsol.status == "optimal":
            return _on_other_grid(fsol, fine, problem, mode, "the documented grid's labels surrounded the target "
                                  "but none met the tolerances")
        fenv = fsol.verdict["envelope"]
        verdict["finer_grid"] = dict(grid=grid, status=fsol.status, envelope=fenv)
        if env["inside"] or fenv["inside"] or not mode.refines(problem):
            where = "inside" if env["inside"] or fenv["inside"] else "next to"
            msg = (f"{sol.message}. The target lies {where} the reachable envelope but no label meets the tolerances, "
                   f"also on a finer grid ({grid}); refine the grid further"
                   + ("" if mode.refines(problem) else ", or turn the terminal refinement on"))
            return dataclasses.replace(sol, verdict=verdict, message=msg)
        # Outside the envelope on this grid and on the finer one, the refinement tried on both. A grid's
        # reach is not monotone in its size (a coarser grid's labels may land where a finer one's do not), so
        # the coarser grid is solved too, with its refinement: optimal there is the answer.
        if mode.layers(coarse) < mode.layers(problem):   # (a grid at the coarsest layers was solved already)
            csol = solve_fn(coarse)
            if csol.status == "optimal":
                return _on_other_grid(csol, coarse, problem, mode, "neither the documented grid's labels nor a finer "
                                      "grid's met the tolerances", finer_grid=verdict["finer_grid"])
            verdict["coarser_grid"] = dict(grid=mode.grid_text(coarse), status=csol.status,
                                           envelope=csol.verdict["envelope"])
        verdict["second_grid"] = second = dict(verdict["finer_grid"], kind="finer")
        senv = fenv
    elif mode.layers(coarse) >= mode.layers(problem):
        # The grid solved has the coarsest layers already (an explorer preset): the second grid is a finer one, solved
        # in full. A coarse grid's "outside" is weak evidence (measured: the rotating preset called 67.5 and
        # 74.5 deg unreachable, which the documented 3-D grid reaches).
        fine = mode.rescaled(problem, **FINE)
        fsol = solve_fn(fine)
        if fsol.status == "optimal":
            return _on_other_grid(fsol, fine, problem, mode, "the target lay outside this coarse grid's labels")
        senv = fsol.verdict["envelope"]
        verdict["second_grid"] = second = dict(grid=mode.grid_text(fine), status=fsol.status, envelope=senv,
                                               kind="finer")
    else:
        csol = solve_fn(mode.evidence(coarse))
        senv = csol.verdict["envelope"]
        verdict["second_grid"] = second = dict(grid=mode.grid_text(coarse), status=csol.status, envelope=senv,
                                               kind="coarser")
        if reachable(csol):
            msg = (f"{sol.message}. The coarser grid ({second['grid']}) reaches the target but this one "
                   f"does not: refine the grid")
            return dataclasses.replace(sol, verdict=verdict, message=msg)
    gaps = [e.get("speed_gap_m_s") for e in (env, senv)]
    too_fast = next((g < 0 for g in gaps if g is not None and math.isfinite(g)), False)
    # Next to the target already (on the coarse grid, or on the grids solved): only inside counts. The coarse
    # grid is the one solved when it had the coarsest layers already.
    coarse_env = senv if second["kind"] == "coarser" else env if mode.layers(coarse) >= mode.layers(problem) else None
    lenient = coarse_env is not None and not coarse_env.get("near_target")
    rows = binding_limits(coarse, solve_fn, mode, too_fast=too_fast, lenient=lenient)
    verdict["diagnosis"] = rows
    verdict["binding"] = binding_text(rows)
    msg = f"unreachable: {describe(env)}; on a {second['kind']} grid too ({describe(senv)}). {verdict['binding']}"
    return dataclasses.replace(sol, status="unreachable", message=msg, verdict=verdict)
