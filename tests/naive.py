"""A naive pure-Python twin of the `paper` mode's layer sweep, written from docs/MODEL.md (mode `paper`).

Plain loops and `math`; no call into solver.network.modes.kernels_paper, solver.network.grid or solver.network.sweep. The atmosphere and
the aero tables come from solver.model.physics (tested on their own in test_core_physics.py). Indices are 0-based:
layer j = 0..n-1 (0 = launch altitude), node i = 0..m-1 (0 = launch range angle), launch node (0, 0).

Arc (k, j-1) -> (i, j), from the state (t, V, gamma_in, m) stored at (k, j-1), as docs/MODEL.md states it:
  ds      = the chord between the two grid points (law of cosines, eq 17), written as the chord vector
            (r_i cos db - r_k, r_i sin db) in the frame of node k, which is the same length without the
            cancellation of r_i^2 + r_k^2 - 2 r_i r_k cos db
  gamma   = atan2(r_i cos db - r_k, r_i sin db)
  dt      = ds / V (eq 18); gamma_dot = (gamma - gamma_in) / dt (eq 22)
  alpha   = eq 9 at the arc's start time; q = rho V^2 / 2 at layer j-1; feasible only if |q alpha| <= limit
  L       = m V gamma_dot + m (g - V^2 / r_k) cos(gamma) - T sin(alpha)   (eq 2 solved for L)
  alpha_trim = C_L^-1(L / (q S), Mach), clamped to the table; D = q S C_D(alpha_trim, Mach)
  V_end   = V + sum over burn segments of ((T cos alpha - D) / m_seg - g sin gamma) h_seg (eq 24, split at t1, t2;
            the stage-1 inert mass drops at t1); feasible only if V_end > 0
  cost    = W_t dt / dt_max + W_V |V_f - V_end| / dV_max + W_gamma |gamma_f - gamma| / dgamma_max (eq 26),
            the maxima (eq 27) over the feasible arcs into the node; "signed" drops the |.| in the numerators
"""
from __future__ import annotations

import math

from solver import Weights, default_problem
from solver.model.params import pack
from solver.model.physics import aero_coeffs, atmosphere, invert_cl

G0_STD = 9.80665   # m/s^2, the mass-flow g0 of eq 7 (Isp in seconds)


PAPER_OPTIONS = dict(mode="paper", speed_tolerance=None, gamma_tolerance=None)


def paper_problem(**sections):
    """The default vehicle in `paper` mode, no terminal tolerances, W = (0, 0.5, 0.5) unless sections override."""
    opts = {**PAPER_OPTIONS, **sections.pop("options", {})}
    sections.setdefault("weights", Weights(0.0, 0.5, 0.5))
    return default_problem(options=opts, **sections)


class Setup:
    """The problem's numbers, read plainly from the Problem (not from the packed P vector)."""

    def __init__(self, problem):
        mi, v, g, ap, c, w = (problem.mission, problem.vehicle, problem.grid, problem.alpha_program,
                              problem.constraints, problem.weights)
        self.problem = problem
        _, self.tab = pack(problem)          # only the table arrays
        self.R0 = mi.R0
        self.mu = mi.mu
        self.S = math.pi * v.reference_diameter ** 2 / 4.0
        s1, s2 = v.stages
        self.tvac = (s1.vacuum_thrust, s2.vacuum_thrust)
        self.ae = (s1.nozzle_exit_area, s2.nozzle_exit_area)
        self.mdot = (s1.vacuum_thrust / (s1.vacuum_isp * G0_STD), s2.vacuum_thrust / (s2.vacuum_isp * G0_STD))
        self.t1 = mi.t0 + s1.propellant_mass / self.mdot[0]
        self.t2 = self.t1 + s2.propellant_mass / self.mdot[1]
        self.drop1 = s1.inert_mass
        self.ap_t0 = mi.t0 + ap.vertical_time
        self.ap_a1, self.ap_a2, self.ap_tau = ap.alpha_max, ap.stage2_amplitude, ap.time_constant
        self.qa_max = c.q_alpha_max
        self.alpha_max = c.alpha_max
        self.enforce_trim = problem.options.enforce_trim
        self.cost = problem.options.paper_cost
        self.W = (w.W_t, w.W_V, w.W_gamma)
        self.v_f = math.sqrt(self.mu / (mi.R0 + mi.h_f))
        self.gamma_f = mi.gamma_f
        self.n, self.m, self.K = g.n, g.m, g.K
        h0, hf = mi.h0, problem.target_altitude
        self.radii = [mi.R0 + h0 + (hf - h0) * frac(j, g.n, g.altitude_spacing) for j in range(g.n)]
        self.betas = [mi.beta0 + g.beta_max * frac(i, g.m, g.beta_spacing) for i in range(g.m)]
        self.launch = dict(t=mi.t0, V=mi.initial_speed, gamma=mi.gamma0, m=v.liftoff_mass)


