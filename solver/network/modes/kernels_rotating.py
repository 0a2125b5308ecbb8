"""Numba kernels of the `dynamic` mode over the rotating Earth: arcs integrate the 3-DOF model (RK4).

The arc is the planar dynamic mode's (kernels_dynamic.py) in three dimensions: the state is (r, v) in ECI and
the mass (solver.model.rotating_eom), the pitch attitude theta (above the local horizontal, in the Earth-fixed
launch plane) is piecewise linear in time, over each RK4 step moving at a constant rate w, |w| <= the
pitch-rate limit, towards the attitude that puts the commanded pitch angle of attack (clipped just inside
the limits) on gamma_p, the flight-path angle of v_rel's projection on the plane, at the step's end. The end
of the step is predicted to first order as in the planar kernel, with gamma_p's exact rate (plane_motion), so
that with omega_E = 0 the aim is the planar kernel's. The limits bind the total angle of attack (the angle
between body axis and v_rel: pitch and sideslip), which is the planar alpha when there is no sideslip.

A label stores the 3-DOF state in the shared columns (solver.network.layout): S_T, S_M, S_THETA as in the
planar mode; S_V and S_GAMMA the inertial speed and flight-path angle (what the bins and the goal see);
S_R = |r|; S_BETA the range angle along the launch plane from the site; S_XTRACK the position's angle out of
the plane (towards its normal) and S_HEADING the inertial velocity's horizontal angle off the plane's
along-track direction. decode / encode convert exactly (to rounding) between these and (r, v).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ...model.constants import MAX_ARC_STEPS, NUMBA_OPTS, PAR_OPTS, STALL_SPEED_M_S
from ...model.params import P_DTMAX, P_DTMAX_HIGH, P_H_HIGH, P_HOLD_END, P_OMEGA, P_R0, P_RATE, P_T2, P_T_LIFT
from ...model.physics import (alpha_program, atmosphere_fast, cut_at_event, event_drop, event_time, phase_at,
                              saturation_limit, steps_back_over_event)
from ...model.rotating_eom import (CTL_THETA, D_ALPHA, D_ALPHA_TOTAL, D_Q, D_SIDESLIP, N_DIAG, N_STATE, VREL_MIN_M_S,
                                   derivs_air, plane_normal)
from ..layout import (S_ALPHA, S_ALPHA_TRIM, S_BETA, S_CTRL, S_GAMMA, S_HEADING, S_M, S_QALPHA, S_R, S_T, S_THETA,
                      S_V, S_XTRACK)
from .kernels_dynamic import (ARC_DESCENDS, ARC_LANDED, ARC_LIMIT, ARC_STALLS, ARC_TOO_LONG, ARC_DUPLICATE,
                              COAST_STEP_FACTOR, END_GAMMA, END_M, END_R, END_STATUS, END_T, END_V, LAND_TOL_M,
                              LIMIT_SLACK, coasting,
                              SPEED_EVENT_ITERATIONS, SPEED_EVENT_TOL_M_S, TRACK_FRACTION)

ARC_BACKWARD = 6      # landed flying backwards in the launch plane (gamma_p beyond BACKWARD_GAMMA_P): another orbit
BACKWARD_GAMMA_P = 0.5 * math.pi + 5.0 * math.pi / 180.0   # rad; near-vertical flight may lean back a little
# The pitch attitude never passes the local vertical (theta <= THETA_MAX): pitching backwards in the launch
# plane would fly the azimuth + 180 deg, another orbit. The aim is clipped there (counted as saturated upwards,
# so larger commands are duplicates). math.inf: no cap (the prune above alone).
THETA_MAX = 0.5 * math.pi
# Fields of fly_arc_rot's result tuple (the end state (r, v, m) goes into its `yout` argument).
FR_STATUS, FR_T, FR_THETA, FR_QA_MAX, FR_ALPHA0, FR_STEPS, FR_SAT_UP, FR_SAT_DOWN = range(8)
# Columns of the step record: time, the state after each step (r, v ECI, m) and the attitude.
RR_T, RR_Y, RR_THETA = 0, 1, 8
N_RREC = 9
# geo: the site axes of the launch plane flown, ECEF: up (0:3), along the plane (3:6), its normal (6:9).
N_GEO = 9


@njit(**NUMBA_OPTS)
def _along(t, x, y, z, P):
    """(e, c): the plane's along-track horizontal e = n x u / |n x u| and c = u x e at ECI position (x, y, z)."""
    r = math.sqrt(x * x + y * y + z * z)
    ux, uy, uz = x / r, y / r, z / r
    nx, ny, nz = plane_normal(t, P)
    ex, ey, ez = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
    en = math.sqrt(ex * ex + ey * ey + ez * ez)
    ex, ey, ez = ex / en, ey / en, ez / en
    return ux, uy, uz, ex, ey, ez, uy * ez - uz * ey, uz * ex - ux * ez, ux * ey - uy * ex


