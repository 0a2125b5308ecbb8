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
A free insertion on an elliptic orbit (the energy-layered network against the multi-phase collocation) has a
second table of the orbit's element errors, and figures of h, V, m, gamma, theta and q (plus what the network's
trajectory alone has); fig_ground_track.png for every rotating problem.
How to read them: docs/BASELINES.md.
"""
from __future__ import annotations

import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from solver.compare import method_row, run_all, with_mass_share
from solver.model.constants import TARGET_ALTITUDE_TOLERANCE_M as TOL_H_M
from solver.model import rotating
from solver.model.schema import spec
from solver.model.trajectory import pitch_rate
from solver.network import energy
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


def _md_table(head: list[str], body: list[list[str]]) -> str:
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
                     + ["| " + " | ".join(cells) + " |" for cells in body])


def orbit_tables(rows: list[dict], ref_wall: float | None) -> str:
    """A free insertion's tables: each method's figures (a method that did not run: its reason), then its orbit
    errors at its own end."""
    head = ["method", "status", "flight time s", "final mass kg", "% of collocation", "max q kPa",
            "re-sim final dr m / dv m/s / dm kg", "on the orbit", "wall time s", "x network-dynamic", "evaluations",
            "last-stage propellant left kg", "propellant margin kg"]
    body, orbit = [], []
    for r in rows:
        if not r.get("available"):
            body.append([r["method"], str(r.get("status", "n/a"))] + [""] * (len(head) - 2))
            continue
        ratio = r["wall_time_s"] / ref_wall if ref_wall else None
        body.append([r["method"], str(r["status"]), _fmt(r["flight_time_s"], ".2f"), _fmt(r["final_mass_kg"], ".2f"),
                     _fmt(r.get("final_mass_pct_of_collocation"), ".3f"), _fmt(r["max_q_kpa"], ".1f"),
                     f"{_fmt(r['resim_final_dr_m'], '.3g')} / {_fmt(r['resim_final_dv_m_s'], '.3g')} / "
                     f"{_fmt(r['resim_final_dm_kg'], '.3g')}",
                     _fmt(r["within_tolerance"]), _fmt(r["wall_time_s"], ".2f"), _fmt(ratio, ".2f"),
                     f"{_fmt(r.get('evaluations'), ',d')} {r.get('evaluations_kind', '')}",
                     _fmt(r["propellant_left_kg"], ".1f"),
                     _fmt(r["propellant_margin_kg"], ".1f", "n/a (not on the orbit)")])
        free = "n/a" if r.get("orbit_error") else "free"
        orbit.append([r["method"], f"{_fmt(r['da_m'], '+.3g')} ({_fmt(r['da_pct'], '+.1e')} %)", _fmt(r["de"], "+.1e"),
                      _fmt(r["di_deg"], "+.1e"), _fmt(r["draan_deg"], "+.1e", free), _fmt(r["dargp_deg"], "+.1e", free)])
    return (_md_table(head, body) + "\n\nOrbit errors (reached minus target) at each method's end:\n\n"
            + _md_table(["method", "a m (%)", "e", "i deg", "RAAN deg", "argument of perigee deg"], orbit))


def markdown_table(rows: list[dict], ref_wall: float | None) -> str:
    """The comparison table (a free insertion's: orbit_tables)."""
    if any("de" in r for r in rows):
        return orbit_tables(rows, ref_wall)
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
        elif e["kind"] == "collocation_phases":
            out.append((e["method"], e["trajectory"], e["resim"].get("flight")))
        else:
            out.append((e["method"], e["result"].trajectory, e["result"].resim.get("flight")))
    return out


def _limit_on(key: str, value) -> bool:
    """Whether a constraint limits anything: set, and below its largest value (which turns it off)."""
    sp = spec(key)
    return value is not None and value < sp.hi * sp.scale * (1.0 - 1e-12)


def _series(fn, tr) -> np.ndarray | None:
    """fn(tr) as floats, or None when the trajectory lacks the column or has no finite value of it."""
    try:
        y = np.asarray(fn(tr), float)
    except KeyError:
        return None
    return y if np.isfinite(y).any() else None


def _top(curves: list[dict], fn) -> float:
    """The largest finite |fn(tr)| over the trajectories that have it (0 when none has)."""
    vals = [float(np.nanmax(np.abs(y))) for tr in curves if (y := _series(fn, tr)) is not None]
    return max(vals, default=0.0)


def _limits(prob, curves):
    """Axis limits from the physically sensible curves (everything but paper mode); paper mode is clipped. The
    targets (an insertion altitude and speed) and the limits that are on widen them; a free insertion's axes
    and those of a limit that is off come from the data."""
    sane = [tr for lab, tr, _ in curves if lab != "network-paper"]
    c, free = prob.constraints, energy.flies(prob)
    t2 = prob.mission.t0 + prob.vehicle.t2
    t_hi = max([t2] + [float(np.nanmax(tr["t"])) for tr in sane if np.nanmax(tr["t"]) < 10 * t2]) * 1.04
    V_hi = max([0.0 if free else prob.mission.v_f, _top(sane, lambda tr: tr["V"])]) * 1.1
    h_hi = max([0.0 if free else prob.target_altitude, _top(sane, lambda tr: tr["h"])]) * 1.1
    on = _limit_on("constraints.q_alpha_max", c.q_alpha_max)
    qa = max([c.q_alpha_max if on else 0.0, _top(sane, lambda tr: tr["q_alpha"])]) * 1.15 or 1.0
    on = _limit_on("constraints.alpha_max", c.alpha_max)
    a_hi = 1.25 * max([c.alpha_max if on else 0.0, _top(sane, lambda tr: tr["alpha"])]) / (math.pi / 180) or 1.0
    # Pitch rate: around the limit (a piecewise-constant alpha, e.g. collocation's, steps: its rate spikes).
    base = math.degrees(c.pitch_rate_max) if c.pitch_rate_max is not None else 2.0
    rates = [float(np.nanmax(np.abs(y))) for tr in sane
             if len(tr["t"]) > 1 and (y := _series(_theta_dot_deg, tr)) is not None]
    rate = max(2.0 * base, min(1.15 * max(rates, default=0.0), 5.0 * base))
    th_lo = min([-10.0] + [1.1 * float(np.nanmin(y)) for tr in sane
                           if (y := _series(lambda tr: np.degrees(_theta(tr)), tr)) is not None])
    return dict(t=(0.0, t_hi), V=(0.0, V_hi / 1e3), h=(-5.0, h_hi / 1e3), m=(0.0, prob.vehicle.liftoff_mass * 1.05 / 1e3),
                alpha=(-a_hi, a_hi), q_alpha=(-qa, qa), gamma=(-10.0, 95.0), theta=(th_lo, 95.0),
                theta_dot=(-rate, rate), q=(0.0, 1.1 * _top(sane, lambda tr: tr["q"]) / 1e3 or 1.0))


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
          ("theta_dot", "pitch rate d theta/dt [deg/s]", _theta_dot_deg, "pitch rate"),
          ("q", "dynamic pressure q [kPa]", lambda tr: tr["q"] / 1e3, "dynamic pressure"))