def frac(i: int, count: int, law: str) -> float:
    """Eq 29: ((i-1)/(count-1))^2 for 1-based i (here 0-based), or linear."""
    s = i / (count - 1)
    return s * s if law == "quadratic" else s


def alpha_program(s: Setup, t: float) -> float:
    """Eq 9 with A1 on stage 1 and the signed A2 after t1."""
    a = 1.0 / s.ap_tau
    if t <= s.ap_t0:
        return 0.0
    if t <= s.t1:
        e = math.exp(-a * (t - s.ap_t0))
        return 4.0 * s.ap_a1 * e * (e - 1.0)
    e = math.exp(-a * (t - s.t1))
    return 4.0 * s.ap_a2 * e * (e - 1.0)


def stage_of(s: Setup, t: float) -> int:
    """docs/MODEL.md: stage 1 for t <= t1, stage 2 for t1 < t <= t2, none after."""
    if t <= s.t1:
        return 1
    if t <= s.t2:
        return 2
    return 0


def thrust(s: Setup, stage: int, p_amb: float) -> tuple[float, float]:
    """(T = T_vac - A_e p, mdot) of a stage; zero after burnout."""
    if stage == 0:
        return 0.0, 0.0
    return max(s.tvac[stage - 1] - s.ae[stage - 1] * p_amb, 0.0), s.mdot[stage - 1]


def air(s: Setup, r: float):
    """(rho, p, speed of sound) at radius r."""
    t = s.tab
    rho, p, a, _ = atmosphere(r - s.R0, t.atm_h, t.atm_t, t.atm_logp, t.atm_logrho)
    return rho, p, a


def arc(s: Setup, src: dict, r_k: float, beta_k: float, r_i: float, beta_i: float, rho: float, p_amb: float,
        a_snd: float) -> dict:
    """One arc from a stored state src (t, V, gamma, m). Returns a dict with 'status' and the arc's values."""
    t, V, gam_in, m = src["t"], src["V"], src["gamma"], src["m"]
    alpha = alpha_program(s, t)
    q = 0.5 * rho * V * V
    out = dict(alpha=alpha, q=q, split_t1=False, split_t2=False)
    if abs(q * alpha) > s.qa_max:
        out["status"] = "q_alpha"
        return out
    db = beta_i - beta_k
    x = r_i * math.cos(db) - r_k          # along the local vertical at node k
    y = r_i * math.sin(db)                # along the local horizontal at node k
    ds = math.sqrt(x * x + y * y)
    gam = math.atan2(x, y)
    dt = ds / V
    g = s.mu / (r_k * r_k)
    gdot = (gam - gam_in) / dt
    T0, _ = thrust(s, stage_of(s, t), p_amb)
    L = m * V * gdot + m * (g - V * V / r_k) * math.cos(gam) - T0 * math.sin(alpha)
    mach = V / a_snd
    t_ = s.tab
    qS = q * s.S
    if qS > 0.0:
        a_trim, _ = invert_cl(L / qS, mach, t_.aero_alpha, t_.aero_mach, t_.aero_cl)
    else:
        a_trim = t_.aero_alpha[-1] if L > 0 else t_.aero_alpha[0]
    _, cd = aero_coeffs(a_trim, mach, t_.aero_alpha, t_.aero_mach, t_.aero_cl, t_.aero_cd)
    D = qS * cd
    # Burn segments: [t, t_end] cut at t1 and t2.
    t_end = t + dt
    cuts = [t]
    for tb, flag in ((s.t1, "split_t1"), (s.t2, "split_t2")):
        if t < tb < t_end:
            cuts.append(tb)
            out[flag] = True
    cuts.append(t_end)
    V_end, m_cur = V, m
    for a, b in zip(cuts[:-1], cuts[1:]):
        st = stage_of(s, 0.5 * (a + b))
        T, md = thrust(s, st, p_amb)
        h = b - a
        V_end += ((T * math.cos(alpha) - D) / m_cur - g * math.sin(gam)) * h
        m_cur -= md * h
        if b == s.t1:
            m_cur -= s.drop1
    out.update(ds=ds, gamma=gam, dt=dt, t_end=t_end, V_end=V_end, m_end=m_cur, alpha_trim=a_trim, lift=L, drag=D)
    if s.enforce_trim and abs(a_trim) > s.alpha_max:
        out["status"] = "trim"
        return out
    if not V_end > 0.0:
        out["status"] = "stall"
        return out
    out["status"] = "ok"
    return out


