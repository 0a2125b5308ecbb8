"""Direct collocation (CasADi + IPOPT) on the rotating-Earth 3-DOF model (docs/MODEL.md section 12): the
reference optimum the rotating network is measured against.

The same transcription as the planar baseline (solver.baselines.collocation, "attitude" formulation): two
phases split at staging (stage 1 over [t0, t1], its inert mass dropped at t1, stage 2 over [t1, t_f]),
Legendre-Gauss-Radau collocation of degree 3 on each interval, the pitch attitude theta a state and its rate
the control (constant on an interval, |rate| <= constraints.pitch_rate_max, unbounded when None), q*alpha
continuation on smooth B-spline aero, then a polish on the exact bilinear tables; minimum t_f (= maximum
last-stage propellant left). What is the rotating model's (solver.model.rotating_eom):
- the states are the ECI position r (3) and velocity v (3), the mass and theta: inverse-square gravity (+ J2
  with model.j2), the aerodynamics on v_rel = v - omega_E z x r with the atmosphere turning with the Earth,
  the thrust with back-pressure along the body axis b = sin(theta) u + cos(theta) e in the Earth-fixed launch
  plane (e = n x u / |n x u|, n the plane's normal turned into ECI at time t);
- the limits bind the total angle of attack alpha_t (between b and v_rel) as the network's kernels do:
  alpha_t <= alpha_max and q alpha_t <= (q alpha)_max at every collocation point; theta <= 90 deg (the
  network's cap: never past the local vertical); the attitude is held at initial.flight_path_angle until
  alpha_program.vertical_time when dynamic.vertical_rise is on (as the network);
- the launch azimuth (of the Earth-fixed plane) is a decision variable, or fixed (the network's trimmed one,
  or a given angle);
- the terminal conditions: altitude h_f, inertial speed V_f, inertial flight-path angle gamma_f (r . v = 0
  for gamma_f = 0) and, with match_inclination, the inclination from r x v equal to the target's.
The optimum's attitude history is re-flown with fly_rotating (solve_ivp, the exact model) for the divergence.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from ..model import rotating
from ..model.params import P_HOLD_END, P_LPN_X, P_LPN_Z, P_MU, P_R0, pack
from ..model.problem import Problem
from ..model.rotating_flight import (AttitudeControl, fly_rotating, rotating_columns, rotating_figures,
                                     trajectory_columns)
from ..model.schema import ProblemError
from ..model.simulate import ProgramAlpha, divergence
from .collocation import (AERO_EXACT, AERO_SMOOTH, CONTINUATION, DEGREE, H_HI_M, H_LO_M, IPOPT_OPTIONS, MACH_TOP,
                          NETWORK_CONTINUATION, POLISH_IPOPT_OPTIONS, RATE_SCALE, THETA_LO, TIE_S, V_HI_M_S,
                          CollocationResult, CollocationRun, _radau, casadi_tables, phase_values, require_two_phases,
                          set_phase_guess, solve_opti, track_attitude)
from .common import REFLIGHT_SAMPLE_S, terminal_summary

log = logging.getLogger(__name__)

N1_DEFAULT = 120             # intervals in phase 1 (stage 1, fixed duration)
N2_DEFAULT = 180             # intervals in phase 2 (stage 2, free end time)
R_SCALE_M, V_SCALE_M_S, M_SCALE_KG = 1e5, 1e3, 1e4   # state scales: r, v (ECI components), m; theta in rad
SCALE = np.array([R_SCALE_M] * 3 + [V_SCALE_M_S] * 3 + [M_SCALE_KG, 1.0])
N_X = 8                      # r (3), v (3), m, theta
THETA_HI = 0.5 * math.pi     # rad: the network's cap (kernels_rotating.THETA_MAX): never past the local vertical
AZIMUTH_SPAN_RAD = math.radians(10.0)   # a free azimuth stays this close to its guess (the network's trim: 2 deg)
# v_rel and the body axis' component normal to it are smoothed by these (m/s; -) so that their derivatives
# exist on the pad (v_rel = 0 there) and at alpha_t = 0; both are negligible against the flight's values.
VREL_EPS_M_S = 1e-3
SIN_ALPHA_EPS = 1e-10
CONE_SPEED_M_S = 10.0        # m/s, below this speed the alpha_max constraint fades (see _acceleration)
ALPHA_PATH_EPS = 1e-4        # -, the same for alpha_t in q alpha_t <= limit (it overstates alpha_t by < 1e-7 rad there)
NETWORK_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "m", "theta")   # what the network guess reads
GUESSES = ("network", "program")
# The guesses are solved on this mesh first, then the fine one from that optimum at a tiny initial barrier
# (measured: from the network at 98 deg, 310 iterations and 120 s of CPU on 120 + 180 intervals directly, without
# converging; 63 on 20 + 30, then 20 on 120 + 180 (71 at mu_init 1e-5, 135 at 1e-3)).
COARSE_MESH = (20, 30)
FINE_IPOPT_OPTIONS = {"ipopt.mu_init": 1e-7}
# IPOPT: the planar options, with a small initial barrier (measured: from the network's guess at 50 deg, 40 + 60
# intervals, IPOPT's default mu_init = 0.1 pushes the iterate off the guess and wanders for over 400
# iterations; 1e-3 converges in 39). Not expanded to SX: it evaluates ~2x faster, but expanding the 120 + 180
# mesh takes ~10 s a solver, more than the ~25 iterations it then runs cost.
IPOPT_OPTIONS_ROTATING = dict(IPOPT_OPTIONS, **{"ipopt.mu_init": 1e-3})
# The exact-aero polish starts at the smooth optimum with its multipliers (a warm start at a tiny barrier) and
# stops at its first primal-feasible (1e-8, scaled), near-stationary (1e-3) iterate. Measured (50 deg, 20 + 30
# intervals): IPOPT reaches that in 3 iterations, t_f 0.009 s above the smooth optimum, then hops between the
# bilinear tables' kinks for hundreds of iterations without meeting tol (its dual infeasibility floor is ~2e-4),
# where the planar polish stalls at 5e-8.
POLISH_IPOPT_OPTIONS_ROTATING = dict(POLISH_IPOPT_OPTIONS, **{
    "ipopt.mu_init": 1e-7, "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.warm_start_slack_bound_push": 1e-9,
    "ipopt.acceptable_tol": 1e-3, "ipopt.acceptable_constr_viol_tol": 1e-8, "ipopt.acceptable_iter": 1,
    "ipopt.max_iter": 200})


@dataclass
class RotatingCollocationResult(CollocationResult):
    """CollocationResult of the rotating model (formulation "attitude"); `alpha` is the pitch angle of attack
    in the launch plane at the knots, and the trajectory has the network's rotating columns."""
    margin_kg: float = math.nan             #: last-stage propellant left at t_f (kg)
    launch_azimuth_deg: float = math.nan    #: the Earth-fixed launch plane's azimuth flown
    final_inclination_deg: float = math.nan
    azimuth_free: bool = True               #: the azimuth was a decision variable


