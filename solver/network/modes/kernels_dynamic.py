"""Numba kernels of the `dynamic` mode: arcs are integrated flight (RK4), landed on the next layer, binned."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ...model.constants import MAX_ARC_STEPS, NUMBA_OPTS, PAR_OPTS, STALL_SPEED_M_S
from ..layout import (S_ALPHA, S_ALPHA_TRIM, S_BETA, S_CTRL, S_DRAG, S_GAMMA, S_LIFT, S_M, S_QALPHA, S_R, S_T,
                     S_V)
from ...model.params import P_DROP1, P_DTMAX, P_DTMAX_HIGH, P_H_HIGH, P_R0, P_T1, P_T2
from ...model.physics import alpha_program, eom_saturated, stage_at


ARC_LANDED = 0
ARC_DESCENDS = 1      # r stops rising before the next layer
ARC_STALLS = 2        # V collapsed
ARC_TOO_LONG = 3      # no landing within MAX_ARC_STEPS steps
ARC_DUPLICATE = 4     # the same flight as a less extreme control that was saturated throughout
CTRL_CONTINUOUS = -2  # S_CTRL of a refined arc: its commanded alpha is S_ALPHA, not one of the control set
LAND_TOL_M = 1e-3     # m, |r - r_next| accepted as landed

# Fields of fly_arc's result tuple.
FA_STATUS, FA_T, FA_V, FA_GAMMA, FA_M, FA_R, FA_BETA, FA_QA_MAX, FA_ALPHA0, FA_STEPS, FA_SATURATED = range(11)
FA_STATE = slice(FA_T, FA_BETA + 1)   # t, V, gamma, m, r, beta: the label state's first six columns
# Columns of fly_arc's step record: the state after each step, the alpha used over it and q at its start.
REC_T, REC_V, REC_GAMMA, REC_M, REC_R, REC_BETA, REC_ALPHA, REC_Q = range(8)
N_REC = 8


@njit(**NUMBA_OPTS)
def rk4_step(t, V, g, m, r, b, ac, dt, st, P, fa, aa, am, acl, acd):
    """One RK4 step of eqs 1-5 under commanded alpha ac (saturated inside every evaluation)."""
    k1 = eom_saturated(t, V, g, m, r, ac, st, P, fa, aa, am, acl, acd)
    h2 = 0.5 * dt
    k2 = eom_saturated(t + h2, V + h2 * k1[0], g + h2 * k1[1], m + h2 * k1[2], r + h2 * k1[3], ac, st, P,
                       fa, aa, am, acl, acd)
    k3 = eom_saturated(t + h2, V + h2 * k2[0], g + h2 * k2[1], m + h2 * k2[2], r + h2 * k2[3], ac, st, P,
                       fa, aa, am, acl, acd)
    k4 = eom_saturated(t + dt, V + dt * k3[0], g + dt * k3[1], m + dt * k3[2], r + dt * k3[3], ac, st, P,
                       fa, aa, am, acl, acd)
    s = dt / 6.0
    sat = k1[5] != ac and k2[5] != ac and k3[5] != ac and k4[5] != ac
    return (V + s * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]), g + s * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
            m + s * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]), r + s * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
            b + s * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4]), k1[5], k1[6], sat)


@njit(**NUMBA_OPTS)
def fly_arc(t, V, g, m, r, b, ac, r_next, P, fa, aa, am, acl, acd, rec):
    """Fly under commanded alpha ac from (t, V, g, m, r, b) until r = r_next.

    Steps are at most dt_max and aimed at the layer (a Newton step on r), split at t1 (stage-1 inert mass
    dropped) and t2. rec: (N, N_REC) array or (0, N_REC); one REC_* row a step.
    Returns (status, t, V, g, m, r, b, max |q alpha|, alpha used at the start, steps, saturated throughout).
    """
    t1, t2 = P[P_T1], P[P_T2]
    # Above the sensible atmosphere the flight is smooth (thrust and gravity): longer steps keep RK4 accurate.
    dtmax = P[P_DTMAX_HIGH] if r - P[P_R0] > P[P_H_HIGH] else P[P_DTMAX]
    qa_max = 0.0
    a0 = math.nan
    nrec = rec.shape[0]
    n = 0
    all_sat = True
    for it in range(MAX_ARC_STEPS):
        dr = r_next - r
        if abs(dr) <= LAND_TOL_M:
            return ARC_LANDED, t, V, g, m, r, b, qa_max, a0, n, all_sat
        if V < STALL_SPEED_M_S:
            return ARC_STALLS, t, V, g, m, r, b, qa_max, a0, n, all_sat
        rdot = V * math.sin(g)
        if dr > 0.0 and rdot <= 0.0:
            return ARC_DESCENDS, t, V, g, m, r, b, qa_max, a0, n, all_sat
        dt = dr / rdot
        if dt > dtmax:
            dt = dtmax
        elif dt < -dtmax:
            dt = -dtmax
        drop = False
        if dt > 0.0:
            if t < t1 < t + dt:
                dt = t1 - t
                drop = True
            elif t < t2 < t + dt:
                dt = t2 - t
        elif (t + dt < t1 <= t) or (t + dt < t2 <= t):
            # A small overshoot just after a stage event: keep it rather than undo the event.
            return ARC_LANDED, t, V, g, m, r, b, qa_max, a0, n, all_sat
        st = stage_at(t + 0.5 * dt, P)   # the stage burning over the step (dt may be negative)
        V, g, m, r, b, au, q, sat = rk4_step(t, V, g, m, r, b, ac, dt, st, P, fa, aa, am, acl, acd)
        all_sat = all_sat and sat
        t += dt
        if drop:
            t = t1
            m -= P[P_DROP1]
        if n == 0:
            a0 = au
        qa = abs(q * au)
        if qa > qa_max:
            qa_max = qa
        if dt < 0.0 and n > 0:
            # A Newton step back after an overshoot: this point replaces the overshot one, and the step
            # that leads to it keeps the alpha it started with.
            n -= 1
            if n < nrec:
                au, q = rec[n, REC_ALPHA], rec[n, REC_Q]
        if n < nrec:
            rec[n, REC_T], rec[n, REC_V], rec[n, REC_GAMMA], rec[n, REC_M] = t, V, g, m
            rec[n, REC_R], rec[n, REC_BETA], rec[n, REC_ALPHA], rec[n, REC_Q] = r, b, au, q
        n += 1
    return ARC_TOO_LONG, t, V, g, m, r, b, qa_max, a0, n, all_sat


@njit(**PAR_OPTS)
def dynamic_arcs(st_prev, n_prev, controls, order, on_program, r_next, cand, status, P, fa, aa, am, acl, acd):
    """Fly every (label, control) pair of a layer; cand[a] gets the landed state of arc a = label*nc + c.

    order lists the control indices outward from alpha = 0, first one sign, then (after a -1) the other.
    Once an arc was saturated at the q*alpha or alpha limit throughout, the more extreme controls of that
    sign fly the same arc; they are marked ARC_DUPLICATE instead of being flown again. With on_program, a
    control is an offset added to the eq 9 alpha program at the arc's start time.
    """
    nc = controls.shape[0]
    rec = np.zeros((0, N_REC))
    for k in prange(n_prev):
        s = st_prev[k]
        base = alpha_program(s[S_T], P) if on_program else 0.0
        saturated = False
        for oi in range(order.shape[0]):
            c = order[oi]
            if c < 0:
                saturated = False
                continue
            a = k * nc + c
            if saturated:
                status[a] = ARC_DUPLICATE
                continue
            ac = base + controls[c]
            res = fly_arc(s[S_T], s[S_V], s[S_GAMMA], s[S_M], s[S_R], s[S_BETA], ac, r_next, P,
                          fa, aa, am, acl, acd, rec)
            status[a] = res[FA_STATUS]
            saturated = res[FA_SATURATED] and controls[c] != 0.0
            o = cand[a]
            o[S_T], o[S_V], o[S_GAMMA] = res[FA_T], res[FA_V], res[FA_GAMMA]
            o[S_M], o[S_R], o[S_BETA] = res[FA_M], res[FA_R], res[FA_BETA]
            o[S_ALPHA] = ac
            o[S_ALPHA_TRIM] = res[FA_ALPHA0]
            o[S_QALPHA] = res[FA_QA_MAX]
            o[S_LIFT] = 0.0
            o[S_DRAG] = 0.0
            o[S_CTRL] = c
