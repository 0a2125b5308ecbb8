"""Direct-collocation reference optimum (the method of GPOPS-II, PSOPT and Dymos) with CasADi + IPOPT.

Problem (docs/BASELINES.md): minimise t_f, the time to reach h_f with V = V_f and gamma = gamma_f, subject
to eqs 1-5, |q alpha| <= (q alpha)_max and |alpha| <= alpha_max, in two phases:
  phase 1, stage 1 burning, t in [t0, t1] (fixed duration);
  the stage-1 inert mass is dropped at t1;
  phase 2, stage 2 burning, t in [t1, t_f], t_f <= t2 (no coast).
Each phase is split into intervals with Legendre-Gauss-Radau collocation of the states (degree 3). The
control depends on the pitch-rate limit (problem.constraints.pitch_rate_max):
- a limit (the default, 2 deg/s): the pitch attitude theta is a sixth state, continuous across intervals and
  staging, starting at gamma0 (alpha = 0 at lift-off, as the network's dynamic mode); its rate is constant
  on each interval and bounded by the limit, so theta is piecewise linear in time. alpha = theta - gamma
  enters the dynamics, and |alpha| <= alpha_max and |q alpha| <= (q alpha)_max are path constraints at the
  collocation points. The optimum is re-flown with PiecewiseAttitude(knots, theta), the same attitude.
- no limit (None): alpha is constant on each interval (theta jumps at the interval ends), re-flown with
  PiecewiseAlpha(knots, alpha, saturated=False).
The atmosphere and aero tables are smooth CasADi B-spline interpolants sampled from solver.physics (the problem's
atmosphere model: U.S. 1976 or exponential) and from problem.aero (tables or drag only); the re-flight uses the
exact model.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..model.params import pack
from ..model.physics import atmosphere_v
from ..model.problem import Problem
from ..model.schema import ProblemError
from ..model.simulate import PiecewiseAlpha, PiecewiseAttitude, ProgramAlpha, fly, initial_state
from .common import resimulate_baseline, terminal_summary, trajectory_from_states

log = logging.getLogger(__name__)

DEGREE = 3                   # collocation points per interval (Radau)
N1_DEFAULT = 120             # intervals in phase 1 (stage 1, fixed 81.9 s)
N2_DEFAULT = 180             # intervals in phase 2 (stage 2, free end time)
TIE_S = 1e-3                 # s; runs whose t_f agree this closely are the same optimum
CONTINUATION = (4.0, 2.0, 1.0)   # solve at these multiples of the q*alpha limit, each warm-started from the last
ATM_H_MIN_M, ATM_H_MAX_M, ATM_DH_M = -5000.0, 600000.0, 100.0   # atmosphere interpolant grid
# Aero interpolants: the continuation runs on cubic B-splines (smooth; they overshoot the tables by up to 0.012
# in C_D at the transonic kinks), then a polish solve switches to bilinear interpolation, which is exactly
# solver.physics.aero_coeffs, warm-started from the smooth optimum.
AERO_SMOOTH, AERO_EXACT = "bspline", "linear"
MACH_TOP = 60.0              # aero table extended (clamped values) to this Mach; the interpolant is 0 outside
H_LO_M, H_HI_M = -1000.0, 400000.0   # altitude bounds of the NLP (inside the interpolant's grid)
V_LO_M_S, V_HI_M_S = 50.0, 12000.0
SCALE = np.array([1e3, 1.0, 1e4, 1e5, 0.1])   # state scales: V m/s, gamma rad, m kg, h m, beta rad
THETA_LO, THETA_HI = -math.pi / 2, math.pi   # rad, bounds of the attitude state (loose: alpha and gamma bind first)
RATE_SCALE = 0.01            # rad/s, scale of the attitude-rate control
JUMP_TOL_RAD = 1e-9          # an attitude change larger than this at one instant is a jump (infinite rate)
IPOPT_OPTIONS = {"ipopt.max_iter": 1000, "ipopt.max_cpu_time": 120.0, "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6,
                 "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
# The exact-aero polish is non-smooth (bilinear table kinks): its dual infeasibility can stall just above tol
# with t_f converged to 1e-10 s, so it stops after 5 (not IPOPT's 15) iterations at the acceptable level.
POLISH_IPOPT_OPTIONS = {"ipopt.acceptable_iter": 5}
NETWORK_CONTINUATION = (1.0,)   # a network guess already meets the limits: no continuation


@dataclass
class CollocationRun:
    """One initial guess taken through the continuation."""
    guess: str
    stages: list                  #: per continuation step: factor, status, success, iterations, t_f, wall time
    success: bool
    status: str
    t_f: float
    wall_time_s: float
    iterations: int
    solution: dict | None = None  #: scaled decision values (for warm starts) and unscaled arrays


@dataclass
class CollocationResult:
    status: str                   #: IPOPT's return status of the reported run ("Solve_Succeeded", ...)
    success: bool
    guess: str                    #: which initial guess gave the reported run
    t_f: float                    #: s, from lift-off
    wall_time_s: float            #: s, building the NLPs + the reported run (its continuation and polish)
    total_wall_time_s: float      #: s, building the NLPs and every guess's continuation and polish
    build_time_s: float
    iterations: int               #: IPOPT iterations of the reported run
    n_intervals: tuple
    runs: list                    #: every CollocationRun
    summary: dict                 #: terminal_summary of the collocation trajectory, plus fields below
    trajectory: dict              #: collocation states at every mesh and collocation point
    knots: np.ndarray             #: interval boundaries (s)
    alpha: np.ndarray             #: rad: per interval (formulation "alpha"), or theta - gamma at the knots ("attitude")
    resim: dict                   #: same-time divergence against solver.simulate.fly (Solution.resim keys)
    reflight: dict                #: the alpha history re-flown to t_f with the exact model (terminal_summary)
    reflight_trajectory: dict
    model_check: dict = field(default_factory=dict)   #: "smooth" / "exact": interpolant vs exact model errors
    formulation: str = "alpha"    #: "attitude" (theta state, rate-limited) or "alpha" (piecewise-constant alpha)
    theta: np.ndarray | None = None       #: rad, attitude at the knots (linear between them); "attitude" only
    pitch_rate: np.ndarray | None = None  #: rad/s, d theta/dt per interval; "attitude" only


# ---------------------------------------------------------------------------------------------
# The smooth model

def casadi_tables(problem: Problem, aero_interp: str = AERO_SMOOTH):
    """CasADi interpolants of the smooth model and their check against the exact one (model_check): a dict of
    log_rho(h), log_p(h), a_sound(h) (cubic B-splines, rho scaled by data.density_scale) and C_L, C_D(alpha,
    Mach) (aero_interp: AERO_SMOOTH or AERO_EXACT, the table extended to MACH_TOP), and the check's dict."""
    import casadi as ca

    P, tab = pack(problem)
    h = np.arange(ATM_H_MIN_M, ATM_H_MAX_M + ATM_DH_M, ATM_DH_M)
    # sampled from physics.atmosphere, below 0 m too (U.S. 1976: the first layer's formula; exponential: its
    # table from -5 km); rho scaled by data.density_scale (P)
    rho, p, a, _ = atmosphere_v(h, tab, P)
    f_lrho = ca.interpolant("log_rho", "bspline", [h], np.log(rho))
    f_lp = ca.interpolant("log_p", "bspline", [h], np.log(p))
    f_a = ca.interpolant("a_sound", "bspline", [h], a)
    ae = problem.aero
    mach = np.asarray(ae.mach, float)
    cl, cd = np.asarray(ae.cl, float), np.asarray(ae.cd, float)
    if mach[-1] < MACH_TOP:   # solver.physics clamps Mach to the table; extend with the last column
        extra = np.linspace(mach[-1] + 1.0, MACH_TOP, 4)
        mach = np.concatenate([mach, extra])
        cl = np.concatenate([cl, np.repeat(cl[:, -1:], extra.size, axis=1)], axis=1)
        cd = np.concatenate([cd, np.repeat(cd[:, -1:], extra.size, axis=1)], axis=1)
    grid = [np.asarray(ae.alpha, float), mach]
    f_cl = ca.interpolant("C_L", aero_interp, grid, cl.ravel(order="F"))
    f_cd = ca.interpolant("C_D", aero_interp, grid, cd.ravel(order="F"))
    check = _model_check(P, tab, f_lrho, f_lp, f_a, f_cl, f_cd)
    return dict(log_rho=f_lrho, log_p=f_lp, a_sound=f_a, C_L=f_cl, C_D=f_cd), check


