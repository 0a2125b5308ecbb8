"""The largest payload that reaches the target (options.objective = "max_payload"), found by the solver.

The propellant left in the last stage falls as the upper mass grows, smoothly and nearly linearly (each extra
kilogram costs the propellant to carry it, or, with a stage loaded to its full burn, frees unburnt propellant
less than one-for-one). The search brackets the root of margin(upper mass) = 0 between an upper mass whose solve
keeps propellant and one whose solve does not reach the target (or keeps none), and closes it by secant steps
(false position), a bisection whenever the bracket's far end has no margin to interpolate. Each step is a whole
solve of the problem at that upper mass; the answer is the solve of the largest upper mass that reaches the target.
"""
from __future__ import annotations

import dataclasses
import logging
import math
from typing import Callable

from ..model.problem import Problem, ProblemError

log = logging.getLogger(__name__)

MARGIN_KEY = "propellant_left_kg"
PAYLOAD_TOL_KG = 0.5          #: kg: the search stops once the kept margin is below this (or the bracket as narrow)
MAX_SOLVES = 10               #: solves at most
FIRST_STEP_FRACTION = 1.0     #: the first step adds this fraction of the margin to the upper mass
SHRINK = 0.5                  #: an unreachable start: the upper mass is scaled by this until a solve reaches


def margin_of(sol) -> float | None:
    """kg of propellant left when the solve reached the target (optimal), else None."""
    if sol.status != "optimal":
        return None
    m = sol.summary.get(MARGIN_KEY)
    return m if m is not None and math.isfinite(m) else None


def with_upper_mass(problem: Problem, upper_mass: float) -> Problem:
    return problem.replace(vehicle=dataclasses.replace(problem.vehicle, upper_mass=float(upper_mass)))


def max_payload(problem: Problem, solve: Callable[[Problem], object], tol_kg: float = PAYLOAD_TOL_KG,
                max_solves: int = MAX_SOLVES, stop: Callable[[], bool] | None = None,
                retry: Callable[[Problem, object], object] | None = None):
    """(the solve at the largest upper mass found to reach the target, history): `solve(problem)` returns a
    Solution; history lists (upper mass kg, status, margin kg or None) in the order solved. retry(problem, best):
    a second try at an upper mass whose solve missed, from the best solve so far (a warm start). The solve returned
    carries summary["max_payload"] with the search's figures; None when no upper mass reached the target."""
    history: list[tuple[float, str, float | None]] = []
    kept: list = []   # the best solve so far, for retry

    def run(upper: float):
        p = with_upper_mass(problem, upper)
        try:
            sol = solve(p)
        except ProblemError as e:   # e.g. an upper mass the lift-off thrust cannot raise
            history.append((upper, f"invalid: {e}", None))
            return None, None
        m = margin_of(sol)
        if (m is None or m <= 0.0) and retry is not None and kept:
            warm = retry(p, kept[-1])
            if margin_of(warm) is not None and margin_of(warm) > (m or 0.0):
                sol, m = warm, margin_of(warm)
        if m is not None and m > 0.0:
            kept.append(sol)
        history.append((upper, sol.status, m))
        log.info("max payload: upper mass %.2f kg -> %s, margin %s", upper, sol.status,
                 "-" if m is None else f"{m:.2f} kg")
        return sol, m

    lo_mass = problem.vehicle.upper_mass
    hi_mass = None                     # the least upper mass seen that kept none or did not reach the target
    best, lo_margin = run(lo_mass)
    while lo_margin is None and len(history) < max_solves and lo_mass > tol_kg:
        if stop is not None and stop():
            break
        hi_mass = lo_mass
        lo_mass *= SHRINK
        best, lo_margin = run(lo_mass)
    if lo_margin is None:
        return None, history
    reached = [(lo_mass, lo_margin)]   # (upper mass, margin > 0) of the solves that kept propellant
    while lo_margin > tol_kg and len(history) < max_solves and not (stop is not None and stop()):
        if hi_mass is not None and hi_mass - lo_mass <= tol_kg:
            break
        trial = lo_mass + FIRST_STEP_FRACTION * lo_margin
        if len(reached) >= 2:   # the secant through the two largest reached upper masses, to margin 0
            (m1, l1), (m2, l2) = sorted(reached)[-2:]
            if l1 > l2:
                trial = m2 + l2 * (m2 - m1) / (l1 - l2)
        if hi_mass is not None and not lo_mass < trial < hi_mass:
            trial = 0.5 * (lo_mass + hi_mass)
        sol, m = run(trial)
        if m is not None and m > 0.0:
            lo_mass, lo_margin, best = trial, m, sol
            reached.append((trial, m))
        else:
            hi_mass = trial if hi_mass is None else min(hi_mass, trial)
    best.summary["max_payload"] = dict(upper_mass_kg=lo_mass, margin_kg=lo_margin, solves=len(history),
                                       unreached_kg=hi_mass,
                                       history=[dict(upper_mass_kg=u, status=s, margin_kg=m) for u, s, m in history])
    return best, history
