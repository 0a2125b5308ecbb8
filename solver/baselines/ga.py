"""GA baseline (the paper's section 4): pymoo's GA over the four eq 9 alpha-program parameters.

Each individual is flown forward with the continuous model (a fixed-step Numba RK4 of solver.physics.eom,
see fastsim.py) until it reaches h_f, hits the ground, stalls or burns out at t2. The vehicle flies a pitch
attitude theta that follows gamma + the program's alpha within the pitch-rate limit
(constraints.pitch_rate_max; with the limit off it is the program itself), so every flight respects the
limit by construction. The fitness is the flight time plus penalties (docs/BASELINES.md), with q*alpha
taken on the flown alpha = theta - gamma:

    J = t_f + W * [ max(0, |V - V_f| / (TOL_V V_f) - 1) + max(0, |gamma - gamma_f| / TOL_GAMMA - 1)
                    + max(0, h_f - h_end) / TOL_H + max(0, max|q alpha| / (q alpha)_max - 1) / TOL_QA ]

with W = 100 s per tolerance unit, TOL_V and TOL_GAMMA the problem's tolerances (Problem.tolerances: 0.5 %
and 0.5 deg by default, the propellant margin's), TOL_H = 1 km and TOL_QA = 1 % of the limit. t_f is the time at h_f, or t2 when the target is not reached.
Every evaluation is recorded, so the report can also show the best individual that respects q*alpha and the
best one within the terminal tolerances. The best individual is re-flown at rtol 1e-10 with solver.simulate,
with the same attitude history (PiecewiseAttitude on the RK4 flight's own theta).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..model.constants import DEG, TARGET_ALTITUDE_TOLERANCE_M
from ..model.params import P_T2, pack
from ..model.problem import Problem
from ..model.program import ST_TARGET, STATUS_NAMES
from ..model.simulate import PiecewiseAttitude, initial_state
from ..model.trajectory import build_trajectory
from .common import resimulate_baseline, terminal_summary
from .fastsim import (NR, REC_THETA, core_tables, R_GAMMA, R_M, R_MAXALPHA, R_MAXQ, R_MAXQA, R_MAXRATE, R_R,
                      R_STATUS, R_T, R_V, rk4_batch, rk4_program)

#: Design variables: (t0 = vertical_time s, alpha_max = A1 rad, time_constant s, stage-2 amplitude A2 rad).
VAR_NAMES = ("vertical_time_s", "alpha_max_rad", "time_constant_s", "stage2_amplitude_rad")
#: Bounds. A1 >= 0 makes the stage-1 hump a pitch-over (alpha = -A1 at its peak); |A1|, |A2| <= 20 deg keeps
#: |alpha| <= constraints.alpha_max (eq 9's hump peaks at exactly its amplitude). They are clipped to the
#: problem's alpha_max when that is smaller.
LOWER = np.array([0.0, 0.0, 2.0, -20.0 * DEG])
UPPER = np.array([30.0, 20.0 * DEG, 100.0, 20.0 * DEG])

PENALTY_WEIGHT_S = 100.0     # s per tolerance unit
TOL_H_M = TARGET_ALTITUDE_TOLERANCE_M   # m, altitude shortfall unit
TOL_QA_REL = 0.01            # fraction of the q*alpha limit
DT_GA_S = 0.2                # s, RK4 step of the GA's flights (aligned to t0, t1 and t2)
ATTITUDE_JUMP_S = 1e-7       # s, width of the t1 attitude jump in the re-flown control (rate limit off only)


@dataclass
class GAResult:
    x: np.ndarray                  #: best design (VAR_NAMES)
    fitness: float
    n_evals: int
    n_gen: int
    pop_size: int
    seed: int
    wall_time_s: float
    fast: dict                     #: the best flight in the GA's RK4: status, t_f, terminal errors, max q*alpha
    summary: dict                  #: terminal_summary of the RK4 trajectory, plus GA and pitch-rate fields
    trajectory: dict               #: trajectory columns of the RK4 flight (with theta, theta_dot)
    reflight: dict                 #: the best re-flown at rtol 1e-10 to the same final time (terminal_summary)
    reflight_trajectory: dict
    resim: dict                    #: same-time divergence RK4 vs rtol 1e-10 (Solution.resim keys, + "flight")
    history: list = field(default_factory=list)      #: best fitness per generation
    archive: dict = field(default_factory=dict)      #: every evaluation: X, F, terminal figures
    notable: dict = field(default_factory=dict)      #: best within q*alpha, best within terminal tolerances

    def params(self) -> dict:
        return program_dict(self.x)


def program_dict(x) -> dict:
    """The alpha_program section (Problem.replace) of design x."""
    return dict(vertical_time=float(x[0]), alpha_max=float(x[1]), time_constant=float(x[2]),
                stage2_amplitude=float(x[3]))


def bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = LOWER.copy(), UPPER.copy()
    hi[0] = min(hi[0], np.nextafter(problem.vehicle.t1, 0.0))   # a problem's vertical rise ends before separation
    amax = problem.constraints.alpha_max
    hi[1] = min(hi[1], amax)
    lo[3], hi[3] = max(lo[3], -amax), min(hi[3], amax)
    return lo, hi


def fitness(problem: Problem, res: np.ndarray) -> np.ndarray:
    """J (s) from rk4_batch result rows (the formula in the module docstring)."""
    mi = problem.mission
    TOL_V_REL, TOL_GAMMA_RAD = problem.tolerances
    t_f = res[:, R_T] - mi.t0
    h_end = res[:, R_R] - mi.R0
    reached = res[:, R_STATUS] == ST_TARGET
    eV = np.maximum(np.abs(res[:, R_V] - mi.v_f) / (TOL_V_REL * mi.v_f) - 1.0, 0.0)
    eg = np.maximum(np.abs(res[:, R_GAMMA] - mi.gamma_f) / TOL_GAMMA_RAD - 1.0, 0.0)
    eh = np.where(reached, 0.0, np.maximum(problem.target_altitude - h_end, 0.0) / TOL_H_M)
    eq = np.maximum(res[:, R_MAXQA] / problem.constraints.q_alpha_max - 1.0, 0.0) / TOL_QA_REL
    return t_f + PENALTY_WEIGHT_S * (eV + eg + eh + eq)


class _Evaluator:
    """Vectorised evaluation of a population with the Numba RK4; records every evaluation."""

    def __init__(self, problem: Problem, dt: float):
        self.problem = problem
        self.P, self.tab = pack(problem)
        self.y0 = initial_state(problem)
        self.dt = dt
        self.X, self.R, self.F = [], [], []

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=np.float64)
        out = np.empty((X.shape[0], NR))
        rk4_batch(self.P, X, self.y0, self.problem.mission.t0, self.dt, self.problem.target_altitude, *core_tables(self.tab), out)
        F = fitness(self.problem, out)
        self.X.append(X.copy())
        self.R.append(out)
        self.F.append(F)
        return F

    def archive(self) -> dict:
        if not self.X:
            return dict(X=np.zeros((0, 4)), R=np.zeros((0, NR)), F=np.zeros(0))
        return dict(X=np.concatenate(self.X), R=np.concatenate(self.R), F=np.concatenate(self.F))


@dataclass
class FastFlight:
    """The GA's RK4 flight of one design: rows at the start, every step end and twice at t1 (before and
    after the stage-1 drop)."""
    res: np.ndarray          #: the NR result values (fastsim R_*)
    t: np.ndarray
    y: np.ndarray            #: (n, 5): V, gamma, m, r, beta
    theta: np.ndarray        #: rad, pitch attitude, linear in time between rows
    alpha: np.ndarray        #: rad, flown alpha = theta - gamma
    problem: Problem         #: the problem with the design's alpha_program
    P: np.ndarray
    tab: tuple

    def trajectory(self) -> dict:
        """The reported columns (solver.model.trajectory), theta and theta_dot from the flight's own attitude."""
        y = self.y
        return build_trajectory(self.problem, dict(t=self.t, V=y[:, 0], gamma=y[:, 1], m=y[:, 2], r=y[:, 3],
                                                   beta=y[:, 4], alpha=self.alpha, theta=self.theta))

    @property
    def max_jump(self) -> float:
        """rad, the largest attitude jump (two rows at one time: t1; nonzero only with the limit off)."""
        same = np.flatnonzero(np.diff(self.t) == 0.0)
        return float(np.max(np.abs(self.theta[same + 1] - self.theta[same]), initial=0.0))

    @property
    def jumps(self) -> bool:
        return self.max_jump > 0.0

    def control(self) -> PiecewiseAttitude:
        """The same attitude for solver.simulate.fly. With the rate limit off theta jumps at t1; the
        post-jump knot moves ATTITUDE_JUMP_S later so that fly's segment ending at t1 keeps the pre-jump line."""
        t, th = self.t.copy(), self.theta
        same = np.flatnonzero(np.diff(t) == 0.0) + 1
        jump = same[th[same] != th[same - 1]]
        t[jump] += ATTITUDE_JUMP_S
        keep = np.ones(t.size, bool)
        keep[np.setdiff1d(same, jump)] = False     # a repeated knot without a jump adds nothing
        return PiecewiseAttitude(t[keep], th[keep])


