"""A fast answer, then a certified one: the network's solution checked by direct collocation seeded with its path.

The network's answer is global and guess-free but sits on a grid; the collocation (solver.baselines.collocation,
CasADi + IPOPT on the smooth model, the same q*alpha, alpha and pitch-rate limits) is local but continuous.
Seeded by the network, it either confirms the answer, improves it, or finds a flight the network missed:

- an `optimal` network answer: one collocation run from its path. The better of the two flights is the answer;
  the collocation's counts only once re-flown with solve_ivp on the exact model within the terminal tolerances
  (summary["source"] says which it is).
- any other answer: collocation runs from the nearest labels' paths (the network's closest top labels) and the
  eq 9 program, each approaching the q*alpha limit by continuation. A run that converges to a flight within the
  tolerances makes the answer `optimal`. Otherwise `unreachable` needs both methods' evidence: the network's
  envelope well outside the target, or every collocation run reporting the problem locally infeasible. Where the
  two do not settle it, the status is `undecided`, with what each method found.

summary["certificate"] records every run. The collocation's flight is checked against the same tolerances as
the network's goal (Problem.tolerances) and the target altitude to TARGET_ALTITUDE_TOLERANCE_M.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Callable

from .model.problem import Problem
from .model.trajectory import terminal_figures
from .network.modes import mode_of
from .network.solution import Solution
from .network.solve import solve as network_solve

log = logging.getLogger(__name__)

CERTIFY_MESH = (60, 90)          #: collocation intervals (stage 1, stage 2): within 0.2 % of the 120 + 180 optimum
CERTIFY_CPU_S = 20.0             #: s, IPOPT's CPU limit on one solve of a certification
EDGE_CONTINUATION = (4.0, 2.0, 1.0)   #: q*alpha multiples, each warm-started from the last (roomy and edge problems)
NEAREST_SEEDS = 3                #: the nearest labels' paths tried before a non-optimal answer stands
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
INFEASIBLE = ("Infeasible_Problem_Detected",)
#: The network's evidence alone settles `unreachable` when the target is this many flight-path tolerances
#: outside the envelope on both grids (no label near it): a local optimiser that fails there adds nothing.
FAR_OUTSIDE_TOLERANCES = 5.0
MARGIN = "propellant_left_kg"


def certifiable(problem: Problem) -> str | None:
    """None when the problem's answers can be certified, else why not (one phrase)."""
    if problem.options.mode != "dynamic":
        return f"the {problem.options.mode} mode's chords are not flight"
    if problem.mission.insertion == "free":
        return ("the two-phase collocation takes no free insertion on an elliptic orbit; the multi-phase one "
                "(solver.baselines.collocation_phases.solve_problem, seconds to minutes) checks it apart")
    if problem.model.dynamics != "planar":
        return "the 3-D collocation takes about a minute: run `compare` for it"
    from .baselines.collocation import two_phase_reason
    return two_phase_reason(problem)


def solve(problem: Problem, on_layer=None, cancel=None, *, verdict: bool = True, polish: bool = True,
          certify: bool = True, stop: Callable[[], bool] | None = None) -> Solution:
    """Solve the layered network of `problem` (solver.network.solve.solve, with its arguments), then certify
    the answer by collocation (certify=False: the network's answer only). See the module docstring."""
    if problem.options.objective == "max_payload":
        sol = _max_payload(problem, on_layer, cancel, verdict, polish)
    else:
        sol = network_solve(problem, on_layer, cancel, verdict=verdict, polish=polish)
    if not certify or sol.status == "cancelled":
        return sol
    return certify_solution(sol, stop=stop)


def _max_payload(problem: Problem, on_layer, cancel, verdict: bool, polish: bool) -> Solution:
    """The network's solve at the largest upper mass that reaches the target (solver.network.payload); at the
    problem's own upper mass when none does (its status then says why)."""
    from .network.payload import max_payload, with_upper_mass
    from .network import energy
    search = problem.replace(options={"objective": "min_time"})
    inner = lambda p: network_solve(p, on_layer, cancel, verdict=verdict, polish=polish)
    # The energy network polishes from the last answer where its sweep's path no longer reaches the orbit.
    retry = (lambda p, best: energy.solve(p, warm=best)) if energy.flies(problem) else None
    best, history = max_payload(search, inner, stop=(lambda: cancel.is_set()) if cancel is not None else None,
                                retry=retry)
    if best is None:
        sol = network_solve(problem, on_layer, cancel, verdict=verdict, polish=polish)
        sol.summary["max_payload"] = dict(upper_mass_kg=None, solves=len(history) + 1,
                                          history=[dict(upper_mass_kg=u, status=st, margin_kg=m)
                                                   for u, st, m in history])
        return sol
    found = best.summary["max_payload"]["upper_mass_kg"]
    best.summary["max_payload_kg"] = found
    return dataclasses.replace(best, problem=with_upper_mass(problem, found),
                               message=f"largest upper mass {found:.1f} kg ({len(history)} solves); " + best.message)