@njit(**NUMBA_OPTS)
def decode(s, P, geo, y):
    """The ECI state (r, v, m) of label row s into y (7)."""
    t, R, b, dl = s[S_T], s[S_R], s[S_BETA], s[S_XTRACK]
    cb, sb, cd, sd = math.cos(b), math.sin(b), math.cos(dl), math.sin(dl)
    xe = R * (cd * (cb * geo[0] + sb * geo[3]) + sd * geo[6])
    ye = R * (cd * (cb * geo[1] + sb * geo[4]) + sd * geo[7])
    ze = R * (cd * (cb * geo[2] + sb * geo[5]) + sd * geo[8])
    a = P[P_OMEGA] * (t - P[P_T_LIFT])
    ca, sa = math.cos(a), math.sin(a)
    x, yy, z = ca * xe - sa * ye, sa * xe + ca * ye, ze
    ux, uy, uz, ex, ey, ez, cx, cy, cz = _along(t, x, yy, z, P)
    V, g, psi = s[S_V], s[S_GAMMA], s[S_HEADING]
    vu, vh = V * math.sin(g), V * math.cos(g)
    ve, vc = vh * math.cos(psi), vh * math.sin(psi)
    y[0], y[1], y[2] = x, yy, z
    y[3], y[4], y[5] = vu * ux + ve * ex + vc * cx, vu * uy + ve * ey + vc * cy, vu * uz + ve * ez + vc * cz
    y[6] = s[S_M]


@njit(**NUMBA_OPTS)
def encode(t, y, P, geo, s):
    """Label columns S_T, S_V, S_GAMMA, S_M, S_R, S_BETA, S_XTRACK, S_HEADING of the ECI state y at time t."""
    x, yy, z = y[0], y[1], y[2]
    R = math.sqrt(x * x + yy * yy + z * z)
    a = P[P_OMEGA] * (t - P[P_T_LIFT])
    ca, sa = math.cos(a), math.sin(a)
    xe, ye, ze = ca * x + sa * yy, -sa * x + ca * yy, z
    pu = xe * geo[0] + ye * geo[1] + ze * geo[2]
    pd = xe * geo[3] + ye * geo[4] + ze * geo[5]
    pn = xe * geo[6] + ye * geo[7] + ze * geo[8]
    ux, uy, uz, ex, ey, ez, cx, cy, cz = _along(t, x, yy, z, P)
    vx, vy, vz = y[3], y[4], y[5]
    vu = vx * ux + vy * uy + vz * uz
    ve = vx * ex + vy * ey + vz * ez
    vc = vx * cx + vy * cy + vz * cz
    s[S_T], s[S_M], s[S_R] = t, y[6], R
    s[S_BETA] = math.atan2(pd, pu)
    s[S_XTRACK] = math.atan2(pn, math.hypot(pu, pd))
    s[S_V] = math.sqrt(vx * vx + vy * vy + vz * vz)
    s[S_GAMMA] = math.atan2(vu, math.hypot(ve, vc))
    s[S_HEADING] = math.atan2(vc, ve)