def flight(problem: Problem, x, dt: float = DT_GA_S) -> FastFlight:
    """The RK4 flight of design x under the rate-limited attitude."""
    prob = problem.replace(alpha_program=program_dict(x))
    P, tab = pack(prob)
    y0 = initial_state(prob)
    nmax = int(math.ceil((P[P_T2] - prob.mission.t0) / dt)) + 8
    rt, ry, res = np.empty(nmax), np.empty((nmax, 6)), np.empty(NR)
    n = rk4_program(P, y0, prob.mission.t0, dt, prob.target_altitude, *core_tables(tab), rt, ry, res)
    t, y, theta = rt[:n].copy(), ry[:n, :5].copy(), ry[:n, REC_THETA].copy()
    return FastFlight(res=res, t=t, y=y, theta=theta, alpha=theta - y[:, 1], problem=prob, P=P, tab=tab)


def fast_flight(problem: Problem, x, dt: float = DT_GA_S):
    """The RK4 flight of design x: (result row, t, y, flown alpha, problem, P, tab); see `flight`."""
    f = flight(problem, x, dt)
    return f.res, f.t, f.y, f.alpha, f.problem, f.P, f.tab


def _rate_fields(problem: Problem, traj: dict, jump: float) -> dict:
    """max_pitch_rate_deg_s (inf if the attitude jumps, as the collocation reports it), max_attitude_jump_deg
    and pitch_rate_limit_deg_s (nan when off)."""
    lim = problem.constraints.pitch_rate_max
    top = math.inf if jump > 0.0 else math.degrees(float(np.max(np.abs(traj["theta_dot"]))))
    return dict(max_pitch_rate_deg_s=top, max_attitude_jump_deg=math.degrees(jump),
                pitch_rate_limit_deg_s=math.degrees(lim) if lim is not None else math.nan)


