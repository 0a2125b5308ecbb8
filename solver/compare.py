"""The methods side by side on one problem: the network in every registered mode, the GA and the collocation
optimum, each as one table row of the same fields. `launch.py compare` (explorer.report) and bench/ read these.
"""
from __future__ import annotations

import math
import time
import traceback

import numpy as np

from .baselines.common import within_target
from .network.modes import MODES, mode_class, variant
from .network.solve import solve

# ---------------------------------------------------------------------------------------------
# Running the methods

def run_network(prob, mode: str, log=print) -> dict:
    """solve() in one mode; a missing mode (ImportError) or a failure is recorded, not raised."""
    entry = dict(method=f"network-{mode}", kind="network", mode=mode)
    t = time.perf_counter()
    try:
        sol = solve(prob.replace(options={"mode": mode}))
    except ImportError as e:
        entry.update(available=False, error=f"mode {mode!r} is not available: {e}")
        log(f"network [{mode}]: not available ({e})")
        return entry
    except Exception as e:   # noqa: BLE001 -- a failed method is reported, the others still run
        entry.update(available=False, error=f"mode {mode!r} failed: {type(e).__name__}: {e}",
                     traceback=traceback.format_exc())
        log(f"network [{mode}]: failed ({type(e).__name__}: {e})")
        return entry
    wall = time.perf_counter() - t
    entry.update(available=True, solution=sol, wall_total_s=wall)
    log(f"network [{mode}]: {sol.status}, t_f = {sol.summary['flight_time_s']:.4g} s, "
        f"{sol.summary['solve_time_s']:.2f} s sweep, {wall:.2f} s with re-simulation")
    return entry


def run_all(prob, ga_population: int = 50, ga_generations: int = 100, seed: int = 1, modes=tuple(MODES),
            collocation_guesses=("linear", "program", "ga", "network"), log=print) -> list[dict]:
    """Every method on `prob`: the network in each mode, the GA, the collocation reference.

    The collocation's "network" guess is the first optimal network solution of a mode whose trajectory is
    flown (not the paper mode's interpolated one); without one that guess is skipped.
    """
    from .baselines.collocation import solve_collocation
    from .baselines.ga import run_ga
    if prob.model.dynamics == "rotating":
        return _run_all_rotating(prob, modes, collocation_guesses, log)
    entries = [run_network(prob, m, log) for m in modes]
    t = time.perf_counter()
    ga = run_ga(prob, pop_size=ga_population, n_gen=ga_generations, seed=seed)
    log(f"GA: {ga.n_evals} evaluations in {ga.wall_time_s:.2f} s; best fitness {ga.fitness:.1f}, "
        f"t_f = {ga.summary['flight_time_s']:.2f} s, max |q alpha| = {ga.summary['max_q_alpha']:.0f} Pa rad")
    entries.append(dict(method="GA", kind="ga", available=True, result=ga, wall_total_s=time.perf_counter() - t))
    t = time.perf_counter()
    flown = [e["solution"] for e in entries if e["kind"] == "network" and e.get("available")
             and e["solution"].status == "optimal"
             and mode_class(e["mode"]).flown == "attitude"]
    guesses = tuple(g for g in collocation_guesses if g != "network" or flown)
    co = solve_collocation(prob, guesses=guesses, ga_program=ga.params(), network=flown[0] if flown else None,
                           verbose=True)
    log(f"collocation: {co.status} from the {co.guess!r} guess, t_f = {co.t_f:.3f} s, "
        f"{co.wall_time_s:.1f} s, {co.iterations} IPOPT iterations")
    entries.append(dict(method="collocation", kind="collocation", available=True, result=co,
                        wall_total_s=time.perf_counter() - t))
    return entries


def _run_all_rotating(prob, modes, collocation_guesses, log) -> list[dict]:
    """run_all over the rotating Earth: the network in each mode that flies 3-DOF arcs, the 3-D collocation
    (seeded by the network); the GA and the paper mode fly planar models only, so their rows say so."""
    from .baselines.collocation_rotating import GUESSES, solve_collocation_rotating
    entries = []
    for m in modes:
        if prob.model.dynamics in variant(mode_class(m), prob.model.dynamics).dynamics:
            entries.append(run_network(prob, m, log))
        else:
            entries.append(dict(method=f"network-{m}", kind="network", mode=m, available=False,
                                error=f"the {m} mode flies planar arcs only"))
    entries.append(dict(method="GA", kind="ga", available=False,
                        error="the GA flies the planar eq 9 program only (not the rotating model)"))
    flown = [e["solution"] for e in entries if e.get("available") and e["solution"].status == "optimal"]
    # The network's answer when there is one (the eq 9 program flown forward converges to the same optimum, at
    # the cost of a second chain); else the program.
    guesses = ("network",) if flown and "network" in collocation_guesses else tuple(
        g for g in collocation_guesses if g in GUESSES and g != "network")
    if not guesses:
        entries.append(dict(method="collocation", kind="collocation", available=False,
                            error="no initial guess: the network found no optimal ascent to start from"))
        return entries
    t = time.perf_counter()
    co = solve_collocation_rotating(prob, network=flown[0] if flown else None, guesses=guesses, verbose=True)
    log(f"collocation (3-D): {co.status} from the {co.guess!r} guess, t_f = {co.t_f:.3f} s, "
        f"{co.wall_time_s:.1f} s, {co.iterations} IPOPT iterations")
    entries.append(dict(method="collocation", kind="collocation", available=True, result=co,
                        wall_total_s=time.perf_counter() - t))
    return entries