def certify_solution(sol: Solution, stop: Callable[[], bool] | None = None) -> Solution:
    """sol checked by collocation seeded with the network's paths (the module docstring); a failure of the
    collocation itself is recorded in the certificate, never raised."""
    why = certifiable(sol.problem)
    if why is not None:
        return _with_certificate(sol, dict(status="not run", reason=why))
    if sol.summary.get("certificate", {}).get("status") not in (None, "pending"):
        return sol
    try:
        import casadi  # noqa: F401
    except ImportError as e:
        return _with_certificate(sol, dict(status="not run", reason=f"casadi is not importable ({e})"))
    t0 = time.perf_counter()
    if sol.status == "optimal":
        out = _certify_optimal(sol, stop)
    else:
        out = _certify_other(sol, stop)
    cert = out.summary["certificate"]
    cert["wall_time_s"] = time.perf_counter() - t0
    out.summary["total_time_s"] = sol.summary.get("total_time_s", 0.0) + cert["wall_time_s"]
    return out


# ------------------------------------------------------------------------------------------------ runs

def _collocate(problem: Problem, seed, continuation, stop=None):
    """(CollocationResult or None, error text): one collocation run from a seed trajectory (or "program")."""
    from .baselines.collocation import solve_collocation
    opts = {"ipopt.max_cpu_time": CERTIFY_CPU_S}
    try:
        if isinstance(seed, str):
            co = solve_collocation(problem, *CERTIFY_MESH, guesses=(seed,), continuation=continuation,
                                   polish=False, ipopt_options=opts, stop=stop, abandon_failed=True)
        else:
            co = solve_collocation(problem, *CERTIFY_MESH, guesses=("network",), network=seed,
                                   network_continuation=continuation, polish=False, ipopt_options=opts, stop=stop,
                                   abandon_failed=True)
    except Exception as e:   # noqa: BLE001 -- a failed certification leaves the network's answer standing
        log.warning("collocation failed: %s: %s", type(e).__name__, e)
        return None, f"{type(e).__name__}: {e}"
    return co, ""


def _run_row(seed_name: str, co, err: str) -> dict:
    if co is None:
        return dict(seed=seed_name, status="error", converged=False, message=err)
    refl = co.reflight
    return dict(seed=seed_name, status=co.status, converged=co.status in CONVERGED and co.success,
                margin_kg=_num(refl.get(MARGIN)), flight_within_tolerance=bool(refl.get("within_tolerance")),
                dV_m_s=_num(refl.get("dV_m_s")), dgamma_deg=_num(refl.get("dgamma_deg")), dh_m=_num(refl.get("dh_m")),
                q_alpha_factors=[st["q_alpha_factor"] for st in co.runs[0].stages] if co.runs else [],
                iterations=co.iterations, wall_time_s=co.total_wall_time_s)


def _num(x):
    return float(x) if x is not None and math.isfinite(float(x)) else None


def _good(co) -> bool:
    """A converged run whose solve_ivp re-flight on the exact model ends within the terminal tolerances."""
    return co is not None and co.success and co.status in CONVERGED and bool(co.reflight.get("within_tolerance"))


# ------------------------------------------------------------------------------------------------ answers

def _certify_optimal(sol: Solution, stop) -> Solution:
    from .baselines.collocation import NETWORK_CONTINUATION
    prob = sol.problem
    co, err = _collocate(prob, sol.trajectory, NETWORK_CONTINUATION, stop)
    rows = [_run_row("network", co, err)]
    if not _good(co) and not (stop is not None and stop()):
        # The network's path already meets the limits; a run that still fails is retried from the looser limits.
        co2, err2 = _collocate(prob, sol.trajectory, EDGE_CONTINUATION, stop)
        rows.append(_run_row("network (q*alpha continuation)", co2, err2))
        co = co2 if _good(co2) else co
    net = sol.summary.get(MARGIN)
    cert = dict(mesh=list(CERTIFY_MESH), runs=rows, network_margin_kg=_num(net))
    if not _good(co):
        cert.update(status="not confirmed", collocation_status=rows[-1]["status"],
                    reason="no collocation run converged to a flight within the tolerances")
        return _with_certificate(sol, cert, note="; not certified: the collocation seeded by it did not converge "
                                 f"to a flight within the tolerances ({rows[-1]['status']})")
    col = co.reflight[MARGIN]
    cert.update(collocation_status=co.status, collocation_margin_kg=float(col),
                network_share=float(net / col) if net is not None and col > 0 else None)
    if net is not None and col <= net:
        cert["status"] = "certified"
        return _with_certificate(sol, cert, note=f"; certified: the collocation seeded by it keeps {col:.1f} kg "
                                 f"(the network {100 * net / col:.1f} % of it)" if col > 0 else "; certified")
    cert["status"] = "improved"
    out = _collocation_answer(sol, co, "optimal", cert)
    share = f"{100 * net / col:.1f} %" if net is not None and col > 0 else "n/a"
    return dataclasses.replace(out, message=sol.message + f"; the collocation seeded by the network's path flies "
                               f"{col:.1f} kg (the network's {net:.1f} kg is {share} of it), re-flown within the "
                               f"tolerances: that flight is the answer")