@njit(**NUMBA_OPTS)
def plane_motion(t, y, dy, P):
    """(gamma_p, d gamma_p/dt, |v_rel|, d|v_rel|/dt, d|r|/dt) at state y with derivatives dy.

    gamma_p = atan2(v_rel.u, v_rel.e) moves with v_rel (dv_rel/dt = a - omega z x v), with the up vector u
    (du/dt = (v - (v.u) u) / |r|) and with the along-track direction e = n x u / |n x u| (the plane normal n
    turns with the Earth: dn/dt = omega z x n). Below VREL_MIN_M_S (on the pad) gamma_p is 90 deg, its rate 0.
    """
    w = P[P_OMEGA]
    rx, ry, rz, vx, vy, vz = y[0], y[1], y[2], y[3], y[4], y[5]
    R = math.sqrt(rx * rx + ry * ry + rz * rz)
    ux, uy, uz = rx / R, ry / R, rz / R
    wx, wy, wz = vx + w * ry, vy - w * rx, vz
    dwx, dwy, dwz = dy[3] + w * vy, dy[4] - w * vx, dy[5]
    vr = vx * ux + vy * uy + vz * uz
    dux, duy, duz = (vx - vr * ux) / R, (vy - vr * uy) / R, (vz - vr * uz) / R
    nx, ny, nz = plane_normal(t, P)
    dnx, dny = -w * ny, w * nx
    fx, fy, fz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    ex, ey, ez = fx / fn, fy / fn, fz / fn
    # d(n x u)/dt = dn/dt x u + n x du/dt (dn_z/dt = 0)
    gx = dny * uz + (ny * duz - nz * duy)
    gy = -dnx * uz + (nz * dux - nx * duz)
    gz = dnx * uy - dny * ux + (nx * duy - ny * dux)
    ge = gx * ex + gy * ey + gz * ez
    dex, dey, dez = (gx - ge * ex) / fn, (gy - ge * ey) / fn, (gz - ge * ez) / fn
    v_up = wx * ux + wy * uy + wz * uz
    v_al = wx * ex + wy * ey + wz * ez
    vrel = math.sqrt(wx * wx + wy * wy + wz * wz)
    den = v_up * v_up + v_al * v_al
    if math.sqrt(den) <= VREL_MIN_M_S:
        return 0.5 * math.pi, 0.0, vrel, 0.0, vr
    d_up = dwx * ux + dwy * uy + dwz * uz + wx * dux + wy * duy + wz * duz
    d_al = dwx * ex + dwy * ey + dwz * ez + wx * dex + wy * dey + wz * dez
    dvrel = (wx * dwx + wy * dwy + wz * dwz) / vrel
    return math.atan2(v_up, v_al), (v_al * d_up - v_up * d_al) / den, vrel, dvrel, vr


@njit(**NUMBA_OPTS)
def eval_rot(t, y, th, st, P, fa, aa, am, acl, acd, dy, diag):
    """dy/dt at attitude th, the air from the fast table; returns the total angle of attack over its limit."""
    R = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    rho, p, a_snd = atmosphere_fast(R - P[P_R0], P, fa)   # rho already scaled
    derivs_air(t, y, th, CTL_THETA, st, P, rho, p, a_snd, aa, am, acl, acd, dy, diag)
    return diag[D_ALPHA_TOTAL] / saturation_limit(diag[D_Q], P)