def two_phase_reason(problem: Problem) -> str | None:
    """None when the collocation baselines can transcribe the vehicle (two burn phases: stage 1 from lift-off to
    its separation, then the last stage to a free cutoff), else why not (one phrase)."""
    ph = problem.vehicle.phases
    if len(ph) != 2 or [p.stage for p in ph] != [1, 2]:
        return f"the collocation transcribes two burn phases; this vehicle has {len(ph)}"
    return None


def require_two_phases(problem: Problem) -> None:
    """ProblemError unless the collocation baselines can transcribe the vehicle (two_phase_reason)."""
    why = two_phase_reason(problem)
    if why is not None:
        raise ProblemError("stage", "a vehicle of two stages without boosters, coasts or a fairing for the "
                           "collocation baselines", len(problem.vehicle.phases), why)


def build_model(problem: Problem, aero_interp: str = AERO_SMOOTH):
    """CasADi functions of the smooth model: f(x_scaled, alpha, stage) -> dx/dt scaled, and q(x_scaled)."""
    import casadi as ca

    tabs, check = casadi_tables(problem, aero_interp)
    f_lrho, f_lp, f_a, f_cl, f_cd = (tabs[k] for k in ("log_rho", "log_p", "a_sound", "C_L", "C_D"))
    v, mi = problem.vehicle, problem.mission
    require_two_phases(problem)
    S, mu, R0 = v.reference_area, mi.mu, mi.R0
    xs = ca.MX.sym("x", 5)
    u = ca.MX.sym("alpha")
    x = xs * SCALE
    V, gam, m, hh = x[0], x[1], x[2], x[3]
    r = R0 + hh
    rho_ = ca.exp(f_lrho(hh))
    p_ = ca.exp(f_lp(hh))
    M = ca.fmin(V / f_a(hh), MACH_TOP - 1e-6)
    uu = ca.vertcat(u, M)
    CL, CD = f_cl(uu), f_cd(uu)
    q = 0.5 * rho_ * V ** 2
    g = mu / r ** 2
    funcs = {}
    for stage, ph in enumerate(v.phases, 1):
        T = ca.fmax(ph.vacuum_thrust - ph.exit_area * p_, 0.0)
        md = ph.mass_flow
        dV = (T * ca.cos(u) - q * S * CD) / m - g * ca.sin(gam)
        dg = (T * ca.sin(u) + q * S * CL) / (m * V) - (g / V - V / r) * ca.cos(gam)
        dx = ca.vertcat(dV, dg, -md, V * ca.sin(gam), V * ca.cos(gam) / r) / SCALE
        funcs[stage] = ca.Function(f"f{stage}", [xs, u], [dx])
    fq = ca.Function("q", [xs], [q])
    return funcs, fq, check


