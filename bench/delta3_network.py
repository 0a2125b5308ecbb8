"""The Delta III benchmark (Betts, Example 6.15) solved by the energy-layered network prototype
(solver/network/energy_prototype.py), beside the multi-phase collocation: final mass, element errors, time,
arcs/s and the solve_ivp re-flight's divergence.

    PYTHONPATH=. python bench/delta3_network.py [--layers 60] [--gamma-bins 48] [--alt-bins 48] [--collocation]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from solver.baselines import collocation_phases as cp
from solver.network import energy_prototype as ep

DEG = math.pi / 180.0


def report(tag, el_err, mass, t_f):
    e = el_err
    print(f"{tag:>14}: m_f {mass:9.2f} kg  t_f {t_f:7.2f} s  da {e['da']:+10.1f} m  de {e['de']:+.2e}  "
          f"di {math.degrees(e['di']):+.4f}  draan {math.degrees(e['draan']):+.4f}  "
          f"dargp {math.degrees(e['dargp']):+.4f} deg")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--layers", type=int, default=40)
    ap.add_argument("--gamma-bins", type=int, default=48)
    ap.add_argument("--alt-bins", type=int, default=48)
    ap.add_argument("--theta-bins", type=int, default=1)
    ap.add_argument("--max-labels", type=int, default=600)
    ap.add_argument("--controls", type=int, default=13)
    ap.add_argument("--dtheta-span", type=float, default=8.0, help="deg, the largest turn an arc")
    ap.add_argument("--spacing", type=float, default=2.0)
    ap.add_argument("--knots", type=int, default=24)
    ap.add_argument("--polish", choices=("resample", "hats"), default="resample",
                    help="resample: theta linear between the polish knots (sqrt-spaced), fitted to the network's "
                         "path; hats: hat corrections on the network's own theta(t) (knots evenly in time)")
    ap.add_argument("--collocation", action="store_true")
    a = ap.parse_args(argv)
    s = ep.delta3_setup()
    u = np.linspace(-1, 1, a.controls)
    g = ep.Grid(layers=a.layers, gamma_bins=a.gamma_bins, alt_bins=a.alt_bins, theta_bins=a.theta_bins,
                max_labels=a.max_labels, spacing=a.spacing,
                dtheta_deg=tuple(a.dtheta_span * np.sign(u) * np.abs(u) ** 3))
    # compile (and warm) the kernels on a small grid first
    tc = time.perf_counter()
    gw = ep.Grid(layers=20, max_labels=50)
    rw = ep.sweep(s, gw)
    kw, thw = ep.backtrack(rw, gw.layers, ep.select_goal(rw, s, gw)[0])
    ep.polish(s, kw, thw, knots=6, resample=True, iterations=1)
    print(f"warm-up {time.perf_counter() - tc:.1f} s")
    t0 = time.perf_counter()
    res = ep.sweep(s, g)
    i, err, ncand = ep.select_goal(res, s, g)
    top = res.labels[-1]
    print(f"sweep {res.wall_s:.2f} s, {res.arcs} arcs ({res.arcs / res.wall_s / 1e3:.0f} k/s), {res.landed} landed, "
          f"labels a layer: {[len(x) for x in res.labels[::6]]}, top {len(top)}, candidates {ncand}")
    kt, kth = ep.backtrack(res, len(res.labels) - 1, i)
    st, tf, yf, _ = ep.program_flight(s, kt, kth)
    el = cp.orbital_elements(top[i, 1:4], top[i, 4:7], s.mu)
    report("network", cp.element_errors(el, s.target), top[i, ep.L_M], top[i, ep.L_T])
    pol = (ep.polish(s, kt, kth, knots=a.knots, resample=True, spacing="sqrt") if a.polish == "resample"
           else ep.polish(s, kt, kth, knots=a.knots))
    wall = time.perf_counter() - t0
    el = cp.orbital_elements(pol.y_f[:3], pol.y_f[3:6], s.mu)
    report("polished", cp.element_errors(el, s.target), pol.y_f[6], pol.t_f)
    print(f"polish {pol.wall_s:.2f} s, {pol.flights} flights, success {pol.success} ({pol.message}); "
          f"solve {wall:.2f} s")
    rf = ep.reflight(s, pol.knots_t, pol.knots_th, pol.normal, pol.t_f)
    el = cp.orbital_elements(rf["r"], rf["v"], s.mu)
    report("re-flight", cp.element_errors(el, s.target), rf["m"], pol.t_f)
    print(f"re-flight divergence: {np.linalg.norm(rf['r'] - pol.y_f[:3]):.2f} m, "
          f"{np.linalg.norm(rf['v'] - pol.y_f[3:6]):.4f} m/s")
    if a.collocation:
        inp = cp.delta3_phases()
        col = cp.solve_phases(**inp)
        report("collocation", col.element_errors, col.final_mass, col.final_time)
        print(f"collocation {col.wall_time_s:.2f} s")
    return res, pol


if __name__ == "__main__":
    main()