GRID_PANELS = ("h", "V", "m", "alpha", "q_alpha", "gamma", "theta", "theta_dot")   # fig_2-6, in this order
FILE_PANELS = ("h", "V", "m", "alpha", "q_alpha", "theta", "theta_dot")   # each also in a file of its own
GRID_COLUMNS = 4
#: A free insertion's: no limit on alpha or the pitch rate binds, and the thrust direction, not alpha, is what
#: both methods fly (alpha and q alpha: the network's alone).
FREE_GRID_PANELS = ("h", "V", "m", "gamma", "theta", "q", "alpha", "q_alpha")
FREE_FILE_PANELS = ("h", "V", "m", "gamma", "theta", "q")


def _panel(key: str) -> tuple:
    return next(p for p in PANELS if p[0] == key)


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
    """One panel: the curves that have its data (a method without the column is left out of it)."""
    free, c = energy.flies(prob), prob.constraints
    for lab, tr, _ in curves:
        t = np.asarray(tr["t"])
        y = _series(fn, tr)
        if y is None:
            continue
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
    if key == "q_alpha" and _limit_on("constraints.q_alpha_max", c.q_alpha_max):
        for s in (1, -1):
            ax.axhline(s * c.q_alpha_max, color="tab:green", lw=1.0, ls="--")
        ax.text(lim["t"][0], c.q_alpha_max, " limit", color="tab:green", fontsize=7, va="bottom")
    if key == "alpha" and _limit_on("constraints.alpha_max", c.alpha_max):
        for s in (1, -1):
            ax.axhline(s * np.degrees(c.alpha_max), color="tab:green", lw=1.0, ls="--")
    if key == "theta_dot" and prob.constraints.pitch_rate_max is not None:
        r = math.degrees(prob.constraints.pitch_rate_max)
        for s in (1, -1):
            ax.axhline(s * r, color="tab:green", lw=1.0, ls="--")
        ax.text(lim["t"][0], r, " limit", color="tab:green", fontsize=7, va="bottom")
    if key == "h" and not free:   # a free insertion has no insertion altitude or speed
        ax.axhline(prob.target_altitude / 1e3, color="tab:green", lw=0.8, ls="--")
    if key == "V" and not free:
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
    free = energy.flies(prob)
    grid_keys, file_keys = (FREE_GRID_PANELS, FREE_FILE_PANELS) if free else (GRID_PANELS, FILE_PANELS)
    # a panel no method has data for is left out
    grid = [p for p in map(_panel, grid_keys) if any(_series(p[2], tr) is not None for _, tr, _ in curves)]
    if free:   # the paper's figure numbers name its own problem's panels only
        grid = [(k, y, f, t.partition(": ")[2] or t) for k, y, f, t in grid]
    paths = []
    for key, ylabel, fn, title in (p for p in grid if p[0] in file_keys):
        fig, ax = plt.subplots(figsize=(7.5, 4.6), dpi=110)
        _draw(ax, key, ylabel, fn, title, prob, curves, lim)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        p = out / f"fig_{key}.png"
        fig.savefig(p)
        plt.close(fig)
        paths.append(p)
    rows = max(1, math.ceil(len(grid) / GRID_COLUMNS))
    fig, axs = plt.subplots(rows, GRID_COLUMNS, figsize=(22, 4.5 * rows), dpi=100, squeeze=False)
    for ax, (key, ylabel, fn, title) in zip(axs.ravel(), grid):
        _draw(ax, key, ylabel, fn, title, prob, curves, lim)
    for ax in axs.ravel()[len(grid):]:
        ax.set_visible(False)
    h, l = axs[0, 0].get_legend_handles_labels()
    fig.legend(h, l, loc="lower center", ncol=max(1, len(l)), fontsize=9)
    if free:
        who = "energy-layered network vs multi-phase collocation, free insertion"
    elif prob.model.dynamics == "rotating":
        who = "network vs 3-D collocation, rotating Earth (paper Figures 2-6)"
    else:
        who = "network vs GA vs collocation (paper Figures 2-6)"
    fig.suptitle(f"{prob.vehicle.name}: {who}", fontsize=12)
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
        for ax, (key, ylabel, fn, _t) in zip(row, map(_panel, ("h", "V", "gamma"))):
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
        elif e["kind"] == "collocation_phases":
            c = e["result"]
            d["collocation"] = dict(method="multi-phase (solver.baselines.collocation_phases)", status=c.status,
                                    success=c.success, objective=c.objective, final_mass_kg=c.final_mass,
                                    payload_kg=c.payload, propellant_left_kg=c.propellant_left,
                                    final_time_s=c.final_time, launch_longitude_deg=math.degrees(c.launch_longitude),
                                    mesh=c.mesh, elements=c.elements, element_errors=c.element_errors,
                                    iterations=c.iterations, wall_time_s=c.wall_time_s, solves=c.solves,
                                    resim=e["resim"], reflight=e.get("reflight"))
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