@njit(**NUMBA_OPTS)
def rot_step(t, y, th, ac, dt, hold, w_back, st, P, fa, aa, am, acl, acd, k1, k2, k3, k4, yt, diag):
    """One RK4 step of the 3-DOF model (y updated in place) with theta(tau) = th + w tau.

    w aims theta at gamma_p + clip(ac) at the step's end, within the pitch-rate limit (the clip keeps the
    total angle, with the sideslip at the step's start, TRACK_FRACTION inside the limit); 0 while held; w_back
    for a step back (dt < 0). Returns (theta, w, worst total angle / limit over the evaluations, pitch alpha
    and q at the step's start, saturated upwards, downwards).
    """
    n = N_STATE
    worst = eval_rot(t, y, th, st, P, fa, aa, am, acl, acd, k1, diag)
    a_s, q_s, beta = diag[D_ALPHA], diag[D_Q], diag[D_SIDESLIP]
    up = down = hold
    if hold:
        w = 0.0
    elif dt < 0.0:
        w = w_back
    else:
        gp, dgp, vrel, dvrel, rdot = plane_motion(t, y, k1, P)
        R = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
        rho, _, _ = atmosphere_fast(R + dt * rdot - P[P_R0], P, fa)
        v_end = vrel + dt * dvrel
        lim = TRACK_FRACTION * saturation_limit(0.5 * rho * v_end * v_end, P)
        if beta != 0.0:   # the limit binds the total angle: cos(alpha_t) = cos(alpha) cos(beta)
            cl = math.cos(lim) / math.cos(beta)
            lim = math.acos(cl) if cl < 1.0 else 0.0
        a_t = ac
        if a_t >= lim:
            a_t = lim
            up = True
        elif a_t <= -lim:
            a_t = -lim
            down = True
        w = (gp + dt * dgp + a_t - th) / dt
        rate = P[P_RATE]
        if w >= rate:
            w = rate
            up = True
        elif w <= -rate:
            w = -rate
            down = True
        if th + w * dt > THETA_MAX:   # never past the vertical (th <= THETA_MAX already: |w| shrinks)
            w = (THETA_MAX - th) / dt
            up = True
    h2 = 0.5 * dt
    for i in range(n):
        yt[i] = y[i] + h2 * k1[i]
    worst = max(worst, eval_rot(t + h2, yt, th + w * h2, st, P, fa, aa, am, acl, acd, k2, diag))
    for i in range(n):
        yt[i] = y[i] + h2 * k2[i]
    worst = max(worst, eval_rot(t + h2, yt, th + w * h2, st, P, fa, aa, am, acl, acd, k3, diag))
    for i in range(n):
        yt[i] = y[i] + dt * k3[i]
    worst = max(worst, eval_rot(t + dt, yt, th + w * dt, st, P, fa, aa, am, acl, acd, k4, diag))
    s = dt / 6.0
    for i in range(n):
        y[i] = y[i] + s * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
    return th + w * dt, w, worst, a_s, q_s, up, down