def _model_check(P, tab, f_lrho, f_lp, f_a, f_cl, f_cd) -> dict:
    """Largest relative error of the smooth interpolants against the exact model (rho as the dynamics see it,
    scaled by data.density_scale), on 0-300 km and the flight box."""
    from ..model.physics import aero_v
    h = np.linspace(0.0, 300e3, 3001) + 37.0
    rho, p, a, _ = atmosphere_v(h, tab, P)
    e_rho = np.max(np.abs(np.exp(np.array(f_lrho(h)).ravel()) / rho - 1))
    e_p = np.max(np.abs(np.exp(np.array(f_lp(h)).ravel()) / p - 1))
    e_a = np.max(np.abs(np.array(f_a(h)).ravel() / a - 1))
    al = np.radians(np.linspace(-20, 20, 81)) + 1e-4
    ma = np.linspace(0.05, 30.0, 300)
    A, Mm = np.meshgrid(al, ma, indexing="ij")
    cl, cd = aero_v(A.ravel(), Mm.ravel(), tab)
    pts = np.vstack([A.ravel(), Mm.ravel()])
    cl_s, cd_s = np.array(f_cl(pts)).ravel(), np.array(f_cd(pts)).ravel()
    return dict(max_rel_err_rho=float(e_rho), max_rel_err_p=float(e_p), max_rel_err_a=float(e_a),
                max_abs_err_cl=float(np.max(np.abs(cl_s - cl))), max_abs_err_cd=float(np.max(np.abs(cd_s - cd))),
                max_cd=float(np.max(cd)))


# ---------------------------------------------------------------------------------------------
# The NLP

def _radau():
    import casadi as ca
    tau = np.append(0.0, ca.collocation_points(DEGREE, "radau"))
    C = np.zeros((DEGREE + 1, DEGREE + 1))   # C[r, j]: derivative of basis r at point j
    D = np.zeros(DEGREE + 1)                # basis values at tau = 1
    for r_ in range(DEGREE + 1):
        coeff = np.array([1.0])
        for s in range(DEGREE + 1):
            if s != r_:
                coeff = np.convolve(coeff, [1.0, -tau[s]]) / (tau[r_] - tau[s])
        D[r_] = np.polyval(coeff, 1.0)
        dcoeff = np.polyder(coeff)
        for j in range(DEGREE + 1):
            C[r_, j] = np.polyval(dcoeff, tau[j])
    return tau, C, D