def _certify_other(sol: Solution, stop) -> Solution:
    prob = sol.problem
    seeds = [("nearest label", sol.trajectory)] if _has_path(sol.trajectory) else []
    seeds += [(f"label {k + 2}", tr) for k, tr in enumerate(sol.seeds[: NEAREST_SEEDS - 1]) if _has_path(tr)]
    seeds.append(("eq 9 program", "program"))
    if sol.status == "unreachable" and _far_outside(sol):
        seeds = seeds[:1]   # the network's evidence is strong: one run from the nearest label is enough
    rows, best = [], None
    for name, seed in seeds:
        if stop is not None and stop():
            break
        co, err = _collocate(prob, seed, EDGE_CONTINUATION, stop)
        rows.append(_run_row(name, co, err))
        if _good(co) and (best is None or co.reflight[MARGIN] > best.reflight[MARGIN]):
            best = co
            break   # a flight within the tolerances settles it: optimal
    cert = dict(mesh=list(CERTIFY_MESH), runs=rows, network_status=sol.status)
    if best is not None:
        col = float(best.reflight[MARGIN])
        cert.update(status="found", collocation_status=best.status, collocation_margin_kg=col, network_share=None)
        out = _collocation_answer(sol, best, "optimal", cert)
        return dataclasses.replace(out, message=f"optimal: the collocation seeded by the network's "
                                   f"{rows[-1]['seed']} path reaches the target ({col:.1f} kg left, re-flown within "
                                   f"the tolerances); the network alone said: {sol.message}")
    statuses = ", ".join(f"{r['seed']}: {r['status']}" for r in rows) or "none run"
    converged_off = [r for r in rows if r["converged"] and not r["flight_within_tolerance"]]
    all_infeasible = bool(rows) and all(r["status"] in INFEASIBLE for r in rows)
    if sol.status == "unreachable" and not converged_off and (_far_outside(sol) or all_infeasible):
        cert.update(status="unreachable", collocation_status=statuses)
        return _with_certificate(sol, cert, note=f"; the collocation agrees (from {len(rows)} seeds: {statuses})")
    if sol.status != "unreachable":
        cert.update(status="not found", collocation_status=statuses)
        return _with_certificate(sol, cert, note=f"; no collocation run found a flight within the tolerances "
                                 f"({statuses})")
    cert.update(status="undecided", collocation_status=statuses)
    found = ("a collocation run converged but its re-flight misses the tolerances" if converged_off else
             "the collocation neither converged nor proved the problem infeasible")
    msg = (f"undecided: the network found no label within the tolerances ({sol.message}); {found} "
           f"({statuses}). Neither rules the target out: refine the grid or relax a limit")
    return _with_certificate(dataclasses.replace(sol, status="undecided", message=msg), cert)


def _has_path(traj) -> bool:
    t = traj.get("t") if isinstance(traj, dict) else None
    return t is not None and len(t) >= 2


def _far_outside(sol: Solution) -> bool:
    """The network's envelope puts the target well outside on both grids (no label near it)."""
    v = sol.verdict
    envs = [v.get("envelope", {}), v.get("second_grid", {}).get("envelope", {})]
    tol_g = math.degrees(sol.problem.tolerances[1] or 0.0)
    far = []
    for env in envs:
        if not env or env.get("inside") or env.get("near_target"):
            return False
        gap = env.get("gamma_gap_deg")
        far.append(gap is not None and math.isfinite(gap) and tol_g > 0 and abs(gap) >= FAR_OUTSIDE_TOLERANCES * tol_g)
    return all(far)


def _collocation_answer(sol: Solution, co, status: str, cert: dict) -> Solution:
    """sol with the collocation's re-flown flight as its trajectory (summary["source"] = "collocation")."""
    prob = sol.problem
    traj = co.reflight_trajectory
    model = mode_of(prob)(prob)
    summary = dict(sol.summary)
    summary.update(terminal_figures(prob, traj, model.P))
    summary.update(source="collocation", certificate=cert, certified=True)
    resim = {k: v for k, v in co.resim.items()}
    resim["reference"] = "collocation states"
    return dataclasses.replace(sol, status=status, trajectory=traj, summary=summary, resim=resim,
                               pending_polish=None)


def _with_certificate(sol: Solution, cert: dict, note: str = "") -> Solution:
    summary = dict(sol.summary, certificate=cert, certified=cert.get("status") in ("certified", "improved", "found"))
    summary.setdefault("source", "network")
    return dataclasses.replace(sol, summary=summary, message=sol.message + note)


def margins(sol: Solution) -> tuple[float | None, float | None]:
    """(the answer's margin, the collocation's margin) in kg; None where there is none."""
    cert = sol.summary.get("certificate", {})
    return _num(sol.summary.get(MARGIN)) if sol.status == "optimal" else None, cert.get("collocation_margin_kg")


__all__ = ["CERTIFY_MESH", "certifiable", "certify_solution", "margins", "solve"]