@njit(**NUMBA_OPTS)
def fly_arc_rot(t, y0, th, ac, r_next, P, fa, aa, am, acl, acd, yout, rec):
    """Fly under commanded alpha ac from (t, y0 = (r, v, m), theta) until |r| = r_next; the end state goes to yout.

    As kernels_dynamic.fly_arc: steps at most dt_max (dt_max_high above high_altitude), aimed at the layer by a
    Newton step on |r|, split at the hold's end and the staging events (their inert mass dropped); from rest on the pad
    (no radial speed yet) the first step is dt_max. rec: (N, N_RREC) or (0, N_RREC), one row a step.
    Returns (status, t, theta, max q alpha_total, pitch alpha at the start, steps, saturated upwards
    throughout, saturated downwards throughout).
    """
    t_hold = P[P_HOLD_END]
    k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
    yt = np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    y = yout
    for i in range(N_STATE):
        y[i] = y0[i]
    R = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    dtmax = P[P_DTMAX_HIGH] if R - P[P_R0] > P[P_H_HIGH] else P[P_DTMAX]
    if coasting(t, R, P):
        dtmax *= COAST_STEP_FACTOR
    qa_max = 0.0
    a0 = math.nan
    nrec = rec.shape[0]
    n = 0
    all_up = True
    all_down = True
    w = 0.0
    om = P[P_OMEGA]
    for it in range(MAX_ARC_STEPS):
        R = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
        dr = r_next - R
        if abs(dr) <= LAND_TOL_M:
            # Flying backwards along the plane is the launch azimuth + 180 deg: not the mission's orbit.
            ux, uy, uz, ex, ey, ez, _, _, _ = _along(t, y[0], y[1], y[2], P)
            wx, wy = y[3] + om * y[1], y[4] - om * y[0]
            if math.atan2(wx * ux + wy * uy + y[5] * uz, wx * ex + wy * ey + y[5] * ez) > BACKWARD_GAMMA_P:
                return ARC_BACKWARD, t, th, qa_max, a0, n, all_up, all_down
            return ARC_LANDED, t, th, qa_max, a0, n, all_up, all_down
        wx, wy = y[3] + om * y[1], y[4] - om * y[0]
        vrel = math.sqrt(wx * wx + wy * wy + y[5] * y[5])
        if it > 0 and vrel < STALL_SPEED_M_S:
            return ARC_STALLS, t, th, qa_max, a0, n, all_up, all_down
        rdot = (y[0] * y[3] + y[1] * y[4] + y[2] * y[5]) / R
        if dr > 0.0 and rdot <= 0.0:
            if vrel >= STALL_SPEED_M_S:
                return ARC_DESCENDS, t, th, qa_max, a0, n, all_up, all_down
            dt = dtmax   # at rest on the pad: the thrust lifts the vehicle off
        else:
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
            return ARC_LANDED, t, th, qa_max, a0, n, all_up, all_down
        st = phase_at(t + 0.5 * dt, P)
        hold = t + 0.5 * dt < t_hold
        th, w, worst, a_s, q_s, up, down = rot_step(t, y, th, ac, dt, hold, w, st, P, fa, aa, am, acl, acd,
                                                    k1, k2, k3, k4, yt, diag)
        if it == 0:
            a0 = a_s
        if worst > 1.0 + LIMIT_SLACK:
            return ARC_LIMIT, t, th, qa_max, a0, n, all_up, all_down
        if dt > 0.0:
            all_up = all_up and up
            all_down = all_down and down
        t += dt
        if event >= 0:
            t = event_time(event, P)
            y[6] -= event_drop(event, P)
        qa = abs(q_s * a_s)
        if qa > qa_max:
            qa_max = qa
        if dt < 0.0 and n > 0:
            n -= 1   # a Newton step back after an overshoot: this point replaces the overshot one
        if n < nrec:
            rec[n, RR_T] = t
            for i in range(N_STATE):
                rec[n, RR_Y + i] = y[i]
            rec[n, RR_THETA] = th
        n += 1
    return ARC_TOO_LONG, t, th, qa_max, a0, n, all_up, all_down


@njit(**PAR_OPTS)
def rotating_arcs(st_prev, n_prev, controls, order, on_program, r_next, cand, status, P, geo, fa, aa, am, acl, acd):
    """Fly every (label, control) pair of a layer, as kernels_dynamic.dynamic_arcs, with the 3-DOF arcs (a coasting
    label's first control alone, kernels_dynamic.coasting)."""
    nc = controls.shape[0]
    for k in prange(n_prev):
        rec = np.zeros((0, N_RREC))
        y0 = np.empty(N_STATE)
        y = np.empty(N_STATE)
        s = st_prev[k]
        decode(s, P, geo, y0)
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
            res = fly_arc_rot(s[S_T], y0, s[S_THETA], ac, r_next, P, fa, aa, am, acl, acd, y, rec)
            status[a] = res[FR_STATUS]
            saturated = coast or (res[FR_SAT_UP] if upward else res[FR_SAT_DOWN])
            o = cand[a]
            encode(res[FR_T], y, P, geo, o)
            o[S_THETA] = res[FR_THETA]
            o[S_ALPHA] = ac
            o[S_ALPHA_TRIM] = res[FR_ALPHA0]
            o[S_QALPHA] = res[FR_QA_MAX]
            o[S_CTRL] = c


