"""A research prototype: the layered network over specific orbital energy, for 3-D ascents to an elliptic orbit
(the Delta III benchmark, solver.baselines.collocation_phases.delta3_phases).

Layers are values of the specific orbital energy E = v^2/2 - mu/r, from the pad's to the target's -mu/(2a), spaced
quadratically (uniform in sqrt(E - E_pad), about uniform in time over the first stage). Thrust increases E whenever
it has a forward component, so every arc lands on the next layer by Newton steps on E, and the top layer meets the
semi-major axis exactly. A label is the full 3-D state (t, r, v, m) with the pitch attitude theta above the local
horizontal, in a fixed inertial launch plane; an arc turns the attitude by one of a discrete set of angles at a
constant pitch rate (the angle over the arc's duration estimated from the energy rate), so theta(t) is continuous
and piecewise linear. The mass is a function of time alone (constant flows, drops at fixed times),
so the earliest label is the heaviest: each (flight-path angle, altitude) bin of a layer keeps its earliest label.
At the top layer the labels within tolerances of e and argp compete on time. The polish refits theta(t) as a
polyline on a few knots (or corrects it by hat functions) and tilts the plane by two angles, and SLSQP puts the end
exactly on the orbit at the earliest cutoff.

The dynamics are solver.model.rotating_eom.derivs_air (thrust along the pitch attitude in the launch plane, drag
on the Earth-relative velocity), called at the lift-off time so the plane stays fixed in inertial space, with the
benchmark's exponential atmosphere and a constant drag coefficient (no lift). Staging is the vehicle's phase table
(phase_at, thrust_mdot, cut_at_event, event_drop).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange

from ..model.constants import NUMBA_OPTS, PAR_OPTS
from ..model.params import (N_PARAMS, P_AERO_SCALE, P_J2, P_LPN_X, P_LPN_Y, P_LPN_Z, P_MU, P_N_PHASES, P_OMEGA,
                            P_PHASES, P_R0, P_RHO_SCALE, P_S, P_T_LIFT, P_THRUST_SCALE, PH_AE, PH_DROP, PH_MDOT,
                            PH_STAGE, PH_T_END, PH_TVAC, PH_WIDTH)
from ..model.physics import cut_at_event, event_at, event_drop, event_time, phase_at, steps_back_over_event
from ..model.rotating_eom import CTL_THETA, N_DIAG, N_STATE, derivs_air

DEG = math.pi / 180.0
SOUND_SPEED_M_S = 300.0      # m/s; only indexes the constant drag table (no Mach dependence)
E_TOL_J_KG = 0.05            # J/kg: an arc has landed on its layer within this (1e-8 of |E_f|: a to 2e-9)
MAX_STEPS = 2000             # RK4 steps an arc may take
IMPACT_M = -10.0             # m below the pad: crashed
CEILING_M = 1.5e6            # m: far above any insertion the benchmark wants
DT_LOW_S = 2.0               # s, RK4 step at most below DT_SWITCH_M
DT_HIGH_S = 8.0              # s, above it (the air is negligible there)
DT_SWITCH_M = 100e3          # m
ARC_TIME_MIN_S = 1.0         # s, bounds of an arc's estimated duration (it scales the pitch rates)
ARC_TIME_MAX_S = 200.0

# Label columns: t, r (3), v (3), m, theta.
L_T, L_R, L_V, L_M, L_TH = 0, 1, 4, 7, 8
N_LABEL = 9
# Arc status
ARC_LANDED, ARC_CRASH, ARC_BURNOUT, ARC_STEPS, ARC_CEILING = 0, 1, 2, 3, 4


# ---------------------------------------------------------------------------------------------
# Inputs

@dataclass
class Setup:
    """The packed problem: P (the kernels' parameter vector, solver.model.params layout), the air (rho0 kg/m^3,
    scale height m, p0 Pa), the drag table (constant C_D), the pad state and the target."""
    P: np.ndarray
    air: np.ndarray
    aero: tuple
    r0: np.ndarray
    v0: np.ndarray
    m0: float
    mu: float
    radius: float
    target: object
    inputs: dict = field(repr=False, default_factory=dict)

    @property
    def t_last(self) -> float:
        n = int(self.P[P_N_PHASES])
        return float(self.P[P_PHASES + PH_WIDTH * (n - 1) + PH_T_END])

    @property
    def energy_target(self) -> float:
        return -self.mu / (2.0 * self.target.a)


def plane_normal_of(i: float, raan: float) -> np.ndarray:
    """Unit normal (angular-momentum direction) of the plane of inclination i and node raan (rad)."""
    return np.array([math.sin(i) * math.sin(raan), -math.sin(i) * math.cos(raan), math.cos(i)])


def delta3_setup() -> Setup:
    """The Delta III benchmark (collocation_phases.delta3_phases / delta3_vehicle) packed for the kernels; the
    launch plane starts as the target's plane."""
    from ..baselines import collocation_phases as cp
    inp = cp.delta3_phases()
    vehicle = cp.delta3_vehicle()
    table = vehicle.phases
    P = np.zeros(P_PHASES + PH_WIDTH * len(table))
    earth, drag, tg = inp["earth"], inp["drag"], inp["target"]
    P[P_R0], P[P_MU], P[P_S] = earth.radius, earth.mu, drag.area
    P[P_AERO_SCALE] = P[P_THRUST_SCALE] = P[P_RHO_SCALE] = 1.0
    P[P_OMEGA], P[P_J2], P[P_T_LIFT] = earth.omega, 0.0, 0.0
    P[P_LPN_X:P_LPN_Z + 1] = plane_normal_of(tg.i, tg.raan)
    P[P_N_PHASES] = len(table)
    for k, ph in enumerate(table):
        row = P_PHASES + PH_WIDTH * k
        P[row + PH_T_END], P[row + PH_TVAC], P[row + PH_AE] = ph.t_end, ph.vacuum_thrust, ph.exit_area
        P[row + PH_MDOT], P[row + PH_DROP], P[row + PH_STAGE] = ph.mass_flow, ph.drop, ph.stage
    atm = inp["atmosphere"]
    air = np.array([atm.rho0, atm.scale_height, atm.p0])
    aero = (np.array([0.0, math.pi]), np.array([0.0, 100.0]), np.zeros((2, 2)), np.full((2, 2), drag.cd))
    r0, v0 = cp.pad_state(inp["launch"], earth, inp["launch"].longitude)
    return Setup(P, air, aero, r0, v0, float(inp["liftoff_mass"]), earth.mu, earth.radius, tg, inp)


