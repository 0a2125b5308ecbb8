"""Atmosphere, aerodynamics, thrust, the staging events of the phase table, the alpha program and eqs 1-5, callable from Numba.

Scalar `@njit` functions take the packed parameter vector P and the table arrays (see params.py).
The `*_v` functions are vectorised versions for analysis.

`atmosphere` is the problem's atmosphere model (U.S. 1976 or exponential: both are a table, see atmosphere.py);
the dynamics use rho * P[P_RHO_SCALE] (data.density_scale), applied
where they read it: `eom`, `atmosphere_fast` (so every user of the fast table gets it), `atmosphere_v` with P,
and the callers of `atmosphere` in simulate, program, the paper mode and the baselines.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .atmosphere import atmosphere
from .constants import NUMBA_OPTS
from .params import (P_AERO_SCALE, P_AMAX, P_FA_DH, P_FA_H0, P_QAMAX, P_AP_A1, P_AP_A2, P_AP_T0, P_AP_TAU, P_MU,
                     P_N_PHASES, P_PHASES, P_R0, P_RHO_SCALE, P_S, P_T1, P_THRUST_SCALE, PH_AE, PH_DROP, PH_MDOT,
                     PH_STAGE, PH_T_END, PH_TVAC, PH_WIDTH, FAST_ATM_DH_M, FAST_ATM_H0_M, FAST_ATM_TOP_M, Tables, pack)



@njit(**NUMBA_OPTS)
def _bracket(x, grid):
    """Index k and weight w with grid[k] <= x <= grid[k+1], clamped to the grid."""
    n = grid.shape[0]
    if x <= grid[0]:
        return 0, 0.0
    if x >= grid[n - 1]:
        return n - 2, 1.0
    k = np.searchsorted(grid, x, side="right") - 1
    return k, (x - grid[k]) / (grid[k + 1] - grid[k])


@njit(**NUMBA_OPTS)
def invert_at(cl, km, wm, aero_alpha, aero_cl):
    """Trim alpha for cl at a Mach bracket, clamped to the table.

    Returns (alpha, clamped, ka, wa): the alpha bracket is reused to read C_D without a second search.
    """
    na = aero_alpha.shape[0]
    c_lo = (1 - wm) * aero_cl[0, km] + wm * aero_cl[0, km + 1]
    c_hi = (1 - wm) * aero_cl[na - 1, km] + wm * aero_cl[na - 1, km + 1]
    if cl <= c_lo:
        return aero_alpha[0], cl < c_lo, 0, 0.0
    if cl >= c_hi:
        return aero_alpha[na - 1], cl > c_hi, na - 2, 1.0
    # C_L is close to linear in alpha: guess the bracket, then walk to it (same bracket as a bisection).
    lo = int((cl - c_lo) / (c_hi - c_lo) * (na - 1))
    lo = min(max(lo, 0), na - 2)
    while lo > 0 and (1 - wm) * aero_cl[lo, km] + wm * aero_cl[lo, km + 1] > cl:
        lo -= 1
    while lo < na - 2 and (1 - wm) * aero_cl[lo + 1, km] + wm * aero_cl[lo + 1, km + 1] <= cl:
        lo += 1
    hi = lo + 1
    v0 = (1 - wm) * aero_cl[lo, km] + wm * aero_cl[lo, km + 1]
    v1 = (1 - wm) * aero_cl[hi, km] + wm * aero_cl[hi, km + 1]
    wa = (cl - v0) / (v1 - v0)
    return aero_alpha[lo] + wa * (aero_alpha[hi] - aero_alpha[lo]), False, lo, wa


@njit(**NUMBA_OPTS)
def coeff_at(ka, wa, km, wm, aero_c):
    """A table coefficient at an (alpha, Mach) bracket."""
    return ((1 - wa) * ((1 - wm) * aero_c[ka, km] + wm * aero_c[ka, km + 1])
            + wa * ((1 - wm) * aero_c[ka + 1, km] + wm * aero_c[ka + 1, km + 1]))


@njit(**NUMBA_OPTS)
def aero_coeffs(alpha, mach, aero_alpha, aero_mach, aero_cl, aero_cd):
    """(C_L, C_D) at (alpha rad, Mach), bilinear, clamped to the table."""
    ka, wa = _bracket(alpha, aero_alpha)
    km, wm = _bracket(mach, aero_mach)
    return coeff_at(ka, wa, km, wm, aero_cl), coeff_at(ka, wa, km, wm, aero_cd)


@njit(**NUMBA_OPTS)
def invert_cl(cl, mach, aero_alpha, aero_mach, aero_cl):
    """alpha (rad) with C_L(alpha, Mach) = cl, clamped to the table; second value: True if clamped."""
    km, wm = _bracket(mach, aero_mach)
    alpha, clamped, _, _ = invert_at(cl, km, wm, aero_alpha, aero_cl)
    return alpha, clamped


@njit(**NUMBA_OPTS)
def phase_at(t, P):
    """The burn phase at time t, from 1 (phase k over (t_end of k-1, t_end of k]); 0 after the last burnout."""
    for k in range(int(P[P_N_PHASES])):
        if t <= P[P_PHASES + PH_WIDTH * k + PH_T_END]:
            return k + 1
    return 0


@njit(**NUMBA_OPTS)
def phase_from(t, P):
    """The burn phase from time t on (left-closed: phase k over [t_end of k-1, t_end of k)); 0 after the last
    burnout. The paper mode's arcs take their thrust so (a node exactly at an event burns the next phase)."""
    for k in range(int(P[P_N_PHASES])):
        if t < P[P_PHASES + PH_WIDTH * k + PH_T_END]:
            return k + 1
    return 0