def _row_dict(problem: Problem, x, r, f) -> dict:
    mi = problem.mission
    return dict(x=program_dict(x), fitness=float(f), status=STATUS_NAMES[int(r[R_STATUS])],
                t_f_s=float(r[R_T] - mi.t0), h_end_m=float(r[R_R] - mi.R0), dV_m_s=float(r[R_V] - mi.v_f),
                dV_rel=float((r[R_V] - mi.v_f) / mi.v_f), dgamma_deg=math.degrees(r[R_GAMMA] - mi.gamma_f),
                final_mass_kg=float(r[R_M]), max_q_alpha=float(r[R_MAXQA]), max_q_pa=float(r[R_MAXQ]),
                max_abs_alpha_deg=math.degrees(r[R_MAXALPHA]), max_pitch_rate_deg_s=math.degrees(r[R_MAXRATE]))


def run_ga(problem: Problem, pop_size: int = 50, n_gen: int = 100, seed: int = 1, dt: float = DT_GA_S,
           verbose: bool = False) -> GAResult:
    """pymoo GA (SBX crossover, polynomial mutation, tournament selection: pymoo's defaults) on eq 9's
    four parameters. Reproducible with `seed`."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize

    ev = _Evaluator(problem, dt)
    lo, hi = bounds(problem)

    class AlphaProgramProblem(PymooProblem):
        def __init__(self):
            super().__init__(n_var=4, n_obj=1, xl=lo, xu=hi)

        def _evaluate(self, X, out, *args, **kwargs):
            out["F"] = ev(X)

    history: list = []

    def callback(algorithm):
        history.append(float(algorithm.opt.get("F").min()))

    ev(np.array([[problem.alpha_program.vertical_time, 0.1, 10.0, 0.0]]))   # compile outside the timed run
    ev.X.clear(), ev.R.clear(), ev.F.clear()
    t_start = time.perf_counter()
    res = minimize(AlphaProgramProblem(), GA(pop_size=pop_size, eliminate_duplicates=True), ("n_gen", n_gen),
                   seed=seed, verbose=verbose, callback=callback, save_history=False)
    wall = time.perf_counter() - t_start
    x = np.asarray(res.X, float).ravel()
    best_f = float(np.atleast_1d(res.F)[0])
    arch = ev.archive()

    fl = flight(problem, x, dt)
    r, t, y, prob = fl.res, fl.t, fl.y, fl.problem
    traj = fl.trajectory()
    summ = terminal_summary(prob, traj)
    summ.update(_rate_fields(prob, traj, fl.max_jump), status=STATUS_NAMES[int(r[R_STATUS])], fitness=best_f,
                n_evals=int(arch["F"].size), wall_time_s=wall, params=program_dict(x))
    resim, refl, refl_traj = resimulate_baseline(prob, t, y, fl.control(), float(t[-1]), P=fl.P, tab=fl.tab)
    refl.update(_rate_fields(prob, refl_traj, fl.max_jump))

    # Notable individuals from the whole archive (honest context for the penalised optimum).
    notable = {}
    R, F, X = arch["R"], arch["F"], arch["X"]
    mi = problem.mission
    TOL_V_REL, TOL_GAMMA_RAD = problem.tolerances
    if F.size:
        reached = R[:, R_STATUS] == ST_TARGET
        okV = np.abs(R[:, R_V] - mi.v_f) <= TOL_V_REL * mi.v_f
        okg = np.abs(R[:, R_GAMMA] - mi.gamma_f) <= TOL_GAMMA_RAD
        okq = R[:, R_MAXQA] <= problem.constraints.q_alpha_max
        t_f = R[:, R_T] - mi.t0
        orbit = reached & okV & okg
        if orbit.any():
            i = np.flatnonzero(orbit)[np.argmin(R[orbit, R_MAXQA])]
            notable["orbit_least_q_alpha"] = _row_dict(problem, X[i], R[i], F[i])
            i = np.flatnonzero(orbit)[np.argmin(t_f[orbit])]
            notable["orbit_fastest"] = _row_dict(problem, X[i], R[i], F[i])
        if okq.any():
            # Terminal miss measured in tolerance units (the fitness's terminal terms, without the dead zone).
            miss = (np.abs(R[:, R_V] - mi.v_f) / (TOL_V_REL * mi.v_f) + np.abs(R[:, R_GAMMA] - mi.gamma_f) / TOL_GAMMA_RAD
                    + np.where(reached, 0.0, (problem.target_altitude - (R[:, R_R] - mi.R0)) / TOL_H_M))
            i = np.flatnonzero(okq)[np.argmin(miss[okq])]
            notable["q_alpha_ok_closest_to_orbit"] = _row_dict(problem, X[i], R[i], F[i])
        notable["counts"] = dict(evaluations=int(F.size), reached_h_f=int(reached.sum()), within_terminal=int(orbit.sum()),
                                 within_q_alpha=int(okq.sum()), within_all=int((orbit & okq).sum()))
    fast = _row_dict(problem, x, r, best_f)
    return GAResult(x=x, fitness=best_f, n_evals=int(F.size), n_gen=n_gen, pop_size=pop_size, seed=seed,
                    wall_time_s=wall, fast=fast, summary=summ, trajectory=traj, reflight=refl,
                    reflight_trajectory=refl_traj, resim=resim, history=history, archive=arch, notable=notable)