# ---------------------------------------------------------------------------------------------
# Flight kernels

@njit(**NUMBA_OPTS)
def _deriv(y, theta, phase, P, air, aa, am, acl, acd, dy, diag):
    r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    f = math.exp(-(r - P[P_R0]) / air[1])
    # Called at the lift-off time: the launch plane does not turn with the Earth (an inertial plane).
    derivs_air(P[P_T_LIFT], y, theta, CTL_THETA, phase, P, air[0] * f, air[2] * f, SOUND_SPEED_M_S, aa, am, acl,
               acd, dy, diag)


@njit(**NUMBA_OPTS)
def energy(y, mu):
    """J/kg, v^2/2 - mu/r."""
    r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    return 0.5 * (y[3] * y[3] + y[4] * y[4] + y[5] * y[5]) - mu / r


@njit(**NUMBA_OPTS)
def _energy_rate(y, dy, mu):
    """dE/dt = v . (dv/dt - g): the work of thrust and drag."""
    r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    k = mu / (r * r * r)
    return (y[3] * (dy[3] + k * y[0]) + y[4] * (dy[4] + k * y[1]) + y[5] * (dy[5] + k * y[2]))


@njit(**NUMBA_OPTS)
def _rk4(t, y, th, w, dt, P, air, aa, am, acl, acd, k1, k2, k3, k4, yt, diag):
    """One RK4 step in place under theta(t + tau) = th + w tau; the phase is the step's midpoint's."""
    ph = phase_at(t + 0.5 * dt, P)
    _deriv(y, th, ph, P, air, aa, am, acl, acd, k1, diag)
    h2 = 0.5 * dt
    for i in range(N_STATE):
        yt[i] = y[i] + h2 * k1[i]
    _deriv(yt, th + w * h2, ph, P, air, aa, am, acl, acd, k2, diag)
    for i in range(N_STATE):
        yt[i] = y[i] + h2 * k2[i]
    _deriv(yt, th + w * h2, ph, P, air, aa, am, acl, acd, k3, diag)
    for i in range(N_STATE):
        yt[i] = y[i] + dt * k3[i]
    _deriv(yt, th + w * dt, ph, P, air, aa, am, acl, acd, k4, diag)
    s = dt / 6.0
    for i in range(N_STATE):
        y[i] += s * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(**NUMBA_OPTS)