def _finite(x):
    return x is not None and isinstance(x, (int, float, np.floating)) and math.isfinite(float(x))


def method_row(prob, e: dict) -> dict:
    """One table row (plain floats/None), the same fields for every method."""
    row = dict(method=e["method"], available=e.get("available", False))
    if not row["available"]:
        row["status"] = e.get("error", "not run")
        return row
    mi = prob.mission
    if e["kind"] == "network":
        sol = e["solution"]
        s, r, tr = sol.summary, sol.resim, sol.trajectory
        h_f, V_f, g_f = float(tr["h"][-1]), float(tr["V"][-1]), float(tr["gamma"][-1])
        left = s["propellant_left_kg"]
        row.update(status=sol.status, flight_time_s=s["flight_time_s"], final_mass_kg=s["final_mass_kg"],
                   dh_m=h_f - prob.target_altitude, dV_m_s=s["dV_m_s"], dV_pct=100 * s["dV_rel"],
                   dgamma_deg=s["dgamma_deg"], max_q_kpa=s["max_q_pa"] / 1e3, max_q_alpha=s["max_q_alpha"],
                   wall_time_s=s["solve_time_s"], wall_total_s=e["wall_total_s"],
                   evaluations=s.get("arcs_evaluated"), evaluations_kind="arcs",
                   propellant_left_kg=left)
        within = within_target(prob, h_f, V_f, g_f)
    else:
        res = e["result"]
        s, r = res.summary, res.resim
        within = bool(s["within_tolerance"])
        row.update(status=s["status"], flight_time_s=s["flight_time_s"], final_mass_kg=s["final_mass_kg"],
                   dh_m=s["dh_m"], dV_m_s=s["dV_m_s"], dV_pct=100 * s["dV_rel"], dgamma_deg=s["dgamma_deg"],
                   max_q_kpa=s["max_q_pa"] / 1e3, max_q_alpha=s["max_q_alpha"], wall_time_s=res.wall_time_s,
                   wall_total_s=e["wall_total_s"], propellant_left_kg=s["propellant_left_kg"])
        if e["kind"] == "ga":
            row.update(evaluations=res.n_evals, evaluations_kind="flights")
        else:
            row.update(evaluations=res.iterations, evaluations_kind="IPOPT iterations")
        h_f, V_f, g_f = s["final_altitude_m"], s["final_V_m_s"], math.radians(s["final_gamma_deg"])
    row["q_alpha_limit"] = prob.constraints.q_alpha_max
    row["q_alpha_violation"] = max(row["max_q_alpha"] - prob.constraints.q_alpha_max, 0.0)
    row["within_tolerance"] = within
    row["propellant_margin_kg"] = row["propellant_left_kg"] if within else None
    row.update(resim_status=r.get("status"), resim_final_dh_m=r.get("final_dh_m"), resim_final_dV_m_s=r.get("final_dV_m_s"),
               resim_final_dgamma_deg=r.get("final_dgamma_deg"), resim_max_dh_m=r.get("max_dh_m"),
               resim_max_dV_m_s=r.get("max_dV_m_s"))
    # The re-flown trajectory's own terminal state (method's final state + divergence at its final time).
    if all(_finite(r.get(k)) for k in ("final_dh_m", "final_dV_m_s", "final_dgamma_deg")) and \
            abs(r.get("t_end_s", math.nan) - (row["flight_time_s"] + mi.t0)) < 1e-6:
        hr, Vr, gr = h_f + r["final_dh_m"], V_f + r["final_dV_m_s"], g_f + math.radians(r["final_dgamma_deg"])
        row.update(reflown_dV_pct=100 * (Vr - mi.v_f) / mi.v_f, reflown_dgamma_deg=math.degrees(gr - mi.gamma_f),
                   reflown_dh_m=hr - prob.target_altitude, reflown_within_tolerance=within_target(prob, hr, Vr, gr))
    else:
        row.update(reflown_dV_pct=None, reflown_dgamma_deg=None, reflown_dh_m=None, reflown_within_tolerance=False)
    return {k: (float(v) if isinstance(v, (np.floating, np.integer)) and not isinstance(v, bool) else v)
            for k, v in row.items()}
