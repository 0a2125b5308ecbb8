"""`launch.py compare`: network (each mode) vs GA vs collocation on one problem; figures, tables, report.

Writes into the report folder:
  report.md            the comparison table, notes and every figure
  comparison.json      one row per method plus the details (GA archive counts, collocation runs, model check)
  comparison.md        the table alone
  trajectories.npz     every method's trajectory and its re-simulation (arrays, SI units)
  fig_h.png, fig_V.png, fig_m.png, fig_alpha.png, fig_q_alpha.png   the paper's Figures 2-6
  fig_theta.png, fig_theta_dot.png   pitch attitude theta and its rate d theta/dt (with +-pitch_rate_max)
  fig_2-6.png          the same panels side by side (plus gamma)
  fig_resim.png        each method against its own re-simulation (h, V, gamma)
How to read them: docs/BASELINES.md.
"""
from __future__ import annotations

import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from solver.compare import method_row, run_all
from solver.model.constants import TARGET_ALTITUDE_TOLERANCE_M as TOL_H_M
from solver.model import rotating
from solver.model.trajectory import pitch_rate
from solver.network.solution import atomic_write, jsonable

COLORS = {"network-paper": "tab:red", "network-dynamic": "tab:blue", "GA": "tab:orange", "collocation": "black"}
STYLES = {"network-paper": "-", "network-dynamic": "-", "GA": "--", "collocation": ":"}


def _fmt(v, fmt=".2f", na="n/a"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return na
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)) and fmt == ",d":
        return format(int(v), ",d")
    try:
        return format(v, fmt)
    except (ValueError, TypeError):
        return str(v)