class _NLP:
    """Two-phase Radau collocation built once; solved for several q*alpha limits and initial guesses.

    X[ph] holds the scaled states at every mesh and collocation point of phase ph (V, gamma, m, h, beta, and
    theta in the attitude formulation); U[ph] the control per interval: alpha (rad) or d theta/dt / RATE_SCALE.
    """

    def __init__(self, problem: Problem, n1: int, n2: int, aero_interp: str = AERO_SMOOTH,
                 ipopt_options: dict | None = None):
        import casadi as ca
        self.problem = problem
        self.n = (n1, n2)
        self.aero_interp = aero_interp
        self.funcs, self.fq, self.model_check = build_model(problem, aero_interp)
        self.tau, C, D = _radau()
        v, mi, c = problem.vehicle, problem.mission, problem.constraints
        self.rate_max = c.pitch_rate_max
        self.attitude = self.rate_max is not None
        self.formulation = "attitude" if self.attitude else "alpha"
        nx = 6 if self.attitude else 5
        self.t0 = mi.t0
        self.t1 = mi.t0 + v.t1
        self.t2 = mi.t0 + v.t2
        opti = ca.Opti()
        self.opti = opti
        self.qa_lim = opti.parameter()
        self.tf = opti.variable()
        opti.set_initial(self.tf, 0.5 * (self.t1 + self.t2))
        opti.subject_to(opti.bounded(self.t1 + 1.0, self.tf, self.t2))
        lo = np.array([V_LO_M_S, -math.pi / 2, 0.0, H_LO_M, -1.0]) / SCALE
        hi = np.array([V_HI_M_S, math.pi / 2 + 0.3, 2 * v.liftoff_mass, H_HI_M, 10.0]) / SCALE
        if self.attitude:
            lo, hi = np.append(lo, THETA_LO), np.append(hi, THETA_HI)
        self.X, self.U = [], []     # per phase: X (nx, n*(d+1)+1), U (n,)
        y0 = initial_state(problem) / SCALE
        y0[3] = mi.h0 / SCALE[3]
        if self.attitude:
            y0 = np.append(y0, mi.gamma0)   # alpha = 0 at lift-off
        x_prev_end = None
        for ph, n in ((1, n1), (2, n2)):
            X = opti.variable(nx, n * (DEGREE + 1) + 1)
            U = opti.variable(n)
            self.X.append(X)
            self.U.append(U)
            for i in range(nx):
                opti.subject_to(opti.bounded(lo[i], X[i, :], hi[i]))
            # The collocation points of every interval (its start is the previous interval's end, or the
            # phase's start, already constrained there).
            pts = [k * (DEGREE + 1) + j for k in range(n) for j in range(1, DEGREE + 1)]
            if self.attitude:
                opti.subject_to(opti.bounded(-self.rate_max / RATE_SCALE, U, self.rate_max / RATE_SCALE))
                al = X[5, pts] - X[1, pts]
                opti.subject_to(opti.bounded(-c.alpha_max, al, c.alpha_max))
                qa = self.fq.map(len(pts))(X[:5, pts]) * al
                opti.subject_to(opti.bounded(-1.0, qa / self.qa_lim, 1.0))
            else:
                opti.subject_to(opti.bounded(-c.alpha_max, U, c.alpha_max))
            if ph == 1:
                opti.subject_to(X[:, 0] == y0)
                dur = self.t1 - self.t0
            else:
                drop = np.zeros(nx)
                drop[2] = v.phases[0].drop / SCALE[2]
                opti.subject_to(X[:, 0] == x_prev_end - drop)   # theta (and alpha) continuous across staging
                dur = self.tf - self.t1
            hk = dur / n
            # Vectorised over the intervals: cols[r] are the columns of point r of every interval (r = 0 its
            # start, r = DEGREE its end, r = DEGREE + 1 the next interval's start).
            cols = [[k * (DEGREE + 1) + r_ for k in range(n)] for r_ in range(DEGREE + 2)]
            fmap = self.funcs[ph].map(n)
            Ut = U.T
            for j in range(1, DEGREE + 1):
                xp = sum(C[r_, j] * X[:, cols[r_]] for r_ in range(DEGREE + 1))
                Xj = X[:, cols[j]]
                if self.attitude:
                    rhs = ca.vertcat(fmap(Xj[:5, :], Xj[5, :] - Xj[1, :]), Ut * RATE_SCALE)
                else:
                    rhs = fmap(Xj, Ut)
                opti.subject_to(xp == hk * rhs)
            x_end = sum(D[r_] * X[:, cols[r_]] for r_ in range(DEGREE + 1))
            opti.subject_to(X[:, cols[DEGREE + 1]] == x_end)
            if not self.attitude:
                qmap = self.fq.map(n)
                for j in range(DEGREE + 1):   # the interval's start and its Radau points (the last is its end)
                    opti.subject_to(opti.bounded(-1.0, qmap(X[:, cols[j]]) * Ut / self.qa_lim, 1.0))
            x_prev_end = X[:, -1]
        xf = self.X[1][:, -1]
        opti.subject_to(xf[3] == problem.target_altitude / SCALE[3])
        opti.subject_to(xf[0] == mi.v_f / SCALE[0])
        opti.subject_to(xf[1] == mi.gamma_f / SCALE[1])
        opti.minimize((self.tf - self.t1) / 100.0)
        opti.solver("ipopt", dict(IPOPT_OPTIONS, **(POLISH_IPOPT_OPTIONS if aero_interp == AERO_EXACT else {}),
                                  **(ipopt_options or {})))

    # ---- times of every column of X in each phase
    def times(self, tf: float):
        out = []
        for ph, n in ((1, self.n[0]), (2, self.n[1])):
            a, b = (self.t0, self.t1) if ph == 1 else (self.t1, tf)
            hk = (b - a) / n
            t = [a + hk * (k + self.tau[j]) for k in range(n) for j in range(DEGREE + 1)]
            out.append(np.append(t, b))
        return out

    def set_guess(self, guess: dict):
        set_phase_guess(self, guess)

    def solve(self, qa_lim: float):
        ok, status, iters, wall, sol = solve_opti(self, qa_lim)
        return ok, status, iters, wall, phase_values(self, sol)


