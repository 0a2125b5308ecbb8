"""The energy-layered network: 3-D ascents over the rotating Earth to an elliptic orbit, the insertion anywhere on
it (final.insertion = "free"; docs/MODES.md, "The energy-layered network").

Layers are values of the specific orbital energy E = v^2/2 - mu/r, from the pad's to the target's -mu/(2a), spaced
quadratically (uniform in sqrt(E - E_pad), about uniform in the speed gained). Thrust raises E whenever it has a
forward component, so every arc lands on the next layer by Newton steps on E, and the top layer meets the
semi-major axis exactly. A label is the full 3-D state (t, r, v, m) with the pitch attitude theta above the local
horizontal, in a launch plane fixed in inertial space (the target's); an arc turns the attitude by one of a
discrete set of angles at a constant pitch rate (the angle over the arc's duration estimated from the energy
rate), so theta(t) is continuous and piecewise linear. The mass is a function of time alone (constant flows,
drops at fixed times), so the earliest label is the heaviest: each (flight-path angle, altitude) bin of a layer
keeps its earliest label. At the top layer the labels within tolerances of e and the argument of perigee compete on
time. The polish refits theta(t) as a polyline on a few knots and tilts the plane by two angles, and SLSQP puts the
end exactly on the orbit at the earliest cutoff.

The dynamics are solver.model.rotating_eom.derivs_air (thrust along the pitch attitude, drag and lift on the
Earth-relative velocity), called at the lift-off time so that the plane stays fixed in inertial space, with the
problem's packed atmosphere (physics.atmosphere_fast) and aerodynamic table; staging is the vehicle's phase table.
EnergyModel is what the mode registry (solver.network.modes.mode_of) hands out for such a problem.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..model import rotating
from ..model.constants import NUMBA_OPTS, PAR_OPTS
from ..model.params import (P_LPN_X, P_LPN_Y, P_LPN_Z, P_MU, P_N_PHASES, P_PHASES, P_R0, P_T_LIFT, PH_AE,
                            PH_T_END, PH_TVAC, PH_WIDTH, Tables, pack)
from ..model.physics import (atmosphere_fast, atmosphere_v, cut_at_event, event_at, event_drop, event_time,
                             fast_atmosphere, phase_at, steps_back_over_event)
from ..model.problem import Problem
from ..model.rotating_eom import CTL_THETA, N_DIAG, N_STATE, derivs_air
from ..model.rotating_flight import AttitudeControl, resimulate_rotating, rotating_columns, rotating_figures, \
    trajectory_columns
from ..model.schema import ProblemError, spec
from .layout import NS, S_BETA, S_GAMMA, S_M, S_R, S_T, S_THETA, S_V
from .solution import Solution

DEG = math.pi / 180.0
E_TOL_J_KG = 0.05            # J/kg: an arc has landed on its layer within this (Delta III: 6e-9 of |E_f|, a to 0.15 m)
MAX_STEPS = 2000             # RK4 steps an arc may take
IMPACT_M = -10.0             # m below the pad's radius R0: crashed
DT_LOW_S = 2.0               # s, RK4 step at most below DT_SWITCH_M
DT_HIGH_S = 8.0              # s, above it, where the flight is smooth (the Delta III re-flight ends 0.16 m off)
DT_SWITCH_M = 100e3          # m
ARC_TIME_MIN_S = 1.0         # s, bounds of an arc's estimated duration (it scales the pitch rates)
ARC_TIME_MAX_S = 200.0
#: deg, labels diving steeper are dropped: a powered ascent dips only gently before its insertion (the Delta III
#: optimum's lowest flight-path angle is -1.4 deg, -3.5 deg with the perigee 15 deg further on); at -15 deg a label
#: sinks at a quarter of its speed.
GAMMA_MIN_DEG = -15.0
#: Labels higher than this many times the target's perigee altitude are dropped (never above its apogee): an
#: ascent pays for every metre it climbs before it gains speed, so it inserts low on the orbit, near the perigee
#: when the argument of perigee allows (bins over a layer's own altitude range stay fine where the labels are).
CEILING_PER_PERIGEE = 3.0
THETA0_STEP_DEG = 1.0        # deg between the lift-off attitudes tried (see liftoff_attitudes)
#: A polished end is on the orbit when its residuals (orbit_residuals: h relative to the target's, e's components)
#: are within this: the plane to 1e-6 rad, e and the argument of perigee to about as much.
ORBIT_RESIDUAL_TOL = 1e-6
POLISH_KNOTS = 24            # polyline knots of the polish (sqrt-spaced: denser over the pitch-over), plus the events
POLISH_ITERATIONS = 60       # SLSQP iterations at most
POLISH_FD_STEP = 1e-6        # forward-difference step of the polish's unknowns (rad of theta, deg of plane tilt)
POLISH_RESTORE_EVALUATIONS = 30   # least-squares evaluations onto the orbit, before and (if needed) after SLSQP
POLISH_FIT_STEP_S = 0.5      # s, the network's theta(t) sampled this often for the polyline's least-squares fit
TRAJECTORY_POINTS = 20000    # steps a recorded flight may hold (a flight takes a few hundred)

# Label columns: t, r (3), v (3), m, theta.
L_T, L_R, L_V, L_M, L_TH = 0, 1, 4, 7, 8
N_LABEL = 9
# Arc status
ARC_LANDED, ARC_CRASH, ARC_BURNOUT, ARC_STEPS, ARC_CEILING = 0, 1, 2, 3, 4


# ---------------------------------------------------------------------------------------------
# Inputs

@dataclass(frozen=True)
class Orbit:
    """The target orbit: a (m), e, i, raan (rad), argp (rad; None: free). raan_free: the problem leaves the node
    free; raan is then the node of the plane through the launch site at the target inclination."""
    a: float
    e: float
    i: float
    raan: float
    argp: float | None
    raan_free: bool


def plane_normal_of(i: float, raan: float) -> np.ndarray:
    """Unit normal (angular-momentum direction) of the plane of inclination i and node raan (rad)."""
    return np.array([math.sin(i) * math.sin(raan), -math.sin(i) * math.cos(raan), math.cos(i)])


def perifocal_axes(i: float, raan: float, argp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P, Q, W) of an orbit: the unit vectors to the perigee, 90 deg past it in the plane, and along h."""
    node = np.array([math.cos(raan), math.sin(raan), 0.0])
    w = plane_normal_of(i, raan)
    m = np.cross(w, node)
    return (math.cos(argp) * node + math.sin(argp) * m, -math.sin(argp) * node + math.cos(argp) * m, w)