def markdown_table(rows: list[dict], ref_wall: float | None) -> str:
    head = ("| method | status | flight time s | final mass kg | dV % | dgamma deg | dh m | max q kPa | max abs(q alpha) Pa rad "
            "| re-sim final dh m / dV m/s / dgamma deg | re-flown within tol | wall time s | x network-dynamic "
            "| evaluations | last-stage propellant left kg | propellant margin kg |")
    ncol = head.count("|") - 1
    lines = [head, "|" + "|".join(["---"] * ncol) + "|"]
    for r in rows:
        if not r.get("available"):
            lines.append(f"| {r['method']} | {r.get('status', 'n/a')} |" + " |" * (ncol - 2))
            continue
        ratio = r["wall_time_s"] / ref_wall if ref_wall else None
        ft = r["flight_time_s"]
        lines.append(" | ".join([
            f"| {r['method']}", str(r["status"]), _fmt(ft, ".2f" if ft < 1e4 else ".4g"), _fmt(r["final_mass_kg"], ".1f"),
            _fmt(r["dV_pct"], ".3f"), _fmt(r["dgamma_deg"], ".3f"), _fmt(r["dh_m"], ".1f"), _fmt(r["max_q_kpa"], ".1f"),
            _fmt(r["max_q_alpha"], ".0f") + (f" (**{r['max_q_alpha'] / r['q_alpha_limit']:.2f}x limit**)"
                                             if r["q_alpha_violation"] > 1e-3 * r["q_alpha_limit"] else ""),
            f"{_fmt(r['resim_final_dh_m'], '.3g')} / {_fmt(r['resim_final_dV_m_s'], '.3g')} / "
            f"{_fmt(r['resim_final_dgamma_deg'], '.3g')}",
            _fmt(r["reflown_within_tolerance"]),
            _fmt(r["wall_time_s"], ".2f"), _fmt(ratio, ".2f"),
            f"{_fmt(r.get('evaluations'), ',d')} {r.get('evaluations_kind', '')}",
            _fmt(r["propellant_left_kg"], ".1f"),
            _fmt(r["propellant_margin_kg"], ".1f", "n/a (tolerance not met)")]) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Figures

def _curves(entries: list[dict]) -> list[tuple[str, dict, dict | None]]:
    """(label, trajectory, re-simulated flight) per available method."""
    out = []
    for e in entries:
        if not e.get("available"):
            continue
        if e["kind"] == "network":
            sol = e["solution"]
            out.append((e["method"], sol.trajectory, sol.resim.get("flight")))
        else:
            out.append((e["method"], e["result"].trajectory, e["result"].resim.get("flight")))
    return out


def _limits(prob, curves):
    """Axis limits from the physically sensible curves (everything but paper mode); paper mode is clipped."""
    sane = [tr for lab, tr, _ in curves if lab != "network-paper"]
    t2 = prob.mission.t0 + prob.vehicle.t2
    t_hi = max([t2] + [float(np.nanmax(tr["t"])) for tr in sane if np.nanmax(tr["t"]) < 10 * t2]) * 1.04
    V_hi = max([prob.mission.v_f] + [float(np.nanmax(tr["V"])) for tr in sane]) * 1.1
    h_hi = max([prob.target_altitude] + [float(np.nanmax(tr["h"])) for tr in sane]) * 1.1
    qa = max([prob.constraints.q_alpha_max] + [float(np.nanmax(np.abs(tr["q_alpha"]))) for tr in sane]) * 1.15
    # Pitch rate: around the limit (a piecewise-constant alpha, e.g. collocation's, steps: its rate spikes).
    base = math.degrees(prob.constraints.pitch_rate_max) if prob.constraints.pitch_rate_max is not None else 2.0
    rates = [float(np.nanmax(np.abs(_theta_dot_deg(tr)))) for tr in sane if len(tr["t"]) > 1]
    rate = max(2.0 * base, min(1.15 * max(rates, default=0.0), 5.0 * base))
    th_lo = min([-10.0] + [1.1 * float(np.nanmin(np.degrees(_theta(tr)))) for tr in sane])
    return dict(t=(0.0, t_hi), V=(0.0, V_hi / 1e3), h=(-5.0, h_hi / 1e3), m=(0.0, prob.vehicle.liftoff_mass * 1.05 / 1e3),
                alpha=(-prob.constraints.alpha_max * 1.25 / (math.pi / 180), prob.constraints.alpha_max * 1.25 / (math.pi / 180)),
                q_alpha=(-qa, qa), gamma=(-10.0, 95.0), theta=(th_lo, 95.0), theta_dot=(-rate, rate))


def _theta(tr) -> np.ndarray:
    """rad, the pitch attitude (gamma + alpha for a trajectory without the column)."""
    return np.asarray(tr["theta"], float) if "theta" in tr else np.asarray(tr["gamma"], float) + np.asarray(tr["alpha"], float)


def _theta_dot_deg(tr) -> np.ndarray:
    """deg/s, d theta/dt over the step from each point to the next."""
    rate = np.asarray(tr["theta_dot"], float) if "theta_dot" in tr else pitch_rate(tr["t"], _theta(tr))
    return np.degrees(rate)


PANELS = (("h", "altitude h [km]", lambda tr: tr["h"] / 1e3, "Figure 2: altitude"),
          ("V", "speed V [km/s]", lambda tr: tr["V"] / 1e3, "Figure 3: speed"),
          ("m", "mass m [t]", lambda tr: tr["m"] / 1e3, "Figure 4: mass"),
          ("alpha", "angle of attack [deg]", lambda tr: np.degrees(tr["alpha"]), "Figure 5: angle of attack"),
          ("q_alpha", "q alpha [Pa rad]", lambda tr: tr["q_alpha"], "Figure 6: q alpha"),
          ("gamma", "flight-path angle [deg]", lambda tr: np.degrees(tr["gamma"]), "flight-path angle"),
          ("theta", "pitch attitude theta [deg]", lambda tr: np.degrees(_theta(tr)), "pitch attitude"),
          ("theta_dot", "pitch rate d theta/dt [deg/s]", _theta_dot_deg, "pitch rate"))
FILE_PANELS = ("h", "V", "m", "alpha", "q_alpha", "theta", "theta_dot")   # each also in a file of its own


def staging_marks(prob) -> list[tuple[float, str]]:
    """(time s, label) of each staging event of the vehicle's phase table: what leaves there, an ignition after a
    coast, or the last burnout."""
    out = []
    phases = prob.vehicle.phases
    for k, ph in enumerate(phases):
        if k == len(phases) - 1:
            label = "burnout"
        elif ph.jettisoned:
            label = " + ".join(ph.jettisoned) + " off"
        elif ph.coast:
            label = f"stage {phases[k + 1].stage} ignition"
        else:
            label = "event"
        out.append((prob.mission.t0 + ph.t_end, label))
    return out


def _draw(ax, key, ylabel, fn, title, prob, curves, lim):
    for lab, tr, _ in curves:
        t = np.asarray(tr["t"])
        y = np.asarray(fn(tr), float)
        label = lab
        if lab == "network-paper" and np.nanmax(t) > lim["t"][1]:
            label += f" (clipped: runs to t = {np.nanmax(t):.3g} s)"
        if (key == "alpha" and lab.startswith("network")) or key == "theta_dot":
            # alpha[k] is held, and theta_dot[k] is the rate, from waypoint k to k+1: draw them as steps
            ax.step(t, y, where="post", color=COLORS.get(lab), lw=1.3, label=label)
        else:
            ax.plot(t, y, STYLES.get(lab, "-"), color=COLORS.get(lab), lw=1.6 if lab != "collocation" else 2.0,
                    marker="." if lab == "network-paper" else None, ms=4, label=label)
    for tt, name in staging_marks(prob):
        ax.axvline(tt, color="0.6", lw=0.8, ls="-.")
        ax.text(tt, 1.0, f" {name}", transform=ax.get_xaxis_transform(), va="top", ha="left", rotation=90,
                fontsize=6, color="0.4")
    if key == "q_alpha":
        for s in (1, -1):
            ax.axhline(s * prob.constraints.q_alpha_max, color="tab:green", lw=1.0, ls="--")
        ax.text(lim["t"][0], prob.constraints.q_alpha_max, " limit", color="tab:green", fontsize=7, va="bottom")
    if key == "alpha":
        for s in (1, -1):
            ax.axhline(s * np.degrees(prob.constraints.alpha_max), color="tab:green", lw=1.0, ls="--")
    if key == "theta_dot" and prob.constraints.pitch_rate_max is not None:
        r = math.degrees(prob.constraints.pitch_rate_max)
        for s in (1, -1):
            ax.axhline(s * r, color="tab:green", lw=1.0, ls="--")
        ax.text(lim["t"][0], r, " limit", color="tab:green", fontsize=7, va="bottom")
    if key == "h":
        ax.axhline(prob.target_altitude / 1e3, color="tab:green", lw=0.8, ls="--")
    if key == "V":
        ax.axhline(prob.mission.v_f / 1e3, color="tab:green", lw=0.8, ls="--")
    ax.set_xlim(*lim["t"])
    ax.set_ylim(*lim[key])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)