def fly_arc(t0, y0, th0, w, e_next, t_stop, P, air, aa, am, acl, acd, yout):
    """Fly theta = th0 + w (t - t0) from (t0, y0) until E = e_next (Newton steps on E, at most DT_LOW_S /
    DT_HIGH_S long, cut at the staging events, whose inert mass is dropped; a step back over an event keeps the
    overshot point). t_stop: the arc fails past it (the last burnout). Returns (status, t, steps)."""
    k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
    yt = np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    dy = np.empty(N_STATE)
    for i in range(N_STATE):
        yout[i] = y0[i]
    mu, R = P[P_MU], P[P_R0]
    t = t0
    for n in range(MAX_STEPS):
        e = energy(yout, mu)
        de = e_next - e
        if abs(de) <= E_TOL_J_KG:
            return ARC_LANDED, t, n
        r = math.sqrt(yout[0] * yout[0] + yout[1] * yout[1] + yout[2] * yout[2])
        if r - R < IMPACT_M:
            return ARC_CRASH, t, n
        if r - R > CEILING_M:
            return ARC_CEILING, t, n
        ph = phase_at(t + 1e-9, P)
        _deriv(yout, th0 + w * (t - t0), ph, P, air, aa, am, acl, acd, dy, diag)
        ed = _energy_rate(yout, dy, mu)
        dmax = DT_LOW_S if r - R < DT_SWITCH_M else DT_HIGH_S
        if ed > 0.0:
            dt = de / ed
            if dt > dmax:
                dt = dmax
            elif dt < -dmax:
                dt = -dmax
        else:
            dt = dmax if de > 0.0 else -dmax
        if dt > 0.0:
            if t >= t_stop:
                return ARC_BURNOUT, t, n
            t_new = min(t + dt, t_stop)
            dt, ev = cut_at_event(t, t_new - t, P)
            if ev >= 0:
                t_new = event_time(ev, P)
            else:
                ev = event_at(t_new, P)
        else:
            ev = -1
            if steps_back_over_event(t, dt, P):
                return ARC_LANDED, t, n
            t_new = t + dt
        _rk4(t, yout, th0 + w * (t - t0), w, t_new - t, P, air, aa, am, acl, acd, k1, k2, k3, k4, yt, diag)
        t = t_new
        if ev >= 0:
            yout[6] -= event_drop(ev, P)
    return ARC_STEPS, t, MAX_STEPS


@njit(**PAR_OPTS)
def layer_arcs(labels, dtheta, e_next, t_stop, P, air, aa, am, acl, acd, out, rate, status, steps):
    """Every (label, control) arc to the layer e_next: out (n * k, N_LABEL) the landed labels. Control c turns
    the attitude by about dtheta[c] over the arc: the pitch rate is dtheta[c] over the arc's duration estimated
    from the label's energy rate (so one control set serves the short low arcs and the long vacuum ones)."""
    n, k = labels.shape[0], dtheta.shape[0]
    mu = P[P_MU]
    for j in prange(n * k):
        i, c = j // k, j % k
        y0 = labels[i, 1:8].copy()
        y = np.empty(N_STATE)
        dy = np.empty(N_STATE)
        diag = np.empty(N_DIAG)
        _deriv(y0, labels[i, L_TH], phase_at(labels[i, L_T] + 1e-9, P), P, air, aa, am, acl, acd, dy, diag)
        ed = _energy_rate(y0, dy, mu)
        de = e_next - energy(y0, mu)
        dt_est = de / ed if ed > 0.0 else ARC_TIME_MAX_S
        dt_est = min(max(dt_est, ARC_TIME_MIN_S), ARC_TIME_MAX_S)
        w = dtheta[c] / dt_est
        st, t, ns = fly_arc(labels[i, L_T], y0, labels[i, L_TH], w, e_next, t_stop, P, air, aa, am, acl, acd, y)
        status[j] = st
        steps[j] = ns
        rate[j] = w
        out[j, L_T] = t
        out[j, 1:8] = y
        out[j, L_TH] = labels[i, L_TH] + w * (t - labels[i, L_T])