# ---------------------------------------------------------------------------------------------
# The model

def _acceleration(ca, problem: Problem, stage: int, r, v, m, theta, t, n_e, rho, p, a_snd, f_cl, f_cd):
    """(dv/dt (3), alpha_t, q) of rotating_eom.derivs_air as CasADi expressions (SI), the air given: rho (data.
    density_scale applied), p, a_snd at the state; n_e the launch plane's unit normal in ECEF."""
    mi, veh = problem.mission, problem.vehicle
    ph = veh.phases[stage - 1]
    w_e = mi.omega_e
    rn = ca.norm_2(r)
    u = r / rn
    # air-relative velocity: the atmosphere turns with the Earth (omega_E z x r = omega_E (-ry, rx, 0))
    w = v - w_e * ca.vertcat(-r[1], r[0], 0.0)
    vrel = ca.sqrt(ca.dot(w, w) + VREL_EPS_M_S ** 2)
    # the plane's normal in ECI at time t, the along-track horizontal e and the body axis b
    c, s = ca.cos(w_e * (t - mi.t0)), ca.sin(w_e * (t - mi.t0))
    n = ca.vertcat(c * n_e[0] - s * n_e[1], s * n_e[0] + c * n_e[1], n_e[2])
    e = ca.cross(n, u)
    e = e / ca.norm_2(e)
    b = ca.sin(theta) * u + ca.cos(theta) * e
    q = 0.5 * rho * vrel ** 2
    ev = w / vrel
    cb = ca.dot(b, ev)
    pv = b - cb * ev                      # the body axis normal to v_rel: the lift's direction
    sb = ca.sqrt(ca.dot(pv, pv) + SIN_ALPHA_EPS ** 2)
    alpha_t = ca.atan2(sb, cb)
    mach = ca.fmin(vrel / a_snd, MACH_TOP - 1e-6)
    am = ca.vertcat(alpha_t, mach)
    qs = q * veh.reference_area
    thrust = ca.fmax(ph.vacuum_thrust - ph.exit_area * p, 0.0)
    acc = (thrust * b - qs * f_cd(am) * ev + qs * f_cl(am) * pv / sb) / m
    # gravity: -mu r / |r|^3, plus J2 (rotating_eom.gravity)
    mu, R0 = mi.mu, mi.R0
    k = -mu / rn ** 3
    j2 = rotating.J2_EARTH if problem.model.j2 else 0.0
    f = 1.5 * j2 * R0 ** 2 / rn ** 2
    zz = 5.0 * r[2] ** 2 / rn ** 2
    g = k * ca.vertcat(r[0] * (1.0 + f * (1.0 - zz)), r[1] * (1.0 + f * (1.0 - zz)), r[2] * (1.0 + f * (3.0 - zz)))
    # For the path constraints: alpha_t with the body axis' normal component smoothed by ALPHA_PATH_EPS (the
    # cone at alpha_t = 0 rounded), and alpha_t <= alpha_max as b . v_rel >= |v_rel| cos(alpha_max), over
    # sqrt(|v_rel|^2 + CONE_SPEED^2): cos(alpha_t) - cos(alpha_max) in flight, with bounded derivatives near the
    # pad, where v_rel has no direction (alpha_t's own derivatives grow as 1 / |v_rel| there).
    alpha_path = ca.atan2(ca.sqrt(ca.dot(pv, pv) + ALPHA_PATH_EPS ** 2), cb)
    cone = (ca.dot(b, w) - math.cos(problem.constraints.alpha_max) * vrel) / ca.sqrt(vrel ** 2 + CONE_SPEED_M_S ** 2)
    return acc + g, alpha_t, q, alpha_path, cone


