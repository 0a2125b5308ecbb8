"""The eq 9 alpha program flown forward: where the alpha-program inputs alone take the vehicle.

`fly_program(problem)` flies eq 9, saturated at the |alpha| and |q alpha| limits (solver.model.simulate's
ProgramAlpha(P, saturated=True)), from lift-off until the target altitude or stage-2 burnout, and reports
the trajectory columns and the terminal figures of solver.model.trajectory. It is a reference line, not an
optimiser: the network (or the GA) chooses the controls; this shows what the program does on its own.

The default integrator is a fixed-step Numba RK4 (steps aligned to t0 and the staging events, so none
crosses a kink or a jump of eq 9 or a staging). solve_ivp (`method="solve_ivp"`, rtol 1e-10) is the reference; it takes
0.05-0.3 s of Python on the build machine, enough to hold the GIL against a running solve, the RK4 about
a millisecond with the GIL released.
"""
from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from .constants import IMPACT_ALTITUDE_M, NUMBA_OPTS, STALL_SPEED_M_S
from .params import P_AP_T0, P_R0, P_RHO_SCALE, P_T1, P_T2, pack
from .physics import (alpha_program, atmosphere, eom, event_at, event_drop, event_drops, event_times, phase_at,
                      saturation_limit, segment_edges)
from .problem import Problem
from .simulate import ProgramAlpha, fly, initial_state
from .trajectory import build_trajectory, terminal_figures

PROGRAM_STEP_S = 0.1            # s, RK4 step (the final states agree with solve_ivp within ~0.01 m/s)
SOLVE_IVP_SAMPLE_S = 0.5        # s, output spacing of the solve_ivp reference flight
MAX_POINTS = 200_000            # RK4 steps at most (a flight to t2 in 0.1 s steps takes a few thousand)
#: End states of a program flight.
ST_TARGET, ST_BURNOUT, ST_IMPACT, ST_STALLED = range(4)
STATUS_NAMES = ("target_altitude", "burnout", "impact", "stalled")
#: fly()'s end states, under this module's names ("ok": it flew to the end time, stage-2 burnout).
FLY_STATUS = {"target_altitude": "target_altitude", "ok": "burnout", "impact": "impact", "stalled": "stalled",
              "failed": "failed"}


# ------------------------------------------------------------------ the Numba flight
@njit(**NUMBA_OPTS)
def _alpha(t, t_lo, V, r, P, atm_h, atm_t, atm_logp, atm_logrho):
    """Eq 9 at max(t, t_lo) (the right-hand limit at a segment start), clipped to the saturation limit."""
    a = alpha_program(max(t, t_lo), P)
    rho = atmosphere(r - P[P_R0], atm_h, atm_t, atm_logp, atm_logrho)[0] * P[P_RHO_SCALE]
    lim = saturation_limit(0.5 * rho * V * V, P)
    return min(max(a, -lim), lim)


@njit(**NUMBA_OPTS)
def _step(t, y, dt, t_lo, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, out):
    k = np.empty((4, 5))
    yt = np.empty(5)
    for s in range(4):
        c = 0.0 if s == 0 else (0.5 if s < 3 else 1.0)
        for i in range(5):
            yt[i] = y[i] if s == 0 else y[i] + c * dt * k[s - 1, i]
        tt = t + c * dt
        a = _alpha(tt, t_lo, yt[0], yt[3], P, atm_h, atm_t, atm_logp, atm_logrho)
        d = eom(tt, yt[0], yt[1], yt[2], yt[3], a, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd)
        for i in range(5):
            k[s, i] = d[i]
    for i in range(5):
        out[i] = y[i] + dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])


@njit(**NUMBA_OPTS)
def rk4_program_flight(P, y0, t_start, edges, dt_max, h_stop, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl,
                       acd, rec_t, rec_y, rec_a):
    """Fly saturated eq 9 from (t_start, y0) over the segments between edges (ascending; a staging event among
    them drops its inert mass) until r - R0 >= h_stop (the crossing found by regula falsi on the last step),
    impact, V <= STALL_SPEED_M_S or the last edge. Records every step's (t, y, alpha), and at each segment
    start at t_start and at a staging event the state with that segment's alpha (so an event appears twice:
    before and after staging).
    Returns (points recorded, status ST_*)."""
    R0 = P[P_R0]
    y = y0.copy()
    yn = np.empty(5)
    n = 0
    nrec = rec_t.shape[0]
    for seg in range(edges.shape[0] - 1):
        a_seg, b_seg = edges[seg], edges[seg + 1]
        if b_seg <= a_seg:
            continue
        ev = event_at(a_seg, P) if seg > 0 else -1
        if ev >= 0:
            y[2] -= event_drop(ev, P)
        stage = phase_at(0.5 * (a_seg + b_seg), P)
        t_lo = a_seg if seg == 0 else a_seg + 1e-9 * max(1.0, abs(a_seg))
        if n < nrec and (seg == 0 or ev >= 0):
            rec_t[n] = a_seg
            rec_y[n, :] = y
            rec_a[n] = _alpha(a_seg, t_lo, y[0], y[3], P, atm_h, atm_t, atm_logp, atm_logrho)
            n += 1
        nstep = int(math.ceil((b_seg - a_seg) / dt_max - 1e-9))
        dt = (b_seg - a_seg) / nstep
        for k in range(nstep):
            t = a_seg + k * dt
            _step(t, y, dt, t_lo, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, yn)
            tn = a_seg + (k + 1) * dt
            status = -1
            if yn[3] - R0 >= h_stop:
                lo, hi = 0.0, dt
                flo, fhi = y[3] - R0 - h_stop, yn[3] - R0 - h_stop
                s = dt
                for it in range(40):
                    s = lo - flo * (hi - lo) / (fhi - flo)
                    _step(t, y, s, t_lo, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, yn)
                    f = yn[3] - R0 - h_stop
                    if abs(f) < 1e-6:
                        break
                    if f > 0:
                        hi, fhi = s, f
                    else:
                        lo, flo = s, f
                tn = t + s
                status = ST_TARGET
            elif yn[3] - R0 < IMPACT_ALTITUDE_M:
                status = ST_IMPACT
            elif yn[0] <= STALL_SPEED_M_S:
                status = ST_STALLED
            for i in range(5):
                y[i] = yn[i]
            if n < nrec:
                rec_t[n] = tn
                rec_y[n, :] = y
                rec_a[n] = _alpha(tn, t_lo, y[0], y[3], P, atm_h, atm_t, atm_logp, atm_logrho)
                n += 1
            if status >= 0:
                return n, status
    return n, ST_BURNOUT