@njit(**NUMBA_OPTS)
def fly_program(knot_t, knot_th, y0, e_end, t_stop, P, air, aa, am, acl, acd, rec):
    """Fly theta(t) linear between the knots (the last slope held beyond them) from the pad (t = 0, y0) until
    E = e_end, steps cut at the knots and the events. rec (N, 9): t, y, theta per step (or shape (0, 9)).
    Returns (status, t, y_end, steps)."""
    k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
    yt = np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    dy = np.empty(N_STATE)
    y = y0.copy()
    mu, R = P[P_MU], P[P_R0]
    nk = knot_t.shape[0]
    t = 0.0
    j = 0
    nrec = rec.shape[0]
    for n in range(20 * MAX_STEPS):
        while j < nk - 2 and t >= knot_t[j + 1]:
            j += 1
        w = (knot_th[j + 1] - knot_th[j]) / (knot_t[j + 1] - knot_t[j])
        th = knot_th[j] + w * (t - knot_t[j])
        if n < nrec:
            rec[n, 0] = t
            rec[n, 1:8] = y
            rec[n, 8] = th
        de = e_end - energy(y, mu)
        if abs(de) <= E_TOL_J_KG:
            return ARC_LANDED, t, y, n
        r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
        if r - R < IMPACT_M:
            return ARC_CRASH, t, y, n
        ph = phase_at(t + 1e-9, P)
        _deriv(y, th, ph, P, air, aa, am, acl, acd, dy, diag)
        ed = _energy_rate(y, dy, mu)
        dmax = DT_LOW_S if r - R < DT_SWITCH_M else DT_HIGH_S
        dt = dmax
        newton = ed > 0.0 and abs(de / ed) < dmax
        if newton:
            dt = de / ed
        if dt > 0.0:
            if t >= t_stop:
                return ARC_BURNOUT, t, y, n
            t_new = min(t + dt, t_stop)
            if j < nk - 1 and t < knot_t[j + 1] < t_new:
                t_new = knot_t[j + 1]
            dt, ev = cut_at_event(t, t_new - t, P)
            if ev >= 0:
                t_new = event_time(ev, P)
            else:
                ev = event_at(t_new, P)   # a knot or the stop exactly at an event
            _rk4(t, y, th, w, t_new - t, P, air, aa, am, acl, acd, k1, k2, k3, k4, yt, diag)
            t = t_new
            if ev >= 0:
                y[6] -= event_drop(ev, P)
            continue
        else:
            # A Newton step back after an overshoot flies the current segment's line (the end lies within
            # a fraction of a step of its knot); never back over an event: the overshot point stays.
            ev = -1
            if steps_back_over_event(t, dt, P):
                return ARC_LANDED, t, y, n
        _rk4(t, y, th, w, dt, P, air, aa, am, acl, acd, k1, k2, k3, k4, yt, diag)
        t += dt
    return ARC_STEPS, t, y, 20 * MAX_STEPS


@njit(**PAR_OPTS)
def program_ends(knot_t, knot_th, normals, y0, e_end, t_stop, P, air, aa, am, acl, acd, out):
    """fly_program for each row of knot_th (m, nk) in the plane of normals[row], in parallel: out (m, 9) = status,
    t, y_end."""
    rec = np.zeros((0, 9))
    for k in prange(knot_th.shape[0]):
        Pk = P.copy()
        Pk[P_LPN_X], Pk[P_LPN_Y], Pk[P_LPN_Z] = normals[k, 0], normals[k, 1], normals[k, 2]
        st, t, y, _ = fly_program(knot_t, knot_th[k], y0, e_end, t_stop, Pk, air, aa, am, acl, acd, rec)
        out[k, 0] = st
        out[k, 1] = t
        out[k, 2:9] = y


# ---------------------------------------------------------------------------------------------
# Orbits