@njit(**NUMBA_OPTS)
def thrust_mdot(phase, p_amb, P):
    """(thrust N, mass flow kg/s) of a phase's motors at ambient pressure p_amb (eq 7); nothing in phase 0."""
    if phase <= 0:
        return 0.0, 0.0
    row = P_PHASES + PH_WIDTH * (phase - 1)
    t = P[row + PH_TVAC] - P[row + PH_AE] * p_amb
    md = P[row + PH_MDOT]
    if t < 0.0:
        t = 0.0
    s = P[P_THRUST_SCALE]
    return t * s, md * s


@njit(**NUMBA_OPTS)
def event_time(k, P):
    """s, the end of phase k + 1 (event k, from 0): a staging event."""
    return P[P_PHASES + PH_WIDTH * k + PH_T_END]


@njit(**NUMBA_OPTS)
def event_drop(k, P):
    """kg, the inert mass jettisoned at event k."""
    return P[P_PHASES + PH_WIDTH * k + PH_DROP]


@njit(**NUMBA_OPTS)
def cut_at_event(t, dt, P):
    """A forward step from t of dt, cut at the first staging event strictly inside it: (dt, event or -1).
    Every integrator takes its steps so: the thrust changes and the mass drops at an event, never inside a step."""
    for k in range(int(P[P_N_PHASES])):
        te = P[P_PHASES + PH_WIDTH * k + PH_T_END]
        if t < te < t + dt:
            return te - t, k
    return dt, -1


@njit(**NUMBA_OPTS)
def steps_back_over_event(t, dt, P):
    """True if the step back from t by dt < 0 would undo a staging event (t + dt < t_event <= t)."""
    for k in range(int(P[P_N_PHASES])):
        te = P[P_PHASES + PH_WIDTH * k + PH_T_END]
        if t + dt < te <= t:
            return True
    return False


@njit(**NUMBA_OPTS)
def event_at(t, P):
    """The staging event at exactly time t, or -1."""
    for k in range(int(P[P_N_PHASES])):
        if P[P_PHASES + PH_WIDTH * k + PH_T_END] == t:
            return k
    return -1


@njit(**NUMBA_OPTS)
def segment_edges(t_start, t_end, t_break, P):
    """t_start, t_break (a control's kink) and the staging events strictly between, and t_end, ascending: the
    segments a fixed-step integrator flies, so that no step crosses a discontinuity."""
    n = int(P[P_N_PHASES])
    e = np.empty(n + 3)
    e[0] = t_start
    m = 1
    if t_start < t_break < t_end:
        e[m] = t_break
        m += 1
    for k in range(n):
        te = P[P_PHASES + PH_WIDTH * k + PH_T_END]
        if t_start < te < t_end:
            e[m] = te
            m += 1
    e[m] = t_end
    return np.unique(e[:m + 1])


def event_times(P) -> np.ndarray:
    """s, the staging events (absolute), in time order: the phases' ends."""
    n = int(P[P_N_PHASES])
    return P[P_PHASES + PH_T_END:P_PHASES + PH_WIDTH * n:PH_WIDTH].copy()


def event_drops(P) -> np.ndarray:
    """kg, the inert mass jettisoned at each staging event."""
    n = int(P[P_N_PHASES])
    return P[P_PHASES + PH_DROP:P_PHASES + PH_WIDTH * n:PH_WIDTH].copy()


def phase_stages(P) -> np.ndarray:
    """The stage in series burning in each phase (0 in a coast)."""
    n = int(P[P_N_PHASES])
    return P[P_PHASES + PH_STAGE:P_PHASES + PH_WIDTH * n:PH_WIDTH].astype(np.int64)


