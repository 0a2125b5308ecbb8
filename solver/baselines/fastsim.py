"""A fixed-step Numba RK4 of eqs 1-5 under the eq 9 alpha program, for the GA's many evaluations.

The steps are aligned to t1 (the stage-1 inert mass is dropped there) and t2 (burnout), so no step
crosses a discontinuity. The flight stops at the first upward crossing of `h_stop` (found to RK4 accuracy
by regula falsi on a partial step), at impact (h < -1 m), at V <= 1 m/s or at t2. The tight-tolerance
solve_ivp re-simulation in solver.simulate is the reference; the GA's best is re-flown there.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model.constants import IMPACT_ALTITUDE_M, NUMBA_OPTS, STALL_SPEED_M_S
from ..model.params import P_AP_A1, P_AP_A2, P_AP_T0, P_AP_TAU, P_DROP1, P_R0, P_T1, P_T2
from ..model.physics import alpha_program, atmosphere, eom, stage_at

def core_tables(tab) -> tuple:
    """The eight table arrays that solver.physics.eom takes, in its order."""
    return (tab.atm_h, tab.atm_t, tab.atm_logp, tab.atm_logrho, tab.aero_alpha, tab.aero_mach, tab.aero_cl,
            tab.aero_cd)


# Status codes of `rk4_program`.
ST_TARGET = 0       # reached h_stop
ST_BURNOUT = 1      # reached t2 below h_stop
ST_IMPACT = 2
ST_STALLED = 3
STATUS_NAMES = ("target_altitude", "burnout", "impact", "stalled")

# Columns of the per-individual result row of `rk4_batch`.
R_STATUS, R_T, R_V, R_GAMMA, R_M, R_R, R_BETA, R_MAXQA, R_MAXQ, R_HMAX = range(10)
NR = 10


@njit(**NUMBA_OPTS)
def _rk4_step(t, y, dt, t_lo, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, out):
    k = np.empty((4, 5))
    yt = np.empty(5)
    for s in range(4):
        if s == 0:
            tt = t
            for i in range(5):
                yt[i] = y[i]
        else:
            c = 0.5 if s < 3 else 1.0
            tt = t + c * dt
            for i in range(5):
                yt[i] = y[i] + c * dt * k[s - 1, i]
        a = alpha_program(max(tt, t_lo), P)   # right-hand limit at a segment start (eq 9 jumps at t1)
        d = eom(tt, yt[0], yt[1], yt[2], yt[3], a, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd)
        for i in range(5):
            k[s, i] = d[i]
    for i in range(5):
        out[i] = y[i] + dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])


@njit(**NUMBA_OPTS)
def _q_alpha(t, y, P, atm_h, atm_t, atm_logp, atm_logrho):
    rho = atmosphere(y[3] - P[P_R0], atm_h, atm_t, atm_logp, atm_logrho)[0]
    q = 0.5 * rho * y[0] * y[0]
    return q, q * alpha_program(t, P)


@njit(**NUMBA_OPTS)
def rk4_program(P, y0, t_start, dt_max, h_stop, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd,
                rec_t, rec_y, res):
    """Fly the alpha program in P from (t_start, y0). Fills res (NR values); returns the number of rows
    written to rec_t / rec_y (pass arrays of length 0 to record nothing)."""
    R0 = P[P_R0]
    t1, t2 = P[P_T1], P[P_T2]
    y = y0.copy()
    yn = np.empty(5)
    t = t_start
    nrec = rec_t.shape[0]
    n = 0
    if nrec > 0:
        rec_t[0] = t
        rec_y[0, :] = y
        n = 1
    q, qa = _q_alpha(t, y, P, atm_h, atm_t, atm_logp, atm_logrho)
    maxq, maxqa = q, abs(qa)
    hmax = y[3] - R0
    status = ST_BURNOUT
    done = False
    for seg in range(2):
        a_seg = t_start if seg == 0 else max(t_start, t1)
        b_seg = t1 if seg == 0 else t2
        if b_seg <= a_seg:
            continue
        if seg == 1 and t_start < t1:
            y[2] -= P[P_DROP1]
        stage = stage_at(0.5 * (a_seg + b_seg), P)
        t_lo = a_seg if seg == 0 else t1 + 1e-9 * max(1.0, abs(t1))
        nstep = int(math.ceil((b_seg - a_seg) / dt_max - 1e-9))
        dt = (b_seg - a_seg) / nstep
        for k in range(nstep):
            t = a_seg + k * dt
            _rk4_step(t, y, dt, t_lo, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, yn)
            tn = a_seg + (k + 1) * dt
            hn = yn[3] - R0
            if hn >= h_stop:
                # Regula falsi on the partial step length s in (0, dt]: h(t + s) = h_stop.
                lo, hi = 0.0, dt
                flo, fhi = y[3] - R0 - h_stop, hn - h_stop
                s = dt
                for it in range(30):
                    s = lo - flo * (hi - lo) / (fhi - flo)
                    _rk4_step(t, y, s, t_lo, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, yn)
                    f = yn[3] - R0 - h_stop
                    if abs(f) < 1e-6:
                        break
                    if f > 0:
                        hi, fhi = s, f
                    else:
                        lo, flo = s, f
                tn = t + s
                status = ST_TARGET
                done = True
            elif hn < IMPACT_ALTITUDE_M:
                status = ST_IMPACT
                done = True
            elif yn[0] <= STALL_SPEED_M_S:
                status = ST_STALLED
                done = True
            t = tn
            for i in range(5):
                y[i] = yn[i]
            q, qa = _q_alpha(t, y, P, atm_h, atm_t, atm_logp, atm_logrho)
            maxq = max(maxq, q)
            maxqa = max(maxqa, abs(qa))
            hmax = max(hmax, y[3] - R0)
            if n < nrec:
                rec_t[n] = t
                rec_y[n, :] = y
                n += 1
            if done:
                break
        if done:
            break
    res[R_STATUS] = status
    res[R_T] = t
    for i in range(5):
        res[R_V + i] = y[i]
    res[R_MAXQA] = maxqa
    res[R_MAXQ] = maxq
    res[R_HMAX] = hmax
    return n


@njit(**NUMBA_OPTS)
def rk4_batch(P, X, y0, t_start, dt_max, h_stop, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, out):
    """Fly every row of X = (t0 s after t_start, A1 rad, tau s, A2 rad); out[i] gets the NR result values."""
    Pi = P.copy()
    rt = np.empty(0)
    ry = np.empty((0, 5))
    for i in range(X.shape[0]):
        Pi[P_AP_T0] = t_start + X[i, 0]
        Pi[P_AP_A1] = X[i, 1]
        Pi[P_AP_TAU] = X[i, 2]
        Pi[P_AP_A2] = X[i, 3]
        rk4_program(Pi, y0, t_start, dt_max, h_stop, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd,
                    rt, ry, out[i])