def _free_notes(prob, entries, rows) -> list[str]:
    """A free insertion's notes: the network's final mass against the collocation's, how each got there."""
    by = {r["method"]: r for r in rows if r.get("available")}
    ent = {e["method"]: e for e in entries if e.get("available")}
    notes = []
    net, co = by.get("network-dynamic"), by.get("collocation")
    if net and co:
        notes.append(f"**Final mass**: the energy-layered network's {net['final_mass_kg']:.2f} kg is "
                     f"{_fmt(net.get('final_mass_pct_of_collocation'), '.3f')} % of the multi-phase collocation's "
                     f"{co['final_mass_kg']:.2f} kg ({net['final_mass_kg'] - co['final_mass_kg']:+.2f} kg); flight times "
                     f"{net['flight_time_s']:.2f} s and {co['flight_time_s']:.2f} s; wall time "
                     f"{net['wall_time_s']:.2f} s and {co['wall_time_s']:.2f} s.")
    if "network-dynamic" in ent:
        sol = ent["network-dynamic"]["solution"]
        s, pol = sol.summary, sol.summary.get("polish") or {}
        notes.append(f"**Energy-layered network** (docs/MODES.md): {sol.message}. Sweep {s['solve_time_s']:.2f} s over "
                     f"{s.get('layers_done', 0) - 1} energy layers, {s.get('arcs_evaluated', 0):,} arcs "
                     f"({_fmt(s.get('arcs_per_s'), ',.0f')} a second); the polish {s.get('polish_time_s', 0.0):.2f} s, "
                     f"{_fmt(pol.get('iterations'), 'd')} SLSQP iterations, {_fmt(pol.get('path_flights'), ',d')} "
                     f"flights, largest orbit residual {_fmt(pol.get('residual'), '.1e')}.")
    if "collocation" in ent:
        e = ent["collocation"]
        c, rs = e["result"], e["resim"]
        el = c.elements
        solves = "; ".join(f"mesh {'+'.join(map(str, x['mesh']))} intervals: {x['status']}, {x['iterations']} "
                           f"iterations, {x['wall_time_s']:.1f} s, {x['objective_kg']:.2f} kg" for x in c.solves)
        notes.append(f"**Multi-phase collocation** (solver.baselines.collocation_phases, from its own guess): {solves}. "
                     f"Insertion at {el['altitude'] / 1e3:.1f} km, gamma {math.degrees(el['gamma']):.2f} deg, "
                     f"{math.degrees(el['nu']):.2f} deg past the perigee, t_f = {c.final_time:.2f} s. Its thrust "
                     f"direction is constant on each interval, which costs it a little final mass against the "
                     f"continuous optimum (docs/BASELINES.md). Re-flight ({rs.get('status')}): the end "
                     f"{_fmt(rs.get('final_dr_m'), '.3g')} m and {_fmt(rs.get('final_dv_m_s'), '.3g')} m/s from the "
                     f"collocation's.")
    return notes