@njit(**NUMBA_OPTS)
def alpha_program(t, P):
    """Eq 9 (rad). A1 on stage 1, the separate signed A2 from t1 on."""
    t0, t1 = P[P_AP_T0], P[P_T1]
    a = 1.0 / P[P_AP_TAU]
    if t <= t0:
        return 0.0
    if t <= t1:
        e = math.exp(-a * (t - t0))
        return 4.0 * P[P_AP_A1] * e * (e - 1.0)
    e = math.exp(-a * (t - t1))
    return 4.0 * P[P_AP_A2] * e * (e - 1.0)


@njit(**NUMBA_OPTS)
def _eom_core(V, gamma, m, r, alpha, phase, rho, p, a_snd, P, aero_alpha, aero_mach, aero_cl, aero_cd):
    q = 0.5 * rho * V * V
    cl, cd = aero_coeffs(alpha, V / a_snd, aero_alpha, aero_mach, aero_cl, aero_cd)
    qs = q * P[P_S] * P[P_AERO_SCALE]
    T, md = thrust_mdot(phase, p, P)
    g = P[P_MU] / (r * r)
    sg, cg = math.sin(gamma), math.cos(gamma)
    dV = (T * math.cos(alpha) - qs * cd) / m - g * sg
    dg = (T * math.sin(alpha) + qs * cl) / (m * V) - (g / V - V / r) * cg
    return dV, dg, -md, V * sg, V * cg / r


@njit(**NUMBA_OPTS)
def eom(t, V, gamma, m, r, alpha, phase, P, atm_h, atm_t, atm_logp, atm_logrho,
        aero_alpha, aero_mach, aero_cl, aero_cd):
    """Eqs 1-5: (dV, dgamma, dm, dr, dbeta) per second, with alpha held and the burn phase given (phase_at)."""
    rho, p, a_snd, _ = atmosphere(r - P[P_R0], atm_h, atm_t, atm_logp, atm_logrho)
    return _eom_core(V, gamma, m, r, alpha, phase, rho * P[P_RHO_SCALE], p, a_snd, P, aero_alpha, aero_mach, aero_cl,
                     aero_cd)


@njit(**NUMBA_OPTS)
def saturation_limit(q, P):
    """The largest |alpha| (rad) allowed by |alpha| <= alpha_max and |q alpha| <= (q alpha)_max."""
    lim = P[P_AMAX]
    if q * lim > P[P_QAMAX]:
        lim = P[P_QAMAX] / q
    return lim


def fast_atmosphere_table(atm_h, atm_t, atm_logp, atm_logrho, h0, dh, top):
    """(N, 3) table of log rho, log p and a on a uniform grid, sampled from `atmosphere`."""
    h = np.arange(h0, top + dh, dh)
    out = np.empty((h.size, 4))
    _atmosphere_loop(h, out, atm_h, atm_t, atm_logp, atm_logrho)
    return np.ascontiguousarray(np.column_stack([np.log(out[:, 0]), np.log(out[:, 1]), out[:, 2]]))


_FAST_CACHE: dict = {}


def fast_atmosphere(tables: Tables) -> np.ndarray:
    """(N, 3) log rho, log p, a on the uniform grid P[P_FA_H0] + k P[P_FA_DH] (cached per atmosphere)."""
    key = (tables.atm_h.tobytes(), tables.atm_logp.tobytes(), tables.atm_logrho.tobytes(), tables.atm_t.tobytes())
    fast = _FAST_CACHE.get(key)
    if fast is None:
        fast = fast_atmosphere_table(tables.atm_h, tables.atm_t, tables.atm_logp, tables.atm_logrho,
                                     FAST_ATM_H0_M, FAST_ATM_DH_M, FAST_ATM_TOP_M)
        _FAST_CACHE.clear()
        _FAST_CACHE[key] = fast
    return fast


@njit(**NUMBA_OPTS)
def atmosphere_fast(h, P, fast_atm):
    """(rho, p, a) by log-linear interpolation in the uniform table (O(1); used inside the arc integrator);
    rho is scaled by P[P_RHO_SCALE] here, so the table stays the standard atmosphere's (and cached)."""
    x = (h - P[P_FA_H0]) / P[P_FA_DH]
    n = fast_atm.shape[0]
    if x < 0.0:
        x = 0.0
    k = int(x)
    if k > n - 2:
        k = n - 2
    w = x - k
    lr = fast_atm[k, 0] + w * (fast_atm[k + 1, 0] - fast_atm[k, 0])
    lp = fast_atm[k, 1] + w * (fast_atm[k + 1, 1] - fast_atm[k, 1])
    a = fast_atm[k, 2] + w * (fast_atm[k + 1, 2] - fast_atm[k, 2])
    return math.exp(lr) * P[P_RHO_SCALE], math.exp(lp), a