# ------------------------------------------------------------------ the wrapper
def _rk4(problem: Problem, P, tab, dt: float):
    mi = problem.mission
    t0, t2 = mi.t0, float(P[P_T2])
    edges = segment_edges(t0, t2, float(P[P_AP_T0]), P)
    n_max = min(MAX_POINTS, int(math.ceil((t2 - t0) / dt)) + 2 * edges.size + 2)
    rec_t, rec_y, rec_a = np.empty(n_max), np.empty((n_max, 5)), np.empty(n_max)
    n, st = rk4_program_flight(P, initial_state(problem), t0, edges, dt, problem.target_altitude, *tab, rec_t, rec_y,
                               rec_a)
    return rec_t[:n], rec_y[:n], rec_a[:n], STATUS_NAMES[st]


def _solve_ivp(problem: Problem, P, tab, sample_s: float):
    mi = problem.mission
    t0, t2 = mi.t0, float(P[P_T2])
    ctl = ProgramAlpha(P, saturated=True)
    events, drops = event_times(P), event_drops(P)
    te = np.unique(np.concatenate([np.arange(t0, t2, sample_s)[1:], events]))
    fl = fly(problem, ctl, t0, initial_state(problem), t2, t_eval=te[(te > t0) & (te <= t2)],
             stop_altitude=problem.target_altitude, P=P, tab=tab)
    t, y, alpha = fl.t, fl.y, fl.alpha
    for te_k, drop in reversed(list(zip(events, drops))):
        k = np.flatnonzero(t == te_k)
        if k.size and k[0] < t.size - 1:
            # fly() logs an event once, before its inert mass drop (at t1 on eq 9's stage-1 branch): add the state
            # just after staging, as the RK4 flight records it.
            i = int(k[0])
            y_after = y[i].copy()
            y_after[2] -= drop
            t = np.insert(t, i + 1, te_k)
            y = np.insert(y, i + 1, y_after, axis=0)
            alpha = np.insert(alpha, i + 1, ctl(np.nextafter(te_k, np.inf), y_after, P, tab))
    return t, y, alpha, FLY_STATUS.get(fl.status, fl.status)


def fly_program(problem: Problem, method: str = "rk4", step_s: float | None = None) -> dict:
    """Fly the problem's eq 9 alpha program (saturated) from lift-off to the target altitude or burnout.

    method "rk4" (steps of step_s, default PROGRAM_STEP_S) or "solve_ivp" (the reference; output every
    step_s, default SOLVE_IVP_SAMPLE_S). Returns a dict:
      status      "target_altitude" (reached problem.target_altitude), "burnout" (stage 2 burnt out below
                  it), "impact", "stalled" (or, solve_ivp only, "failed")
      message     one line saying so
      trajectory  the reported columns (solver.model.trajectory.TRAJECTORY_COLUMNS, incl. theta and
                  theta_dot). t1 appears twice, before and after staging: eq 9 restarts at 0 with A2 there,
                  so the attitude steps in an instant (theta_dot there is the neighbouring steps' rate)
      figures     terminal_figures (dV_m_s, dgamma_deg, propellant_left_kg, max_pitch_rate_deg_s, ...)
                  plus staging_attitude_step_deg (theta after minus before t1, deg; 0 when t1 is not reached)
      wall_time_s the computation's wall time
    """
    if method not in ("rk4", "solve_ivp"):
        raise ValueError(f"fly_program: method is 'rk4' or 'solve_ivp', got {method!r}")
    t_wall = time.perf_counter()
    P, tab = pack(problem)
    if method == "rk4":
        t, y, alpha, status = _rk4(problem, P, tab, step_s or PROGRAM_STEP_S)
    else:
        t, y, alpha, status = _solve_ivp(problem, P, tab, step_s or SOLVE_IVP_SAMPLE_S)
    traj = build_trajectory(problem, dict(t=t, V=y[:, 0], gamma=y[:, 1], m=y[:, 2], r=y[:, 3], beta=y[:, 4],
                                          alpha=alpha))
    figs = terminal_figures(problem, traj, P)
    k = np.flatnonzero((t[:-1] == P[P_T1]) & (np.diff(t) == 0))
    figs["staging_attitude_step_deg"] = math.degrees(traj["theta"][k[0] + 1] - traj["theta"][k[0]]) if k.size else 0.0
    h_f = figs["final_altitude_m"]
    if status == "target_altitude":
        msg = f"reached {h_f / 1e3:.1f} km at t = {figs['final_time_s']:.1f} s"
    elif status == "burnout":
        msg = f"burnt out at {h_f / 1e3:.1f} km (t = {figs['final_time_s']:.1f} s), below the target altitude"
    else:
        msg = f"{status} at {h_f / 1e3:.1f} km, t = {figs['final_time_s']:.1f} s"
    return dict(status=status, message=msg, trajectory=traj, figures=figs, wall_time_s=time.perf_counter() - t_wall)