def rhs_with_air(problem: Problem, stage: int, aero_interp: str = AERO_EXACT):
    """CasADi Function (y (7, SI: r, v ECI, m), theta, t, n_E (3), rho, p, a) -> dy/dt (7): the collocation's
    right-hand side with the air given, to check against rotating_eom.derivs_air (AERO_EXACT: the bilinear
    tables, which are physics.aero_coeffs)."""
    import casadi as ca
    tabs, _ = casadi_tables(problem, aero_interp)
    y, th, t, ne = ca.MX.sym("y", 7), ca.MX.sym("theta"), ca.MX.sym("t"), ca.MX.sym("n_e", 3)
    rho, p, a = ca.MX.sym("rho"), ca.MX.sym("p"), ca.MX.sym("a")
    dv = _acceleration(ca, problem, stage, y[:3], y[3:6], y[6], th, t, ne, rho, p, a, tabs["C_L"], tabs["C_D"])[0]
    md = problem.vehicle.phases[stage - 1].mass_flow
    return ca.Function(f"rot_rhs_air{stage}", [y, th, t, ne, rho, p, a], [ca.vertcat(y[3:6], dv, -md)])


def build_rotating_model(problem: Problem, aero_interp: str = AERO_SMOOTH):
    """({stage: Function f(x (8, scaled), t, n_E (3)) -> (dx/dt scaled (7: r, v, m), alpha_t (smoothed), q, h,
    the alpha_max cone (>= 0 inside))}, model check): the smooth model (casadi_tables' atmosphere and aero)."""
    import casadi as ca
    require_two_phases(problem)
    tabs, check = casadi_tables(problem, aero_interp)
    xs, t, ne = ca.MX.sym("x", N_X), ca.MX.sym("t"), ca.MX.sym("n_e", 3)
    x = xs * SCALE
    r, v, m, th = x[:3], x[3:6], x[6], x[7]
    hh = ca.norm_2(r) - problem.mission.R0
    rho, p, a = ca.exp(tabs["log_rho"](hh)), ca.exp(tabs["log_p"](hh)), tabs["a_sound"](hh)
    funcs = {}
    for stage in (1, 2):
        dv, _, q, alpha_path, cone = _acceleration(ca, problem, stage, r, v, m, th, t, ne, rho, p, a, tabs["C_L"],
                                                   tabs["C_D"])
        md = problem.vehicle.phases[stage - 1].mass_flow
        dx = ca.vertcat(v, dv, -md) / SCALE[:7]
        funcs[stage] = ca.Function(f"rot_f{stage}", [xs, t, ne], [dx, alpha_path, q, hh, cone])
    return funcs, check


def plane_normal_ecef(mission, azimuth, ca=None):
    """The Earth-fixed launch plane's unit normal u x d (ECEF) at azimuth (rad; a CasADi expression with ca):
    d = cos(Az) north + sin(Az) east at the site, so u x d = sin(Az) north - cos(Az) east."""
    up = rotating.radial(mission.latitude, mission.longitude)
    _, east, north = rotating.local_axes(up)
    if ca is None:
        return math.sin(azimuth) * north - math.cos(azimuth) * east
    return ca.sin(azimuth) * ca.DM(north) - ca.cos(azimuth) * ca.DM(east)


def _start_state(problem: Problem, azimuth, ca=None):
    """The lift-off state (7, SI) in the launch plane at azimuth (rotating_flight.launch_plane_state at lift-off,
    ECI = ECEF then): at rest on the pad, or initial.speed relative to the ground along initial.flight_path_angle,
    initial.range_angle from the site. A CasADi expression with ca (a free azimuth), else numpy."""
    mi = problem.mission
    up0 = rotating.radial(mi.latitude, mi.longitude)
    _, east, north = rotating.local_axes(up0)
    if ca is None:
        d0 = math.cos(azimuth) * north + math.sin(azimuth) * east
    else:
        up0, east, north = ca.DM(up0), ca.DM(east), ca.DM(north)
        d0 = ca.cos(azimuth) * north + ca.sin(azimuth) * east
    b0 = mi.beta0
    up = math.cos(b0) * up0 + math.sin(b0) * d0
    ahead = -math.sin(b0) * up0 + math.cos(b0) * d0
    pos = (mi.R0 + mi.h0) * up
    vel = (mi.v0 or 0.0) * (math.sin(mi.gamma0) * up + math.cos(mi.gamma0) * ahead)
    m0 = problem.vehicle.liftoff_mass
    # at rest on the turning Earth: v = omega_E z x r
    if ca is None:
        return np.concatenate([pos, vel + mi.omega_e * np.cross(rotating.Z_AXIS, pos), [m0]])
    return ca.vertcat(pos, vel + mi.omega_e * ca.vertcat(-pos[1], pos[0], 0.0), m0)


# ---------------------------------------------------------------------------------------------
# The NLP