def _wrap(x):
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def top_errors(labels: np.ndarray, s: Setup) -> np.ndarray:
    """(n, 4): e - e_t, argp - argp_t (rad), i - i_t, raan - raan_t (rad) of the top-layer labels, vectorised."""
    mu = s.mu
    r, v = labels[:, L_R:L_R + 3], labels[:, L_V:L_V + 3]
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=1)
    ev = np.cross(v, h) / mu - r / np.linalg.norm(r, axis=1)[:, None]
    e = np.linalg.norm(ev, axis=1)
    inc = np.arccos(np.clip(h[:, 2] / hn, -1, 1))
    node = np.column_stack([-h[:, 1], h[:, 0], np.zeros(len(h))])
    nn = np.linalg.norm(node, axis=1)
    raan = np.arctan2(node[:, 1], node[:, 0])
    cw = np.einsum("ij,ij->i", node, ev) / (nn * e)
    argp = np.arccos(np.clip(cw, -1, 1))
    argp = np.where(ev[:, 2] < 0, 2 * math.pi - argp, argp)
    tg = s.target
    return np.column_stack([e - tg.e, _wrap(argp - tg.argp), inc - tg.i, _wrap(raan - tg.raan)])


# ---------------------------------------------------------------------------------------------
# The sweep

@dataclass
class Grid:
    """The network's settings (the defaults are the measured ones of bench/delta3_network.py)."""
    layers: int = 40               #: energy layers above the pad
    gamma_bins: int = 48           #: flight-path-angle bins a layer (over the layer's own range)
    alt_bins: int = 48             #: altitude bins a layer
    theta_bins: int = 1            #: pitch-attitude bins a layer (1: labels of other attitudes compete)
    max_labels: int = 600          #: a layer keeps at most this many (the bins widen 1.5x until they fit)
    #: deg, the attitude turn of each control over an arc (cubic in [-1, 1]: fine near 0)
    dtheta_deg: tuple = tuple(8.0 * np.sign(u) * abs(u) ** 3 for u in np.linspace(-1, 1, 13))
    spacing: float = 2.0           #: E_j - E_pad grows as (j / n) ** spacing
    theta0_deg: tuple = tuple(np.arange(50.0, 90.01, 1.0))   #: deg, the lift-off attitudes tried
    e_tol: float = 0.002           #: a top label is a candidate within this of e ...
    argp_tol_deg: float = 0.5      #: ... and this of argp (deg)
    gamma_min_deg: float = -15.0   #: deg, labels diving steeper are dropped
    h_max_m: float = 400e3         #: m, labels higher are dropped (the benchmark inserts near 200 km)


def energy_layers(s: Setup, n: int, spacing: float = 2.0) -> np.ndarray:
    """E_1..E_n from the pad's energy to the target's, E_j - E_pad in proportion to (j / n) ** spacing (2: uniform
    in sqrt(E - E_pad), about in speed gained)."""
    e0 = energy(np.concatenate([s.r0, s.v0, [s.m0]]), s.mu)
    q = np.linspace(0.0, 1.0, n + 1)[1:]
    return e0 + (s.energy_target - e0) * q ** spacing


def _bin_keep(labels: np.ndarray, g: Grid, r_earth: float) -> np.ndarray:
    """Indices of the earliest label of each (flight-path angle, altitude[, theta]) bin over the layer's own
    ranges, after dropping labels outside the corridor (gamma below gamma_min, above h_max). Past max_labels
    the bins widen by 1.5x at a time until the winners fit (coverage kept, not the earliest alone)."""
    r, v = labels[:, L_R:L_R + 3], labels[:, L_V:L_V + 3]
    rn = np.linalg.norm(r, axis=1)
    gam = np.arcsin(np.einsum("ij,ij->i", r, v) / (rn * np.linalg.norm(v, axis=1)))
    h = rn - r_earth
    inside = np.flatnonzero((gam >= g.gamma_min_deg * DEG) & (h <= g.h_max_m))
    if inside.size == 0:
        return inside
    gam, h, th, t = gam[inside], h[inside], labels[inside, L_TH], labels[inside, L_T]

    def idx(x, b):
        lo, hi = x.min(), x.max()
        return np.minimum(((x - lo) / max(hi - lo, 1e-12) * b).astype(np.int64), b - 1)
    bg, bh, bt = g.gamma_bins, g.alt_bins, g.theta_bins
    while True:
        key = (idx(gam, bg) * bh + idx(h, bh)) * bt + idx(th, bt)
        order = np.lexsort((t, key))
        first = np.ones(order.size, bool)
        first[1:] = key[order[1:]] != key[order[:-1]]
        keep = order[first]
        if keep.size <= g.max_labels or bg * bh * bt <= 4:
            return inside[keep]
        bg, bh = max(1, int(bg / 1.5)), max(1, int(bh / 1.5))