@njit(**NUMBA_OPTS)
def plane_gamma(states, P, geo, v_blend, out):
    """out[k]: the flight-path angle of label row states[k] that its bin sees: of the in-plane part of
    v_rel + f omega_E z x r, f = min(1, |v_rel| / v_blend), in (-180, 180] (beyond 90 deg: flying backwards
    along the plane), 90 deg at rest. f = 0 (v_blend = inf): the relative gamma_p the attitude flies, which
    tells the pad's labels apart (their inertial velocity is the ground's); f = 1 near orbit: the inertial
    flight-path angle of the goal (in the plane)."""
    y = np.empty(N_STATE)
    om = P[P_OMEGA]
    for k in range(states.shape[0]):
        decode(states[k], P, geo, y)
        ux, uy, uz, ex, ey, ez, _, _, _ = _along(states[k, S_T], y[0], y[1], y[2], P)
        wx, wy, wz = y[3] + om * y[1], y[4] - om * y[0], y[5]
        vrel = math.sqrt(wx * wx + wy * wy + wz * wz)
        f = min(1.0, vrel / v_blend)
        wx, wy = wx - f * om * y[1], wy + f * om * y[0]
        v_up = wx * ux + wy * uy + wz * uz
        v_al = wx * ex + wy * ey + wz * ez
        out[k] = 0.5 * math.pi if vrel <= VREL_MIN_M_S else math.atan2(v_up, v_al)


@njit(**NUMBA_OPTS)
def relative_motion(states, P, geo, out):
    """out[k] = (|v_rel|, flight-path angle of v_rel) of label rows states[k] (the ground-relative bins)."""
    y = np.empty(N_STATE)
    om = P[P_OMEGA]
    for k in range(states.shape[0]):
        decode(states[k], P, geo, y)
        R = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
        wx, wy, wz = y[3] + om * y[1], y[4] - om * y[0], y[5]
        vr = math.sqrt(wx * wx + wy * wy + wz * wz)
        out[k, 0] = vr
        out[k, 1] = math.asin(min(1.0, max(-1.0, (wx * y[0] + wy * y[1] + wz * y[2]) / (R * vr)))) if vr > 0 else 0.5 * math.pi


@njit(**NUMBA_OPTS)
def _speed(y):
    return math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5])


@njit(**NUMBA_OPTS)
def _arcs_to_speed(t0, y, th0, commands, radii, v_target, P, fa, aa, am, acl, acd, ts, ys, ths):
    """The arcs k = 0..N-2 of fly_to_speed_rot's flight from (t0, y, th0), y updated in place; each arc's start
    state (the last command's too, if reached) goes to ts, ys, ths when they have rows. Returns (status, t, theta,
    arcs started, ended): ended when an arc failed or the speed reached v_target before the last command."""
    ytmp = np.empty(N_STATE)
    no_rec = np.zeros((0, N_RREC))
    record = ts.shape[0] > 0
    t, th = t0, th0
    n_arcs = commands.shape[0]
    for k in range(n_arcs - 1):
        if record:
            ts[k], ths[k] = t, th
            for i in range(N_STATE):
                ys[k, i] = y[i]
        res = fly_arc_rot(t, y, th, commands[k], radii[k], P, fa, aa, am, acl, acd, ytmp, no_rec)
        if res[FR_STATUS] != ARC_LANDED:
            return int(res[FR_STATUS]), t, th, k + 1, True
        for i in range(N_STATE):
            y[i] = ytmp[i]
        t, th = res[FR_T], res[FR_THETA]
        if _speed(y) >= v_target:
            return ARC_LANDED, t, th, k + 1, True
    if record and n_arcs > 0:
        ts[n_arcs - 1], ths[n_arcs - 1] = t, th
        for i in range(N_STATE):
            ys[n_arcs - 1, i] = y[i]
    return ARC_LANDED, t, th, n_arcs, False