def _ground_track(prob, curves, out: Path, plt) -> Path:
    """fig_ground_track.png: latitude against longitude of each 3-D flight (rotating problems), the site marked."""
    fig, ax = plt.subplots(figsize=(7.5, 4.6), dpi=110)
    for lab, tr, _ in curves:
        if "lat" in tr:
            ax.plot(np.degrees(tr["lon"]), np.degrees(tr["lat"]), STYLES.get(lab, "-"), color=COLORS.get(lab),
                    lw=1.6 if lab != "collocation" else 2.0, label=lab)
    mi = prob.mission
    ax.plot(math.degrees(mi.longitude), math.degrees(mi.latitude), "k^", ms=7, label="launch site")
    ax.set_xlabel("longitude [deg E]")
    ax.set_ylabel("latitude [deg N]")
    ax.set_title(f"ground track to i = {math.degrees(rotating.target_inclination(mi)):.1f} deg", fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    p = out / "fig_ground_track.png"
    fig.savefig(p)
    plt.close(fig)
    return p


def make_figures(prob, entries: list[dict], out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    curves = _curves(entries)
    lim = _limits(prob, curves)
    paths = []
    for key, ylabel, fn, title in (p for p in PANELS if p[0] in FILE_PANELS):
        fig, ax = plt.subplots(figsize=(7.5, 4.6), dpi=110)
        _draw(ax, key, ylabel, fn, title, prob, curves, lim)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        p = out / f"fig_{key}.png"
        fig.savefig(p)
        plt.close(fig)
        paths.append(p)
    fig, axs = plt.subplots(2, 4, figsize=(22, 9), dpi=100)
    for ax, (key, ylabel, fn, title) in zip(axs.ravel(), PANELS):
        _draw(ax, key, ylabel, fn, title, prob, curves, lim)
    h, l = axs[0, 0].get_legend_handles_labels()
    fig.legend(h, l, loc="lower center", ncol=len(l), fontsize=9)
    who = "network vs 3-D collocation, rotating Earth" if prob.model.dynamics == "rotating" else "network vs GA vs collocation"
    fig.suptitle(f"{prob.vehicle.name}: {who} (paper Figures 2-6)", fontsize=12)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    p = out / "fig_2-6.png"
    fig.savefig(p)
    plt.close(fig)
    paths.append(p)
    if any("lat" in tr for _, tr, _ in curves):
        paths.append(_ground_track(prob, curves, out, plt))
    # Each method against its own continuous re-simulation.
    fig, axs = plt.subplots(len(curves), 3, figsize=(15, 3.0 * len(curves)), dpi=95, squeeze=False)
    for row, (lab, tr, fl) in zip(axs, curves):
        for ax, (key, ylabel, fn, _t) in zip(row, (PANELS[0], PANELS[1], PANELS[5])):
            if fl is not None:   # underneath, wide and pale, so a perfect match still shows
                ax.plot(fl["t"], fn(fl), color="tab:purple", lw=4.0, alpha=0.35, label="re-simulation (solve_ivp)")
            ax.plot(tr["t"], fn(tr), color=COLORS.get(lab), lw=1.2, marker="." if lab == "network-paper" else None,
                    ms=3, label=f"{lab}")
            ax.set_xlim(*lim["t"])
            ax.set_ylim(*lim[key])
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        row[0].set_title(f"{lab}: h", fontsize=9)
        row[1].set_title(f"{lab}: V", fontsize=9)
        row[2].set_title(f"{lab}: gamma", fontsize=9)
        row[0].legend(fontsize=7)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    p = out / "fig_resim.png"
    fig.savefig(p)
    plt.close(fig)
    paths.append(p)
    return paths


# ---------------------------------------------------------------------------------------------
# Files

def _jsonable(x):
    return jsonable(x, drop=("flight",))


def details(prob, entries: list[dict]) -> dict:
    d = {}
    for e in entries:
        if not e.get("available"):
            d[e["method"]] = dict(error=e.get("error"))
            continue
        if e["kind"] == "network":
            sol = e["solution"]
            d[e["method"]] = dict(status=sol.status, message=sol.message, summary=sol.summary, resim=sol.resim)
        elif e["kind"] == "ga":
            g = e["result"]
            d["GA"] = dict(params=g.params(), params_deg=dict(vertical_time_s=g.x[0], alpha_max_deg=math.degrees(g.x[1]),
                                                          time_constant_s=g.x[2], stage2_amplitude_deg=math.degrees(g.x[3])),
                           fitness=g.fitness, n_evals=g.n_evals, pop_size=g.pop_size, n_gen=g.n_gen, seed=g.seed,
                           wall_time_s=g.wall_time_s, rk4_flight=g.fast, summary=g.summary, resim=g.resim,
                           reflown=g.reflight, notable=g.notable, best_fitness_per_generation=g.history)
        else:
            c = e["result"]
            d["collocation"] = dict(status=c.status, success=c.success, guess=c.guess, t_f=c.t_f,
                                    wall_time_s=c.wall_time_s, iterations=c.iterations, n_intervals=c.n_intervals,
                                    runs=[dict(guess=r.guess, success=r.success, status=r.status, t_f=r.t_f,
                                               wall_time_s=r.wall_time_s, iterations=r.iterations, stages=r.stages)
                                          for r in c.runs],
                                    summary=c.summary, resim=c.resim, reflown=c.reflight, model_check=c.model_check,
                                    knots=c.knots, alpha=c.alpha)
    return _jsonable(d)


def save_trajectories(entries: list[dict], path: Path) -> Path:
    import io
    arrays = {}
    for lab, tr, fl in _curves(entries):
        for k, v in tr.items():
            arrays[f"{lab}/{k}"] = np.asarray(v)
        for k, v in (fl or {}).items():
            arrays[f"{lab}/resim_{k}"] = np.asarray(v)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write(path, buf.getvalue())


def _notes(prob, entries, rows) -> list[str]:
    by = {r["method"]: r for r in rows}
    ent = {e["method"]: e for e in entries}
    notes = []
    co = ent.get("collocation", {}).get("result")
    if co is not None and prob.model.dynamics == "rotating":
        s = co.summary
        notes.append(f"**Collocation reference (3-D, rotating Earth)**: IPOPT status `{co.status}` from the `{co.guess}` "
                     f"initial guess; t_f = {co.t_f:.3f} s, last-stage propellant margin {s['propellant_left_kg']:.1f} kg, "
                     f"inclination {_fmt(s.get('final_inclination_deg'), '.4f')} deg, launch azimuth "
                     f"{_fmt(s.get('launch_azimuth_deg'), '.4f')} deg (a decision variable). Every run: "
                     + "; ".join(f"{r.guess}: {r.status}, t_f = {r.t_f:.3f} s, {r.iterations} iterations" for r in co.runs)
                     + ". The GA and the paper mode fly planar models only (rows above).")
        co = None
    if co is not None:
        s = co.summary
        runs = "; ".join(f"{r.guess}: {r.status}, t_f = {r.t_f:.3f} s, {r.iterations} iterations "
                         f"({', '.join(st['status'] for st in r.stages)})" for r in co.runs)
        notes.append(f"**Collocation reference**: IPOPT status `{co.status}` (reported run: the `{co.guess}` initial "
                     f"guess). t_f = {co.t_f:.3f} s; last-stage propellant margin {s['propellant_left_kg']:.1f} kg "
                     f"= (t2 - t_f) x mdot2 = ({prob.mission.t0 + prob.vehicle.t2:.2f} - {co.t_f:.2f}) x "
                     f"{prob.vehicle.stages[1].mass_flow:.2f} kg/s. Max |q alpha| on the mesh with the exact "
                     f"atmosphere {s['max_q_alpha']:.2f} Pa rad; re-flown {co.reflight['max_q_alpha']:.2f} Pa rad "
                     f"(sampled every 0.1 s). Mesh {co.n_intervals[0]} + {co.n_intervals[1]} intervals, Radau degree 3, "
                     f"piecewise-constant alpha. Every run: {runs}.")
        mc, mx = co.model_check["smooth"], co.model_check.get("exact")
        txt = (f"Collocation model check: max relative error of the atmosphere interpolants against solver.model.physics "
               f"rho {mc['max_rel_err_rho']:.1e}, p {mc['max_rel_err_p']:.1e}, a {mc['max_rel_err_a']:.1e}. "
               f"The continuation's B-spline aero differs from the tables by up to C_L {mc['max_abs_err_cl']:.3f}, "
               f"C_D {mc['max_abs_err_cd']:.3f} (transonic overshoot)")
        if mx is not None:
            txt += (f"; the final polish solve uses the bilinear tables themselves (C_L {mx['max_abs_err_cl']:.1e}, "
                    f"C_D {mx['max_abs_err_cd']:.1e}).")
        notes.append(txt)
    ga = ent.get("GA", {}).get("result")
    if ga is not None:
        s, n = ga.summary, ga.notable
        c = n.get("counts", {})
        x = ga.x
        notes.append(f"**GA best** (fitness {ga.fitness:.1f} s; pop {ga.pop_size}, {ga.n_gen} generations, seed {ga.seed}, "
                     f"{ga.n_evals} flights in {ga.wall_time_s:.2f} s): t0 = {x[0]:.2f} s, A1 = {math.degrees(x[1]):.2f} deg, "
                     f"time constant {x[2]:.2f} s, A2 = {math.degrees(x[3]):.2f} deg. It reaches h_f at "
                     f"{s['flight_time_s']:.2f} s with V off by {100 * s['dV_rel']:.2f} % and gamma off by "
                     f"{s['dgamma_deg']:.2f} deg, and **violates the q*alpha limit: max |q alpha| = "
                     f"{s['max_q_alpha']:.0f} Pa rad vs {prob.constraints.q_alpha_max:.0f} "
                     f"({s['max_q_alpha'] / prob.constraints.q_alpha_max:.2f}x)**. Of its {c.get('evaluations', 0)} "
                     f"flights, {c.get('reached_h_f', 0)} reached h_f, {c.get('within_terminal', 0)} were within the "
                     f"terminal tolerances, {c.get('within_q_alpha', 0)} respected q*alpha and "
                     f"{c.get('within_all', 0)} did both.")
        if "q_alpha_ok_closest_to_orbit" in n:
            b = n["q_alpha_ok_closest_to_orbit"]
            notes.append(f"Best GA flight that respects q*alpha ({b['max_q_alpha']:.0f} Pa rad): {b['status']} at "
                         f"{b['t_f_s']:.1f} s, V off by {100 * b['dV_rel']:.1f} %, gamma off by {b['dgamma_deg']:.1f} deg.")
        if "orbit_least_q_alpha" in n:
            b = n["orbit_least_q_alpha"]
            notes.append(f"GA flight within the terminal tolerances with the least q*alpha: {b['max_q_alpha']:.0f} Pa rad "
                         f"at t_f = {b['t_f_s']:.1f} s.")
        notes.append(f"GA fast integration (RK4, fixed 0.2 s steps) vs solve_ivp rtol 1e-10 at the same times: final "
                     f"dh {ga.resim.get('final_dh_m', math.nan):.3g} m, dV {ga.resim.get('final_dV_m_s', math.nan):.3g} m/s, "
                     f"dgamma {ga.resim.get('final_dgamma_deg', math.nan):.3g} deg.")
    pp = by.get("network-paper")
    if pp and pp.get("available"):
        notes.append(f"**Paper-mode network**: flight time {pp['flight_time_s']:.3g} s, V off by {pp['dV_pct']:.2f} %, "
                     f"gamma off by {pp['dgamma_deg']:.2f} deg; its re-simulation ends "
                     f"{_fmt(pp['resim_final_dh_m'], '.3g')} m away in altitude "
                     f"({ent['network-paper']['solution'].resim.get('status')}). The grid's chord geometry is not "
                     f"flyable (docs/MODEL.md). Its curves are plotted as they are; the axes are clipped to the range of the "
                     f"other methods, so the paper-mode curves leave the frame.")
    for e in entries:
        if not e.get("available"):
            notes.append(f"**{e['method']}**: {e.get('error')}")
    return notes


def write_report(prob, entries: list[dict], out: Path, args_dict: dict | None = None, wall_total: float | None = None):
    out.mkdir(parents=True, exist_ok=True)
    rows = [method_row(prob, e) for e in entries]
    ref = next((r for r in rows if r["method"] == "network-dynamic" and r.get("available")), None)
    ref_wall = ref["wall_time_s"] if ref else None
    table = markdown_table(rows, ref_wall)
    figs = make_figures(prob, entries, out)
    npz = save_trajectories(entries, out / "trajectories.npz")
    TOL_V_REL, TOL_GAMMA_RAD = prob.tolerances
    meta = dict(problem_source=prob.source, grid=dict(m=prob.grid.m, n=prob.grid.n, K=prob.grid.K),
                machine=dict(platform=platform.platform(), python=platform.python_version(),
                             processor=platform.processor()), args=args_dict or {}, total_wall_time_s=wall_total,
                tolerances=dict(V_rel=TOL_V_REL, gamma_deg=math.degrees(TOL_GAMMA_RAD), h_m=TOL_H_M))
    atomic_write(out / "comparison.json", json.dumps(_jsonable(dict(meta=meta, rows=rows, details=details(prob, entries))),
                                                  indent=1))
    atomic_write(out / "comparison.md", table + "\n")
    notes = _notes(prob, entries, rows)
    md = [f"# Network vs GA vs collocation: {prob.vehicle.name}", "",
          f"Problem: `{prob.source}`; h_f = {prob.target_altitude / 1e3:.1f} km, V_f = {prob.mission.v_f:.1f} m/s, "
          f"gamma_f = {math.degrees(prob.mission.gamma_f):.1f} deg; |q alpha| <= {prob.constraints.q_alpha_max:.0f} Pa rad, "
          f"|alpha| <= {math.degrees(prob.constraints.alpha_max):.1f} deg; t1 = {prob.mission.t0 + prob.vehicle.t1:.2f} s, "
          f"t2 = {prob.mission.t0 + prob.vehicle.t2:.2f} s. Network grid m = {prob.grid.m}, n = {prob.grid.n}, "
          f"K = {prob.grid.K} (paper mode; the dynamic mode uses its own settings).", "",
          "## Comparison", "", table, "",
          "Columns: terminal errors are V - V_f, gamma - gamma_f and h - h_f of the method's own final state. "
          "*Re-sim* is the method's control history re-flown with solver.model.simulate (solve_ivp DOP853, rtol 1e-10) "
          "and compared at the method's own times; *re-flown within tol* applies the tolerances "
          f"(|V - V_f| <= {100 * TOL_V_REL:.1f} %, |gamma - gamma_f| <= {math.degrees(TOL_GAMMA_RAD):.1f} deg, "
          f"|h - h_f| <= {TOL_H_M / 1e3:.0f} km) to the re-flown state. *Propellant margin* is the last-stage propellant "
          "left when the method's own final state is within those tolerances (else n/a). Wall time is the method's "
          "own computation (network: the sweep; GA: the optimisation; collocation: building its NLPs plus the reported "
          "run's continuation and polish; the other initial guesses' times are in comparison.json), without the "
          "re-simulation check; the ratio is to the network's dynamic mode on this machine in this run "
          "(bench/compare_bench.py times them side by side).", "",
          "## Notes", ""] + [f"- {n}" for n in notes] + ["", "## Figures", ""]
    for p in figs:
        md.append(f"![{p.stem}]({p.name})")
        md.append("")
    md.append(f"Data: `comparison.json`, `comparison.md`, `{npz.name}`. How to read this report: docs/BASELINES.md.")
    if wall_total is not None:
        md.append(f"\nTotal wall time of this report: {wall_total:.1f} s ({platform.platform()}).")
    atomic_write(out / "report.md", "\n".join(md) + "\n")
    return rows


def run_compare(args) -> int:
    """Entry point of `launch.py compare`."""
    from .problem_args import problem_from_args
    t = time.perf_counter()
    prob = problem_from_args(args)
    out = Path(args.out)
    entries = run_all(prob, ga_population=args.ga_population, ga_generations=args.ga_generations, seed=args.seed)
    args_dict = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k != "func"}
    rows = write_report(prob, entries, out, args_dict, time.perf_counter() - t)
    print(markdown_table(rows, next((r["wall_time_s"] for r in rows
                                     if r["method"] == "network-dynamic" and r.get("available")), None)))
    print(f"wrote {out / 'report.md'}")
    co = next(e for e in entries if e["method"] == "collocation").get("result")
    return 0 if co is not None and co.success else 1
