"""The margin polish of the dynamic arc models (docs/MODEL.md section 10): the optimiser they share.

An optimal path's commands get a smooth correction alpha_k + sum_i c_i phi_i(t_k) (hat functions phi_i evenly
spaced in time over the arcs after the vertical rise); the model flies it to the speed event V = V_f (not the
tangent top layer) and SLSQP minimises that end time, i.e. maximises the last-stage propellant left, subject to
h = h_f and gamma = gamma_f there. Over the rotating Earth a second stage (finer_stage) corrects the result again
on twice the knots, evenly spaced in arcs, with trust-constr; both stages there search weights scaled by their
effect on the end conditions. The model supplies the flight; this module the bases and the search.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .batched import Evaluations
from .kernels_dynamic import ARC_LANDED, END_GAMMA, END_R, END_STATUS, END_T, N_END

POLISH_MAX_ITERATIONS = 25    # SLSQP iterations at most (best_commands' default; the planar model sets its own)
POLISH_MAX_ITERATIONS_3D = 60  # ... over the rotating Earth: its steeper start needs more (measured, 50 deg: 25 -> none kept)
POLISH_FINE_ITERATIONS = 45    # trust-constr iterations of the 3-D second stage (finer_stage; 90 gained nothing more)
POLISH_FD_STEP = 1e-4         # rad, the finite-difference step of its gradients (planar)
POLISH_FD_STEP_3D = 1e-5      # ... over the rotating Earth (bench/rotating_polish_study.py, 28 cases: at 1e-4 four
                              # polishes kept nothing, at 1e-6 one)
POLISH_ALTITUDE_TOL_M = 1.0   # m: a polished end farther than this from the target altitude is not kept
POLISH_GAMMA_FRACTION = 0.02  # ... nor one off in gamma by more than this fraction of the tolerance
POLISH_RESTORE_EVALUATIONS = 60  # least-squares evaluations that bring SLSQP's last point onto the end conditions
KNOT_SCALE_LIMIT = 100.0      # a scaled weight's unit stays within this factor of the median unit (best_commands)
TRUST_RADIUS = 0.01           # trust-constr's first step (in the searched weights: rad, or scaled rad)
POLISH_TAIL_POINTS = 4096     # points recorded on the polished flight's last segment, at most
LIVE_FRACTION = 0.99          # of alpha_max: inside the kernels' aim (TRACK_FRACTION = 0.995 of the limit)


def hat_basis(t_start: np.ndarray, t_hold: float, k: int) -> np.ndarray | None:
    """(arcs, k) hat functions evenly spaced in time over the arcs starting at or after t_hold (the vertical
    rise's end), 0 before; None when fewer than two arcs are free or k < 1."""
    free = np.flatnonzero(t_start >= t_hold)
    if k <= 0 or free.size < 2:
        return None
    t = t_start[free]
    tau = (t - t[0]) / max(t[-1] - t[0], 1e-9)
    basis = np.zeros((t_start.size, k))
    basis[free] = (np.maximum(0.0, 1.0 - np.abs(tau[:, None] - np.linspace(0.0, 1.0, k)[None, :]) * (k - 1))
                   if k > 1 else 1.0)
    return basis


def arc_basis(t_start: np.ndarray, t_hold: float, k: int) -> np.ndarray | None:
    """hat_basis with the k hat functions evenly spaced in arcs instead of time: denser where the layers are
    (the low ones, quadratic in altitude), i.e. over the pitch-over."""
    return hat_basis(np.where(t_start >= t_hold, np.arange(t_start.size, dtype=float), -1.0), 0.0, k)


def live_commands(commands: np.ndarray, alpha_max: float) -> np.ndarray:
    """The commands moved just inside the alpha the arcs fly at most (kernels_dynamic.TRACK_FRACTION of
    alpha_max): beyond it a small change flies the same arc, and the polish's finite differences see no
    gradient there (measured: three of eight knots dead on the rotating explorer preset at 50 deg, where the
    polish then kept nothing). The rotating model starts from them; the planar one from its commands as
    they are (measured on the family: from these, member 12 kept 91.9 % of the collocation margin instead of
    97.2 %, 00 and 02 gained 0.2 and 2.3 kg)."""
    lim = LIVE_FRACTION * alpha_max
    return np.clip(commands, -lim, lim)


def balanced(first: np.ndarray) -> np.ndarray:
    """An order of rows that starts at arcs `first` in which each half (the kernels' prange gives each of the
    threads a contiguous block) holds long and short flights alike: longest, shortest, next longest, ..."""
    o = np.argsort(first, kind="stable")
    out = np.empty_like(o)
    out[0::2], out[1::2] = o[: (o.size + 1) // 2], o[::-1][: o.size // 2]
    return out


class PartialFlights:
    """best_commands' ends and ends_from built from a model's kernels.

    starts(c0) -> (arcs started, the states at their starts, c0's end row or None) of c0's flight;
    flown_from(states, first, C) -> the ends (N_END columns) of C's rows flown from states[first[i]]. Rows that
    change c0 only past where its flight ended or failed fly c0's flight. When starts gives the end row, a
    single flight (the optimiser's value at a point) keeps its arcs' states, so the finite differences at that
    point fly only the arcs after each knot's change, with no flight of the point itself again."""

    MEMO = 4   # points whose arc states are kept

    def __init__(self, ends: Callable, starts: Callable, flown_from: Callable):
        self._ends, self._starts, self._flown_from = ends, starts, flown_from
        self._memo: dict = {}

    def _started(self, c0: np.ndarray):
        key = c0.tobytes()
        if key not in self._memo:
            if len(self._memo) >= self.MEMO:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = self._starts(c0)
        return self._memo[key]

    def ends(self, C: np.ndarray) -> np.ndarray:
        if C.shape[0] == 1:
            end = self._started(np.ascontiguousarray(C[0]))[2]
            if end is not None:
                return end[None].copy()
        return self._ends(C)

    def ends_from(self, c0: np.ndarray, first: np.ndarray, C: np.ndarray) -> np.ndarray:
        started, states, _ = self._started(np.ascontiguousarray(c0))
        out = np.empty((C.shape[0], N_END))
        fly = first < started
        if fly.any():
            rows = np.flatnonzero(fly)
            rows = rows[balanced(first[rows])]
            out[rows] = self._flown_from(states, first[rows].astype(np.int64), np.ascontiguousarray(C[rows]))
        if not fly.all():
            out[~fly] = self.ends(c0[None])[0]
        return out


def best_commands(base: np.ndarray, basis: np.ndarray, span: float, ends: Callable, r_top: float,
                  gamma_f: float, tol_g: float, t_ref: float, max_iterations: int = POLISH_MAX_ITERATIONS,
                  ends_from: Callable | None = None, stop: Callable | None = None, method: str = "SLSQP",
                  fd_step: float = POLISH_FD_STEP, scaled: bool = False, restore: str = "trf",
                  restore_enough: float = 0.0, bounded: bool = True):
    """(commands, the optimiser's result, path flights) of the earliest acceptable end found, or None.

    ends(C) -> the path_ends rows (kernels_dynamic.END_*) of the flights to the speed event of the command
    rows C (B, arcs). Acceptable: within POLISH_ALTITUDE_TOL_M of r_top, POLISH_GAMMA_FRACTION of the gamma
    tolerance, and earlier than t_ref (the unpolished path's end). Every flight tried, the finite
    differences' too, is a candidate: SLSQP's last iterate need not be one. ends_from(commands, first, C), if
    given, flies row i of C from the state at the start of its arc first[i] of commands' flight (the arcs
    before are the same): the finite differences then skip the arcs their hat function does not reach.
    stop() True ends the search at its next iteration (the best end found so far stands). method: "SLSQP", or
    "trust-constr" (one flight an iteration: no line search). fd_step: the forward differences' step on a weight.
    scaled: each weight searched in units that move the end conditions alike (from the Jacobian at the start);
    restore: scipy least_squares' method for the last Gauss-Newton steps onto the end conditions; restore_enough > 0
    ends them once both end errors are within that fraction of what is acceptable (0: until least_squares stops).
    bounded: trust-constr keeps the weights within +-span (its interior-point method); False leaves them free, as
    the commands are clipped to +-span anyway, and runs its equality-constrained SQP alone.
    """
    from scipy.optimize import least_squares, minimize
    k = basis.shape[1]
    best = [t_ref, None]
    stopped = stop if stop is not None else (lambda: False)

    def commands(X):
        return np.clip(base[None, :] + X @ basis.T, -span, span)

    def values(X):   # (end time, h - h_f per km, gamma - gamma_f per tolerance) of each row of weights
        return scored(X, ends(commands(X)))

    def differences(x, X):   # values(X) for rows X near x, each flown from where its commands leave x's
        c0, C = commands(x[None])[0], commands(X)
        changed = C != c0[None, :]
        first = np.where(changed.any(axis=1), np.argmax(changed, axis=1), C.shape[1])
        return scored(X, ends_from(c0, first, C))

    def scored(X, E):
        ok = E[:, END_STATUS] == ARC_LANDED
        F = np.column_stack([E[:, END_T], (E[:, END_R] - r_top) / 1e3, (E[:, END_GAMMA] - gamma_f) / tol_g])
        F[~ok] = (t_ref + 100.0, -10.0, -10.0)
        good = ok & (np.abs(F[:, 1]) * 1e3 <= POLISH_ALTITUDE_TOL_M) & (np.abs(F[:, 2]) <= POLISH_GAMMA_FRACTION)
        for i in np.flatnonzero(good):
            if F[i, 0] < best[0]:
                best[:] = [F[i, 0], X[i].copy()]
        return F

    ev = Evaluations(values, fd_step, -span, span, None if ends_from is None else differences)

    def halt(*_):
        if stopped():
            raise StopIteration
    sc = np.ones(k)
    if scaled:   # over the rotating Earth an early knot moves the end altitude ~1e4 x as much as a late one
        J0 = ev.jacobian(np.zeros(k))[1:]
        J0 = J0 / np.maximum(np.abs(J0).max(axis=1, keepdims=True), 1e-300)
        c = np.linalg.norm(J0, axis=0)
        c = np.where(c > 0, c, np.median(c[c > 0]) if (c > 0).any() else 1.0)
        sc = np.clip(np.median(c) / c, 1.0 / KNOT_SCALE_LIMIT, KNOT_SCALE_LIMIT)
    objective, gradient = (lambda y: ev.value(sc * y)[0]), (lambda y: ev.jacobian(sc * y)[0] * sc)
    misses, misses_jac = (lambda y: ev.value(sc * y)[1:]), (lambda y: ev.jacobian(sc * y)[1:] * sc[None, :])
    if method == "trust-constr":
        from scipy.optimize import Bounds, NonlinearConstraint
        no_hessian = np.zeros((k, k))   # a quasi-linear model: the trust region, not curvature, bounds its steps
        fit = minimize(objective, np.zeros(k), jac=gradient, hess=lambda c: no_hessian, method="trust-constr",
                       bounds=Bounds(-span / sc, span / sc) if bounded else None,
                       constraints=[NonlinearConstraint(misses, 0.0, 0.0, jac=misses_jac, hess=lambda c, v: no_hessian)],
                       options=dict(maxiter=max_iterations, initial_tr_radius=TRUST_RADIUS), callback=halt)
    else:
        fit = minimize(objective, np.zeros(k), jac=gradient, method="SLSQP", bounds=list(zip(-span / sc, span / sc)),
                       constraints=[dict(type="eq", fun=misses, jac=misses_jac)],
                       options=dict(maxiter=max_iterations, ftol=1e-6), callback=halt)
    x_end = np.clip(sc * fit.x, -span, span)
    F = ev.value(x_end)
    if not stopped() and not (abs(F[1]) * 1e3 <= POLISH_ALTITUDE_TOL_M and abs(F[2]) <= POLISH_GAMMA_FRACTION):
        # The optimiser stopped short of the end conditions: a few Gauss-Newton steps on them alone, from there.
        scale = np.array([1e3 / POLISH_ALTITUDE_TOL_M, 1.0 / POLISH_GAMMA_FRACTION])

        def landed(intermediate_result):
            if np.max(np.abs(intermediate_result.fun)) <= restore_enough:
                raise StopIteration
        least_squares(lambda c: ev.value(c)[1:] * scale, x_end, jac=lambda c: ev.jacobian(c)[1:] * scale[:, None],
                      max_nfev=POLISH_RESTORE_EVALUATIONS, bounds=(-span, span), method=restore,
                      callback=landed if restore_enough > 0 else None)
    if best[1] is None:
        return None
    return np.clip(base + basis @ best[1], -span, span), fit, ev.flights


def finer_stage(found: tuple, basis: np.ndarray, span: float, ends: Callable, r_top: float, gamma_f: float,
                tol_g: float, max_iterations: int, ends_from: Callable | None = None,
                stop: Callable | None = None, **search) -> tuple:
    """A second polish from found's (commands, fit, flights) on a finer basis, kept if it ends earlier still:
    (commands, fit, path flights of both stages, whether the second was kept). search: best_commands' search
    settings (fd_step, scaled, restore, restore_enough, bounded). It runs trust-constr: SLSQP's
    line searches took 396 flights for 45 iterations on the 24-knot basis (98 deg, documented 3-D grid),
    trust-constr 45, for the same margin within 0.2 kg."""
    cmd, fit, flights = found
    if stop is not None and stop():
        return cmd, fit, flights, False
    t_ref = float(ends(cmd[None])[0, END_T])
    again = best_commands(cmd, basis, span, ends, r_top, gamma_f, tol_g, t_ref, max_iterations, ends_from, stop,
                          method="trust-constr", **search)
    if again is None:
        return cmd, fit, flights + 1, False
    return again[0], again[1], flights + 1 + again[2], True


def polish_info(fit, flights: int, knots: int, gain_kg: float, dr_m: float, dgamma_rad: float,
                change: np.ndarray) -> dict:
    """The summary's `polish` entry."""
    return dict(knots=int(knots), gain_kg=float(gain_kg), iterations=int(fit.nit), path_flights=int(flights),
                converged=bool(fit.success), end_altitude_error_m=float(dr_m),
                end_gamma_error_deg=float(np.degrees(dgamma_rad)), max_change_deg=float(np.degrees(np.max(np.abs(change)))))