def set_phase_guess(nlp, guess: dict) -> None:
    """Initial values of a two-phase NLP (its opti, tf, X and U per phase; multipliers when the guess has them)."""
    o = nlp.opti
    o.set_initial(nlp.tf, guess["tf"])
    for ph in range(2):
        o.set_initial(nlp.X[ph], guess["X"][ph])
        o.set_initial(nlp.U[ph], guess["U"][ph])
    if "lam_g" in guess:
        o.set_initial(o.lam_g, guess["lam_g"])


def run_opti(o):
    """(success, IPOPT status, iterations, wall s, solution or debug values) of one CasADi Opti solve; an IPOPT
    failure is a result, not an exception."""
    t = time.perf_counter()
    try:
        sol = o.solve()
        ok = True
    except RuntimeError:
        sol = o.debug
        ok = False
    wall = time.perf_counter() - t
    st = o.stats()
    ok = ok and bool(st.get("success", False))
    return ok, st.get("return_status", "unknown"), int(st.get("iter_count", -1)), wall, sol


def solve_opti(nlp, qa_lim: float):
    """run_opti of the NLP at this q*alpha limit."""
    nlp.opti.set_value(nlp.qa_lim, qa_lim)
    return run_opti(nlp.opti)


def phase_values(nlp, sol) -> dict:
    """tf, the states and controls per phase and the multipliers of a solved (or debug) NLP, as arrays."""
    return dict(tf=float(sol.value(nlp.tf)), X=[np.array(sol.value(x)) for x in nlp.X],
                U=[np.atleast_1d(np.array(sol.value(u))) for u in nlp.U], lam_g=np.array(sol.value(nlp.opti.lam_g)))


# ---------------------------------------------------------------------------------------------
# Initial guesses

def track_attitude(edges, target, theta0: float, rate_max: float, hold=None):
    """(rate per interval (n,), theta at the edges (n + 1,)): theta starts at theta0 and chases target (at the
    edges) knot to knot within |rate| <= rate_max, linear inside an interval; rate 0 where hold (n,) is set."""
    n = len(edges) - 1
    rate = np.empty(n)
    th_k = np.empty(n + 1)
    th_k[0] = theta0
    for k in range(n):
        dt = edges[k + 1] - edges[k]
        rate[k] = 0.0 if hold is not None and hold[k] else np.clip((target[k + 1] - th_k[k]) / dt, -rate_max, rate_max)
        th_k[k + 1] = th_k[k] + rate[k] * dt
    return rate, th_k