def flies(problem: Problem) -> bool:
    """Whether the problem asks for the energy network: its target is anywhere on the orbit."""
    return problem.mission.free_insertion


def check(problem: Problem) -> None:
    """ProblemError (one line, naming the field) for a problem the energy network does not fly: it flies the
    3-D model to an elliptic orbit with drag only, maximising the final mass, with no attitude limits."""
    mi, c, o = problem.mission, problem.constraints, problem.options
    why = "for a free insertion (final.insertion = 'free': the energy-layered network)"
    if o.mode != "dynamic":
        raise ProblemError("options.mode", f"'dynamic' {why}", o.mode)
    if problem.model.dynamics != "rotating":
        raise ProblemError("model.dynamics", f"'rotating' {why}, which flies 3-D", problem.model.dynamics)
    if not mi.elliptic or not mi.orbit_e > 0.0:
        raise ProblemError("final.insertion", "'altitude' for a circular target (the energy-layered network flies "
                           "to an elliptic orbit: final.perigee_altitude and final.apogee_altitude, or "
                           "final.semi_major_axis and final.eccentricity)", mi.insertion)
    if problem.model.aero != "drag_only":
        raise ProblemError("aero.model", f"'drag_only' {why}, which flies the thrust direction, not a trimmed "
                           "lift", problem.model.aero)
    # The network limits no angle: it takes a problem whose limits cannot bind (each at its largest value).
    for key, value in (("constraints.alpha_max", c.alpha_max), ("constraints.q_alpha_max", c.q_alpha_max)):
        sp = spec(key)
        if value < sp.hi * sp.scale * (1.0 - 1e-12):
            raise ProblemError(key, f"{sp.hi:g} {sp.unit} (off) {why}, which does not limit the angle of attack",
                               value / sp.scale)
    if c.pitch_rate_max is not None:
        raise ProblemError("constraints.pitch_rate_max", f"off {why}, which does not limit the pitch rate",
                           math.degrees(c.pitch_rate_max))


def target_orbit(problem: Problem) -> Orbit:
    """The problem's target orbit; a free RAAN is the node of the plane through the site at the target inclination
    on the problem's pass (solver.model.rotating's inertial launch azimuth)."""
    mi = problem.mission
    i = rotating.target_inclination(mi)
    raan = mi.raan
    if raan is None:
        az = rotating.inertial_azimuth(i, mi.latitude, mi.orbit_pass == "ascending")
        n = rotating.launch_plane_normal(mi.latitude, mi.longitude, az)   # ECI: ECEF at lift-off
        raan = math.atan2(n[0], -n[1]) % (2.0 * math.pi)
    return Orbit(mi.orbit_a, mi.orbit_e, i, raan, mi.argument_of_perigee, mi.raan is None)


def liftoff_attitudes(problem: Problem, P: np.ndarray, tab: Tables) -> np.ndarray:
    """rad, the lift-off attitudes tried: every THETA0_STEP_DEG from initial.flight_path_angle down to the lowest
    one whose thrust still holds the weight up, asin(W / T) at the pad (flatter ones sink back)."""
    mi, v = problem.mission, problem.vehicle
    _, p0, _, _ = atmosphere_v(mi.h0, tab)
    thrust = P[P_PHASES + PH_TVAC] - P[P_PHASES + PH_AE] * float(p0[0])
    weight = v.liftoff_mass * mi.mu / (mi.R0 + mi.h0) ** 2
    lowest = math.asin(min(1.0, weight / thrust))
    n = max(1, int(math.floor((mi.gamma0 - lowest) / (THETA0_STEP_DEG * DEG))) + 1)
    return mi.gamma0 - THETA0_STEP_DEG * DEG * np.arange(n)


@dataclass
class Setup:
    """A problem packed for the kernels: P (solver.model.params, its launch-plane normal the target's, in ECI),
    the tables, the fast atmosphere, the pad state, the target and the corridor."""
    problem: Problem
    P: np.ndarray
    tab: Tables
    fast: np.ndarray
    t0: float
    y0: np.ndarray
    target: Orbit
    h_max: float             #: m, labels higher are dropped
    h_abort: float           #: m, an arc above this (the target's apogee) fails
    theta0: np.ndarray       #: rad, the lift-off attitudes

    @property
    def mu(self) -> float:
        return float(self.P[P_MU])

    @property
    def radius(self) -> float:
        return float(self.P[P_R0])

    @property
    def tables(self) -> tuple:
        """The kernels' table arguments: the fast atmosphere, then the aero table."""
        t = self.tab
        return self.fast, t.aero_alpha, t.aero_mach, t.aero_cl, t.aero_cd

    @property
    def t_last(self) -> float:
        n = int(self.P[P_N_PHASES])
        return float(self.P[P_PHASES + PH_WIDTH * (n - 1) + PH_T_END])

    @property
    def energy_target(self) -> float:
        return -self.mu / (2.0 * self.target.a)

    @property
    def h_target(self) -> float:
        """m^2/s, the target's specific angular momentum."""
        tg = self.target
        return math.sqrt(self.mu * tg.a * (1.0 - tg.e ** 2))

    @property
    def normal(self) -> np.ndarray:
        return self.P[P_LPN_X:P_LPN_Z + 1].copy()

    def with_normal(self, normal) -> np.ndarray:
        """P flying the plane of unit normal `normal` (ECI)."""
        P = self.P.copy()
        P[P_LPN_X:P_LPN_Z + 1] = normal
        return P


def setup_of(problem: Problem) -> Setup:
    """The problem packed for the energy network (check raises for one it does not fly)."""
    check(problem)
    mi = problem.mission
    P, tab = pack(problem)
    tg = target_orbit(problem)
    P[P_LPN_X:P_LPN_Z + 1] = plane_normal_of(tg.i, tg.raan)
    from ..model.rotating_flight import initial_state
    r_p, r_a = tg.a * (1.0 - tg.e), tg.a * (1.0 + tg.e)
    h_apogee = r_a - mi.R0
    h_max = min(h_apogee, CEILING_PER_PERIGEE * (r_p - mi.R0))
    return Setup(problem, P, tab, fast_atmosphere(tab), float(mi.t0), initial_state(problem), tg, h_max, h_apogee,
                 liftoff_attitudes(problem, P, tab))


# ---------------------------------------------------------------------------------------------
# Flight kernels