def arc_costs(s: Setup, arcs: list) -> list:
    """Eq 26 cost of each feasible arc (None for the others), with the eq 27 maxima over the feasible ones."""
    ok = [a for a in arcs if a is not None and a["status"] == "ok"]
    if not ok:
        return [None] * len(arcs)
    dt_max = max(a["dt"] for a in ok)
    dv_max = max(abs(s.v_f - a["V_end"]) for a in ok)
    dg_max = max(abs(s.gamma_f - a["gamma"]) for a in ok)
    wt, wv, wg = s.W
    out = []
    for a in arcs:
        if a is None or a["status"] != "ok":
            out.append(None)
            continue
        dv, dg = s.v_f - a["V_end"], s.gamma_f - a["gamma"]
        if s.cost != "signed":
            dv, dg = abs(dv), abs(dg)
        c = 0.0
        if dt_max > 0:
            c += wt * a["dt"] / dt_max
        if dv_max > 0:
            c += wv * dv / dv_max
        if dg_max > 0:
            c += wg * dg / dg_max
        out.append(c)
    return out


def arcs_into(s: Setup, j: int, i: int, p_prev: list, st_prev: list, air_prev) -> tuple[list, list]:
    """All arcs into node (i, j) from the reached nodes of layer j-1 in the field of view; (ks, arcs)."""
    rho, p_amb, a_snd = air_prev
    ks, arcs = [], []
    for k in range(max(0, i - s.K + 1), i + 1):
        ks.append(k)
        if p_prev[k] == math.inf:
            arcs.append(None)
            continue
        arcs.append(arc(s, st_prev[k], s.radii[j - 1], s.betas[k], s.radii[j], s.betas[i], rho, p_amb, a_snd))
    return ks, arcs


def sweep(problem) -> dict:
    """The whole label-setting sweep (eqs 14-16). Returns labels p[j][i], parent[j][i], states and counts."""
    s = Setup(problem)
    n, m = s.n, s.m
    inf = math.inf
    p = [[inf] * m for _ in range(n)]
    parent = [[-1] * m for _ in range(n)]
    states = [[None] * m for _ in range(n)]
    p[0][0] = 0.0
    states[0][0] = dict(s.launch)
    counts = dict(evaluated=0, feasible=0, q_alpha=0, trim=0, stall=0, split_t1=0, split_t2=0)
    for j in range(1, n):
        air_prev = air(s, s.radii[j - 1])
        for i in range(m):
            ks, arcs = arcs_into(s, j, i, p[j - 1], states[j - 1], air_prev)
            costs = arc_costs(s, arcs)
            best, best_k, best_arc = inf, -1, None
            for k, a, c in zip(ks, arcs, costs):
                if a is None:
                    continue
                counts["evaluated"] += 1
                counts["split_t1"] += a["split_t1"]
                counts["split_t2"] += a["split_t2"]
                if a["status"] != "ok":
                    counts[a["status"]] += 1
                    continue
                counts["feasible"] += 1
                label = p[j - 1][k] + c
                if label < best:
                    best, best_k, best_arc = label, k, a
            if best_k >= 0:
                p[j][i] = best
                parent[j][i] = best_k
                states[j][i] = dict(t=best_arc["t_end"], V=best_arc["V_end"], gamma=best_arc["gamma"],
                                    m=best_arc["m_end"], alpha=best_arc["alpha"], alpha_trim=best_arc["alpha_trim"],
                                    lift=best_arc["lift"], drag=best_arc["drag"])
    return dict(p=p, parent=parent, states=states, counts=counts, setup=s)