@njit(**NUMBA_OPTS)
def fly_to_speed_rot(t0, y0, th0, commands, radii, v_target, P, fa, aa, am, acl, acd, yout, rec):
    """kernels_dynamic.fly_to_speed over the rotating Earth: arcs k = 0..N-2 to |r| = radii[k] (fly_arc_rot),
    then the last command in time until the inertial speed is v_target (the margin polish's end).

    The end state (r, v, m) goes to yout. rec: (M, N_RREC) or (0, N_RREC), the last segment's points. Returns
    (status, t, theta, points recorded).
    """
    y = yout
    for i in range(N_STATE):
        y[i] = y0[i]
    none = np.empty(0)
    status, t, th, _, ended = _arcs_to_speed(t0, y, th0, commands, radii, v_target, P, fa, aa, am, acl, acd, none,
                                             np.empty((0, N_STATE)), none)
    if ended:
        return status, t, th, 0
    n_arcs = commands.shape[0]
    k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
    yt, ys = np.empty(N_STATE), np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    ac = commands[n_arcs - 1]
    t2 = P[P_T2]
    w = 0.0
    n = 0
    nrec = rec.shape[0]
    for it in range(MAX_ARC_STEPS):
        R = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
        dt = min(P[P_DTMAX_HIGH] if R - P[P_R0] > P[P_H_HIGH] else P[P_DTMAX], t2 - t)
        if dt <= 1e-9:
            return ARC_TOO_LONG, t, th, n
        dt, event = cut_at_event(t, dt, P)
        st = phase_at(t + 0.5 * dt, P)
        for i in range(N_STATE):
            ys[i] = y[i]
        v0 = _speed(y)
        th1, w1, worst, a_s, q_s, up, down = rot_step(t, y, th, ac, dt, False, w, st, P, fa, aa, am, acl, acd,
                                                      k1, k2, k3, k4, yt, diag)
        if worst > 1.0 + LIMIT_SLACK:
            return ARC_LIMIT, t, th, n
        v1 = _speed(y)
        hit = v1 >= v_target
        if hit:
            # The step that reaches v_target, shortened (re-flown from its start) by a few secant steps.
            lo, v_lo, hi, v_hi = 0.0, v0, dt, v1
            d = dt
            for _ in range(SPEED_EVENT_ITERATIONS):
                d = lo + (v_target - v_lo) * (hi - lo) / (v_hi - v_lo)
                for i in range(N_STATE):
                    y[i] = ys[i]
                th1, w1, worst, a_s, q_s, up, down = rot_step(t, y, th, ac, d, False, w, st, P, fa, aa, am, acl,
                                                              acd, k1, k2, k3, k4, yt, diag)
                v1 = _speed(y)
                if abs(v1 - v_target) <= SPEED_EVENT_TOL_M_S:
                    break
                if v1 < v_target:
                    lo, v_lo = d, v1
                else:
                    hi, v_hi = d, v1
            dt = d
        t += dt
        th, w = th1, w1
        if event >= 0 and not hit:
            t = event_time(event, P)
            y[6] -= event_drop(event, P)
        if n < nrec:
            rec[n, RR_T] = t
            for i in range(N_STATE):
                rec[n, RR_Y + i] = y[i]
            rec[n, RR_THETA] = th
        n += 1
        if hit:
            return ARC_LANDED, t, th, n
    return ARC_TOO_LONG, t, th, n


