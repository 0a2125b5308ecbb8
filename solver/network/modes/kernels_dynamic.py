"""Numba kernels of the `dynamic` mode: arcs are integrated flight (RK4) under a rate-limited attitude.

The vehicle flies a pitch attitude theta(t), piecewise linear in time: over each RK4 step theta moves at a
constant rate w, |w| <= the pitch-rate limit, towards the attitude that puts the commanded alpha (clipped
just inside the alpha and q*alpha limits) on the flight path at the step's end. alpha = theta - gamma is
what the aerodynamics and the thrust see. An arc whose flown alpha leaves the limits (the attitude could
not follow fast enough) is pruned. theta is part of the label, so the attitude is continuous from arc to
arc and across staging. Until the vertical-rise time t0 the attitude is held (alpha = 0 from a vertical
launch).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ...model.constants import MAX_ARC_STEPS, NUMBA_OPTS, PAR_OPTS, STALL_SPEED_M_S
from ..layout import (S_ALPHA, S_ALPHA_TRIM, S_BETA, S_CTRL, S_DRAG, S_GAMMA, S_LIFT, S_M, S_QALPHA, S_R, S_T,
                      S_THETA, S_V)
from ...model.params import P_HOLD_END, P_DTMAX, P_DTMAX_HIGH, P_H_HIGH, P_R0, P_RATE, P_T2
from ...model.physics import (_eom_core, alpha_program, atmosphere_fast, cut_at_event, event_drop, event_time,
                              phase_at, saturation_limit, steps_back_over_event)


ARC_LANDED = 0
ARC_DESCENDS = 1      # r stops rising before the next layer
ARC_STALLS = 2        # V collapsed
ARC_TOO_LONG = 3      # no landing within MAX_ARC_STEPS steps
ARC_DUPLICATE = 4     # the same flight as a less extreme control that was saturated throughout
ARC_LIMIT = 5         # the flown alpha left |alpha| <= alpha_max or |q alpha| <= (q alpha)_max
CTRL_CONTINUOUS = -2  # S_CTRL of a refined arc: its commanded alpha is S_ALPHA, not one of the control set
LAND_TOL_M = 1e-3     # m, |r - r_next| accepted as landed
TRACK_FRACTION = 0.995  # the attitude aims the commanded alpha this far inside the alpha / q*alpha limit
LIMIT_SLACK = 1e-3    # relative excess over the limit an RK4 evaluation may show before the arc is pruned
SPEED_EVENT_TOL_M_S = 1e-3   # the margin polish's flight ends this close to V_f
SPEED_EVENT_ITERATIONS = 6
# A coast's RK4 steps against dt_max_high: 12 s at the default 4 s. RK4 on a Kepler arc at 150 km, 1200 s: 3.8 mm
# off a 0.25 s reference with 12 s steps (0.05 mm with 4 s); the coasts of the default ascent take some 1000 s.
COAST_STEP_FACTOR = 3.0

# Fields of fly_arc's result tuple.
(FA_STATUS, FA_T, FA_V, FA_GAMMA, FA_M, FA_R, FA_BETA, FA_THETA, FA_QA_MAX, FA_ALPHA0, FA_STEPS, FA_SAT_UP,
 FA_SAT_DOWN) = range(13)
FA_STATE = slice(FA_T, FA_BETA + 1)   # t, V, gamma, m, r, beta: the label state's first six columns
# Columns of fly_arc's step record: the state after each step and its attitude.
REC_T, REC_V, REC_GAMMA, REC_M, REC_R, REC_BETA, REC_THETA = range(7)
N_REC = 7


@njit(**NUMBA_OPTS)
def eom_attitude(V, g, m, r, theta, st, P, fa, aa, am, acl, acd):
    """Eqs 1-5 at attitude theta (alpha = theta - gamma); also (alpha, |alpha| / its limit, q)."""
    rho, p, a_snd = atmosphere_fast(r - P[P_R0], P, fa)
    q = 0.5 * rho * V * V
    alpha = theta - g
    dV, dg, dm, dr, db = _eom_core(V, g, m, r, alpha, st, rho, p, a_snd, P, aa, am, acl, acd)
    return dV, dg, dm, dr, db, alpha, abs(alpha) / saturation_limit(q, P), q


@njit(**NUMBA_OPTS)
def limit_at(V, r, P, fa):
    """The alpha limit (rad) at (V, r): alpha_max or (q alpha)_max / q."""
    rho, _, _ = atmosphere_fast(r - P[P_R0], P, fa)
    return saturation_limit(0.5 * rho * V * V, P)


@njit(**NUMBA_OPTS)
def attitude_step(V, g, m, r, b, th, ac, dt, hold, w_back, st, P, fa, aa, am, acl, acd):
    """One RK4 step of eqs 1-5 with theta(tau) = th + w tau.

    w aims theta at gamma + clip(ac) at the step's end, within the pitch-rate limit; 0 while held; w_back
    for a step back (dt < 0), which retraces the previous line. Returns the new state, theta, w, the
    largest |alpha| / limit over the four evaluations, and whether the step was saturated upwards /
    downwards (a more extreme command of that sign flies the same step).
    """
    k1 = eom_attitude(V, g, m, r, th, st, P, fa, aa, am, acl, acd)
    up = down = hold
    if hold:
        w = 0.0
    elif dt < 0.0:
        w = w_back
    else:
        lim = TRACK_FRACTION * limit_at(V + dt * k1[0], r + dt * k1[3], P, fa)
        a_t = ac
        if a_t >= lim:
            a_t = lim
            up = True
        elif a_t <= -lim:
            a_t = -lim
            down = True
        w = (g + dt * k1[1] + a_t - th) / dt
        rate = P[P_RATE]
        if w >= rate:
            w = rate
            up = True
        elif w <= -rate:
            w = -rate
            down = True
    h2 = 0.5 * dt
    k2 = eom_attitude(V + h2 * k1[0], g + h2 * k1[1], m + h2 * k1[2], r + h2 * k1[3], th + w * h2, st, P,
                      fa, aa, am, acl, acd)
    k3 = eom_attitude(V + h2 * k2[0], g + h2 * k2[1], m + h2 * k2[2], r + h2 * k2[3], th + w * h2, st, P,
                      fa, aa, am, acl, acd)
    k4 = eom_attitude(V + dt * k3[0], g + dt * k3[1], m + dt * k3[2], r + dt * k3[3], th + w * dt, st, P,
                      fa, aa, am, acl, acd)
    s = dt / 6.0
    worst = max(max(k1[6], k2[6]), max(k3[6], k4[6]))
    return (V + s * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]), g + s * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
            m + s * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]), r + s * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
            b + s * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4]), th + w * dt, w, worst, k1[5], k1[7], up, down)


@njit(**NUMBA_OPTS)
def coasting(t, r, P):
    """True at time t, radius r after stage-2 burnout above dynamic.high_altitude: no thrust and (almost) no air.
    The commanded alpha no longer steers, so every control flies the same arc (to drag at the parts-per-million
    level): the sweeps fly a coasting label's first control (alpha 0, the least drag) and count the others as
    duplicates. And the flight is a Kepler arc: its steps are COAST_STEP_FACTOR x dt_max_high long."""
    return t >= P[P_T2] and r - P[P_R0] >= P[P_H_HIGH]


@njit(**NUMBA_OPTS)
def fly_arc(t, V, g, m, r, b, th, ac, r_next, P, fa, aa, am, acl, acd, rec):
    """Fly under commanded alpha ac from (t, V, g, m, r, b, theta) until r = r_next.

    Steps are at most dt_max and aimed at the layer (a Newton step on r), split at t0 (end of the vertical
    rise) and at the staging events (where the phase's inert mass is dropped). rec: (N, N_REC) array or (0, N_REC); one REC_* row a step.
    Returns (status, t, V, g, m, r, b, theta, max |q alpha|, alpha at the start, steps, saturated upwards
    throughout, saturated downwards throughout).
    """
    t_hold = P[P_HOLD_END]
    # Above the sensible atmosphere the flight is smooth (thrust and gravity): longer steps keep RK4 accurate.
    dtmax = P[P_DTMAX_HIGH] if r - P[P_R0] > P[P_H_HIGH] else P[P_DTMAX]
    if coasting(t, r, P):
        dtmax *= COAST_STEP_FACTOR
    qa_max = 0.0
    a0 = th - g
    nrec = rec.shape[0]
    n = 0
    all_up = True
    all_down = True
    w = 0.0
    for it in range(MAX_ARC_STEPS):
        dr = r_next - r
        if abs(dr) <= LAND_TOL_M:
            return ARC_LANDED, t, V, g, m, r, b, th, qa_max, a0, n, all_up, all_down
        if V < STALL_SPEED_M_S:
            return ARC_STALLS, t, V, g, m, r, b, th, qa_max, a0, n, all_up, all_down
        rdot = V * math.sin(g)
        if dr > 0.0 and rdot <= 0.0:
            return ARC_DESCENDS, t, V, g, m, r, b, th, qa_max, a0, n, all_up, all_down
        dt = dr / rdot
        if dt > dtmax:
            dt = dtmax
        elif dt < -dtmax:
            dt = -dtmax
        event = -1
        if dt > 0.0:
            if t < t_hold < t + dt:
                dt = t_hold - t
            else:
                dt, event = cut_at_event(t, dt, P)
        elif (t + dt < t_hold <= t) or steps_back_over_event(t, dt, P):
            # A small overshoot just after an event: keep it rather than undo the event.
            return ARC_LANDED, t, V, g, m, r, b, th, qa_max, a0, n, all_up, all_down
        st = phase_at(t + 0.5 * dt, P)   # the phase burning over the step (dt may be negative)
        hold = t + 0.5 * dt < t_hold
        V, g, m, r, b, th, w, worst, a_s, q_s, up, down = attitude_step(V, g, m, r, b, th, ac, dt, hold, w, st, P,
                                                                        fa, aa, am, acl, acd)
        if worst > 1.0 + LIMIT_SLACK:
            return ARC_LIMIT, t, V, g, m, r, b, th, qa_max, a0, n, all_up, all_down
        if dt > 0.0:   # a step back retraces the previous step's line, and its saturation
            all_up = all_up and up
            all_down = all_down and down
        t += dt
        if event >= 0:
            t = event_time(event, P)
            m -= event_drop(event, P)
        qa = abs(q_s * a_s)
        if qa > qa_max:
            qa_max = qa
        if dt < 0.0 and n > 0:
            # A Newton step back after an overshoot: this point replaces the overshot one.
            n -= 1
        if n < nrec:
            rec[n, REC_T], rec[n, REC_V], rec[n, REC_GAMMA], rec[n, REC_M] = t, V, g, m
            rec[n, REC_R], rec[n, REC_BETA], rec[n, REC_THETA] = r, b, th
        n += 1
    return ARC_TOO_LONG, t, V, g, m, r, b, th, qa_max, a0, n, all_up, all_down


@njit(**PAR_OPTS)
def dynamic_arcs(st_prev, n_prev, controls, order, on_program, r_next, cand, status, P, fa, aa, am, acl, acd):
    """Fly every (label, control) pair of a layer; cand[a] gets the landed state of arc a = label*nc + c.

    order lists the control indices outward from alpha = 0, first the non-negative ones ascending, then
    (after a -1) the negative ones descending. Once an arc was saturated throughout in the direction of
    the walk (at the alpha / q*alpha limit or at the pitch-rate limit), the more extreme controls fly the
    same arc; they are marked ARC_DUPLICATE instead of being flown again, as are all but the first control of a
    coasting label (coasting). With on_program, a control is
    an offset added to the eq 9 alpha program at the arc's start time.
    """
    nc = controls.shape[0]
    rec = np.zeros((0, N_REC))
    # prange hands each thread a contiguous block of iterations; a layer's labels are in bin order, so its
    # coasting (one-arc) labels come together. Every other label a thread keeps the blocks' work alike.
    half = (n_prev + 1) // 2
    for i in prange(n_prev):
        k = 2 * i if i < half else 2 * (i - half) + 1
        s = st_prev[k]
        base = alpha_program(s[S_T], P) if on_program else 0.0
        saturated = False
        upward = True
        coast = coasting(s[S_T], s[S_R], P)
        for oi in range(order.shape[0]):
            c = order[oi]
            if c < 0:
                saturated = coast
                upward = False
                continue
            a = k * nc + c
            if saturated:
                status[a] = ARC_DUPLICATE
                continue
            ac = base + controls[c]
            res = fly_arc(s[S_T], s[S_V], s[S_GAMMA], s[S_M], s[S_R], s[S_BETA], s[S_THETA], ac, r_next, P,
                          fa, aa, am, acl, acd, rec)
            status[a] = res[FA_STATUS]
            saturated = coast or (res[FA_SAT_UP] if upward else res[FA_SAT_DOWN])
            o = cand[a]
            o[S_T], o[S_V], o[S_GAMMA] = res[FA_T], res[FA_V], res[FA_GAMMA]
            o[S_M], o[S_R], o[S_BETA] = res[FA_M], res[FA_R], res[FA_BETA]
            o[S_THETA] = res[FA_THETA]
            o[S_ALPHA] = ac
            o[S_ALPHA_TRIM] = res[FA_ALPHA0]
            o[S_QALPHA] = res[FA_QA_MAX]
            o[S_LIFT] = 0.0
            o[S_DRAG] = 0.0
            o[S_CTRL] = c


@njit(**NUMBA_OPTS)
def fly_path(start, commands, radii, P, fa, aa, am, acl, acd):
    """Fly arcs k = 0..N-1 under commands[k] from start (t, V, gamma, m, r, beta, theta) up to radii[k].

    Returns (status of the first arc that did not land or ARC_LANDED, arcs flown, end state as in start,
    max |q alpha|).
    """
    rec = np.zeros((0, N_REC))
    s = start.copy()
    qa = 0.0
    for k in range(commands.shape[0]):
        res = fly_arc(s[0], s[1], s[2], s[3], s[4], s[5], s[6], commands[k], radii[k], P, fa, aa, am, acl, acd, rec)
        if res[FA_STATUS] != ARC_LANDED:
            return res[FA_STATUS], k, s, qa
        s[0], s[1], s[2], s[3], s[4], s[5], s[6] = res[1], res[2], res[3], res[4], res[5], res[6], res[7]
        if res[FA_QA_MAX] > qa:
            qa = res[FA_QA_MAX]
    return ARC_LANDED, commands.shape[0], s, qa


@njit(**NUMBA_OPTS)
def fly_to_speed(start, commands, radii, v_target, P, fa, aa, am, acl, acd, rec):
    """Fly arcs k = 0..N-2 under commands[k] from start (t, V, gamma, m, r, beta, theta) up to radii[k], then the
    last command in time until V = v_target (the margin polish's end: the speed event, not a layer).

    The last segment takes steps of at most dt_max_high (dt_max below high_altitude), cut at the staging events,
    and ends
    interpolated linearly inside the step that crosses v_target. An arc reaching v_target early ends there.
    rec: (M, N_REC) or (0, N_REC), the last segment's points. Returns (status, end state as in start, points
    recorded); status ARC_LANDED, an arc's failure, or ARC_TOO_LONG when burnout comes first.
    """
    s = start.copy()
    nrec = rec.shape[0]
    no_rec = np.zeros((0, N_REC))
    n_arcs = commands.shape[0]
    for k in range(n_arcs - 1):
        res = fly_arc(s[0], s[1], s[2], s[3], s[4], s[5], s[6], commands[k], radii[k], P, fa, aa, am, acl, acd,
                      no_rec)
        if res[FA_STATUS] != ARC_LANDED:
            return res[FA_STATUS], s, 0
        s[0], s[1], s[2], s[3], s[4], s[5], s[6] = res[1], res[2], res[3], res[4], res[5], res[6], res[7]
        if s[1] >= v_target:
            return ARC_LANDED, s, 0
    t, V, g, m, r, b, th = s[0], s[1], s[2], s[3], s[4], s[5], s[6]
    ac = commands[n_arcs - 1]
    t2 = P[P_T2]
    w = 0.0
    n = 0
    for it in range(MAX_ARC_STEPS):
        dtmax = P[P_DTMAX_HIGH] if r - P[P_R0] > P[P_H_HIGH] else P[P_DTMAX]
        dt = min(dtmax, t2 - t)
        if dt <= 1e-9:
            s[0], s[1], s[2], s[3], s[4], s[5], s[6] = t, V, g, m, r, b, th
            return ARC_TOO_LONG, s, n
        dt, event = cut_at_event(t, dt, P)
        st = phase_at(t + 0.5 * dt, P)
        V1, g1, m1, r1, b1, th1, w, worst, a_s, q_s, up, down = attitude_step(V, g, m, r, b, th, ac, dt, False, w, st,
                                                                             P, fa, aa, am, acl, acd)
        if worst > 1.0 + LIMIT_SLACK:
            s[0], s[1], s[2], s[3], s[4], s[5], s[6] = t, V, g, m, r, b, th
            return ARC_LIMIT, s, n
        hit = V1 >= v_target
        if hit:
            # The step that reaches v_target, shortened (re-flown, so the end is an RK4 point, not an
            # interpolation) by a few secant steps on its length.
            lo, v_lo, hi, v_hi = 0.0, V, dt, V1
            d = dt
            for _ in range(SPEED_EVENT_ITERATIONS):
                d = lo + (v_target - v_lo) * (hi - lo) / (v_hi - v_lo)
                V1, g1, m1, r1, b1, th1, w, worst, a_s, q_s, up, down = attitude_step(
                    V, g, m, r, b, th, ac, d, False, w, st, P, fa, aa, am, acl, acd)
                if abs(V1 - v_target) <= SPEED_EVENT_TOL_M_S:
                    break
                if V1 < v_target:
                    lo, v_lo = d, V1
                else:
                    hi, v_hi = d, V1
            dt = d
        t, V, g, m, r, b, th = t + dt, V1, g1, m1, r1, b1, th1
        if event >= 0 and not hit:
            t = event_time(event, P)
            m -= event_drop(event, P)
        if n < nrec:
            rec[n, REC_T], rec[n, REC_V], rec[n, REC_GAMMA], rec[n, REC_M] = t, V, g, m
            rec[n, REC_R], rec[n, REC_BETA], rec[n, REC_THETA] = r, b, th
        n += 1
        if hit:
            s[0], s[1], s[2], s[3], s[4], s[5], s[6] = t, V, g, m, r, b, th
            return ARC_LANDED, s, n
    s[0], s[1], s[2], s[3], s[4], s[5], s[6] = t, V, g, m, r, b, th
    return ARC_TOO_LONG, s, n


# Columns of path_ends' output: the end of each command sequence's flight (nan when it failed).
END_STATUS, END_T, END_V, END_GAMMA, END_R, END_M = range(6)
N_END = 6


@njit(**NUMBA_OPTS)
def _end_row(status, s, row):
    """A path_ends row (END_* columns) of a flight ending at state s: nan but the status when it did not land."""
    ok = status == ARC_LANDED
    row[END_STATUS] = status
    row[END_T] = s[0] if ok else math.nan
    row[END_V] = s[1] if ok else math.nan
    row[END_GAMMA] = s[2] if ok else math.nan
    row[END_R] = s[4] if ok else math.nan
    row[END_M] = s[3] if ok else math.nan


@njit(**NUMBA_OPTS)
def path_starts(start, commands, radii, v_target, P, fa, aa, am, acl, acd, starts, end):
    """fly_to_speed's flight of commands, keeping the state at the start of each arc k = 0..N-1 in starts (N, 7)
    and its end in end (a path_ends row). Returns how many arcs it starts (fewer when an arc fails or reaches
    v_target early). The same arithmetic as fly_to_speed."""
    s = start.copy()
    no_rec = np.zeros((0, N_REC))
    n_arcs = commands.shape[0]
    for k in range(n_arcs - 1):
        starts[k, :] = s
        res = fly_arc(s[0], s[1], s[2], s[3], s[4], s[5], s[6], commands[k], radii[k], P, fa, aa, am, acl, acd,
                      no_rec)
        if res[FA_STATUS] != ARC_LANDED:
            _end_row(res[FA_STATUS], s, end)
            return k + 1
        s[0], s[1], s[2], s[3], s[4], s[5], s[6] = res[1], res[2], res[3], res[4], res[5], res[6], res[7]
        if s[1] >= v_target:
            _end_row(ARC_LANDED, s, end)
            return k + 1
    starts[n_arcs - 1, :] = s
    status, s, _ = fly_to_speed(s, commands[n_arcs - 1:], radii[n_arcs - 1:], v_target, P, fa, aa, am, acl, acd,
                                no_rec)
    _end_row(status, s, end)
    return n_arcs


@njit(**PAR_OPTS)
def speed_ends_from(starts, first, commands, radii, v_target, P, fa, aa, am, acl, acd, out):
    """path_ends to the speed event for rows that share a flight's first arcs: row b is flown from the state at
    the start of its arc first[b] (path_starts), commands[b, first[b]:]. The same arithmetic as flying it from
    the start, with fewer arcs."""
    no_rec = np.zeros((0, N_REC))
    for b in prange(commands.shape[0]):
        f = first[b]
        status, s, _ = fly_to_speed(starts[f], commands[b, f:], radii[f:], v_target, P, fa, aa, am, acl, acd, no_rec)
        _end_row(status, s, out[b])


@njit(**PAR_OPTS)
def path_ends(start, commands, radii, v_target, P, fa, aa, am, acl, acd, out):
    """The ends of many flights from one start, one a row of commands (B, N), in parallel: to radii[N-1] along
    the layers (fly_path) when v_target <= 0, else to the speed event (fly_to_speed). out (B, N_END): status,
    t, V, gamma, r, m (nan when the status is not ARC_LANDED). What the refinement's and the polish's finite
    differences need, without a Python call per arc."""
    no_rec = np.zeros((0, N_REC))
    for b in prange(commands.shape[0]):
        if v_target > 0.0:
            status, s, _ = fly_to_speed(start, commands[b], radii, v_target, P, fa, aa, am, acl, acd, no_rec)
        else:
            status, _, s, _ = fly_path(start, commands[b], radii, P, fa, aa, am, acl, acd)
        _end_row(status, s, out[b])