@njit(**NUMBA_OPTS)
def _deriv(y, theta, phase, P, fast, aa, am, acl, acd, dy, diag):
    r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    rho, p, a = atmosphere_fast(r - P[P_R0], P, fast)
    # Called at the lift-off time: the launch plane does not turn with the Earth (an inertial plane).
    derivs_air(P[P_T_LIFT], y, theta, CTL_THETA, phase, P, rho, p, a, aa, am, acl, acd, dy, diag)


@njit(**NUMBA_OPTS)
def energy(y, mu):
    """J/kg, v^2/2 - mu/r."""
    r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    return 0.5 * (y[3] * y[3] + y[4] * y[4] + y[5] * y[5]) - mu / r


@njit(**NUMBA_OPTS)
def _energy_rate(y, dy, mu):
    """dE/dt = v . (dv/dt - g): the work of thrust and drag (and of J2, when on)."""
    r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    k = mu / (r * r * r)
    return (y[3] * (dy[3] + k * y[0]) + y[4] * (dy[4] + k * y[1]) + y[5] * (dy[5] + k * y[2]))


@njit(**NUMBA_OPTS)
def _rk4(t, y, th, w, dt, P, fast, aa, am, acl, acd, k1, k2, k3, k4, yt, diag):
    """One RK4 step in place under theta(t + tau) = th + w tau; the phase is the step's midpoint's."""
    ph = phase_at(t + 0.5 * dt, P)
    _deriv(y, th, ph, P, fast, aa, am, acl, acd, k1, diag)
    h2 = 0.5 * dt
    for i in range(N_STATE):
        yt[i] = y[i] + h2 * k1[i]
    _deriv(yt, th + w * h2, ph, P, fast, aa, am, acl, acd, k2, diag)
    for i in range(N_STATE):
        yt[i] = y[i] + h2 * k2[i]
    _deriv(yt, th + w * h2, ph, P, fast, aa, am, acl, acd, k3, diag)
    for i in range(N_STATE):
        yt[i] = y[i] + dt * k3[i]
    _deriv(yt, th + w * dt, ph, P, fast, aa, am, acl, acd, k4, diag)
    s = dt / 6.0
    for i in range(N_STATE):
        y[i] += s * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(**NUMBA_OPTS)
def fly_arc(t0, y0, th0, w, e_next, t_stop, h_abort, P, fast, aa, am, acl, acd, yout):
    """Fly theta = th0 + w (t - t0) from (t0, y0) until E = e_next (Newton steps on E, at most DT_LOW_S /
    DT_HIGH_S long, cut at the staging events, whose inert mass is dropped; a step back over an event keeps the
    overshot point). t_stop: the arc fails past it (the last burnout); h_abort (m): and above it.
    Returns (status, t, steps)."""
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
        if r - R > h_abort:
            return ARC_CEILING, t, n
        ph = phase_at(t + 1e-9, P)
        _deriv(yout, th0 + w * (t - t0), ph, P, fast, aa, am, acl, acd, dy, diag)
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
        _rk4(t, yout, th0 + w * (t - t0), w, t_new - t, P, fast, aa, am, acl, acd, k1, k2, k3, k4, yt, diag)
        t = t_new
        if ev >= 0:
            yout[6] -= event_drop(ev, P)
    return ARC_STEPS, t, MAX_STEPS


@njit(**PAR_OPTS)
def layer_arcs(labels, dtheta, e_next, t_stop, h_abort, P, fast, aa, am, acl, acd, out, rate, status, steps):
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
        _deriv(y0, labels[i, L_TH], phase_at(labels[i, L_T] + 1e-9, P), P, fast, aa, am, acl, acd, dy, diag)
        ed = _energy_rate(y0, dy, mu)
        de = e_next - energy(y0, mu)
        dt_est = de / ed if ed > 0.0 else ARC_TIME_MAX_S
        dt_est = min(max(dt_est, ARC_TIME_MIN_S), ARC_TIME_MAX_S)
        w = dtheta[c] / dt_est
        st, t, ns = fly_arc(labels[i, L_T], y0, labels[i, L_TH], w, e_next, t_stop, h_abort, P, fast, aa, am, acl,
                            acd, y)
        status[j] = st
        steps[j] = ns
        rate[j] = w
        out[j, L_T] = t
        out[j, 1:8] = y
        out[j, L_TH] = labels[i, L_TH] + w * (t - labels[i, L_T])


@njit(**NUMBA_OPTS)
def fly_program(knot_t, knot_th, y0, e_end, t_stop, P, fast, aa, am, acl, acd, rec):
    """Fly theta(t) linear between the knots (the last slope held beyond them) from (knot_t[0], y0) until
    E = e_end, steps cut at the knots and the events. rec (N, 9): t, y, theta per step (or shape (0, 9)).
    Returns (status, t, y_end, steps)."""
    k1, k2, k3, k4 = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE)
    yt = np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    dy = np.empty(N_STATE)
    y = y0.copy()
    mu, R = P[P_MU], P[P_R0]
    nk = knot_t.shape[0]
    t = knot_t[0]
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
        _deriv(y, th, ph, P, fast, aa, am, acl, acd, dy, diag)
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
            _rk4(t, y, th, w, t_new - t, P, fast, aa, am, acl, acd, k1, k2, k3, k4, yt, diag)
            t = t_new
            if ev >= 0:
                y[6] -= event_drop(ev, P)
            continue
        else:
            # A Newton step back after an overshoot flies the current segment's line (the end lies within
            # a fraction of a step of its knot); never back over an event: the overshot point stays.
            if steps_back_over_event(t, dt, P):
                return ARC_LANDED, t, y, n
        _rk4(t, y, th, w, dt, P, fast, aa, am, acl, acd, k1, k2, k3, k4, yt, diag)
        t += dt
    return ARC_STEPS, t, y, 20 * MAX_STEPS


# Serial on purpose: a batch is the polish's ~30 flights, some 10 ms of work, and on busy cores a parallel region's
# barrier cost more than a second thread gained (the Delta III polish on 2 shared cores: 3.2-3.6 s on 2 threads,
# 1.5-1.8 s on 1; docs/MODES.md).
@njit(**NUMBA_OPTS)
def program_ends(knot_t, knot_th, normals, y0, e_end, t_stop, P, fast, aa, am, acl, acd, out):
    """fly_program for each row of knot_th (m, nk) in the plane of normals[row]: out (m, 9) = status, t, y_end."""
    rec = np.zeros((0, 9))
    for k in range(knot_th.shape[0]):
        Pk = P.copy()
        Pk[P_LPN_X], Pk[P_LPN_Y], Pk[P_LPN_Z] = normals[k, 0], normals[k, 1], normals[k, 2]
        st, t, y, _ = fly_program(knot_t, knot_th[k], y0, e_end, t_stop, Pk, fast, aa, am, acl, acd, rec)
        out[k, 0] = st
        out[k, 1] = t
        out[k, 2:9] = y