@njit(**NUMBA_OPTS)
def fly_path_rot(t0, y0, th0, commands, radii, P, fa, aa, am, acl, acd, yout):
    """Arcs k = 0..N-1 under commands[k] from (t0, y0, th0) up to radii[k]; the end state goes to yout.
    Returns (status of the first arc that did not land or ARC_LANDED, t, theta)."""
    for i in range(N_STATE):
        yout[i] = y0[i]
    t, th = t0, th0
    no_rec = np.zeros((0, N_RREC))
    ytmp = np.empty(N_STATE)
    for k in range(commands.shape[0]):
        res = fly_arc_rot(t, yout, th, commands[k], radii[k], P, fa, aa, am, acl, acd, ytmp, no_rec)
        if res[FR_STATUS] != ARC_LANDED:
            return res[FR_STATUS], t, th
        for i in range(N_STATE):
            yout[i] = ytmp[i]
        t, th = res[FR_T], res[FR_THETA]
    return ARC_LANDED, t, th


@njit(**NUMBA_OPTS)
def _end_row(status, t, y, row):
    """A path_ends row (END_* columns) of a flight ending at (t, y): nan but the status when it did not land."""
    R = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    V = _speed(y)
    ok = status == ARC_LANDED
    row[END_STATUS] = status
    row[END_T] = t if ok else math.nan
    row[END_V] = V if ok else math.nan
    row[END_GAMMA] = math.asin((y[0] * y[3] + y[1] * y[4] + y[2] * y[5]) / (R * V)) if ok else math.nan
    row[END_R] = R if ok else math.nan
    row[END_M] = y[6] if ok else math.nan


@njit(**PAR_OPTS)
def path_ends_rot(t0, y0, th0, commands, radii, v_target, P, fa, aa, am, acl, acd, out):
    """kernels_dynamic.path_ends with the 3-DOF arcs: the ends of many flights from (t0, y0, th0), one a row of
    commands, in parallel; V and gamma inertial (as the labels' S_V, S_GAMMA)."""
    no_rec = np.zeros((0, N_RREC))
    for b in prange(commands.shape[0]):
        y = np.empty(N_STATE)
        if v_target > 0.0:
            status, t, _, _ = fly_to_speed_rot(t0, y0, th0, commands[b], radii, v_target, P, fa, aa, am, acl, acd,
                                               y, no_rec)
        else:
            status, t, _ = fly_path_rot(t0, y0, th0, commands[b], radii, P, fa, aa, am, acl, acd, y)
        _end_row(status, t, y, out[b])


@njit(**NUMBA_OPTS)
def path_starts_rot(t0, y0, th0, commands, radii, v_target, P, fa, aa, am, acl, acd, ts, ys, ths):
    """The state at the start of each arc k = 0..N-2 of fly_to_speed_rot's flight of commands (ts, ys (N, 7), ths);
    returns how many arcs it starts (fewer when an arc fails or reaches v_target early)."""
    y = np.empty(N_STATE)
    for i in range(N_STATE):
        y[i] = y0[i]
    return _arcs_to_speed(t0, y, th0, commands, radii, v_target, P, fa, aa, am, acl, acd, ts, ys, ths)[3]


@njit(**PAR_OPTS)
def speed_ends_from_rot(ts, ys, ths, first, commands, radii, v_target, P, fa, aa, am, acl, acd, out):
    """path_ends_rot to the speed event for rows that share a flight's first arcs: row b is flown from the state
    at the start of its arc first[b] (path_starts_rot's ts, ys, ths), commands[b, first[b]:]. The same arithmetic
    as flying it from the start."""
    no_rec = np.zeros((0, N_RREC))
    for b in prange(commands.shape[0]):
        f = first[b]
        y = np.empty(N_STATE)
        status, t, _, _ = fly_to_speed_rot(ts[f], ys[f], ths[f], commands[b, f:], radii[f:], v_target, P, fa, aa, am,
                                           acl, acd, y, no_rec)
        _end_row(status, t, y, out[b])