def _notes(prob, entries, rows) -> list[str]:
    if energy.flies(prob):
        return _free_notes(prob, entries, rows) + _unavailable_notes(entries)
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
    return notes + _unavailable_notes(entries)


def _unavailable_notes(entries) -> list[str]:
    return [f"**{e['method']}**: {e.get('error')}" for e in entries if not e.get("available")]


def _free_text(prob) -> tuple[str, str, str]:
    """(title, problem line, columns text) of a free insertion's report."""
    mi, v = prob.mission, prob.vehicle
    tg = energy.target_orbit(prob)
    deg = math.degrees
    raan = "free" if tg.raan_free else f"{deg(tg.raan):.2f} deg"
    argp = "free" if tg.argp is None else f"{deg(tg.argp):.2f} deg"
    events = ", ".join(f"{name} at {t:.1f} s" for t, name in staging_marks(prob))
    problem = (f"Problem: `{prob.source}`; the insertion anywhere on the orbit a = {tg.a / 1e3:.2f} km, e = {tg.e:.4f}, "
               f"i = {deg(tg.i):.2f} deg, RAAN {raan}, argument of perigee {argp}; lift-off mass "
               f"{v.liftoff_mass:.0f} kg, upper mass {v.upper_mass:.0f} kg, {len(v.phases)} phases ({events}); from "
               f"{deg(mi.latitude):.2f} deg N, objective {prob.options.objective}.")
    columns = ("Columns: the method's own final state. *% of collocation* is its final mass in % of the multi-phase "
               "collocation's. *On the orbit*: its end passes the test the energy network's answer passes to be "
               f"optimal (the energy within {energy.E_TOL_J_KG:g} J/kg of the target's, the angular momentum and "
               f"the eccentricity vector's residuals within {energy.ORBIT_RESIDUAL_TOL:g}: "
               "solver.network.energy.on_orbit); *propellant margin* is the last stage's propellant left when it "
               "does (else n/a). *Re-sim*: the method's control history re-flown by solve_ivp DOP853 (the network's "
               "attitude history, rtol 1e-10; the collocation's thrust directions interval by interval, rtol 1e-12), "
               "the distance, speed and mass between the two ends. Wall time is the method's own computation "
               "(network: the sweep and the polish, which together put it on the orbit; collocation: building and "
               "solving its NLPs, the coarse mesh then the fine one), without the re-flight; the ratio is to the "
               "network on this machine in this run. The orbit errors are reached minus target of the method's end "
               "(free: an element the target leaves free). The GA and the paper mode fly planar models to an "
               "insertion altitude only (their rows).")
    return f"Energy-layered network vs multi-phase collocation: {v.name}", problem, columns


