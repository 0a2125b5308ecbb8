"""The Delta III benchmark (Betts, Example 6.15; assets/vehicles/delta3.toml) solved by the energy-layered network
(solver/network/energy.py), beside the multi-phase collocation: final mass, element errors, time, arcs/s and the
solve_ivp re-flight's divergence. Any vehicle file with a free insertion on an elliptic orbit takes --vehicle.

    PYTHONPATH=. python bench/delta3_network.py [--vehicle FILE] [--layers 40] [--max-labels 400] [--knots 24]
        [--collocation]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from solver import load_problem
from solver.model.resources import VEHICLES_DIR
from solver.network import energy as en


def report(tag, err, mass, t_f):
    print(f"{tag:>14}: m_f {mass:9.2f} kg  t_f {t_f:7.2f} s  da {err['a']:+10.1f} m  de {err['e']:+.2e}  "
          f"di {math.degrees(err['i']):+.4f}  draan {math.degrees(err['raan']):+.4f}  "
          f"dargp {math.degrees(err['argp']):+.4f} deg")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--vehicle", default=str(VEHICLES_DIR / "delta3.toml"))
    d = en.Grid()
    ap.add_argument("--layers", type=int, default=d.layers)
    ap.add_argument("--gamma-bins", type=int, default=d.gamma_bins)
    ap.add_argument("--alt-bins", type=int, default=d.alt_bins)
    ap.add_argument("--theta-bins", type=int, default=d.theta_bins)
    ap.add_argument("--max-labels", type=int, default=d.max_labels)
    ap.add_argument("--controls", type=int, default=len(d.dtheta_deg))
    ap.add_argument("--dtheta-span", type=float, default=max(d.dtheta_deg), help="deg, the largest turn an arc")
    ap.add_argument("--spacing", type=float, default=d.spacing)
    ap.add_argument("--knots", type=int, default=en.POLISH_KNOTS)
    ap.add_argument("--collocation", action="store_true")
    a = ap.parse_args(argv)
    problem = load_problem(a.vehicle)
    s = en.setup_of(problem)
    u = np.linspace(-1, 1, a.controls)
    g = en.Grid(layers=a.layers, gamma_bins=a.gamma_bins, alt_bins=a.alt_bins, theta_bins=a.theta_bins,
                max_labels=a.max_labels, spacing=a.spacing,
                dtheta_deg=tuple(float(x) for x in a.dtheta_span * np.sign(u) * np.abs(u) ** 3))
    # compile (and warm) the kernels on a small grid first
    tc = time.perf_counter()
    gw = en.Grid(layers=20, max_labels=50)
    rw = en.sweep(s, gw)
    kw, thw, _ = en.backtrack(rw, len(rw.labels) - 1, en.select_goal(rw, s, gw)[0])
    en.polish(s, kw, thw, knots=6, iterations=1)
    print(f"warm-up {time.perf_counter() - tc:.1f} s")
    t0 = time.perf_counter()
    res = en.sweep(s, g)
    i, err, ncand = en.select_goal(res, s, g)
    top = res.labels[-1]
    print(f"sweep {res.wall_s:.2f} s, {res.arcs} arcs ({res.arcs / res.wall_s / 1e3:.0f} k/s), {res.landed} landed, "
          f"labels a layer: {[len(x) for x in res.labels[::6]]}, top {len(top)}, candidates {ncand}")
    kt, kth, _ = en.backtrack(res, len(res.labels) - 1, i)
    report("network", err, top[i, en.L_M], top[i, en.L_T])
    pol = en.polish(s, kt, kth, knots=a.knots)
    wall = time.perf_counter() - t0
    report("polished", en.element_errors(s, pol.y_f[:3], pol.y_f[3:6]), pol.y_f[6], pol.t_f)
    print(f"polish {pol.wall_s:.2f} s, {pol.flights} flights, {pol.iterations} iterations, on the orbit "
          f"{pol.success} ({pol.message}); solve {wall:.2f} s")
    traj, _ = en.trajectory(s, pol.knots_t, pol.knots_th, pol.normal)
    rf = en.resimulate(s, traj, pol.normal)
    print(f"re-flight (solve_ivp): end {rf['final_dr_m']:.2f} m, {rf['final_dv_m_s']:.4f} m/s from the network's; "
          f"inclination error {rf['inclination_error_deg']:+.2e} deg")
    if a.collocation:
        from solver.baselines import collocation_phases as cp
        col = cp.solve_problem(problem)
        e = col.element_errors
        report("collocation", dict(a=e["da"], e=e["de"], i=e["di"], raan=0.0 if math.isnan(e["draan"]) else
                                   e["draan"], argp=0.0 if math.isnan(e["dargp"]) else e["dargp"]),
               col.final_mass, col.final_time)
        print(f"collocation {col.wall_time_s:.2f} s ({col.status})")
    return res, pol


if __name__ == "__main__":
    main()