def _guess_from_flight(nlp: _NLP, t_fl, y_fl, alpha_fl, tf: float, theta_fl=None) -> dict:
    """Interpolate a forward flight (t, y rows V gamma m r beta, alpha; optionally theta) onto the mesh.

    The mass is set from the constant mass flows (it is known exactly). In the attitude formulation the
    guess's theta tracks the flight's gamma + alpha (or theta_fl) within the pitch-rate limit.
    """
    prob = nlp.problem
    R0 = prob.mission.R0
    v = prob.vehicle
    s1, s2 = v.stages
    ts = nlp.times(tf)
    t_fl = np.asarray(t_fl, float)
    y = np.asarray(y_fl, float).copy()
    y[:, 3] -= R0
    alpha_fl = np.asarray(alpha_fl, float)
    th_fl = y[:, 1] + alpha_fl if theta_fl is None else np.asarray(theta_fl, float)
    X, U = [], []
    theta0 = prob.mission.gamma0
    for ph, t in enumerate(ts):
        # Phase 2 is time-stretched so the flight's end maps to tf.
        if ph == 1 and t_fl[-1] > nlp.t1:
            tq = nlp.t1 + (t - nlp.t1) * (t_fl[-1] - nlp.t1) / (tf - nlp.t1)
        else:
            tq = t
        sel = (t_fl <= nlp.t1 + 1e-9) if ph == 0 else (t_fl >= nlp.t1 - 1e-9)
        tt, yy, aa, th = t_fl[sel], y[sel], alpha_fl[sel], th_fl[sel]
        if tt.size < 2:
            tt, yy, aa, th = t_fl, y, alpha_fl, th_fl
        Xi = np.vstack([np.interp(tq, tt, yy[:, i]) for i in range(5)]) / SCALE[:, None]
        if ph == 0:
            Xi[2] = (v.liftoff_mass - s1.mass_flow * (t - nlp.t0)) / SCALE[2]
        else:
            m1 = v.liftoff_mass - s1.mass_flow * (nlp.t1 - nlp.t0) - s1.inert_mass
            Xi[2] = (m1 - s2.mass_flow * (t - nlp.t1)) / SCALE[2]
        n = nlp.n[ph]
        starts = np.arange(n) * (DEGREE + 1)
        if nlp.attitude:
            # Rate-limited tracking of the flight's attitude, knot to knot; theta linear inside an interval.
            edges = np.append(t[starts], t[-1])
            target = np.interp(np.append(tq[starts], tq[-1]), tt, th)
            rate, th_k = track_attitude(edges, target, theta0, nlp.rate_max)
            k_of = np.minimum(np.arange(t.size) // (DEGREE + 1), n - 1)
            Xi = np.vstack([Xi, th_k[k_of] + rate[k_of] * (t - edges[k_of])])
            theta0 = th_k[-1]
            U.append(rate / RATE_SCALE)
        else:
            U.append(np.interp(tq[starts], tt, aa))
        X.append(Xi)
    return dict(tf=tf, X=X, U=U)


def guess_linear(nlp: _NLP, tf: float = 250.0) -> dict:
    """A crude guess: V, gamma and h linear in time between the boundary values, exact mass, alpha = 0."""
    mi, v = nlp.problem.mission, nlp.problem.vehicle
    t = np.linspace(nlp.t0, tf, 400)
    s = (t - t[0]) / (t[-1] - t[0])
    V = mi.initial_speed + (mi.v_f - mi.initial_speed) * s
    gam = mi.gamma0 + (mi.gamma_f - mi.gamma0) * s
    h = mi.h0 + (nlp.problem.target_altitude - mi.h0) * s
    s1, s2 = v.stages
    m = np.where(t <= nlp.t1, v.liftoff_mass - s1.mass_flow * (t - nlp.t0),
                 v.liftoff_mass - s1.propellant_mass - s1.inert_mass - s2.mass_flow * (t - nlp.t1))
    beta = 0.1 * s
    y = np.column_stack([V, gam, m, h + mi.R0, beta])
    return _guess_from_flight(nlp, t, y, np.zeros_like(t), tf)


def guess_program(nlp: _NLP, alpha_program: dict | None = None) -> dict:
    """A forward flight of an eq 9 alpha program (the problem's own, or the given section) to h_f or t2."""
    prob = nlp.problem if alpha_program is None else nlp.problem.replace(alpha_program=alpha_program)
    P, tab = pack(prob)
    fl = fly(prob, ProgramAlpha(P), prob.mission.t0, initial_state(prob), nlp.t2, stop_altitude=prob.target_altitude,
             P=P, tab=tab, max_step=1.0)
    tf = float(min(max(fl.t[-1], nlp.t1 + 20.0), nlp.t2))
    return _guess_from_flight(nlp, fl.t, fl.y, fl.alpha, tf)


NETWORK_COLUMNS = ("t", "V", "gamma", "m", "h", "beta")   # a network trajectory's columns the guess needs


def guess_network(nlp: _NLP, network) -> dict:
    """The network's trajectory (a solver.network Solution, or its `trajectory` dict: t, V, gamma, m, h, beta,
    alpha and/or theta, SI) interpolated onto the mesh, t_f from its last point."""
    traj = getattr(network, "trajectory", network)
    if not isinstance(traj, dict):
        raise ValueError(f"network guess: expected a Solution or a trajectory dict, got {type(network).__name__}")
    missing = [k for k in NETWORK_COLUMNS if k not in traj] + ([] if "alpha" in traj or "theta" in traj else
                                                                ["alpha or theta"])
    if missing:
        raise ValueError(f"network guess: the trajectory lacks column(s) {', '.join(missing)}")
    t = np.asarray(traj["t"], float)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError(f"network guess: the trajectory's t must be finite and non-decreasing with >= 2 points "
                         f"(got {t.size} points)")
    gam = np.asarray(traj["gamma"], float)
    theta = np.asarray(traj["theta"], float) if "theta" in traj else None
    alpha = np.asarray(traj["alpha"], float) if "alpha" in traj else theta - gam
    y = np.column_stack([traj["V"], gam, traj["m"], np.asarray(traj["h"], float) + nlp.problem.mission.R0,
                         traj["beta"]])
    # Keep t_f inside the NLP's box (a trajectory past burnout, as the paper mode's, is clipped).
    tf = float(min(max(t[-1], nlp.t1 + 20.0), nlp.t2))
    return _guess_from_flight(nlp, t, y, alpha, tf, theta_fl=theta)


# ---------------------------------------------------------------------------------------------
# The public call

def solve_collocation(problem: Problem, n1: int = N1_DEFAULT, n2: int = N2_DEFAULT, guesses=("linear", "program"),
                      ga_program: dict | None = None, continuation=CONTINUATION, polish: bool = True,
                      verbose: bool = False, stop_at_first: bool = False, network=None,
                      network_continuation=NETWORK_CONTINUATION, ipopt_options: dict | None = None,
                      stop=None, abandon_failed: bool = False) -> CollocationResult:
    """Solve the two-phase minimum-time ascent from each initial guess by q*alpha continuation.

    guesses: names among "linear" (crude), "program" (the problem's eq 9 program flown forward), "ga"
    (the eq 9 program `ga_program` flown forward) and "network" (the trajectory of `network`: a network
    Solution or its trajectory dict; the caller solves the network, since the baselines do not import it).
    Each guess goes through the continuation (`network_continuation` for the network guess) on the smooth
    model, then (polish=True) one solve with the exact bilinear aero tables. The reported optimum is the
    converged run with the smallest t_f; every run's status is kept in `runs`. ipopt_options override
    IPOPT_OPTIONS (e.g. a lower "ipopt.max_cpu_time"); stop() True skips the remaining guesses. abandon_failed:
    a continuation step that fails ends its guess's chain (a looser limit that fails makes the tighter ones
    start from a poor point; a certification needs its answer quickly).
    """
    unknown = [g for g in guesses if g not in ("linear", "program", "ga", "network")]
    if unknown:
        raise ValueError(f"unknown initial guess {unknown[0]!r} (choose from linear, program, ga, network)")
    if "network" in guesses and network is None:
        raise ValueError("the 'network' initial guess needs network= (a network Solution or its trajectory dict)")
    if not guesses:
        raise ValueError("guesses: name at least one initial guess")
    t_all = time.perf_counter()
    nlp = _NLP(problem, n1, n2, AERO_SMOOTH, ipopt_options)
    exact = _NLP(problem, n1, n2, AERO_EXACT, ipopt_options) if polish else None
    t_build = time.perf_counter() - t_all
    qa = problem.constraints.q_alpha_max
    runs = []
    for g in guesses:
        if stop is not None and runs and stop():
            break
        if g == "linear":
            guess = guess_linear(nlp)
        elif g == "program":
            guess = guess_program(nlp)
        elif g == "ga":
            if ga_program is None:
                continue
            guess = guess_program(nlp, ga_program)
        else:
            guess = guess_network(nlp, network)
        stages, vals = [], None
        ok = False
        status = "not run"
        wall = 0.0
        iters = 0
        steps = [(fac, nlp) for fac in (network_continuation if g == "network" else continuation)]
        if exact is not None:
            steps.append((1.0, exact))
        for fac, prog in steps:
            prog.set_guess(guess if vals is None else vals)
            ok, status, it, w, vals = prog.solve(fac * qa)
            wall += w
            iters += max(it, 0)
            stages.append(dict(q_alpha_factor=fac, aero=prog.aero_interp, success=ok, status=status, iterations=it,
                               t_f=vals["tf"], wall_time_s=w))
            log.log(logging.INFO if verbose else logging.DEBUG,
                    "collocation [%s] x%g q*alpha, %s aero: %s, %d iterations, t_f = %.3f s, %.1f s",
                    g, fac, prog.aero_interp, status, it, vals["tf"], w)
            if abandon_failed and not ok:
                break
        runs.append(CollocationRun(guess=g, stages=stages, success=ok and stages[-1]["q_alpha_factor"] == 1.0,
                                   status=status, t_f=vals["tf"], wall_time_s=wall, iterations=iters, solution=vals))
        if stop_at_first and runs[-1].success:
            break
    if not runs:
        raise ValueError("no initial guess could be built (the 'ga' guess needs ga_program=)")
    ok_runs = [r for r in runs if r.success] or runs
    t_best = min(r.t_f for r in ok_runs)
    best = next(r for r in ok_runs if r.t_f <= t_best + TIE_S)   # ties: the earliest guess (the crude one first)
    check = dict(smooth=nlp.model_check, exact=exact.model_check if exact is not None else None)
    return _finish(exact or nlp, best, runs, t_build, time.perf_counter() - t_all, check)


def _finish(nlp: _NLP, best: CollocationRun, runs: list, t_build: float, t_total: float,
            check: dict) -> CollocationResult:
    prob = nlp.problem
    vals = best.solution
    tf = vals["tf"]
    ts = nlp.times(tf)
    R0 = prob.mission.R0
    # Every point, phase 1 then phase 2 (t1 appears twice: before and after the drop; so does every interval
    # end, as the next interval's start).
    t_all, y_all, a_all, th_all = [], [], [], []
    knots, ctrl, th_knots = [], [], []
    for ph in range(2):
        X = np.asarray(vals["X"][ph])
        U = vals["U"][ph]
        n = nlp.n[ph]
        starts = np.arange(n) * (DEGREE + 1)
        y = (X[:5] * SCALE[:, None]).T.copy()
        y[:, 3] += R0
        t_all.append(ts[ph])
        y_all.append(y)
        if nlp.attitude:
            th = X[5]
            th_all.append(th)
            a_all.append(th - y[:, 1])
            th_knots.append(th[starts])
            ctrl.append(U * RATE_SCALE)
        else:
            idx = np.minimum(np.arange(X.shape[1]) // (DEGREE + 1), n - 1)
            a_all.append(U[idx])
            ctrl.append(U)
        knots.append(ts[ph][starts])
    knots = np.append(np.concatenate(knots), tf)
    ctrl = np.concatenate(ctrl)
    t = np.concatenate(t_all)
    y = np.concatenate(y_all)
    a = np.concatenate(a_all)
    if nlp.attitude:
        theta_all = np.concatenate(th_all)
        theta_knots = np.append(np.concatenate(th_knots), theta_all[-1])
        gamma_knots = np.interp(knots, t, y[:, 1])   # gamma is continuous: duplicates at a time agree
        alpha_out, rates = theta_knots - gamma_knots, ctrl
        traj = trajectory_from_states(prob, t, y, a, theta=theta_all)
        ctl = PiecewiseAttitude(knots, theta_knots)
        max_rate = float(np.max(np.abs(rates)))
        jump = 0.0
    else:
        theta_knots = rates = None
        alpha_out = ctrl
        traj = trajectory_from_states(prob, t, y, a)
        ctl = PiecewiseAlpha(knots, ctrl, saturated=False)
        # theta_dot (pitch_rate) skips the zero-length steps, where piecewise-constant alpha makes theta jump.
        same = np.diff(t) == 0
        jump = float(np.max(np.abs(np.diff(traj["theta"])[same]), initial=0.0))
        max_rate = math.inf if jump > JUMP_TOL_RAD else float(np.max(np.abs(traj["theta_dot"])))
    summ = terminal_summary(prob, traj)
    wall = t_build + best.wall_time_s
    lim = prob.constraints.pitch_rate_max
    summ.update(status=best.status, success=best.success, guess=best.guess, wall_time_s=wall, build_time_s=t_build,
                total_wall_time_s=t_total,
                iterations=best.iterations, iterations_all_runs=sum(r.iterations for r in runs), n_intervals=list(nlp.n), degree=DEGREE,
                q_alpha_max_on_mesh=float(np.max(np.abs(traj["q_alpha"]))), formulation=nlp.formulation,
                max_pitch_rate_deg_s=math.degrees(max_rate),
                pitch_rate_limit_deg_s=math.degrees(lim) if lim is not None else math.nan,
                max_attitude_jump_deg=math.degrees(jump))
    # Re-simulation with the exact model: same-time divergence at the interval boundaries, and the
    # re-flown trajectory's own terminal state at t_f. (Flying on to an h_f event is ill-posed here: gamma_f = 0
    # makes h_f the apex, so a re-flight a few metres low never crosses it.)
    n1 = nlp.n[0]
    b1 = np.arange(0, n1 * (DEGREE + 1) + 1, DEGREE + 1)          # phase-1 boundaries incl. its end (pre-drop)
    b2 = np.arange(DEGREE + 1, nlp.n[1] * (DEGREE + 1) + 1, DEGREE + 1)   # phase-2 boundaries after t1
    t_ref = np.concatenate([ts[0][b1], ts[1][b2]])
    y_ref = np.concatenate([y_all[0][b1], y_all[1][b2]])
    P, tab = pack(prob)
    resim, refl, refl_traj = resimulate_baseline(prob, t_ref, y_ref, ctl, tf, P=P, tab=tab)
    return CollocationResult(status=best.status, success=best.success, guess=best.guess, t_f=tf, wall_time_s=wall,
                             total_wall_time_s=t_total, build_time_s=t_build, iterations=best.iterations,
                             n_intervals=tuple(nlp.n), runs=runs, summary=summ, trajectory=traj, knots=knots,
                             alpha=alpha_out, resim=resim, reflight=refl, reflight_trajectory=refl_traj,
                             model_check=check, formulation=nlp.formulation, theta=theta_knots, pitch_rate=rates)