class _RotatingNLP:
    """Two-phase Radau collocation of the 3-DOF model, built once; solved for several q*alpha limits and guesses.

    X[ph] holds the scaled states (r, v, m, theta) at every mesh and collocation point of phase ph; U[ph] the
    pitch rate / RATE_SCALE per interval. Phase 1's intervals end at the vertical-rise hold's end when there is
    one (the rate is 0 on the hold's intervals, and the limits are not imposed there: nothing is steered).
    azimuth: None (a decision variable near az_ref) or a fixed angle (rad).
    """

    def __init__(self, problem: Problem, n1: int, n2: int, aero_interp: str, azimuth, az_ref: float,
                 match_inclination: bool, ipopt_options: dict):
        import casadi as ca
        self.problem = problem
        self.n = (n1, n2)
        self.aero_interp = aero_interp
        self.funcs, self.model_check = build_rotating_model(problem, aero_interp)
        self.tau, C, D = _radau()
        v, mi, c = problem.vehicle, problem.mission, problem.constraints
        P, _ = pack(problem)
        self.rate_max = c.pitch_rate_max if c.pitch_rate_max is not None else math.inf
        self.t0, self.t1, self.t2 = mi.t0, mi.t0 + v.t1, mi.t0 + v.t2
        t_hold = float(P[P_HOLD_END])
        self.t_hold = t_hold if self.t0 < t_hold < self.t1 else None
        # Interval edges as fractions of each phase, and the held intervals.
        if self.t_hold is None:
            s1, hold1 = np.linspace(0.0, 1.0, n1 + 1), np.zeros(n1, bool)
        else:
            fh = (self.t_hold - self.t0) / (self.t1 - self.t0)
            nh = min(max(1, int(round(n1 * fh))), n1 - 1)
            s1 = np.concatenate([np.linspace(0.0, fh, nh + 1), np.linspace(fh, 1.0, n1 - nh + 1)[1:]])
            hold1 = np.arange(n1) < nh
        self.frac = (s1, np.linspace(0.0, 1.0, n2 + 1))
        self.hold = (hold1, np.zeros(n2, bool))
        opti = ca.Opti()
        self.opti = opti
        self.qa_lim = opti.parameter()
        self.tf = opti.variable()
        opti.set_initial(self.tf, 0.5 * (self.t1 + self.t2))
        opti.subject_to(opti.bounded(self.t1 + 1.0, self.tf, self.t2))
        self.az_free = azimuth is None
        if self.az_free:
            self.az = opti.variable()
            opti.set_initial(self.az, az_ref)
            opti.subject_to(opti.bounded(az_ref - AZIMUTH_SPAN_RAD, self.az, az_ref + AZIMUTH_SPAN_RAD))
            n_e = plane_normal_ecef(mi, self.az, ca)
            y0 = _start_state(problem, self.az, ca) if (mi.v0 or mi.beta0) else ca.DM(_start_state(problem, az_ref))
        else:
            self.az = float(azimuth)
            n_e = ca.DM(plane_normal_ecef(mi, self.az))
            y0 = ca.DM(_start_state(problem, self.az))
        r_hi = (mi.R0 + H_HI_M) / R_SCALE_M
        lo = np.array([-r_hi] * 3 + [-V_HI_M_S / V_SCALE_M_S] * 3 + [0.0, THETA_LO])
        hi = np.array([r_hi] * 3 + [V_HI_M_S / V_SCALE_M_S] * 3 + [2 * v.liftoff_mass / M_SCALE_KG, THETA_HI])
        self.X, self.U = [], []
        x_prev_end = None
        for ph, n in enumerate(self.n):
            X = opti.variable(N_X, n * (DEGREE + 1) + 1)
            U = opti.variable(n)
            self.X.append(X)
            self.U.append(U)
            for i in range(N_X):
                opti.subject_to(opti.bounded(lo[i], X[i, :], hi[i]))
            held = self.hold[ph]
            if held.any():
                opti.subject_to(U[np.flatnonzero(held).tolist()] == 0)
            free = np.flatnonzero(~held)
            if math.isfinite(self.rate_max):
                opti.subject_to(opti.bounded(-self.rate_max / RATE_SCALE, U[free.tolist()], self.rate_max / RATE_SCALE))
            if ph == 0:
                opti.subject_to(X[:7, 0] == y0 / SCALE[:7])
                opti.subject_to(X[7, 0] == mi.gamma0)   # the attitude at lift-off, as the network's
                a, b = self.t0, self.t1
            else:
                drop = np.zeros(N_X)
                drop[6] = v.phases[0].drop / M_SCALE_KG
                opti.subject_to(X[:, 0] == x_prev_end - drop)   # r, v, theta continuous across staging
                a, b = self.t1, self.tf
            s = self.frac[ph]
            ds = np.diff(s).reshape(1, n)
            hk_row = (b - a) * ca.DM(ds)                  # (1, n) interval lengths (symbolic in phase 2)
            cols = [[k * (DEGREE + 1) + r_ for k in range(n)] for r_ in range(DEGREE + 2)]
            fmap = self.funcs[ph + 1].map(n)
            Ut = U.T
            steer = [k for k in range(n) if not held[k]]
            for j in range(1, DEGREE + 1):
                xp = sum(C[r_, j] * X[:, cols[r_]] for r_ in range(DEGREE + 1))
                Xj = X[:, cols[j]]
                tj = a + (b - a) * ca.DM(s[:-1].reshape(1, n) + ds * self.tau[j])
                dx, alpha_t, q, hh, cone = fmap(Xj, tj, n_e)
                rhs = ca.vertcat(dx, Ut * RATE_SCALE)
                opti.subject_to(xp == ca.repmat(hk_row, N_X, 1) * rhs)
                opti.subject_to(opti.bounded(H_LO_M / 1e5, hh / 1e5, H_HI_M / 1e5))
                if steer:
                    opti.subject_to(cone[steer] >= 0.0)
                    opti.subject_to(q[steer] * alpha_t[steer] / self.qa_lim <= 1.0)
            x_end = sum(D[r_] * X[:, cols[r_]] for r_ in range(DEGREE + 1))
            opti.subject_to(X[:, cols[DEGREE + 1]] == x_end)
            x_prev_end = X[:, -1]
        xf = self.X[1][:, -1]
        rf, vf = xf[:3], xf[3:6]
        r_goal = (mi.R0 + problem.target_altitude) / R_SCALE_M
        v_goal = mi.v_f / V_SCALE_M_S
        opti.subject_to(ca.norm_2(rf) == r_goal)
        opti.subject_to(ca.norm_2(vf) == v_goal)
        # sin(gamma_f) = r . v / (|r| |v|), with |r| and |v| at their goals
        opti.subject_to(ca.dot(rf, vf) / (r_goal * v_goal) == math.sin(mi.gamma_f))
        self.match_inclination = match_inclination
        if match_inclination:
            h = ca.cross(rf, vf)
            opti.subject_to(h[2] / ca.norm_2(h) == math.cos(rotating.target_inclination(mi)))
        opti.minimize((self.tf - self.t1) / 100.0)
        polish = POLISH_IPOPT_OPTIONS_ROTATING if aero_interp == AERO_EXACT else {}
        opti.solver("ipopt", dict(ipopt_options, **polish))

    def times(self, tf: float):
        """The times of every column of X in each phase."""
        out = []
        for ph, (a, b) in enumerate(((self.t0, self.t1), (self.t1, tf))):
            s = self.frac[ph]
            t = [a + (b - a) * (s[k] + (s[k + 1] - s[k]) * self.tau[j]) for k in range(self.n[ph])
                 for j in range(DEGREE + 1)]
            out.append(np.append(t, b))
        return out

    def set_guess(self, guess: dict):
        set_phase_guess(self, guess)
        if self.az_free:
            self.opti.set_initial(self.az, guess["az"])

    def solve(self, qa_lim: float):
        ok, status, iters, wall, sol = solve_opti(self, qa_lim)
        vals = phase_values(self, sol)
        vals["az"] = float(sol.value(self.az)) if self.az_free else self.az
        return ok, status, iters, wall, vals


