"""Numba kernels of the `paper` mode: one layer of the label-setting sweep (sections 3.1-3.4, docs/MODEL.md)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ...model.constants import NUMBA_OPTS, PAR_OPTS
from ..layout import (C_EVALUATED, C_FEASIBLE, C_PRUNED_QALPHA, C_PRUNED_STALL, C_PRUNED_TRIM, S_ALPHA, S_ALPHA_TRIM,
                     S_BETA, S_CTRL, S_DRAG, S_GAMMA, S_LIFT, S_M, S_QALPHA, S_R, S_T, S_V)
from ...model.params import P_AMAX, P_GF, P_MU, P_QAMAX, P_S, P_TRIM, P_VF, P_WG, P_WT, P_WV
from ...model.physics import _bracket, alpha_program, coeff_at, event_drop, event_time, invert_at, phase_from, thrust_mdot

COST_ABSOLUTE, COST_SIGNED, COST_CHORD = 0, 1, 2
COST_KINDS = {"absolute": COST_ABSOLUTE, "signed": COST_SIGNED, "chord": COST_CHORD}
TINY = 1e-300
NODE_CHUNK = 64     # nodes per parallel work item


# Columns of the per-source table: what every arc leaving a node shares.
SRC_V, SRC_GIN, SRC_M, SRC_T, SRC_ALPHA, SRC_Q, SRC_MV, SRC_B, SRC_C, SRC_CA, SRC_T0, SRC_MD0, SRC_SEG, SRC_KM, \
    SRC_WM = range(15)
N_SRC = 15


@njit(**NUMBA_OPTS)
def source_row(V, gin, m, t, rk, rho, p_amb, a_snd, P, aero_mach, out):
    """Fill out[:] with the per-source quantities of node state (V, gin, m, t) on a layer of radius rk."""
    alpha = alpha_program(t, P)
    q = 0.5 * rho * V * V
    g = P[P_MU] / (rk * rk)
    st0 = phase_from(t, P)
    T0, md0 = thrust_mdot(st0, p_amb, P)
    km, wm = _bracket(V / a_snd, aero_mach)
    out[SRC_V], out[SRC_GIN], out[SRC_M], out[SRC_T] = V, gin, m, t
    out[SRC_ALPHA], out[SRC_Q] = alpha, q
    out[SRC_MV] = m * V
    out[SRC_B] = m * g - m * V * V / rk          # eq 2's gravity and centrifugal terms, per cos(gamma)
    out[SRC_C] = T0 * math.sin(alpha)
    out[SRC_CA] = math.cos(alpha)
    out[SRC_T0], out[SRC_MD0] = T0, md0
    out[SRC_SEG] = (event_time(st0 - 1, P) if st0 > 0 else math.inf) - t   # time to the next staging event
    out[SRC_KM], out[SRC_WM] = km, wm


@njit(**NUMBA_OPTS)
def paper_arc(src, rk, ri, cosd, sind, g, p_amb, P, aero_alpha, aero_cl, aero_cd):
    """One arc (k, j-1) -> (i, j) as docs/MODEL.md states the paper's method; src is the source's row.

    Returns (dt, V_end, gamma_arc, m_end, t_end, alpha_trim, trim_bad, L, D).
    """
    V, gin, m, t = src[SRC_V], src[SRC_GIN], src[SRC_M], src[SRC_T]
    dy = ri * cosd - rk
    dx = ri * sind
    ds = math.sqrt(dx * dx + dy * dy)
    gam = math.atan2(dy, dx)
    dt = ds / V
    cg = dx / ds if ds > 0.0 else 0.0
    # Eq 2 solved for L (eq 23 plus the m V^2 cos(gamma)/r term it drops).
    gdot = (gam - gin) / dt if dt > 0.0 else 0.0
    L = src[SRC_MV] * gdot + src[SRC_B] * cg - src[SRC_C]
    qs = src[SRC_Q] * P[P_S]
    cl = L / qs if qs > TINY else (1e30 if L > 0 else -1e30)
    km, wm = int(src[SRC_KM]), src[SRC_WM]
    a_trim, clamped, ka, wa = invert_at(cl, km, wm, aero_alpha, aero_cl)
    trim_bad = clamped or abs(a_trim) > P[P_AMAX]
    D = qs * coeff_at(ka, wa, km, wm, aero_cd)
    ca = src[SRC_CA]
    sgam = dy / ds if ds > 0.0 else 1.0
    if dt <= src[SRC_SEG]:
        # The arc stays within one stage (the common case).
        Vn = V + ((src[SRC_T0] * ca - D) / m - g * sgam) * dt
        return dt, Vn, gam, m - src[SRC_MD0] * dt, t + dt, a_trim, trim_bad, L, D
    # Thrust integrates phase by phase; the arc is split at the staging events (docs/MODEL.md).
    tt, rem, Vn, mn = t, dt, V, m
    while rem > 0.0:
        st = phase_from(tt, P)
        seg_end = event_time(st - 1, P) if st > 0 else math.inf
        to_event = seg_end - tt
        h = min(rem, to_event)
        T, md = thrust_mdot(st, p_amb, P)
        Vn += ((T * ca - D) / mn - g * sgam) * h
        mn -= md * h
        tt = seg_end if h == to_event else tt + h   # land exactly on the event: the loop always advances
        rem -= h
        if st > 0 and tt >= seg_end:
            mn -= event_drop(st - 1, P)
    return dt, Vn, gam, mn, t + dt, a_trim, trim_bad, L, D


@njit(**PAR_OPTS)
def paper_layer(K, r_prev, r_cur, beta, cosb, sinb, rho, p_amb, a_snd,
                p_prev, st_prev, p_out, par_out, st_out, cnt,
                P, aero_alpha, aero_mach, aero_cl, aero_cd, cost_kind):
    """Fill layer j's labels p_out, parents par_out and states st_out from layer j-1 (eqs 14-16, 26-27).

    cost_kind: COST_ABSOLUTE or COST_SIGNED (eq 26), or COST_CHORD: a state-independent diagnostic, the
    chord length in metres with every constraint off (the sweep is then a plain DAG shortest path).
    cnt[i, :] receives per-node arc counters. Unreached nodes keep p = inf and parent = -1.
    """
    chord = cost_kind == COST_CHORD
    m = p_prev.shape[0]
    src = np.empty((m, N_SRC))
    src_ok = np.zeros(m, np.bool_)
    qa_max = P[P_QAMAX]
    g = P[P_MU] / (r_prev * r_prev)
    # O(m) cheap work: a plain loop saves a parallel region (and its barrier) per layer.
    for k in range(m):
        if math.isfinite(p_prev[k]):
            source_row(st_prev[k, S_V], st_prev[k, S_GAMMA], st_prev[k, S_M], st_prev[k, S_T], r_prev, rho, p_amb,
                       a_snd, P, aero_mach, src[k])
            src_ok[k] = abs(src[k, SRC_Q] * src[k, SRC_ALPHA]) <= qa_max
    VF, GF = P[P_VF], P[P_GF]
    WT, WV, WG = P[P_WT], P[P_WV], P[P_WG]
    enforce = P[P_TRIM] > 0.5
    nchunk = (m + NODE_CHUNK - 1) // NODE_CHUNK
    for ch in prange(nchunk):
        # Scratch for the arcs into one node, allocated once per chunk of nodes.
        b_dt = np.empty(K)
        b_dv = np.empty(K)
        b_dg = np.empty(K)
        b_ok = np.empty(K, np.bool_)
        for i in range(ch * NODE_CHUNK, min(m, (ch + 1) * NODE_CHUNK)):
            k_lo = max(0, i - K + 1)
            nk = i - k_lo + 1
            b_ok[:nk] = False
            dt_max = 0.0
            dv_max = 0.0
            dg_max = 0.0
            c_eval = 0
            c_feas = 0
            c_qa = 0
            c_stall = 0
            c_trim = 0
            cbi, sbi = cosb[i], sinb[i]
            for kk in range(nk):
                k = k_lo + kk
                if not math.isfinite(p_prev[k]):
                    continue
                c_eval += 1
                if chord:
                    cosd = cbi * cosb[k] + sbi * sinb[k]
                    sind = sbi * cosb[k] - cbi * sinb[k]
                    dy = r_cur * cosd - r_prev
                    dx = r_cur * sind
                    c_feas += 1
                    b_ok[kk] = True
                    b_dt[kk] = math.sqrt(dx * dx + dy * dy)
                    continue
                if not src_ok[k]:
                    c_qa += 1
                    continue
                cosd = cbi * cosb[k] + sbi * sinb[k]
                sind = sbi * cosb[k] - cbi * sinb[k]
                dt, Vn, gam, _, _, _, trim_bad, _, _ = paper_arc(src[k], r_prev, r_cur, cosd, sind, g, p_amb, P,
                                                                 aero_alpha, aero_cl, aero_cd)
                if enforce and trim_bad:
                    c_trim += 1
                    continue
                if not (Vn > 0.0) or not math.isfinite(dt):
                    c_stall += 1
                    continue
                c_feas += 1
                b_ok[kk] = True
                b_dt[kk] = dt
                if cost_kind == COST_SIGNED:
                    b_dv[kk] = VF - Vn
                    b_dg[kk] = GF - gam
                else:
                    b_dv[kk] = abs(VF - Vn)
                    b_dg[kk] = abs(GF - gam)
                dt_max = max(dt_max, dt)
                dv_max = max(dv_max, abs(VF - Vn))
                dg_max = max(dg_max, abs(GF - gam))
            cnt[i, C_EVALUATED] += c_eval
            cnt[i, C_FEASIBLE] += c_feas
            cnt[i, C_PRUNED_QALPHA] += c_qa
            cnt[i, C_PRUNED_STALL] += c_stall
            cnt[i, C_PRUNED_TRIM] += c_trim
            p_out[i] = math.inf
            par_out[i] = -1
            if c_feas == 0:
                continue
            # Eq 27 maxima over the feasible arcs entering this node; guard an all-equal set.
            it = 1.0 / dt_max if dt_max > 0 else 0.0
            iv = 1.0 / dv_max if dv_max > 0 else 0.0
            ig = 1.0 / dg_max if dg_max > 0 else 0.0
            best = math.inf
            bk = -1
            for kk in range(nk):
                if b_ok[kk]:
                    if chord:
                        lab = p_prev[k_lo + kk] + b_dt[kk]
                    else:
                        lab = p_prev[k_lo + kk] + (WT * b_dt[kk] * it + WV * b_dv[kk] * iv + WG * b_dg[kk] * ig)
                    if lab < best:
                        best = lab
                        bk = k_lo + kk
            k = bk
            cosd = cbi * cosb[k] + sbi * sinb[k]
            sind = sbi * cosb[k] - cbi * sinb[k]
            dt, Vn, gam, mn, tn, a_trim, _, L, D = paper_arc(src[k], r_prev, r_cur, cosd, sind, g, p_amb, P,
                                                             aero_alpha, aero_cl, aero_cd)
            p_out[i] = best
            par_out[i] = k
            st_out[i, S_T] = tn
            st_out[i, S_V] = Vn
            st_out[i, S_GAMMA] = gam
            st_out[i, S_M] = mn
            st_out[i, S_R] = r_cur
            st_out[i, S_BETA] = beta[i]
            st_out[i, S_ALPHA] = src[k, SRC_ALPHA]
            st_out[i, S_ALPHA_TRIM] = a_trim
            st_out[i, S_QALPHA] = src[k, SRC_Q] * src[k, SRC_ALPHA]
            st_out[i, S_LIFT] = L
            st_out[i, S_DRAG] = D
            st_out[i, S_CTRL] = k
