"""A fixed-step Numba RK4 of eqs 1-5 under an attitude that follows the eq 9 alpha program, for the GA.

The vehicle flies a pitch attitude theta, piecewise linear in time (the approach of the dynamic mode's
kernel, solver/network/modes/kernels_dynamic.py attitude_step): over each RK4 step theta moves at a
constant rate w, |w| <= the pitch-rate limit P[P_RATE], aimed at theta_cmd = gamma + alpha_program at the
step's end (gamma there predicted to second order, and the aim corrected for the chord's dt^2/12 curvature
bias). alpha = theta - gamma is what the aerodynamics and the thrust see. The program is not saturated at
the alpha or q*alpha limits (the GA penalises q*alpha instead). With the limit off (P_RATE = inf) theta
follows the command and jumps with eq 9 at t1, so the flight is the plain alpha program's to the RK4's
accuracy.

The steps are aligned to the program's t0 (its kink) and the staging events (an inert mass is dropped there;
eq 9 jumps at t1, stage 1's separation; the last burnout ends the flight), so no step crosses a discontinuity. The flight stops at the first upward
crossing of `h_stop` (found to RK4 accuracy by regula falsi on a partial step along the same attitude
line), at impact (h < -1 m), at V <= 1 m/s or at t2. The tight-tolerance solve_ivp re-simulation in
solver.simulate is the reference; the GA's best is re-flown there with the same attitude
(PiecewiseAttitude on the recorded theta).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model.constants import IMPACT_ALTITUDE_M, NUMBA_OPTS, STALL_SPEED_M_S
from ..model.params import P_AP_A1, P_AP_A2, P_AP_T0, P_AP_TAU, P_R0, P_RATE, P_RHO_SCALE, P_T1, P_T2
from ..model.physics import alpha_program, atmosphere, eom, event_at, event_drop, phase_at, segment_edges
from ..model.program import ST_BURNOUT, ST_IMPACT, ST_STALLED, ST_TARGET


def core_tables(tab) -> tuple:
    """The eight table arrays that solver.physics.eom takes, in its order."""
    return (tab.atm_h, tab.atm_t, tab.atm_logp, tab.atm_logrho, tab.aero_alpha, tab.aero_mach, tab.aero_cl,
            tab.aero_cd)


# Status codes of `rk4_program`: those of the eq 9 program flight (reached h_stop, t2 below it, impact, stalled).

# Columns of the per-individual result row of `rk4_batch`. R_MAXQA and R_MAXALPHA use the flown alpha
# (theta - gamma) at every step end; R_MAXRATE is the largest |d theta/dt| of a step (rad/s; inf if theta
# jumped at t1, which only happens with the limit off). R_THETA is the final attitude.
(R_STATUS, R_T, R_V, R_GAMMA, R_M, R_R, R_BETA, R_MAXQA, R_MAXQ, R_HMAX, R_THETA, R_MAXRATE,
 R_MAXALPHA) = range(13)
NR = 13
REC_THETA = 5       # column of rec_y that gets theta when rec_y has 6 columns


@njit(**NUMBA_OPTS)
def attitude_rate(th, gamma, slope, dt, alpha_end, rate):
    """rad/s, the step's constant pitch rate: theta aimed at gamma + alpha_end at the step's end (gamma
    there predicted as gamma + dt * slope), clipped to +-rate."""
    w = (gamma + dt * slope + alpha_end - th) / dt
    if w > rate:
        return rate
    if w < -rate:
        return -rate
    return w


@njit(**NUMBA_OPTS)
def _rk4_step(y, th, w, dt, k, yt, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, out):
    """One RK4 step of length dt from y with theta(tau) = th + w tau. k (4, 5): row 0 holds the derivatives
    at (y, th) on entry, rows 1-3 are filled; yt (5,) is work space."""
    for s in range(1, 4):
        c = 0.5 if s < 3 else 1.0
        for i in range(5):
            yt[i] = y[i] + c * dt * k[s - 1, i]
        # eom is called directly, not through a helper: the extra call level cost 30 % of the GA's time.
        d = eom(0.0, yt[0], yt[1], yt[2], yt[3], th + w * c * dt - yt[1], stage, P, atm_h, atm_t, atm_logp,
                atm_logrho, aa, am, acl, acd)
        for i in range(5):
            k[s, i] = d[i]
    for i in range(5):
        out[i] = y[i] + dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])


@njit(**NUMBA_OPTS)
def _q_alpha(y, th, P, atm_h, atm_t, atm_logp, atm_logrho):
    """(q, q * flown alpha, flown alpha) at state y and attitude th."""
    rho = atmosphere(y[3] - P[P_R0], atm_h, atm_t, atm_logp, atm_logrho)[0] * P[P_RHO_SCALE]
    q = 0.5 * rho * y[0] * y[0]
    a = th - y[1]
    return q, q * a, a


@njit(**NUMBA_OPTS)
def _record(n, nrec, t, y, th, rec_t, rec_y):
    if n < nrec:
        rec_t[n] = t
        for i in range(5):
            rec_y[n, i] = y[i]
        if rec_y.shape[1] > REC_THETA:
            rec_y[n, REC_THETA] = th
        return n + 1
    return n


@njit(**NUMBA_OPTS)
def rk4_program(P, y0, t_start, dt_max, h_stop, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd,
                rec_t, rec_y, res):
    """Fly the attitude that follows the alpha program in P from (t_start, y0), theta starting on the
    command. Fills res (NR values); returns the number of rows written to rec_t / rec_y (pass arrays of
    length 0 to record nothing; rec_y with 6 columns also gets theta).

    The rows are the start, every step end and, at each staging event the flight passes, a second row with the
    inert mass dropped (and at t1, with the rate limit off, theta on eq 9's right-hand limit there).
    """
    R0 = P[P_R0]
    t1, t2 = P[P_T1], P[P_T2]
    rate = P[P_RATE]
    y = y0.copy()
    yn = np.empty(5)
    k = np.empty((4, 5))
    yt = np.empty(5)
    t = t_start
    th = y[1] + alpha_program(t_start, P)
    nrec = rec_t.shape[0]
    n = _record(0, nrec, t, y, th, rec_t, rec_y)
    q, qa, a = _q_alpha(y, th, P, atm_h, atm_t, atm_logp, atm_logrho)
    maxq, maxqa, maxa = q, abs(qa), abs(a)
    maxw = 0.0
    hmax = y[3] - R0
    status = ST_BURNOUT
    done = False
    t0 = P[P_AP_T0]
    # Segments [t_start, t0] (vertical rise), [t0, t1] (the stage-1 hump), [t1, t2], and cut at every other staging
    # event; eq 9 kinks at t0 and jumps at t1.
    edges = segment_edges(t_start, t2, t0, P)
    for seg in range(edges.shape[0] - 1):
        a_seg, b_seg = edges[seg], edges[seg + 1]
        ev = event_at(a_seg, P) if seg > 0 else -1
        if ev >= 0:
            y[2] -= event_drop(ev, P)
            if a_seg == t1 and math.isinf(rate):
                # No rate limit: the attitude follows eq 9's jump at t1 (the stage-2 branch's right-hand limit).
                th_jump = y[1] + alpha_program(t1 + 1e-9 * max(1.0, abs(t1)), P)
                if th_jump != th:
                    maxw = math.inf
                th = th_jump
            n = _record(n, nrec, t, y, th, rec_t, rec_y)
        stage = phase_at(0.5 * (a_seg + b_seg), P)
        nstep = int(math.ceil((b_seg - a_seg) / dt_max - 1e-9))
        dt = (b_seg - a_seg) / nstep
        dg_prev = math.nan
        cmd_prev = cmd_now = math.nan
        a_now = alpha_program(a_seg + 1e-9 * max(1.0, abs(a_seg)), P)   # right-hand limit at t1
        for j in range(nstep):
            t = a_seg + j * dt
            tn = b_seg if j == nstep - 1 else a_seg + (j + 1) * dt   # exactly the event at the segment's end
            d = eom(0.0, y[0], y[1], y[2], y[3], th - y[1], stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am,
                    acl, acd)
            for i in range(5):
                k[0, i] = d[i]
            # gamma at the step's end, predicted to second order with d2gamma/dt2 from the previous step's
            # derivative (first order on a segment's first step). An Euler aim lags the command by
            # dt^2/2 d2gamma/dt2 at every step end, a bias that moved a limit-off arrival at h_f by 0.1 s.
            slope = k[0, 1] if j == 0 else 1.5 * k[0, 1] - 0.5 * dg_prev
            dg_prev = k[0, 1]
            a_end = alpha_program(tn, P)
            cmd_prev, cmd_now = cmd_now, y[1] + a_now
            aim = a_end
            if j >= 2:
                # A chord through points on a curved command is off its mean by dt^2/12 d2theta_cmd/dt2 (the
                # trapezoid rule's error); the knot aims that much inside, so the flown attitude keeps the
                # command's mean over each step (from a segment's third step on, with three commands known).
                aim -= (y[1] + dt * slope + a_end - 2.0 * cmd_now + cmd_prev) / 12.0
            a_now = a_end
            w = attitude_rate(th, y[1], slope, dt, aim, rate)
            _rk4_step(y, th, w, dt, k, yt, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, yn)
            hn = yn[3] - R0
            if hn >= h_stop:
                # Regula falsi on the partial step length s in (0, dt] along the same attitude line.
                lo, hi = 0.0, dt
                flo, fhi = y[3] - R0 - h_stop, hn - h_stop
                s = dt
                for it in range(30):
                    s = lo - flo * (hi - lo) / (fhi - flo)
                    _rk4_step(y, th, w, s, k, yt, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, yn)
                    f = yn[3] - R0 - h_stop
                    if abs(f) < 1e-6:
                        break
                    if f > 0:
                        hi, fhi = s, f
                    else:
                        lo, flo = s, f
                tn = t + s
                th = th + w * s
                status = ST_TARGET
                done = True
            else:
                th = th + w * dt
                if hn < IMPACT_ALTITUDE_M:
                    status = ST_IMPACT
                    done = True
                elif yn[0] <= STALL_SPEED_M_S:
                    status = ST_STALLED
                    done = True
            t = tn
            for i in range(5):
                y[i] = yn[i]
            maxw = max(maxw, abs(w))
            q, qa, a = _q_alpha(y, th, P, atm_h, atm_t, atm_logp, atm_logrho)
            maxq = max(maxq, q)
            maxqa = max(maxqa, abs(qa))
            maxa = max(maxa, abs(a))
            hmax = max(hmax, y[3] - R0)
            if n < nrec:
                n = _record(n, nrec, t, y, th, rec_t, rec_y)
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
    res[R_THETA] = th
    res[R_MAXRATE] = maxw
    res[R_MAXALPHA] = maxa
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