# ---------------------------------------------------------------------------------------------
# Orbits

def _wrap(x):
    return (np.asarray(x, float) + math.pi) % (2.0 * math.pi) - math.pi


def element_errors(s: Setup, r, v) -> dict:
    """Reached minus target of ECI states r, v ((3,) or (n, 3)): a (m), e, i, raan, argp (rad, wrapped); raan
    (argp) is 0 where the problem leaves it free."""
    el = rotating.orbit_elements(r, v, s.mu)
    tg = s.target
    zero = np.zeros_like(np.asarray(el["e"], float))
    return dict(a=el["a"] - tg.a, e=el["e"] - tg.e, i=el["inclination"] - tg.i,
                raan=zero if tg.raan_free else _wrap(el["raan"] - tg.raan),
                argp=zero if tg.argp is None else _wrap(el["arg_perigee"] - tg.argp))


def orbit_residuals(s: Setup, r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, k) smooth end conditions of ECI states r, v (n, 3), zero on the target orbit (a is met by the energy):
    the angular momentum h against the target's, h_t W (3, relative), or with a free node |h| and h_z (2); with
    the argument of perigee, the eccentricity vector's component along the perigee's normal Q (of the target's
    plane, or of the state's own node when that is free)."""
    tg, mu, h_t = s.target, s.mu, s.h_target
    h = np.cross(r, v)
    ev = np.cross(v, h) / mu - r / np.linalg.norm(r, axis=1)[:, None]
    if not tg.raan_free:
        _, Q, W = perifocal_axes(tg.i, tg.raan, 0.0 if tg.argp is None else tg.argp)
        cols = [(h - h_t * W) / h_t]
    else:
        hn = np.linalg.norm(h, axis=1)
        cols = [((hn - h_t) / h_t)[:, None], ((h[:, 2] - h_t * math.cos(tg.i)) / h_t)[:, None]]
        node = np.column_stack([-h[:, 1], h[:, 0], np.zeros(len(h))])
        node /= np.linalg.norm(node, axis=1)[:, None]
        m = np.cross(h / hn[:, None], node)
        Q = None if tg.argp is None else -math.sin(tg.argp) * node + math.cos(tg.argp) * m
    if tg.argp is not None:
        cols.append(np.sum(ev * Q, axis=-1).reshape(-1, 1))
    return np.hstack(cols)


def on_orbit(s: Setup, r, v) -> bool:
    """Whether an ECI state (r m, v m/s) is on the target orbit as an optimal answer's end is: its energy within
    E_TOL_J_KG of the target's (where a flight lands) and its orbit_residuals within ORBIT_RESIDUAL_TOL. The
    polish's success, and any other method's end held to the same test (solver.compare), read it."""
    r, v = np.asarray(r, float).reshape(1, 3), np.asarray(v, float).reshape(1, 3)
    de = energy(np.concatenate([r[0], v[0]]), s.mu) - s.energy_target
    return bool(abs(de) <= E_TOL_J_KG and np.max(np.abs(orbit_residuals(s, r, v))) <= ORBIT_RESIDUAL_TOL)


# ---------------------------------------------------------------------------------------------
# The sweep

@dataclass(frozen=True)
class Grid:
    """The network's settings (measured on the Delta III: docs/MODES.md)."""
    layers: int = 40               #: energy layers above the pad
    gamma_bins: int = 48           #: flight-path-angle bins a layer (over the layer's own range)
    alt_bins: int = 48             #: altitude bins a layer
    theta_bins: int = 1            #: pitch-attitude bins a layer (1: labels of other attitudes compete)
    max_labels: int = 400          #: a layer keeps at most this many (the bins widen 1.5x until they fit)
    #: deg, the attitude turn of each control over an arc (cubic in [-1, 1]: fine near 0)
    dtheta_deg: tuple = tuple(float(8.0 * np.sign(u) * abs(u) ** 3) for u in np.linspace(-1, 1, 13))
    spacing: float = 2.0           #: E_j - E_pad grows as (j / n) ** spacing
    e_tol: float = 0.002           #: a top label is a goal candidate within this of e ...
    argp_tol_deg: float = 0.5      #: ... and this of the argument of perigee (deg)


GRID = Grid()
BIN_WIDEN = 1.5                    # a crowded layer's bins widen by this factor at a time


def energy_layers(s: Setup, n: int, spacing: float = 2.0) -> np.ndarray:
    """E_1..E_n from the pad's energy to the target's, E_j - E_pad in proportion to (j / n) ** spacing (2: uniform
    in sqrt(E - E_pad), about in speed gained)."""
    e0 = energy(s.y0, s.mu)
    q = np.linspace(0.0, 1.0, n + 1)[1:]
    return e0 + (s.energy_target - e0) * q ** spacing


def _gamma_h(s: Setup, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(inertial flight-path angle rad, altitude m) of label rows."""
    r, v = labels[:, L_R:L_R + 3], labels[:, L_V:L_V + 3]
    rn = np.linalg.norm(r, axis=1)
    gam = np.arcsin(np.clip(np.einsum("ij,ij->i", r, v) / (rn * np.linalg.norm(v, axis=1)), -1.0, 1.0))
    return gam, rn - s.radius


def _bin_keep(s: Setup, labels: np.ndarray, g: Grid) -> np.ndarray:
    """Indices of the earliest label of each (flight-path angle, altitude[, theta]) bin over the layer's own
    ranges, after dropping labels outside the corridor (gamma below GAMMA_MIN_DEG, above the ceiling). Past
    max_labels the bins widen by BIN_WIDEN at a time until the winners fit (coverage kept, not the earliest alone)."""
    gam, h = _gamma_h(s, labels)
    inside = np.flatnonzero((gam >= GAMMA_MIN_DEG * DEG) & (h <= s.h_max))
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
        bg, bh = max(1, int(bg / BIN_WIDEN)), max(1, int(bh / BIN_WIDEN))


def label_rows(s: Setup, labels: np.ndarray) -> np.ndarray:
    """Label rows in the shared state layout (solver.network.layout): t, inertial V and gamma, m, r, the range
    angle beta in the launch plane from the pad, theta (for on_layer callbacks and the Solution's field)."""
    rows = np.zeros((labels.shape[0], NS))
    gam, h = _gamma_h(s, labels)
    r = labels[:, L_R:L_R + 3]
    u0 = s.y0[:3] / np.linalg.norm(s.y0[:3])
    d0 = np.cross(s.normal, u0)
    d0 /= np.linalg.norm(d0)
    rows[:, S_T], rows[:, S_M], rows[:, S_THETA] = labels[:, L_T], labels[:, L_M], labels[:, L_TH]
    rows[:, S_V] = np.linalg.norm(labels[:, L_V:L_V + 3], axis=1)
    rows[:, S_GAMMA], rows[:, S_R] = gam, h + s.radius
    rows[:, S_BETA] = np.arctan2(r @ d0, r @ u0)
    return rows


@dataclass
class SweepResult:
    layers: np.ndarray      #: J/kg, the energy of each layer above the pad
    labels: list            #: per layer from the pad's: (n, N_LABEL)
    parent: list            #: per layer: the parent's index in the layer below
    rate: list              #: per layer: the pitch rate flown into each label (rad/s)
    arcs: int
    landed: int
    wall_s: float
    cancelled: bool = False

    @property
    def complete(self) -> bool:
        """Whether labels reached the top layer."""
        return len(self.labels) - 1 == self.layers.size and self.labels[-1].shape[0] > 0


def _emit(on_layer, s: Setup, j: int, lab: np.ndarray) -> None:
    from .sweep import _arity
    p = lab[:, L_T].copy()
    reached = np.ones(p.size, bool)
    if _arity(on_layer) >= 4:
        on_layer(j, p, reached, label_rows(s, lab))
    else:
        on_layer(j, p, reached)


def sweep(s: Setup, g: Grid = GRID, on_layer=None, cancel=None) -> SweepResult:
    """The forward label-setting sweep over the energy layers. on_layer(j, p_j, reached_j[, state_j]) runs after
    each layer (p: the labels' times); cancel (a threading.Event) is checked between layers."""
    t_start = time.perf_counter()
    E = energy_layers(s, g.layers, g.spacing)
    dth = np.array(g.dtheta_deg) * DEG
    lab = np.zeros((s.theta0.size, N_LABEL))
    lab[:, L_T] = s.t0
    lab[:, 1:8] = s.y0
    lab[:, L_TH] = s.theta0
    labels, parents, rts = [lab], [np.full(s.theta0.size, -1)], [np.zeros(s.theta0.size)]
    if on_layer is not None:
        _emit(on_layer, s, 0, lab)
    arcs = landed = 0
    cancelled = False
    for j, e_next in enumerate(E):
        if cancel is not None and cancel.is_set():
            cancelled = True
            break
        n, k = lab.shape[0], dth.size
        out = np.empty((n * k, N_LABEL))
        rate = np.empty(n * k)
        status = np.empty(n * k, np.int64)
        steps = np.empty(n * k, np.int64)
        layer_arcs(lab, dth, e_next, s.t_last, s.h_abort, s.P, *s.tables, out, rate, status, steps)
        arcs += n * k
        ok = np.flatnonzero(status == ARC_LANDED)
        landed += ok.size
        if ok.size == 0:
            break
        cand = out[ok]
        keep = _bin_keep(s, cand, g) if j < g.layers - 1 else np.arange(ok.size)
        if keep.size == 0:
            break
        lab = cand[keep]
        src = ok[keep]
        labels.append(lab)
        parents.append(src // k)
        rts.append(rate[src])
        if on_layer is not None:
            _emit(on_layer, s, j + 1, lab)
    return SweepResult(E, labels, parents, rts, arcs, landed, time.perf_counter() - t_start, cancelled)


def backtrack(res: SweepResult, j_top: int, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(knot times, attitudes, label index per layer) of the path to label i of layer j_top: theta at every
    arc's start and at the end."""
    ts, ths, ids = [], [], []
    for j in range(j_top, 0, -1):
        lab = res.labels[j][i]
        ts.append(lab[L_T])
        ths.append(lab[L_TH])
        ids.append(i)
        i = res.parent[j][i]
    ts.append(res.labels[0][i][L_T])
    ths.append(res.labels[0][i][L_TH])
    ids.append(i)
    return np.array(ts[::-1]), np.array(ths[::-1]), np.array(ids[::-1], np.int64)


def select_goal(res: SweepResult, s: Setup, g: Grid = GRID) -> tuple[int, dict, int]:
    """(index, element errors, candidates) of the earliest top-layer label within the e and argp tolerances
    (else the closest in tolerance units)."""
    top = res.labels[-1]
    err = element_errors(s, top[:, L_R:L_R + 3], top[:, L_V:L_V + 3])
    scaled = np.column_stack([np.abs(err["e"]) / g.e_tol, np.abs(err["argp"]) / (g.argp_tol_deg * DEG)])
    ok = np.flatnonzero(np.all(scaled <= 1.0, axis=1))
    i = int(ok[np.argmin(top[ok, L_T])]) if ok.size else int(np.argmin(np.max(scaled, axis=1)))
    return i, {k: float(v[i]) for k, v in err.items()}, int(ok.size)


# ---------------------------------------------------------------------------------------------
# Flights of a pitch program

def program_flight(s: Setup, kt, kth, normal=None, e_end: float | None = None, record: bool = False):
    """(status, t_end, y_end, rec) of theta(t) through the knots (kt, kth) in the plane of `normal` (default the
    target's) from the pad to the energy e_end (default the target's); rec: the steps' (t, y, theta) rows when
    record, else empty."""
    P = s.P if normal is None else s.with_normal(normal)
    rec = np.zeros((TRAJECTORY_POINTS if record else 0, 9))
    st, t, y, n = fly_program(np.ascontiguousarray(kt, dtype=float), np.ascontiguousarray(kth, dtype=float), s.y0,
                              s.energy_target if e_end is None else float(e_end), s.t_last, P, *s.tables, rec)
    return int(st), float(t), y.copy(), rec[:min(n + 1, rec.shape[0])]


def _monotonic(rec: np.ndarray) -> np.ndarray:
    """A recorded flight's rows without the Newton overshoot before its end (the last step may go back in time
    along the same line): strictly increasing times."""
    t_end = rec[-1, 0]
    keep = np.flatnonzero(rec[:-1, 0] < t_end)
    keep = keep[np.concatenate([[True], np.diff(rec[keep, 0]) > 0])] if keep.size else keep
    return rec[np.concatenate([keep, [rec.shape[0] - 1]])]


# ---------------------------------------------------------------------------------------------
# The polish

@dataclass
class PolishResult:
    knots_t: np.ndarray
    knots_th: np.ndarray
    normal: np.ndarray
    t_f: float
    y_f: np.ndarray
    success: bool            #: the end is on the orbit (ORBIT_RESIDUAL_TOL)
    flights: int
    iterations: int
    wall_s: float
    message: str
    residual: float          #: the end's largest orbit residual


def polish_knots(s: Setup, t0: float, T: float, knots: int) -> np.ndarray:
    """Knot times over [t0, T], `knots` of them evenly in sqrt(t - t0) (denser over the pitch-over), with the
    staging events added (the thrust acceleration jumps there, so may theta's slope)."""
    q = np.linspace(0.0, 1.0, knots)
    ev = [x for x in _event_times(s) if t0 < x < T]
    return np.union1d(t0 + (T - t0) * q * q, ev)


def _event_times(s: Setup) -> list:
    n = int(s.P[P_N_PHASES])
    return [float(s.P[P_PHASES + PH_WIDTH * k + PH_T_END]) for k in range(n)]


def polish(s: Setup, kt, kth, knots: int = POLISH_KNOTS, iterations: int = POLISH_ITERATIONS,
           fd_step: float = POLISH_FD_STEP) -> PolishResult:
    """theta(t) linear between the polish knots (polish_knots), started from the least-squares fit of the
    network's theta there (the arc-to-arc zig-zag is dropped), and the plane's (i, raan) shifted by (d_i, d_raan)
    deg: a least squares restores the end conditions (orbit_residuals) first, then SLSQP minimises the time E
    reaches the target's subject to them (a is exact from the energy): the latest cutoff's mass is the largest."""
    from scipy.optimize import least_squares, minimize
    t_start = time.perf_counter()
    tg = s.target
    grid_t = np.ascontiguousarray(polish_knots(s, float(kt[0]), float(kt[-1]), knots))
    ts = np.linspace(kt[0], kt[-1], int((kt[-1] - kt[0]) / POLISH_FIT_STEP_S) + 1)
    A = np.column_stack([np.interp(ts, grid_t, np.eye(grid_t.size)[k]) for k in range(grid_t.size)])
    base = np.linalg.lstsq(A, np.interp(ts, kt, kth), rcond=None)[0]
    nk = grid_t.size
    flights = [0]
    cache = {}
    bad = (1e4, np.full(orbit_residuals(s, s.y0[None, :3], s.y0[None, 3:6]).shape[1], 10.0))

    def normals(X):
        inc, node = tg.i + X[:, nk] * DEG, tg.raan + X[:, nk + 1] * DEG
        return np.column_stack([np.sin(inc) * np.sin(node), -np.sin(inc) * np.cos(node), np.cos(inc)])

    def fly_many(X):
        """Fly the rows of X not yet flown, in one parallel kernel call, into the cache."""
        new = [x for x in X if x.tobytes() not in cache]
        if not new:
            return
        Xn = np.array(new)
        TH = np.ascontiguousarray(base[None, :] + Xn[:, :nk])
        out = np.empty((len(new), 9))
        program_ends(grid_t, TH, normals(Xn), s.y0, s.energy_target, s.t_last, s.P, *s.tables, out)
        flights[0] += len(new)
        g_all = orbit_residuals(s, out[:, 2:5], out[:, 5:8])
        for x, row, gk in zip(new, out, g_all):
            # a flight that never reaches E_f: a flat, bad value (the start is a network path that does)
            cache[x.tobytes()] = (row[1], gk) if row[0] == ARC_LANDED else bad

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
    jac = lambda x: num_grad(con, x)
    x0 = np.zeros(nk + 2)
    # Restore the end conditions first (a least squares on them alone), then minimise the time on them.
    ls = least_squares(con, x0, jac=jac, method="trf", max_nfev=POLISH_RESTORE_EVALUATIONS, xtol=1e-12, ftol=1e-12)
    r = minimize(obj, ls.x, jac=lambda x: num_grad(obj, x).ravel(), method="SLSQP",
                 constraints=[dict(type="eq", fun=con, jac=jac)], options=dict(maxiter=iterations, ftol=1e-10))
    x = r.x
    if np.max(np.abs(con(x))) > 100.0 * ORBIT_RESIDUAL_TOL:
        x = least_squares(con, x, jac=jac, method="trf", max_nfev=POLISH_RESTORE_EVALUATIONS, xtol=1e-12,
                          ftol=1e-12).x
    th = base + x[:nk]
    n = normals(x[None, :])[0]
    st, t, y, _ = program_flight(s, grid_t, th, n)
    res = float(np.max(np.abs(orbit_residuals(s, y[None, :3], y[None, 3:6])))) if st == ARC_LANDED else math.inf
    return PolishResult(grid_t, th, n, t, y, st == ARC_LANDED and on_orbit(s, y[:3], y[3:6]), flights[0],
                        int(r.nit), time.perf_counter() - t_start, str(r.message), res)


# ---------------------------------------------------------------------------------------------
# Trajectory, figures, re-simulation

def trajectory(s: Setup, kt, kth, normal, e_end: float | None = None) -> tuple[dict, dict]:
    """(the reported trajectory columns, rotating_columns' output) of a program flown from the pad to e_end:
    those of the rotating network (solver.model.rotating_flight.trajectory_columns: V and gamma inertial, the
    ground track, the ECI state), alpha_cmd the flown alpha (the attitude is the control)."""
    st, t, y, rec = program_flight(s, kt, kth, normal, e_end, record=True)
    rec = _monotonic(rec)
    P = s.with_normal(normal)
    c = rotating_columns(s.problem, rec[:, 0], rec[:, 1:8], AttitudeControl(rec[:, 0], rec[:, 8]), P, s.tab,
                         inertial_plane=True)
    c["elements"] = rotating.orbit_elements(c["r"][-1], c["v"][-1], s.mu)
    traj = trajectory_columns(c)
    traj["alpha_cmd"] = traj["alpha"]
    return traj, c


def figures(s: Setup, c: dict, normal) -> dict:
    """The rotating network's summary keys (solver.model.rotating_flight.rotating_figures: times, final mass,
    the last stage's propellant margin, inclination, node, perigee / apogee, max q ...) and the orbit's elements
    against the target's. The launch azimuths are the flown plane's at the pad: inertial, and relative to the
    ground for the end's speed (rotating.relative_azimuth); no speed or flight-path target (free insertion)."""
    mi, tg = s.problem.mission, s.target
    f = rotating_figures(s.problem, c, s.with_normal(normal))
    f.pop("dV_rel", None)
    el = c["elements"]
    up = s.y0[:3] / np.linalg.norm(s.y0[:3])
    d = np.cross(normal, up)
    az_i = float(rotating.azimuth_of(d, up)) % (2.0 * math.pi)
    err = element_errors(s, c["r"][-1], c["v"][-1])
    deg = math.degrees
    f.update(inertial_azimuth_deg=deg(az_i),
             launch_azimuth_deg=deg(rotating.relative_azimuth(az_i, f["final_V_inertial_m_s"],
                                                              rotating.site_speed(mi))),
             final_semi_major_axis_m=float(el["a"]), final_eccentricity=float(el["e"]),
             final_argument_of_perigee_deg=deg(float(el["arg_perigee"])),
             target_semi_major_axis_m=tg.a, target_eccentricity=tg.e, target_raan_deg=deg(tg.raan),
             target_argument_of_perigee_deg=deg(tg.argp) if tg.argp is not None else math.nan,
             raan_free=tg.raan_free, semi_major_axis_error_m=float(err["a"]), eccentricity_error=float(err["e"]),
             raan_error_deg=math.nan if tg.raan_free else deg(float(err["raan"])),
             argument_of_perigee_error_deg=math.nan if tg.argp is None else deg(float(err["argp"])),
             final_gamma_deg=deg(float(c["gamma_inertial"][-1])), final_V_m_s=float(c["V_inertial"][-1]),
             downrange_m=float(c["downrange"][-1]), plane_normal=[float(x) for x in normal])
    return f


def resimulate(s: Setup, traj: dict, normal) -> dict:
    """The trajectory re-flown by solve_ivp (solver.model.rotating_flight.resimulate_rotating on the inertial plane
    of `normal`): the divergence at its points and at its end (final_dr_m, final_dv_m_s)."""
    return resimulate_rotating(s.problem, traj, s.with_normal(normal), s.tab, inertial_plane=True)


# ---------------------------------------------------------------------------------------------
# The solve

def _field(res: SweepResult, s: Setup):
    """The Solution's label field: times p[j, i] (inf where no label), parents, (r, beta) positions."""
    n = len(res.labels)
    width = max(lab.shape[0] for lab in res.labels)
    p = np.full((n, width), np.inf)
    parent = np.full((n, width), -1, np.int64)
    pos = np.full((n, width, 2), np.nan)
    for j, lab in enumerate(res.labels):
        rows = label_rows(s, lab)
        p[j, :lab.shape[0]] = lab[:, L_T]
        parent[j, :lab.shape[0]] = res.parent[j]
        pos[j, :lab.shape[0], 0], pos[j, :lab.shape[0], 1] = rows[:, S_R], rows[:, S_BETA]
    return p, parent, pos


def solve(problem: Problem, on_layer=None, cancel=None, grid: Grid = GRID, warm: Solution | None = None) -> Solution:
    """The energy network's answer to `problem`: the sweep, the goal, its path polished onto the orbit, the
    trajectory and its solve_ivp re-flight. Never raises for an unreachable orbit: the status says what happened
    ("optimal": on the orbit; "tolerance_not_met": a top label, but the polish did not put it on the orbit;
    "infeasible": no label reached the top layer; "cancelled"). warm: an optimal Solution of a neighbouring problem
    (another upper mass) whose attitude history the polish starts from instead of a sweep's path."""
    if warm is not None:
        return _solve_warm(problem, warm)
    t_start = time.perf_counter()
    s = setup_of(problem)
    res = sweep(s, grid, on_layer, cancel)
    t_sweep = time.perf_counter() - t_start
    pol = None
    info: dict = {}
    if res.cancelled or not res.complete:
        j = len(res.labels) - 1
        i = int(np.argmin(res.labels[j][:, L_T]))
        kt, kth, ids = backtrack(res, j, i)
        status = "cancelled" if res.cancelled else "infeasible"
        msg = (f"cancelled after layer {j} of {grid.layers}" if res.cancelled else
               f"no label reached the top energy layer (a = {s.target.a / 1e3:.1f} km); the highest reached: "
               f"layer {j} of {grid.layers}")
        e_end = res.layers[j - 1] if j > 0 else energy(s.y0, s.mu)
        normal = s.normal
        kn, thn = kt, kth
    else:
        j = len(res.labels) - 1
        i, err0, n_cand = select_goal(res, s, grid)
        kt, kth, ids = backtrack(res, j, i)
        m_network = float(res.labels[j][i, L_M])
        pol = polish(s, kt, kth, POLISH_KNOTS)
        e_end = None
        status, normal, kn, thn, msg = _outcome(
            s, kt, kth, pol, f"on the orbit: the network's path ({n_cand} top labels within the e and argp "
            f"tolerances) polished onto it, {pol.y_f[6] - m_network:+.1f} kg",
            "the polish did not put the network's path on the orbit")
        if not pol.success:
            msg += "; the network's path is reported"
        info = dict(gain_kg=float(pol.y_f[6] - m_network), path_flights=pol.flights, iterations=pol.iterations,
                    knots=int(pol.knots_t.size), wall_s=pol.wall_s, message=pol.message, residual=pol.residual,
                    network_final_mass_kg=m_network,
                    network_errors={k: (math.degrees(v) if k in ("i", "raan", "argp") else v)
                                    for k, v in err0.items()}, candidates=n_cand)
    traj, cols = trajectory(s, kn, thn, normal, e_end)
    summary = figures(s, cols, normal)
    t_polish = pol.wall_s if pol is not None else 0.0
    resim = resimulate(s, traj, normal) if problem.options.resimulate else {"status": "off"}
    labels, parent, pos = _field(res, s)
    t_total = time.perf_counter() - t_start
    summary.update(mode=problem.options.mode, network="energy layers", solve_time_s=t_sweep, polish_time_s=t_polish,
                   total_time_s=t_total, arcs_evaluated=res.arcs, arcs_feasible=res.landed,
                   arcs_per_s=res.arcs / res.wall_s if res.wall_s > 0 else math.nan,
                   labels_reached=int(np.isfinite(labels).sum()), layers_done=len(res.labels), goal_layer=j,
                   goal_label=int(ids[-1]), counters=dict(evaluated=res.arcs, feasible=res.landed),
                   polished=pol is not None and pol.success, polish=info)
    return Solution(problem=problem, status=status, message=msg, trajectory=traj, summary=summary, resim=resim,
                    labels=labels, parent=parent, positions=pos, path=ids)


def _outcome(s: Setup, kt, kth, pol: PolishResult, on_orbit: str, missed: str):
    """(status, plane normal, knot times, knot attitudes, message) of a polish: its program when it reached the
    orbit, else the program it started from, with the residual it stopped at."""
    if pol.success:
        return "optimal", pol.normal, pol.knots_t, pol.knots_th, on_orbit
    return ("tolerance_not_met", s.normal, kt, kth,
            f"{missed} (largest residual {pol.residual:.2g}; {pol.message})")


def _solve_warm(problem: Problem, warm: Solution) -> Solution:
    """The polish from a neighbouring problem's flown attitude (solve's warm start): a search over the upper mass
    moves its answer a little at a time, and near the largest upper mass the sweep's unpolished path no longer
    reaches the orbit while the polished one still does."""
    t_start = time.perf_counter()
    s = setup_of(problem)
    tr = warm.trajectory
    kt, kth = np.asarray(tr["t"], float), np.asarray(tr["theta"], float)
    pol = polish(s, kt, kth, POLISH_KNOTS)
    status, normal, kn, thn, msg = _outcome(
        s, kt, kth, pol, f"on the orbit: polished from a neighbouring problem's flight (upper mass "
        f"{warm.problem.vehicle.upper_mass:.1f} kg)", "the polish from a neighbouring problem's flight did not "
        "reach the orbit")
    traj, cols = trajectory(s, kn, thn, normal)
    summary = figures(s, cols, normal)
    resim = resimulate(s, traj, normal) if problem.options.resimulate else {"status": "off"}
    summary.update(mode=problem.options.mode, network="energy layers (warm start)", solve_time_s=0.0,
                   polish_time_s=pol.wall_s, total_time_s=time.perf_counter() - t_start, arcs_evaluated=0,
                   arcs_feasible=0, arcs_per_s=math.nan, labels_reached=0, layers_done=0,
                   polished=pol.success, polish=dict(path_flights=pol.flights, iterations=pol.iterations,
                                                     residual=pol.residual, message=pol.message, warm=True))
    return Solution(problem=problem, status=status, message=msg, trajectory=traj, summary=summary, resim=resim)


# ---------------------------------------------------------------------------------------------
# The registry's view

class EnergyModel:
    """The energy network as the mode registry hands it out (solver.network.modes.mode_of, for a rotating problem
    whose insertion is free): what the budget, the CLI and the GUI ask before a solve (the ArcModel class
    interface), and the solve itself (solver.network.solve.solve calls it)."""
    name = "dynamic"               #: the options.mode it answers for (mode_of picks it by the target)
    network = "energy-layered"     #: names it in messages
    title = "energy-layered network: 3-D ascents to an elliptic orbit, the insertion anywhere on it"
    settings = "dynamic"
    dynamics = ("rotating",)
    aero_models = ("drag_only",)
    flown = "attitude"
    diagnosable = False
    interactive: dict = {}
    own_solve = True               #: solve.solve hands the whole solve to it (its own sweep, polish and plane)
    position_columns = (S_R, S_BETA)
    size_fields: tuple = ()        #: its grid is Grid's, not the problem's
    explorable = False             #: the explorer does not show it yet
    recordable = False             #: nor does the Rerun recording
    #: paper-mode arcs (solver.network.budget's unit) an arc costs: about ARC_STEPS RK4 steps of the 3-D model
    #: (40 paper arcs a step, RotatingModel.step_work); the Delta III's sweep takes 9.2 steps an arc
    ARC_STEPS = 10
    STEP_WORK = 40.0
    #: flights the polish makes at most: each least squares and SLSQP iteration differences every unknown
    POLISH_FLIGHT_ITERATIONS = 2 * POLISH_RESTORE_EVALUATIONS + 2 * POLISH_ITERATIONS
    FLIGHT_STEPS = 250             # RK4 steps of a whole flight, about (the Delta III's 214)

    def __init__(self, problem: Problem):
        self.problem = problem
        self.setup = setup_of(problem)
        self.P, self.tab = self.setup.P, self.setup.tab
        self.n_layers = self.layers(problem)

    check = staticmethod(check)

    @classmethod
    def layers(cls, problem: Problem) -> int:
        """Layers of the network, the pad's included."""
        return GRID.layers + 1

    @classmethod
    def layer_radii(cls, problem: Problem) -> np.ndarray:
        """None are altitudes: an energy layer has labels at any radius."""
        return np.empty(0)

    @classmethod
    def grid_nodes(cls, problem: Problem):
        return None

    @classmethod
    def range_extent(cls, problem: Problem):
        return None

    @classmethod
    def estimate_arcs(cls, problem: Problem) -> int:
        n_theta0 = int(math.ceil(0.5 * math.pi / (THETA0_STEP_DEG * DEG))) + 1
        return len(GRID.dtheta_deg) * (n_theta0 + GRID.layers * GRID.max_labels)

    @classmethod
    def arc_work(cls, problem: Problem) -> float:
        return cls.ARC_STEPS * cls.STEP_WORK

    @classmethod
    def kept_labels(cls, problem: Problem) -> int:
        return cls.layers(problem) * GRID.max_labels

    @classmethod
    def refine_arcs(cls, problem: Problem) -> int:
        return 0

    @classmethod
    def polish_arcs(cls, problem: Problem) -> int:
        unknowns = POLISH_KNOTS + len(problem.vehicle.phases) + 2
        return cls.POLISH_FLIGHT_ITERATIONS * (unknowns + 1) * cls.FLIGHT_STEPS // cls.ARC_STEPS

    @classmethod
    def layer_arcs(cls, problem: Problem) -> int:
        return GRID.max_labels * len(GRID.dtheta_deg)

    @classmethod
    def refines(cls, problem: Problem) -> bool:
        return False

    @classmethod
    def polishes(cls, problem: Problem) -> bool:
        return True

    @classmethod
    def grid_text(cls, problem: Problem) -> str:
        return f"{GRID.layers} energy layers x {GRID.max_labels} labels, {len(GRID.dtheta_deg)} controls"

    @classmethod
    def describe(cls, problem: Problem) -> str:
        mi = problem.mission
        return (f"dynamic mode, energy-layered network ({cls.grid_text(problem)}) to a = {mi.orbit_a / 1e3:.1f} km, "
                f"e = {mi.orbit_e:.4f}, the insertion free")

    def set_plane(self, normal) -> None:
        """Fly the plane of unit normal `normal` (ECI), e.g. the one a Solution's polish ended on."""
        self.setup.P[P_LPN_X:P_LPN_Z + 1] = np.asarray(normal, float)

    def resimulate(self, traj: dict) -> dict:
        return resimulate(self.setup, traj, self.setup.normal)

    def solve(self, on_layer=None, cancel=None) -> Solution:
        return solve(self.problem, on_layer, cancel)
