"""The methods side by side on one problem: the network in every registered mode, the GA and the collocation
optimum, each as one table row of the same fields. `launch.py compare` (explorer.report) and bench/ read these.

A free insertion on an elliptic orbit (solver.network.energy.flies) is the energy-layered network's against the
multi-phase collocation (solver.baselines.collocation_phases); its rows carry the orbit's element errors in place
of the altitude, speed and flight-path errors.
"""
from __future__ import annotations

import math
import time
import traceback

import numpy as np

from .baselines.common import within_target
from .model.schema import ProblemError
from .network import energy
from .network.modes import MODES, mode_class, mode_of, variant
from .network.solve import solve

#: Why a free insertion has no GA row.
GA_FREE_INSERTION = "the GA flies the planar eq 9 program to an insertion altitude only (not a free insertion in 3-D)"
ECI_COLUMNS = ("x", "y", "z", "vx", "vy", "vz")   # a rotating trajectory's inertial state columns

# ---------------------------------------------------------------------------------------------
# Running the methods

def _failed(entry: dict, what: str, who: str, e: Exception, log) -> dict:
    """entry marked unavailable by exception e (its error line and traceback), logged as who's failure."""
    entry.update(available=False, error=f"{what}: {type(e).__name__}: {e}", traceback=traceback.format_exc())
    log(f"{who}: failed ({type(e).__name__}: {e})")
    return entry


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
        return _failed(entry, f"mode {mode!r} failed", f"network [{mode}]", e, log)
    wall = time.perf_counter() - t
    entry.update(available=True, solution=sol, wall_total_s=wall)
    log(f"network [{mode}]: {sol.status}, t_f = {sol.summary['flight_time_s']:.4g} s, "
        f"{sol.summary['solve_time_s']:.2f} s sweep, {wall:.2f} s with re-simulation")
    return entry


def run_all(prob, ga_population: int = 50, ga_generations: int = 100, seed: int = 1, modes=tuple(MODES),
            collocation_guesses=("linear", "program", "ga", "network"), log=print) -> list[dict]:
    """Every method on `prob`: the network in each mode, the GA, the collocation reference.

    The collocation's "network" guess is the first optimal network solution of a mode whose trajectory is
    flown (not the paper mode's interpolated one); without one that guess is skipped. A free insertion is the
    energy-layered network's against the multi-phase collocation (_run_all_free).
    """
    if energy.flies(prob):
        return _run_all_free(prob, modes, log)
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


def _run_all_free(prob, modes, log) -> list[dict]:
    """run_all for a free insertion: the network in each mode that takes it (the energy-layered network answers
    for the dynamic mode; mode_of says why another does not), the multi-phase collocation from its own guess (it
    takes no seed); the GA's row says why it does not run."""
    entries = []
    for m in modes:
        try:
            mode_of(prob.replace(options={"mode": m}))
        except ProblemError as e:
            entries.append(dict(method=f"network-{m}", kind="network", mode=m, available=False, error=str(e)))
            continue
        entries.append(run_network(prob, m, log))
    entries.append(dict(method="GA", kind="ga", available=False, error=GA_FREE_INSERTION))
    entries.append(run_phases(prob, log))
    return entries


def run_phases(prob, log=print) -> dict:
    """The multi-phase collocation (collocation_phases.solve_problem) and its re-flight as a compare entry: the
    result, its trajectory columns and its re-flight as a resim (final_dr_m, final_dv_m_s, final_dm_kg and the
    flight). A missing casadi, a problem it does not take or a failure is recorded, not raised."""
    entry = dict(method="collocation", kind="collocation_phases")
    t = time.perf_counter()
    try:
        from .baselines import collocation_phases as cp
        res = cp.solve_problem(prob, verbose=True)
    except Exception as e:   # noqa: BLE001 -- a failed method is reported, the others still run
        return _failed(entry, "the multi-phase collocation failed", "collocation (multi-phase)", e, log)
    wall = time.perf_counter() - t
    try:
        rf = cp.reflight(res)
        resim = dict(status="ok", final_dr_m=rf["dr_m"], final_dv_m_s=rf["dv_m_s"], final_dm_kg=rf["dm_kg"],
                     max_phase_end_dr_m=rf["max_phase_end_dr_m"], max_phase_end_dv_m_s=rf["max_phase_end_dv_m_s"],
                     flight=rf["flight"])
    except Exception as e:   # noqa: BLE001 -- the optimum stands; its row says the check did not run
        rf, resim = None, dict(status=f"re-flight failed: {type(e).__name__}: {e}")
    entry.update(available=True, result=res, trajectory=cp.trajectory(res), reflight=rf, resim=resim,
                 wall_total_s=time.perf_counter() - t)
    log(f"collocation (multi-phase): {res.status}, final mass {res.final_mass:.2f} kg, t_f = {res.final_time:.3f} s, "
        f"{wall:.1f} s, {res.iterations} IPOPT iterations")
    return entry


def _finite(x):
    return x is not None and isinstance(x, (int, float, np.floating)) and math.isfinite(float(x))