@njit(**NUMBA_OPTS)
def eom_saturated(t, V, gamma, m, r, alpha_cmd, phase, P, fast_atm, aero_alpha, aero_mach, aero_cl, aero_cd):
    """Eqs 1-5 with the commanded alpha clipped at the q*alpha boundary; also returns (alpha used, q)."""
    rho, p, a_snd = atmosphere_fast(r - P[P_R0], P, fast_atm)   # rho already scaled
    q = 0.5 * rho * V * V
    lim = saturation_limit(q, P)
    alpha = min(max(alpha_cmd, -lim), lim)
    dV, dg, dm, dr, db = _eom_core(V, gamma, m, r, alpha, phase, rho, p, a_snd, P, aero_alpha, aero_mach,
                                   aero_cl, aero_cd)
    return dV, dg, dm, dr, db, alpha, q


# ---------------------------------------------------------------------------------------------
# Vectorised versions for analysis

@njit(**NUMBA_OPTS)
def _atmosphere_loop(h, out, atm_h, atm_t, atm_logp, atm_logrho):
    for i in range(h.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = atmosphere(h[i], atm_h, atm_t, atm_logp, atm_logrho)


def atmosphere_v(h, tables: Tables, P=None):
    """(rho, p, a, T) arrays at geometric altitudes h (m); with P, rho as the dynamics see it (scaled by
    P[P_RHO_SCALE]), without, the standard atmosphere's."""
    h = np.atleast_1d(np.asarray(h, dtype=np.float64)).ravel()
    out = np.empty((h.size, 4))
    _atmosphere_loop(h, out, tables.atm_h, tables.atm_t, tables.atm_logp, tables.atm_logrho)
    rho = out[:, 0] if P is None else out[:, 0] * P[P_RHO_SCALE]
    return rho, out[:, 1], out[:, 2], out[:, 3]


@njit(**NUMBA_OPTS)
def _aero_loop(alpha, mach, out, aa, am, acl, acd):
    for i in range(alpha.shape[0]):
        out[i, 0], out[i, 1] = aero_coeffs(alpha[i], mach[i], aa, am, acl, acd)


def aero_v(alpha, mach, tables: Tables):
    """(C_L, C_D) arrays."""
    alpha, mach = np.broadcast_arrays(np.asarray(alpha, np.float64).ravel(), np.asarray(mach, np.float64).ravel())
    out = np.empty((alpha.size, 2))
    _aero_loop(np.ascontiguousarray(alpha), np.ascontiguousarray(mach), out, tables.aero_alpha, tables.aero_mach,
               tables.aero_cl, tables.aero_cd)
    return out[:, 0], out[:, 1]


@njit(**NUMBA_OPTS)
def _invert_loop(cl, mach, out, clamped, aa, am, acl):
    for i in range(cl.shape[0]):
        out[i], clamped[i] = invert_cl(cl[i], mach[i], aa, am, acl)


def invert_cl_v(cl, mach, tables: Tables):
    """(alpha rad, clamped bool) arrays with C_L(alpha, Mach) = cl."""
    cl, mach = np.broadcast_arrays(np.asarray(cl, np.float64).ravel(), np.asarray(mach, np.float64).ravel())
    out = np.empty(cl.size)
    clamped = np.empty(cl.size, np.bool_)
    _invert_loop(np.ascontiguousarray(cl), np.ascontiguousarray(mach), out, clamped, tables.aero_alpha,
                 tables.aero_mach, tables.aero_cl)
    return out, clamped


def alpha_program_v(t, P):
    """Eq 9 at times t (s), rad."""
    t = np.atleast_1d(np.asarray(t, np.float64))
    return np.array([alpha_program(x, P) for x in t.ravel()]).reshape(t.shape)


def phase_v(t, P):
    """The burn phase (phase_at) at times t."""
    t = np.atleast_1d(np.asarray(t, np.float64))
    return np.array([phase_at(x, P) for x in t.ravel()], dtype=np.int64).reshape(t.shape)


def stage_v(t, P):
    """The stage in series burning at times t (0 in a coast and after the last burnout)."""
    ph = phase_v(t, P)
    return np.where(ph > 0, np.concatenate([[0], phase_stages(P)])[ph], 0)


def flight_quantities(problem, t, h, V, gamma, m, alpha):
    """q, Mach, T, D, L, q*alpha and stage at each point (arrays), with alpha as the aero and thrust angle."""
    P, tab = pack(problem)
    rho, p, a, _ = atmosphere_v(h, tab, P)
    V = np.asarray(V, float)
    alpha = np.asarray(alpha, float)
    q = 0.5 * rho * V ** 2
    mach = V / a
    cl, cd = aero_v(alpha, mach, tab)
    ph = phase_v(t, P)
    thrust = np.array([thrust_mdot(k, pk, P)[0] for k, pk in zip(ph, p)])
    st = stage_v(t, P)
    S = P[P_S]
    return dict(q=q, mach=mach, thrust=thrust, drag=q * S * cd, lift=q * S * cl, q_alpha=q * alpha, stage=st)