# ---------------------------------------------------------------------------------------------
# Initial guesses

def _guess_from_flight(nlp: _RotatingNLP, t_fl, Y_fl, theta_fl, tf: float, az: float) -> dict:
    """A flight (t, Y (N, 7) ECI r, v, m, theta) on the mesh: phase 2 time-stretched so the flight's end maps to
    tf, the mass from the constant mass flows, theta tracking the flight's within the rate limit."""
    prob = nlp.problem
    v = prob.vehicle
    p1, p2 = v.phases
    t_fl, Y_fl, theta_fl = np.asarray(t_fl, float), np.asarray(Y_fl, float), np.asarray(theta_fl, float)
    X, U = [], []
    theta0 = prob.mission.gamma0
    for ph, t in enumerate(nlp.times(tf)):
        tq = nlp.t1 + (t - nlp.t1) * (t_fl[-1] - nlp.t1) / (tf - nlp.t1) if ph == 1 and t_fl[-1] > nlp.t1 else t
        Xi = np.vstack([np.interp(tq, t_fl, Y_fl[:, i]) for i in range(6)] + [np.zeros_like(t), np.zeros_like(t)])
        if ph == 0:
            Xi[6] = v.liftoff_mass - p1.mass_flow * (t - nlp.t0)
        else:
            Xi[6] = v.liftoff_mass - p1.mass_flow * (nlp.t1 - nlp.t0) - p1.drop - p2.mass_flow * (t - nlp.t1)
        n = nlp.n[ph]
        starts = np.arange(n) * (DEGREE + 1)
        edges = np.append(t[starts], t[-1])
        target = np.minimum(np.interp(np.append(tq[starts], tq[-1]), t_fl, theta_fl), THETA_HI)
        rate, th_k = track_attitude(edges, target, theta0, nlp.rate_max, hold=nlp.hold[ph])
        k_of = np.minimum(np.arange(t.size) // (DEGREE + 1), n - 1)
        Xi[7] = th_k[k_of] + rate[k_of] * (t - edges[k_of])
        theta0 = th_k[-1]
        X.append(Xi / SCALE[:, None])
        U.append(rate / RATE_SCALE)
    return dict(tf=tf, az=az, X=X, U=U)


def regrid(coarse: _RotatingNLP, vals: dict, fine: _RotatingNLP) -> dict:
    """The coarse mesh's solution vals as a guess on the fine mesh (its states at every point, flown as a flight
    by _guess_from_flight: theta re-tracked on the fine knots, within the rate limit)."""
    t, Y = [], []
    for ph, tt in enumerate(coarse.times(vals["tf"])):
        t.append(tt)
        Y.append((np.asarray(vals["X"][ph]) * SCALE[:, None]).T)
    t, Y = np.concatenate(t), np.concatenate(Y)
    return _guess_from_flight(fine, t, Y[:, :7], Y[:, 7], vals["tf"], vals["az"])


def network_azimuth(network) -> float | None:
    """rad, the launch azimuth the network flew (its summary's launch_azimuth_deg, after the trim), or None."""
    summ = getattr(network, "summary", None)
    az = None if not isinstance(summ, dict) else summ.get("launch_azimuth_deg")
    return None if az is None or not math.isfinite(az) else math.radians(az)


def guess_network(nlp: _RotatingNLP, network, az: float) -> dict:
    """The network's rotating trajectory (a Solution, or its trajectory dict: t, x, y, z, vx, vy, vz, m, theta,
    SI) on the mesh, t_f from its last point (clipped to [t1 + 20 s, t2])."""
    traj = getattr(network, "trajectory", network)
    if not isinstance(traj, dict):
        raise ValueError(f"network guess: expected a Solution or a trajectory dict, got {type(network).__name__}")
    missing = [k for k in NETWORK_COLUMNS if k not in traj]
    if missing:
        raise ValueError(f"network guess: the trajectory lacks column(s) {', '.join(missing)} (a rotating "
                         f"network trajectory has them)")
    t = np.asarray(traj["t"], float)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError(f"network guess: the trajectory's t must be finite and non-decreasing with >= 2 points "
                         f"(got {t.size} points)")
    Y = np.column_stack([traj[k] for k in NETWORK_COLUMNS[1:8]])
    tf = float(min(max(t[-1], nlp.t1 + 20.0), nlp.t2))
    return _guess_from_flight(nlp, t, Y, traj["theta"], tf, az)


def guess_program(nlp: _RotatingNLP, az: float) -> dict:
    """The problem's eq 9 program (saturated) flown forward with fly_rotating to h_f or t2, on the plane at az."""
    prob = nlp.problem
    P, tab = pack(prob)
    P[P_LPN_X:P_LPN_Z + 1] = plane_normal_ecef(prob.mission, az)
    fl = fly_rotating(prob, ProgramAlpha(P, saturated=True), (nlp.t0, nlp.t2), _start_state(prob, az),
                      stop_altitude=prob.target_altitude, P=P, tab=tab, max_step=1.0)
    Y = np.column_stack([fl["r"], fl["v"], fl["m"]])
    tf = float(min(max(fl["t"][-1], nlp.t1 + 20.0), nlp.t2))
    return _guess_from_flight(nlp, fl["t"], Y, fl["theta"], tf, az)


# ---------------------------------------------------------------------------------------------
# The public call

def solve_collocation_rotating(problem: Problem, network=None, guesses=("network",), n1: int = N1_DEFAULT,
                               n2: int = N2_DEFAULT, azimuth="free", match_inclination: bool | None = None,
                               continuation=CONTINUATION, network_continuation=NETWORK_CONTINUATION,
                               polish: bool = True, verbose: bool = False, stop_at_first: bool = False,
                               coarse=COARSE_MESH, ipopt_options: dict | None = None) -> RotatingCollocationResult:
    """Minimum-time ascent of the rotating 3-DOF model by two-phase Radau collocation, from each initial guess.

    guesses: "network" (the trajectory of `network`, a rotating network Solution or its trajectory dict; the
    caller solves the network, the baselines do not import it) and/or "program" (the eq 9 program flown
    forward). azimuth: "free" (a decision variable, starting at the network's trimmed azimuth, else the
    problem's corrected one), "network" (fixed at the network's trimmed one) or an angle (rad, fixed).
    match_inclination: impose the target inclination at t_f (default: with a free azimuth; a fixed plane
    barely moves the inclination). Each guess goes through the continuation (`network_continuation` for the
    network guess) on the smooth model and the coarse mesh `coarse` (intervals (phase 1, phase 2); None: on
    n1 + n2 directly), then one smooth solve on n1 + n2 from the coarse optimum, then (polish) one solve on
    the exact bilinear aero tables; the reported optimum is the converged run with the smallest t_f.
    """
    if problem.model.dynamics != "rotating":
        raise ProblemError("model.dynamics", "'rotating' for the rotating collocation", problem.model.dynamics)
    unknown = [g for g in guesses if g not in GUESSES]
    if unknown:
        raise ValueError(f"unknown initial guess {unknown[0]!r} (choose from {', '.join(GUESSES)})")
    if not guesses:
        raise ValueError("guesses: name at least one initial guess")
    if "network" in guesses and network is None:
        raise ValueError("the 'network' initial guess needs network= (a rotating network Solution or its "
                         "trajectory dict)")
    for name, n in (("n1", n1), ("n2", n2)):
        if not (isinstance(n, (int, np.integer)) and n >= 2):
            raise ValueError(f"{name}: intervals of the phase, an integer >= 2, got {n!r}")
    az_net = None if network is None else network_azimuth(network)
    az_ref = az_net if az_net is not None else rotating.launch_azimuths(problem.mission)[0]
    if isinstance(azimuth, str):
        if azimuth not in ("free", "network"):
            raise ValueError(f"azimuth: 'free', 'network' or an angle (rad), got {azimuth!r}")
        if azimuth == "network" and az_net is None:
            raise ValueError("azimuth='network' needs network= with a summary's launch_azimuth_deg (a Solution)")
        az_fixed = None if azimuth == "free" else az_net
    else:
        az_fixed = float(azimuth)
        if not math.isfinite(az_fixed):
            raise ValueError(f"azimuth: a finite angle (rad), got {azimuth!r}")
        az_ref = az_fixed
    match = az_fixed is None if match_inclination is None else bool(match_inclination)
    opts = dict(IPOPT_OPTIONS_ROTATING, **(ipopt_options or {}))
    t_all = time.perf_counter()
    build = lambda interp, m1, m2: _RotatingNLP(problem, m1, m2, interp, az_fixed, az_ref, match, opts)
    exact = build(AERO_EXACT, n1, n2) if polish else None
    if coarse is not None and (coarse[0] < n1 or coarse[1] < n2):
        first = build(AERO_SMOOTH, min(coarse[0], n1), min(coarse[1], n2))
        nlp = _RotatingNLP(problem, n1, n2, AERO_SMOOTH, az_fixed, az_ref, match, dict(opts, **FINE_IPOPT_OPTIONS))
    else:
        first = nlp = build(AERO_SMOOTH, n1, n2)
    t_build = time.perf_counter() - t_all
    qa = problem.constraints.q_alpha_max
    runs = []
    for g in guesses:
        guess = guess_network(first, network, az_ref) if g == "network" else guess_program(first, az_ref)
        stages, vals, prev = [], None, first
        ok, status, wall, iters = False, "not run", 0.0, 0
        steps = [(fac, first) for fac in (network_continuation if g == "network" else continuation)]
        if first is not nlp:
            steps.append((1.0, nlp))
        if exact is not None:
            steps.append((1.0, exact))
        for fac, prog in steps:
            if vals is not None and prog.n != prev.n:   # onto the finer mesh: the coarse optimum as its guess
                vals = regrid(prev, vals, prog)
            prog.set_guess(guess if vals is None else vals)
            ok, status, it, w, vals = prog.solve(fac * qa)
            prev = prog
            wall += w
            iters += max(it, 0)
            stages.append(dict(q_alpha_factor=fac, aero=prog.aero_interp, n_intervals=list(prog.n), success=ok,
                               status=status, iterations=it, t_f=vals["tf"], azimuth_deg=math.degrees(vals["az"]),
                               wall_time_s=w))
            log.log(logging.INFO if verbose else logging.DEBUG,
                    "rotating collocation [%s] %d + %d intervals, x%g q*alpha, %s aero: %s, %d iterations, "
                    "t_f = %.3f s, Az = %.4f deg, %.1f s", g, prog.n[0], prog.n[1], fac, prog.aero_interp, status, it,
                    vals["tf"], math.degrees(vals["az"]), w)
        # Success: every solve of the chain converged (the polish's acceptable level is lenient: see
        # POLISH_IPOPT_OPTIONS_ROTATING), and the last one at the actual limit.
        success = all(st["success"] for st in stages) and stages[-1]["q_alpha_factor"] == 1.0
        runs.append(CollocationRun(guess=g, stages=stages, success=success, status=status, t_f=vals["tf"],
                                   wall_time_s=wall, iterations=iters, solution=vals))
        if stop_at_first and runs[-1].success:
            break
    ok_runs = [r for r in runs if r.success] or runs
    t_best = min(r.t_f for r in ok_runs)
    best = next(r for r in ok_runs if r.t_f <= t_best + TIE_S)
    check = dict(smooth=nlp.model_check, exact=exact.model_check if exact is not None else None)
    return _finish(exact or nlp, best, runs, t_build, time.perf_counter() - t_all, check, az_net)


# ---------------------------------------------------------------------------------------------
# The result

def _summary(problem: Problem, c: dict, P) -> tuple[dict, dict]:
    """(trajectory, summary): the columns and terminal_summary + rotating_figures of 3-DOF rows c."""
    c["elements"] = rotating.orbit_elements(c["r"][-1], c["v"][-1], P[P_MU])
    traj = trajectory_columns(c)
    summ = terminal_summary(problem, traj)
    summ.update(rotating_figures(problem, c, P))
    return traj, summ


def _finish(nlp: _RotatingNLP, best: CollocationRun, runs: list, t_build: float, t_total: float, check: dict,
            az_net: float | None) -> RotatingCollocationResult:
    prob = nlp.problem
    vals = best.solution
    tf, az = vals["tf"], vals["az"]
    ts = nlp.times(tf)
    P, tab = pack(prob)
    P[P_LPN_X:P_LPN_Z + 1] = plane_normal_ecef(prob.mission, az)
    # Every point once (an interval's end is the next one's start), t1 twice: before and after the drop.
    t_all, y_all, knots, th_knots, rates = [], [], [], [], []
    for ph in range(2):
        X = np.asarray(vals["X"][ph]) * SCALE[:, None]
        n = nlp.n[ph]
        starts = np.arange(n) * (DEGREE + 1)
        keep = np.append(np.flatnonzero(np.arange(X.shape[1] - 1) % (DEGREE + 1) != DEGREE), X.shape[1] - 1)
        t_all.append(ts[ph][keep])
        y_all.append(X[:, keep].T)
        knots.append(ts[ph][starts])
        th_knots.append(X[7, starts])
        rates.append(np.asarray(vals["U"][ph]) * RATE_SCALE)
    t = np.concatenate(t_all)
    Y = np.concatenate(y_all)
    knots = np.append(np.concatenate(knots), tf)
    theta_knots = np.append(np.concatenate(th_knots), Y[-1, 7])
    rates = np.concatenate(rates)
    ctl = AttitudeControl(knots, theta_knots)
    c = rotating_columns(prob, t, np.ascontiguousarray(Y[:, :7]), ctl, P, tab)
    traj, summ = _summary(prob, c, P)
    alpha_knots = np.interp(knots, t, traj["alpha"])
    lim = prob.constraints.pitch_rate_max
    steer = ~np.concatenate(nlp.hold)
    summ.update(status=best.status, success=best.success, guess=best.guess, wall_time_s=t_build + best.wall_time_s,
                build_time_s=t_build, total_wall_time_s=t_total, iterations=best.iterations,
                iterations_all_runs=sum(r.iterations for r in runs), n_intervals=list(nlp.n), degree=DEGREE,
                formulation="attitude", azimuth_free=nlp.az_free, match_inclination=nlp.match_inclination,
                network_launch_azimuth_deg=math.degrees(az_net) if az_net is not None else math.nan,
                max_pitch_rate_deg_s=math.degrees(float(np.max(np.abs(rates[steer]), initial=0.0))),
                pitch_rate_limit_deg_s=math.degrees(lim) if lim is not None else math.nan,
                max_alpha_total_deg=math.degrees(float(np.max(traj["alpha_total"][1:]))),
                q_alpha_total_max_on_mesh=float(np.max(traj["q_alpha_total"])), max_attitude_jump_deg=0.0,
                hold_end_s=nlp.t_hold if nlp.t_hold is not None else math.nan)
    resim, refl, refl_traj = _reflight(prob, nlp, ts, vals, ctl, tf, P, tab)
    return RotatingCollocationResult(
        status=best.status, success=best.success, guess=best.guess, t_f=tf, wall_time_s=summ["wall_time_s"],
        total_wall_time_s=t_total, build_time_s=t_build, iterations=best.iterations, n_intervals=tuple(nlp.n),
        runs=runs, summary=summ, trajectory=traj, knots=knots, alpha=alpha_knots, resim=resim, reflight=refl,
        reflight_trajectory=refl_traj, model_check=check, formulation="attitude", theta=theta_knots, pitch_rate=rates,
        margin_kg=summ["propellant_left_kg"], launch_azimuth_deg=summ["launch_azimuth_deg"],
        final_inclination_deg=summ["final_inclination_deg"], azimuth_free=nlp.az_free)


def _reflight(prob: Problem, nlp: _RotatingNLP, ts, vals, ctl, tf: float, P, tab):
    """The attitude history re-flown with fly_rotating (DOP853, rtol 1e-10) from the collocation's first state to
    t_f: (resim, reflight, reflight_trajectory). resim: the divergence (V, gamma inertial, m, r) at the interval
    boundaries (phase 1's end before the drop), keys as Solution.resim, plus the re-flight's final inclination
    and its columns ("flight"); reflight: terminal_summary + rotating_figures of the re-flight (q alpha sampled
    every 0.1 s and at the knots)."""
    b1 = np.arange(0, nlp.n[0] * (DEGREE + 1) + 1, DEGREE + 1)
    b2 = np.arange(DEGREE + 1, nlp.n[1] * (DEGREE + 1) + 1, DEGREE + 1)
    X = [np.asarray(vals["X"][ph]) * SCALE[:, None] for ph in range(2)]
    t_ref = np.concatenate([ts[0][b1], ts[1][b2]])
    y_ref = np.concatenate([X[0][:7, b1].T, X[1][:7, b2].T])
    t0 = float(t_ref[0])
    te = np.unique(np.concatenate([t_ref, np.arange(t0 + REFLIGHT_SAMPLE_S, tf, REFLIGHT_SAMPLE_S), [tf]]))
    fl = fly_rotating(prob, ctl, (t0, tf), y_ref[0], t_eval=te[te > t0], P=P, tab=tab)
    ft = fl["t"]
    idx = np.minimum(np.searchsorted(ft, t_ref), ft.size - 1)
    ok = np.abs(ft[idx] - t_ref) < 1e-9
    resim = dict(status=fl["status"], points_compared=int(ok.sum()), t_end_s=float(ft[-1]), reached_end=bool(ok[-1]))
    if ok.sum() >= 2:
        r_ref = y_ref[ok, :3]
        ref = np.column_stack([np.linalg.norm(y_ref[ok, 3:6], axis=1), rotating.elevation_of(y_ref[ok, 3:6], r_ref),
                               y_ref[ok, 6], np.linalg.norm(r_ref, axis=1)])
        k = idx[ok]
        sim = np.column_stack([fl["V_inertial"][k], fl["gamma_inertial"][k], fl["m"][k], fl["h"][k] + P[P_R0]])
        resim.update(divergence(sim - ref, ref[-1, 0]))
        resim["max_dr_m"] = float(np.max(np.linalg.norm(fl["r"][k] - r_ref, axis=1)))
    else:
        resim["status"] = f"re-simulation ended early ({fl['status']})"
    fig = fl["figures"]
    resim.update(final_inclination_deg=fig["final_inclination_deg"], inclination_error_deg=fig["inclination_error_deg"],
                 final_V_inertial_m_s=fig["final_V_inertial_m_s"], max_sideslip_deg=fig["max_sideslip_deg"])
    # the re-flight's columns, as resimulate_rotating reports them (V, gamma inertial)
    resim["flight"] = dict(t=ft, h=fl["h"], V=fl["V_inertial"], gamma=fl["gamma_inertial"], m=fl["m"], beta=fl["beta"],
                           alpha=fl["alpha"], lat=fl["lat"], lon=fl["lon"])
    traj = trajectory_columns(fl)
    refl = terminal_summary(prob, traj)
    refl.update(fig, status=fl["status"])
    return resim, refl, traj