def method_row(prob, e: dict) -> dict:
    """One table row (plain floats/None), the same fields for every method."""
    row = dict(method=e["method"], available=e.get("available", False))
    if not row["available"]:
        row["status"] = e.get("error", "not run")
        return row
    if energy.flies(prob):
        return _plain(_orbit_row(prob, e, row))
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
    return _plain(row)


def _plain(row: dict) -> dict:
    return {k: (float(v) if isinstance(v, (np.floating, np.integer)) and not isinstance(v, bool) else v)
            for k, v in row.items()}


def _orbit_row(prob, e: dict, row: dict) -> dict:
    """method_row of a free insertion: the common fields, the final state's element errors against the target
    (energy.element_errors; RAAN or argp None where the problem leaves it free) and within_tolerance, the end on
    the orbit by the test the energy network's answer passes to be optimal (energy.on_orbit). The altitude, speed
    and flight-path errors at an insertion altitude do not apply (None). Wall time: the network's sweep and
    polish (together they put it on the orbit), the collocation's NLPs."""
    if e["kind"] == "network":
        sol = e["solution"]
        s, r, tr = sol.summary, sol.resim, sol.trajectory
        end = np.array([tr[k][-1] for k in ECI_COLUMNS], float)
        row.update(status=sol.status, flight_time_s=s["flight_time_s"], final_mass_kg=s["final_mass_kg"],
                   max_q_kpa=s["max_q_pa"] / 1e3, max_q_alpha=s.get("max_q_alpha"),
                   wall_time_s=s["solve_time_s"] + s.get("polish_time_s", 0.0), evaluations=s.get("arcs_evaluated"),
                   evaluations_kind="arcs", propellant_left_kg=s["propellant_left_kg"])
    else:
        res, r, tr = e["result"], e["resim"], e["trajectory"]
        last = res.phases[-1]
        end = np.concatenate([last["r"][-1], last["v"][-1]])
        row.update(status=res.status, flight_time_s=res.final_time - float(res.phases[0]["t"][0]),
                   final_mass_kg=res.final_mass, max_q_kpa=float(np.max(tr["q"])) / 1e3, max_q_alpha=None,
                   wall_time_s=res.wall_time_s, evaluations=res.iterations, evaluations_kind="IPOPT iterations",
                   propellant_left_kg=res.propellant_left)
    row.update(wall_total_s=e["wall_total_s"], dh_m=None, dV_m_s=None, dV_pct=None, dgamma_deg=None,
               q_alpha_limit=None, q_alpha_violation=None, resim_status=r.get("status"),
               resim_final_dr_m=r.get("final_dr_m"), resim_final_dv_m_s=r.get("final_dv_m_s"),
               resim_final_dm_kg=r.get("final_dm_kg"), resim_final_dh_m=r.get("final_dh_m"),
               resim_final_dV_m_s=r.get("final_dV_m_s"), resim_final_dgamma_deg=r.get("final_dgamma_deg"),
               reflown_dV_pct=None, reflown_dgamma_deg=None, reflown_dh_m=None, reflown_within_tolerance=None)
    row.update(orbit_errors(prob, end[:3], end[3:]))
    row["propellant_margin_kg"] = row["propellant_left_kg"] if row["within_tolerance"] else None
    return row


def orbit_errors(prob, r, v) -> dict:
    """The element errors of an ECI state (r m, v m/s) against a free insertion's target: da_m, da_pct, de, di_deg,
    draan_deg, dargp_deg (None where the target leaves it free), and within_tolerance (energy.on_orbit). All None
    and False when the energy network does not take the problem (energy.check's reason in orbit_error)."""
    try:   # the target is the energy network's whatever options.mode says (run_all runs each mode apart)
        s = energy.setup_of(prob.replace(options={"mode": "dynamic"}))
    except ProblemError as e:
        return dict(da_m=None, da_pct=None, de=None, di_deg=None, draan_deg=None, dargp_deg=None,
                    within_tolerance=False, orbit_error=str(e))
    err, tg = energy.element_errors(s, r, v), s.target
    return dict(da_m=float(err["a"]), da_pct=100.0 * float(err["a"]) / tg.a, de=float(err["e"]),
                di_deg=math.degrees(err["i"]), draan_deg=None if tg.raan_free else math.degrees(err["raan"]),
                dargp_deg=None if tg.argp is None else math.degrees(err["argp"]),
                within_tolerance=energy.on_orbit(s, r, v))


def with_mass_share(rows: list[dict]) -> list[dict]:
    """rows with final_mass_pct_of_collocation: each available method's final mass in % of the collocation's
    (None without an available collocation row)."""
    co = next((r for r in rows if r["method"] == "collocation" and r.get("available")), None)
    ref = co.get("final_mass_kg") if co else None
    for r in rows:
        if r.get("available"):
            m = r.get("final_mass_kg")
            r["final_mass_pct_of_collocation"] = 100.0 * m / ref if _finite(ref) and ref > 0 and _finite(m) else None
    return rows