@dataclass
class SweepResult:
    layers: np.ndarray
    labels: list            #: per layer (n, N_LABEL)
    parent: list            #: per layer: the parent's index in the layer below
    rate: list              #: per layer: the pitch rate flown into each label (rad/s)
    arcs: int
    landed: int
    wall_s: float


def sweep(s: Setup, g: Grid) -> SweepResult:
    """The forward label-setting sweep over the energy layers."""
    t_start = time.perf_counter()
    E = energy_layers(s, g.layers, g.spacing)
    aa, am, acl, acd = s.aero
    dth = np.array(g.dtheta_deg) * DEG
    y0 = np.concatenate([s.r0, s.v0, [s.m0]])
    th0 = np.array(g.theta0_deg) * DEG
    lab = np.zeros((th0.size, N_LABEL))
    lab[:, 1:8] = y0
    lab[:, L_TH] = th0
    labels, parents, rts = [lab], [np.full(th0.size, -1)], [np.zeros(th0.size)]
    arcs = landed = 0
    for j, e_next in enumerate(E):
        n = lab.shape[0]
        k = dth.size
        out = np.empty((n * k, N_LABEL))
        rate = np.empty(n * k)
        status = np.empty(n * k, np.int64)
        steps = np.empty(n * k, np.int64)
        layer_arcs(lab, dth, e_next, s.t_last, s.P, s.air, aa, am, acl, acd, out, rate, status, steps)
        arcs += n * k
        ok = np.flatnonzero(status == ARC_LANDED)
        landed += ok.size
        if ok.size == 0:
            break
        cand = out[ok]
        keep = _bin_keep(cand, g, s.radius) if j < g.layers - 1 else np.arange(ok.size)
        lab = cand[keep]
        src = ok[keep]
        labels.append(lab)
        parents.append(src // k)
        rts.append(rate[src])
    return SweepResult(E, labels, parents, rts, arcs, landed, time.perf_counter() - t_start)


def backtrack(res: SweepResult, j_top: int, i: int):
    """The knots (t, theta) of the path to label i of layer j_top (theta at every arc's start and the end)."""
    ts, ths = [], []
    for j in range(j_top, 0, -1):
        lab = res.labels[j][i]
        ts.append(lab[L_T])
        ths.append(lab[L_TH])
        i = res.parent[j][i]
    ts.append(0.0)
    ths.append(res.labels[0][i][L_TH])
    return np.array(ts[::-1]), np.array(ths[::-1])


def select_goal(res: SweepResult, s: Setup, g: Grid):
    """(index, errors, candidates) of the earliest top-layer label within the e and argp tolerances (else the
    closest in tolerance units)."""
    if len(res.labels) - 1 < res.layers.size or res.labels[-1].shape[0] == 0:
        raise RuntimeError(f"no label reached the top layer (the sweep stopped at layer {len(res.labels) - 1} of "
                           f"{res.layers.size})")
    top = res.labels[-1]
    err = top_errors(top, s)
    scaled = np.abs(err[:, :2]) / np.array([g.e_tol, g.argp_tol_deg * DEG])
    ok = np.flatnonzero(np.all(scaled <= 1.0, axis=1))
    if ok.size:
        i = ok[np.argmin(top[ok, L_T])]
    else:
        i = int(np.argmin(np.max(scaled, axis=1)))
    return int(i), err[i], ok.size


# ---------------------------------------------------------------------------------------------
# The polish

def program_flight(s: Setup, kt, kth, normal=None, rec_n: int = 0):
    P = s.P if normal is None else s.P.copy()
    if normal is not None:
        P[P_LPN_X:P_LPN_Z + 1] = normal
    aa, am, acl, acd = s.aero
    rec = np.zeros((rec_n, 9))
    st, t, y, n = fly_program(np.ascontiguousarray(kt), np.ascontiguousarray(kth),
                              np.concatenate([s.r0, s.v0, [s.m0]]), s.energy_target, s.t_last, P, s.air,
                              aa, am, acl, acd, rec)
    return st, t, y, rec[:min(n + 1, rec_n)]


def _hats(t, T, k):
    tau = np.clip(t / T, 0.0, 1.0)
    c = np.linspace(0.0, 1.0, k)
    return np.maximum(0.0, 1.0 - np.abs(tau[:, None] - c[None, :]) * (k - 1))


@dataclass
class PolishResult:
    knots_t: np.ndarray
    knots_th: np.ndarray
    normal: np.ndarray
    t_f: float
    y_f: np.ndarray
    success: bool
    flights: int
    wall_s: float
    message: str


def polish_knots(s: Setup, T: float, knots: int, spacing: str = "time") -> np.ndarray:
    """Knot times over [0, T]: `knots` evenly in time, or in sqrt(t) ("sqrt": denser over the pitch-over), with
    the staging events added (the thrust acceleration jumps there, so may theta's slope)."""
    q = np.linspace(0.0, 1.0, knots)
    kt = T * (q * q if spacing == "sqrt" else q)
    ev = [x for x in _event_times(s) if 0.0 < x < T]
    return np.union1d(kt, ev)


def _event_times(s: Setup) -> list:
    n = int(s.P[P_N_PHASES])
    return [float(s.P[P_PHASES + PH_WIDTH * k + PH_T_END]) for k in range(n)]


def polish(s: Setup, kt, kth, knots: int = 12, iterations: int = 60, fd_step: float = 1e-6,
           resample: bool = False, spacing: str = "time") -> PolishResult:
    """theta(t) + sum c_i hat_i(t) (knots hats evenly in time over the path) and the plane's (i, raan) shifted by
    (d_i, d_raan): SLSQP minimises the time E reaches E_f subject to h = h_t W and e . Q = 0 (the target's
    perifocal axes), i.e. e, i, raan, argp on the target with a exact from the energy. resample: theta becomes
    linear between the polish knots (polish_knots, `spacing`), started from the network's theta there, the
    corrections the knot values themselves: the network's arc-to-arc zig-zag is dropped."""
    from scipy.optimize import minimize
    from ..baselines.collocation_phases import perifocal_axes
    t0 = time.perf_counter()
    tg = s.target
    Pv, Qv, Wv = perifocal_axes(tg.i, tg.raan, tg.argp)
    h_t = math.sqrt(s.mu * tg.a * (1.0 - tg.e ** 2))
    T = kt[-1]
    if resample:
        grid_t = polish_knots(s, T, knots, spacing)
        # least-squares fit (every 0.5 s) of the network's theta by the polyline on the knots
        ts = np.linspace(0.0, T, int(T / 0.5) + 1)
        A = np.column_stack([np.interp(ts, grid_t, np.eye(grid_t.size)[k]) for k in range(grid_t.size)])
        base = np.linalg.lstsq(A, np.interp(ts, kt, kth), rcond=None)[0]
        B = np.eye(grid_t.size)
        knots = grid_t.size
    else:
        grid_t = np.union1d(kt, np.linspace(0.0, T, knots))
        base = np.interp(grid_t, kt, kth)
        B = _hats(grid_t, T, knots)
    grid_t = np.ascontiguousarray(grid_t)
    flights = [0]
    cache = {}

    aa, am, acl, acd = s.aero
    y0 = np.concatenate([s.r0, s.v0, [s.m0]])

    def fly_many(X):
        """Fly the rows of X not yet flown, in one parallel kernel call, into the cache."""
        new = [x for x in X if x.tobytes() not in cache]
        if not new:
            return
        Xn = np.array(new)
        TH = np.ascontiguousarray(base[None, :] + Xn[:, :knots] @ B.T)
        inc, node = tg.i + Xn[:, knots] * DEG, tg.raan + Xn[:, knots + 1] * DEG
        N = np.column_stack([np.sin(inc) * np.sin(node), -np.sin(inc) * np.cos(node), np.cos(inc)])
        out = np.empty((len(new), 9))
        program_ends(grid_t, TH, N, y0, s.energy_target, s.t_last, s.P, s.air, aa, am, acl, acd, out)
        flights[0] += len(new)
        r, v = out[:, 2:5], out[:, 5:8]
        h = np.cross(r, v)
        ev = np.cross(v, h) / s.mu - r / np.linalg.norm(r, axis=1)[:, None]
        g_all = np.column_stack([(h - h_t * Wv) / h_t, ev @ Qv])
        for x, row, gk in zip(new, out, g_all):
            # a flight that never reaches E_f: a flat, bad value (the start is a network path that does)
            cache[x.tobytes()] = (row[1], gk) if row[0] == ARC_LANDED else (1e4, np.full(4, 10.0))

    def fly(x):
        fly_many([x])
        return cache[x.tobytes()]

    def num_grad(f, x):
        steps = [x] + [x + fd_step * np.eye(x.size)[i] for i in range(x.size)]
        fly_many(steps)
        f0 = np.asarray(f(x))
        return np.array([(np.asarray(f(xp)) - f0) / fd_step for xp in steps[1:]]).T

    obj = lambda x: fly(x)[0] / 100.0
    con = lambda x: fly(x)[1] * 100.0
    x0 = np.zeros(knots + 2)
    # Restore the end conditions first (a least-squares on them alone), then minimise the time on them.
    from scipy.optimize import least_squares
    ls = least_squares(con, x0, jac=lambda x: num_grad(con, x), method="trf", max_nfev=30, xtol=1e-12, ftol=1e-12)
    x1 = ls.x
    r = minimize(obj, x1, jac=lambda x: num_grad(obj, x).ravel(), method="SLSQP",
                 constraints=[dict(type="eq", fun=con, jac=lambda x: num_grad(con, x))],
                 options=dict(maxiter=iterations, ftol=1e-10))
    x = r.x
    if np.max(np.abs(con(x))) > 1e-4:
        ls = least_squares(con, x, jac=lambda x: num_grad(con, x), method="trf", max_nfev=30, xtol=1e-12,
                           ftol=1e-12)
        x = ls.x
    t_f, _ = fly(x)
    th = base + B @ x[:knots]
    n = plane_normal_of(tg.i + x[knots] * DEG, tg.raan + x[knots + 1] * DEG)
    st, t, y, _ = program_flight(s, grid_t, th, n)
    return PolishResult(grid_t, th, n, t, y, bool(np.max(np.abs(con(x))) < 1e-4), flights[0],
                        time.perf_counter() - t0, str(r.message))


# ---------------------------------------------------------------------------------------------
# Re-flight

def reflight(s: Setup, kt, kth, normal, t_f: float, rtol: float = 1e-10, atol: float = 1e-8) -> dict:
    """The pitch program flown with solve_ivp (DOP853) through the phases (collocation_phases.rhs_numpy, the
    thrust along theta in the plane of `normal`), segment by segment between the knots and events, to t_f."""
    from scipy.integrate import solve_ivp
    from ..baselines.collocation_phases import rhs_numpy
    inp = s.inputs
    phases = inp["phases"]
    edges = np.union1d(np.union1d(kt[kt < t_f], [ph.t_start for ph in phases if ph.t_start < t_f]), [t_f])
    y = np.concatenate([s.r0, s.v0, [s.m0]])

    def u_of(t, r):
        th = np.interp(t, kt, kth) if t <= kt[-1] else kth[-1] + (kth[-1] - kth[-2]) / (kt[-1] - kt[-2]) * (t - kt[-1])
        ur = r / np.linalg.norm(r)
        e = np.cross(normal, ur)
        e /= np.linalg.norm(e)
        return math.sin(th) * ur + math.cos(th) * e

    for a, b in zip(edges[:-1], edges[1:]):
        k = max(i for i, ph in enumerate(phases) if ph.t_start <= a + 1e-9)
        ph = phases[k]
        if abs(a - ph.t_start) < 1e-9 and a > 0:
            y = y.copy()
            y[6] -= ph.drop_at_start
        f = lambda t, yy: rhs_numpy(t, yy, u_of(t, yy[:3]), ph, inp["earth"], inp["atmosphere"], inp["drag"])
        sol = solve_ivp(f, (a, b), y, method="DOP853", rtol=rtol, atol=atol)
        y = sol.y[:, -1]
    return dict(r=y[:3], v=y[3:6], m=float(y[6]))