def _altitude_text(prob) -> tuple[str, str, str]:
    """(title, problem line, columns text) of an insertion at an altitude's report."""
    TOL_V_REL, TOL_GAMMA_RAD = prob.tolerances
    problem = (f"Problem: `{prob.source}`; h_f = {prob.target_altitude / 1e3:.1f} km, V_f = {prob.mission.v_f:.1f} m/s, "
               f"gamma_f = {math.degrees(prob.mission.gamma_f):.1f} deg; |q alpha| <= {prob.constraints.q_alpha_max:.0f} Pa rad, "
               f"|alpha| <= {math.degrees(prob.constraints.alpha_max):.1f} deg; t1 = {prob.mission.t0 + prob.vehicle.t1:.2f} s, "
               f"t2 = {prob.mission.t0 + prob.vehicle.t2:.2f} s. Network grid m = {prob.grid.m}, n = {prob.grid.n}, "
               f"K = {prob.grid.K} (paper mode; the dynamic mode uses its own settings).")
    columns = ("Columns: terminal errors are V - V_f, gamma - gamma_f and h - h_f of the method's own final state. "
               "*Re-sim* is the method's control history re-flown with solver.model.simulate (solve_ivp DOP853, rtol 1e-10) "
               "and compared at the method's own times; *re-flown within tol* applies the tolerances "
               f"(|V - V_f| <= {100 * TOL_V_REL:.1f} %, |gamma - gamma_f| <= {math.degrees(TOL_GAMMA_RAD):.1f} deg, "
               f"|h - h_f| <= {TOL_H_M / 1e3:.0f} km) to the re-flown state. *Propellant margin* is the last-stage propellant "
               "left when the method's own final state is within those tolerances (else n/a). Wall time is the method's "
               "own computation (network: the sweep; GA: the optimisation; collocation: building its NLPs plus the reported "
               "run's continuation and polish; the other initial guesses' times are in comparison.json), without the "
               "re-simulation check; the ratio is to the network's dynamic mode on this machine in this run "
               "(bench/compare_bench.py times them side by side).")
    return f"Network vs GA vs collocation: {prob.vehicle.name}", problem, columns


def write_report(prob, entries: list[dict], out: Path, args_dict: dict | None = None, wall_total: float | None = None):
    out.mkdir(parents=True, exist_ok=True)
    rows = with_mass_share([method_row(prob, e) for e in entries])
    ref = next((r for r in rows if r["method"] == "network-dynamic" and r.get("available")), None)
    ref_wall = ref["wall_time_s"] if ref else None
    table = markdown_table(rows, ref_wall)
    figs = make_figures(prob, entries, out)
    npz = save_trajectories(entries, out / "trajectories.npz")
    free = energy.flies(prob)
    TOL_V_REL, TOL_GAMMA_RAD = prob.tolerances
    tolerances = (dict(energy_J_kg=energy.E_TOL_J_KG, orbit_residual=energy.ORBIT_RESIDUAL_TOL) if free else
                  dict(V_rel=TOL_V_REL, gamma_deg=math.degrees(TOL_GAMMA_RAD), h_m=TOL_H_M))
    meta = dict(problem_source=prob.source, grid=dict(m=prob.grid.m, n=prob.grid.n, K=prob.grid.K),
                machine=dict(platform=platform.platform(), python=platform.python_version(),
                             processor=platform.processor()), args=args_dict or {}, total_wall_time_s=wall_total,
                tolerances=tolerances)
    atomic_write(out / "comparison.json", json.dumps(_jsonable(dict(meta=meta, rows=rows, details=details(prob, entries))),
                                                  indent=1))
    atomic_write(out / "comparison.md", table + "\n")
    notes = _notes(prob, entries, rows)
    title, problem, columns = _free_text(prob) if free else _altitude_text(prob)
    md = [f"# {title}", "", problem, "", "## Comparison", "", table, "", columns, "",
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
