"""The `dynamic` mode over the rotating Earth (model.dynamics = "rotating"): the same layered network, whose arcs
integrate the 3-DOF model (solver.model.rotating_eom) in the Earth-fixed launch plane (docs/MODES.md, "The
dynamic mode over the rotating Earth").

What changes against the planar `DynamicModel` (everything else is inherited: bins, label cost, goal, verdict
scaling):
- the arcs (kernels_rotating.py): RK4 on (r, v, m) in ECI under the rate-limited pitch attitude, the limits on
  the total angle of attack; a label keeps the 3-DOF state in the shared columns (S_V, S_GAMMA inertial);
- the launch: at rest on the pad (or initial.speed relative to the ground), the binned and targeted speed and
  flight-path angle are inertial; the goal is the circular orbit's V_f at gamma_f = 0;
- an azimuth trim after the solve: the corrected launch azimuth leaves ~0.1 deg of inclination error in powered
  flight; the goal path's commands are re-flown on a launch plane turned until the orbit's inclination is the
  target's (a secant on the azimuth), and refined again if that moved V or gamma out of the tolerances;
- the trajectory (inertial V and gamma, plus lat, lon, V_rel, ...) and its re-simulation with
  solver.model.rotating_flight.fly_rotating (solve_ivp) under the same attitude history.
"""
from __future__ import annotations

import math

import numpy as np

from ...model import rotating
from ...model.constants import MAX_ARC_STEPS
from ...model.params import P_HOLD_END, P_LPN_X, P_LPN_Z, P_MU, P_T2
from ...model.problem import Problem
from ...model.rotating_eom import N_STATE
from ...model.rotating_flight import (AttitudeControl, initial_state, resimulate_rotating, rotating_columns,
                                      rotating_figures, trajectory_columns)
from ...model.trajectory import ROTATING_EXTRA_COLUMNS  # noqa: F401  (documents the extra columns it reports)
from ..layout import (NS, S_ALPHA, S_ALPHA_TRIM, S_BETA, S_CTRL, S_GAMMA, S_QALPHA, S_M, S_R, S_T, S_THETA, S_V,
                      S_XTRACK)
from ..sweep import Layer, terminal_errors, within_tolerance
from .dynamic import REFINE_FD_STEP_3D, DynamicModel, gamma_bins, terminal_fit
from .kernels_dynamic import ARC_DESCENDS, ARC_LANDED, ARC_TOO_LONG, CTRL_CONTINUOUS, N_END
from .kernels_rotating import (ARC_BACKWARD, FR_ALPHA0, FR_QA_MAX, FR_STATUS, FR_STEPS, FR_T, FR_THETA, N_RREC, RR_T,
                               RR_THETA, RR_Y, decode, encode, fly_arc_rot, fly_to_speed_rot, path_ends_rot,
                               path_starts_rot, speed_ends_from_rot,
                               plane_gamma, relative_motion, rotating_arcs)
from .polish import (POLISH_FD_STEP_3D, POLISH_FINE_ITERATIONS, POLISH_MAX_ITERATIONS_3D, POLISH_RESTORE_EVALUATIONS,
                     POLISH_TAIL_POINTS, arc_basis, best_commands, finer_stage, hat_basis, PartialFlights,
                     live_commands, polish_info)

#: How labels are binned (measured: docs/MODES.md): "plane" by (gamma_b, V inertial), gamma_b the in-plane
#: flight-path angle of v_rel + f omega_E z x r with f = min(1, |v_rel| / BIN_BLEND_M_S) (kernels_rotating.
#: plane_gamma): relative near the pad, where every attitude has about the ground's inertial velocity, inertial
#: (the goal's) from BIN_BLEND_M_S on, and flying backwards in bins of its own; "inertial" by the inertial
#: (gamma, V); "relative" by the ground-relative ones; "union": the winners of the inertial and the plane bins.
BIN_FRAME = "plane"
BIN_BLEND_M_S = 1000.0
INCLINATION_TRIM_TOL_RAD = math.radians(0.005)   # the trim stops once the inclination is this close
TRIM_PROBE_RAD = math.radians(0.05)              # the secant's first azimuth step
TRIM_MAX_RAD = math.radians(2.0)                 # the trim never turns the plane further than this
TRIM_ITERATIONS = 4                              # path flights of the secant, at most (after the probe)
REFINE_KNOTS = 6    # hat functions in time of the terminal refinement's correction (measured: docs/MODES.md)
TRIM_ACCEPT = 0.5                                # a trim is kept only if it at least halves the error
# The margin polish's second stage: from the first's commands, with this many times its knots, evenly spaced in arcs
# (denser over the pitch-over), by trust-constr (polish.finer_stage; measured, docs/MODES.md: 98 deg 90.6 -> 95 % of
# the 3-D collocation margin on the documented grid, every inclination up).
POLISH_FINE_FACTOR_3D = 2
# How both stages search (polish.best_commands; bench/rotating_polish_study.py, 28 grid x inclination cases, docs/MODES.md):
# the weights scaled by their effect on the end conditions, and the restoration by dogbox (trf stopped after 3
# evaluations 125 m off, where two Gauss-Newton steps met the end). Against the previous search: a gain kept in 28 of 28
# cases instead of 24, the median 97.6 -> 98.4 % of the 3-D collocation margin, the lowest 82.0 -> 92.7 %.
POLISH_SEARCH_3D = dict(scaled=True, restore="dogbox")


def site_axes(mission, azimuth: float) -> np.ndarray:
    """geo (N_GEO): the site's up, along-plane and plane-normal unit vectors (ECEF) of the launch plane at
    azimuth (rad), as kernels_rotating.decode / encode read them."""
    up0 = rotating.radial(mission.latitude, mission.longitude)
    n = rotating.launch_plane_normal(mission.latitude, mission.longitude, azimuth)
    d0 = np.cross(n, up0)
    d0 /= np.linalg.norm(d0)
    return np.ascontiguousarray(np.concatenate([up0, d0, n]))


class RotatingModel(DynamicModel):
    """Arc model for mode `dynamic` when model.dynamics is "rotating" (solver.network.modes.mode_of picks it)."""

    name = "dynamic"
    title = "dynamic over the rotating Earth: every arc integrates the 3-DOF model (flyable, ours)"
    dynamics = ("rotating",)
    # (r, beta, the angle out of the launch plane, t): enough to place a label in ECI (kernels_rotating.decode)
    position_columns = (S_R, S_BETA, S_XTRACK, S_T)
    # A 3-D arc costs some 6x a planar one: the explorer's preset is smaller than the planar mode's, and takes
    # the long steps from 80 km up (measured, docs/MODES.md: the sweep 0.35-0.40 -> 0.25-0.30 s, the re-simulated
    # end unchanged to 0.01 m/s and 2.5 m); the explorer polishes after showing the network's path.
    interactive = {"dynamic": dict(layers=30, gamma_bins=64, n_controls=7, max_labels=150, dt_max=1.0, dt_max_high=4.0,
                                   high_altitude=80e3, polish_knots=8)}
    step_work = 40.0   # paper-mode arcs a 3-DOF RK4 step costs (measured 19-35 on one thread: solver.network.budget)

    @classmethod
    def polish_stages(cls, knots: int) -> list[tuple[int, int]]:
        return [(POLISH_MAX_ITERATIONS_3D + POLISH_RESTORE_EVALUATIONS, knots),
                (POLISH_FINE_ITERATIONS, POLISH_FINE_FACTOR_3D * knots)]

    @classmethod
    def describe(cls, problem: Problem) -> str:
        i = math.degrees(rotating.target_inclination(problem.mission))
        return super().describe(problem).replace("dynamic mode", f"dynamic mode over the rotating Earth (i = {i:.1f} deg)")

    def __init__(self, problem: Problem):
        super().__init__(problem)
        self.P = self.P.copy()   # the launch plane's normal changes with the azimuth trim
        self.azimuth0 = rotating.launch_azimuths(problem.mission)[0]
        self.set_azimuth(self.azimuth0)
        self.trim_info: dict = {}

    def set_azimuth(self, azimuth: float) -> None:
        """Fly the launch plane at azimuth (rad, relative to the ground, from north)."""
        self.azimuth = float(azimuth)
        self.geo = site_axes(self.problem.mission, self.azimuth)
        self.P[P_LPN_X:P_LPN_Z + 1] = self.geo[6:9]

    # -------------------------------------------------------------- labels
    def encode_state(self, t: float, y: np.ndarray) -> np.ndarray:
        row = np.zeros(NS)
        encode(t, np.ascontiguousarray(y, dtype=float), self.P, self.geo, row)
        return row

    def decode_state(self, row: np.ndarray) -> np.ndarray:
        y = np.empty(N_STATE)
        decode(np.ascontiguousarray(row, dtype=float), self.P, self.geo, y)
        return y

    def first_layer(self) -> Layer:
        mi = self.problem.mission
        lay = Layer.empty(1)
        lay.p[0] = 0.0
        lay.state[0] = self.encode_state(mi.t0, initial_state(self.problem))
        lay.state[0, S_THETA] = mi.gamma0   # the attitude at lift-off: initial.flight_path_angle (vertical)
        lay.state[0, S_CTRL] = -1
        return lay

    # Flying backwards in the launch plane counts with the arcs that cannot climb on.
    climb_statuses = (ARC_DESCENDS, ARC_TOO_LONG, ARC_BACKWARD)

    def fly_layer(self, j: int, prev: Layer, cand: np.ndarray, status: np.ndarray) -> None:
        cand[:] = 0.0   # the 3-DOF kernel leaves the planar-only columns alone
        rotating_arcs(prev.state, prev.p.shape[0], self.controls, self.order, self.on_program, self.radii[j], cand,
                      status, self.P, self.geo, *self.arc_tables)

    def _winners(self, cand: np.ndarray, arcs: np.ndarray, key: np.ndarray, widen: float) -> np.ndarray:
        if BIN_FRAME == "inertial":
            return super()._winners(cand, arcs, key, widen)
        if BIN_FRAME == "union":
            # The winners of the inertial (gamma, V) bins and of the in-plane relative ones: the inertial bins
            # resolve the goal, the relative ones the attitudes near the pad (and forward against backward).
            a = super()._winners(cand, arcs, key, widen)
            b = self._frame_winners(cand, arcs, key, widen, "plane")
            return np.union1d(a, b)
        return self._frame_winners(cand, arcs, key, widen, BIN_FRAME)

    def _frame_winners(self, cand, arcs, key, widen, frame):
        d = self.problem.dynamic
        sub = np.ascontiguousarray(cand[arcs])
        if frame == "plane":
            # gamma: the in-plane relative gamma_p (what the attitude flies: it tells the pad's labels apart,
            # where the inertial (gamma, V) of every attitude is about the ground's 381 m/s eastward, and it
            # separates forward from backward flight); V: inertial, the goal's.
            g = np.empty(arcs.size)
            plane_gamma(sub, self.P, self.geo, BIN_BLEND_M_S, g)
            V = cand[arcs, S_V]
        else:   # "relative": the ground-relative (gamma, V)
            rel = np.empty((arcs.size, 2))
            relative_motion(sub, self.P, self.geo, rel)
            V, g = rel[:, 0], rel[:, 1]
        n_g = max(1, int(self.n_gamma / widen))
        width = self.speed_bin * widen
        n_v = int(math.ceil(self.speed_range / width))
        back = g > 0.5 * np.pi
        gb = np.where(back, n_g + gamma_bins(np.pi - g, n_g), gamma_bins(g, n_g))
        bins = gb * n_v + np.minimum((V / width).astype(np.int64), n_v - 1)
        order = np.lexsort((arcs, key[arcs], bins))
        b = bins[order]
        first = np.ones(b.size, bool)
        first[1:] = b[1:] != b[:-1]
        won = arcs[order[first]]
        if n_g == 1 and n_v == 1 and won.size > d.max_labels:
            won = np.sort(won[np.argsort(key[won], kind="stable")[:d.max_labels]])
        return won

    # -------------------------------------------------------------- flying a path
    def fly_row(self, s: np.ndarray, ac: float, r_next: float, rec=None):
        """Fly one arc from label row s under command ac to radius r_next: (status, new label row, steps)."""
        y = np.empty(N_STATE)
        rec = np.zeros((0, N_RREC)) if rec is None else rec
        res = fly_arc_rot(s[S_T], self.decode_state(s), s[S_THETA], ac, r_next, self.P, *self.arc_tables, y, rec)
        row = self.encode_state(res[FR_T], y)
        row[S_THETA], row[S_ALPHA], row[S_ALPHA_TRIM], row[S_QALPHA] = res[FR_THETA], ac, res[FR_ALPHA0], res[FR_QA_MAX]
        return int(res[FR_STATUS]), row, int(res[FR_STEPS])

    def fly_commands(self, start: np.ndarray, commands: np.ndarray, j0: int, ctrl=None):
        """Label rows after flying commands[i] from start (a row at layer j0) to layers j0+1, ...; None when one
        does not land. ctrl: the S_CTRL column of the rows (default: CTRL_CONTINUOUS)."""
        rows, s = [], start
        for i, a in enumerate(commands):
            st, s, _ = self.fly_row(s, float(a), self.radii[j0 + 1 + i])
            if st != ARC_LANDED:
                return None
            s[S_CTRL] = CTRL_CONTINUOUS if ctrl is None else ctrl[i]
            rows.append(s)
        return np.array(rows) if rows else np.zeros((0, NS))

    def refine(self, states: np.ndarray):
        """Terminal refinement over the rotating Earth: a smooth correction of the whole ascent's commands.

        The 3-DOF top labels arrive still climbing a few degrees (the sweep's rate-limited attitude turns late),
        and the last few arcs cannot bend the path that far without leaving the tolerances in speed. So every
        arc from the end of the vertical rise to the last one that starts before stage-2 burnout gets
        alpha_k + sum_i c_i phi_i(t_k): REFINE_KNOTS hat functions phi_i evenly spaced in time, c fitted by
        bounded least squares (the planar refinement's residual: terminal errors in tolerance units and a
        small pull towards c = 0), alpha clipped to +-alpha_max. A coast after burnout keeps its commands.
        dynamic.refine_arcs = 0 turns it off. Returns (states, info) or None.
        """
        mi = self.problem.mission
        n = states.shape[0]
        if self.problem.dynamic.refine_arcs <= 0 or n < 2:
            return None
        burning = np.flatnonzero(states[:-1, S_T] < self.P[P_T2])
        last = int(burning[-1]) + 1 if burning.size else n - 1   # the last arc that starts before burnout
        free = np.flatnonzero(states[:last, S_T] >= self.P[P_HOLD_END])
        j0 = int(free[0]) if free.size else last - 1             # the label the corrected arcs start from
        N = last - j0
        if N <= 0:
            return None
        base = states[j0 + 1:last + 1, S_ALPHA].copy()
        coast = states[last + 1:, S_ALPHA].copy()
        tol_v, tol_g = self.problem.tolerances
        span = self.problem.constraints.alpha_max
        t = states[j0:last, S_T]   # each arc's start time
        k = min(REFINE_KNOTS, N)
        basis = hat_basis(t, t[0], k)
        if basis is None:   # a single arc
            basis = np.ones((N, 1))

        def commands(c):
            return np.clip(base + basis @ c, -span, span)

        y0, radii = self.decode_state(states[j0]), np.ascontiguousarray(self.radii[j0 + 1:])

        def ends(X):
            C = np.hstack([np.clip(base[None, :] + X @ basis.T, -span, span), np.broadcast_to(coast, (X.shape[0], coast.size))])
            return self.path_ends(states[j0, S_T], y0, states[j0, S_THETA], C, radii, 0.0)

        fit, flights = terminal_fit(ends, np.zeros(k), (-2 * span, 2 * span), span, mi, (tol_v, tol_g), REFINE_FD_STEP_3D)
        rows = self.fly_commands(states[j0], np.concatenate([commands(fit.x), coast]), j0)
        if rows is None:
            return None
        out = states.copy()
        out[j0 + 1:] = rows
        return out, dict(arcs=int(N), knots=int(k), max_change_deg=float(np.degrees(np.max(np.abs(commands(fit.x) - base)))),
                         evaluations=int(fit.nfev), path_flights=int(flights))

    def path_ends(self, t0: float, y0: np.ndarray, th0: float, commands: np.ndarray, radii: np.ndarray,
                  v_target: float) -> np.ndarray:
        """kernels_rotating.path_ends_rot: the ends (END_* columns) of the flights of the command rows from
        (t0, y0, th0), to radii[-1] (v_target 0) or to the inertial speed v_target."""
        out = np.empty((commands.shape[0], N_END))
        path_ends_rot(float(t0), np.ascontiguousarray(y0, dtype=float), float(th0), np.ascontiguousarray(commands, dtype=float),
                      radii, v_target, self.P, *self.arc_tables, out)
        return out

    def reach(self, states: np.ndarray):
        """No whole-ascent correction over the rotating Earth yet (the planar one flies planar arcs)."""
        return None

    def polish(self, states: np.ndarray, stop=None):
        """The margin polish (solver.network.modes.polish) with the 3-DOF arcs: the commands after the vertical rise
        corrected smoothly, the flight ending at the inertial speed V_f (kernels_rotating.fly_to_speed_rot) with
        h = h_f and the inertial gamma = gamma_f there, on the launch plane flown (after the azimuth trim).
        Kept only if it gains margin and keeps the inclination within the trim's tolerance of the unpolished
        path's error. Returns (waypoints, info) or None."""
        mi = self.problem.mission
        basis = hat_basis(states[:-1, S_T], self.P[P_HOLD_END], self.problem.dynamic.polish_knots)
        if basis is None:
            return None
        t0, th0 = float(states[0, S_T]), float(states[0, S_THETA])
        y0 = self.decode_state(states[0])
        radii = np.ascontiguousarray(self.radii[1:])
        y = np.empty(N_STATE)

        def ends(C):
            return self.path_ends(t0, y0, th0, C, radii, mi.v_f)

        def starts(c0):
            ts, ys, ths = np.empty(c0.size), np.empty((c0.size, N_STATE)), np.empty(c0.size)
            return (path_starts_rot(t0, y0, th0, c0, radii, mi.v_f, self.P, *self.arc_tables, ts, ys, ths), (ts, ys, ths),
                    None)

        def flown_from(at, first, C):
            out = np.empty((C.shape[0], N_END))
            speed_ends_from_rot(*at, first, C, radii, mi.v_f, self.P, *self.arc_tables, out)
            return out

        ends_from = PartialFlights(ends, starts, flown_from).ends_from

        base = live_commands(states[1:, S_ALPHA], self.problem.constraints.alpha_max)
        found = best_commands(base, basis, self.problem.constraints.alpha_max, ends, self.radii[-1], mi.gamma_f,
                              self.problem.tolerances[1], states[-1, S_T], POLISH_MAX_ITERATIONS_3D, ends_from, stop,
                              fd_step=POLISH_FD_STEP_3D, **POLISH_SEARCH_3D)
        if found is None:
            return None
        fine = arc_basis(states[:-1, S_T], self.P[P_HOLD_END], POLISH_FINE_FACTOR_3D * basis.shape[1])
        cmd, fit, flights, fine_kept = finer_stage(found, fine, self.problem.constraints.alpha_max, ends, self.radii[-1],
                                                   mi.gamma_f, self.problem.tolerances[1], POLISH_FINE_ITERATIONS,
                                                   ends_from, stop, fd_step=POLISH_FD_STEP_3D,
                                                   **POLISH_SEARCH_3D)
        rec = np.zeros((POLISH_TAIL_POINTS, N_RREC))
        status, t_end, _, n_tail = fly_to_speed_rot(t0, y0, th0, cmd, radii, mi.v_f, self.P, *self.arc_tables, y, rec)
        gain = y[6] - states[-1, S_M]
        if status != ARC_LANDED or gain <= 0.0 or not 0 < n_tail <= rec.shape[0]:
            return None
        end_row = self.encode_state(t_end, y)
        if abs(self.inclination_error(end_row)) > abs(self.inclination_error(states[-1])) + INCLINATION_TRIM_TOL_RAD:
            return None
        rows = self.fly_commands(states[0], cmd[:-1], 0)
        if rows is None:
            return None
        wp = self.waypoints(np.vstack([states[:1], rows]), tail=(rec[:n_tail], cmd[-1]))
        R = math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
        info = polish_info(fit, flights, basis.shape[1], gain, R - self.radii[-1], end_row[S_GAMMA] - mi.gamma_f, cmd - base)
        return wp, dict(info, fine_knots=int(fine.shape[1]), fine_kept=bool(fine_kept))

    # -------------------------------------------------------------- the inclination: azimuth trim
    def inclination_error(self, row: np.ndarray) -> float:
        """rad, the osculating inclination at label row minus the target's."""
        y = self.decode_state(row)
        el = rotating.orbit_elements(y[:3], y[3:6], self.P[P_MU])
        return el["inclination"] - rotating.target_inclination(self.problem.mission)

    def _reflown(self, states: np.ndarray, azimuth: float):
        """The path's commands re-flown on the launch plane at azimuth (the pad state kept): rows or None."""
        y0 = self.decode_state(states[0])
        self.set_azimuth(azimuth)
        start = self.encode_state(states[0, S_T], y0)
        start[S_THETA:] = states[0, S_THETA:]
        start[S_CTRL] = states[0, S_CTRL]
        rows = self.fly_commands(start, states[1:, S_ALPHA], 0, ctrl=states[1:, S_CTRL])
        return None if rows is None else np.vstack([start, rows])

    def trim(self, states: np.ndarray):
        """The goal path re-flown on a launch plane turned (a secant on the azimuth) until the inclination is
        within INCLINATION_TRIM_TOL_RAD of the target's; refined again if V or gamma left the tolerances. The
        untrimmed path is kept when the trim fails. Returns (states, info); self flies the chosen azimuth."""
        mi, opt = self.problem.mission, self.problem.options
        az0, e0 = self.azimuth, self.inclination_error(states[-1])
        info = dict(initial_error_deg=math.degrees(e0), azimuth_trim_deg=0.0, path_flights=0, refined=False)
        self.trim_info = info
        if abs(e0) <= INCLINATION_TRIM_TOL_RAD:
            return states, info
        # The secant on e(az): a probe step in the direction the great-circle formula gives, then secant steps.
        best = (abs(e0), az0, states, e0)
        a_prev, e_prev = az0, e0
        di = rotating.azimuth_inclination
        slope = (di(az0 + 1e-4, mi.latitude) - di(az0 - 1e-4, mi.latitude)) / 2e-4
        # First step: the great circle's own slope di/dAz (a full Newton step), at least the probe.
        step = -e0 / slope if abs(slope) > 1e-6 else TRIM_PROBE_RAD
        step = math.copysign(min(max(abs(step), TRIM_PROBE_RAD), TRIM_MAX_RAD), step)
        a = az0 + step
        for _ in range(TRIM_ITERATIONS + 1):
            rows = self._reflown(states, a)
            info["path_flights"] += 1
            if rows is None:
                break
            e = self.inclination_error(rows[-1])
            if abs(e) < best[0]:
                best = (abs(e), a, rows, e)
            if abs(e) <= INCLINATION_TRIM_TOL_RAD or e == e_prev:
                break
            a, a_prev, e_prev = a - e * (a - a_prev) / (e - e_prev), a, e
            a = min(max(a, az0 - TRIM_MAX_RAD), az0 + TRIM_MAX_RAD)
        _, az, rows, e = best
        if az == az0 or abs(e) > TRIM_ACCEPT * abs(e0):   # e.g. due east: the azimuth barely moves the inclination
            self.set_azimuth(az0)
            return states, info
        ev, eg = terminal_errors(rows[-1:], mi.v_f, mi.gamma_f)
        self.set_azimuth(az)
        if not within_tolerance(ev, eg, opt.speed_tolerance, opt.gamma_tolerance)[0]:
            out = self.refine(rows) if self.problem.dynamic.refine_arcs > 0 else None
            ok = False
            if out is not None:
                ev, eg = terminal_errors(out[0][-1:], mi.v_f, mi.gamma_f)
                ok = bool(within_tolerance(ev, eg, opt.speed_tolerance, opt.gamma_tolerance)[0])
            if not ok:
                self.set_azimuth(az0)
                info["note"] = "the trimmed path missed the V / gamma tolerances: untrimmed path kept"
                return states, info
            rows = out[0]
            e = self.inclination_error(rows[-1])
            info["refined"] = True
        info.update(azimuth_trim_deg=math.degrees(az - az0), final_error_deg=math.degrees(e))
        return rows, info

    # -------------------------------------------------------------- the trajectory
    def waypoints(self, states: np.ndarray, tail=None) -> dict:
        """Replay the path's arcs step by step (the same integrator): t, the ECI state Y (N, 7), theta and the
        commanded alpha of each step. tail: (RR rows, command) of a last segment flown on from the last state
        (the margin polish's)."""
        ts, Ys, ths, cmd = [np.array([states[0, S_T]])], [self.decode_state(states[0])[None]], [states[:1, S_THETA]], []
        rec = np.zeros((MAX_ARC_STEPS, N_RREC))
        for k in range(1, states.shape[0]):
            ac = states[k, S_ALPHA]
            st, row, n = self.fly_row(states[k - 1], ac, self.radii[k], rec)
            if st != ARC_LANDED or n == 0 or not np.allclose(row[:6], states[k, :6], rtol=0, atol=1e-6):
                raise RuntimeError(f"replay of arc {k} did not land where the sweep did")
            ts.append(rec[:n, RR_T].copy())
            Ys.append(rec[:n, RR_Y:RR_Y + N_STATE].copy())
            ths.append(rec[:n, RR_THETA].copy())
            cmd.append(np.full(n, ac))
        if tail is not None and tail[0].shape[0]:
            r = tail[0]
            ts.append(r[:, RR_T].copy())
            Ys.append(r[:, RR_Y:RR_Y + N_STATE].copy())
            ths.append(r[:, RR_THETA].copy())
            cmd.append(np.full(r.shape[0], tail[1]))
        ac_all = np.concatenate([np.concatenate(cmd) if cmd else np.zeros(0), [cmd[-1][-1] if cmd else 0.0]])
        return dict(t=np.concatenate(ts), Y=np.concatenate(Ys), theta=np.concatenate(ths), alpha_cmd=ac_all)

    def trajectory(self, wp: dict) -> dict:
        """The usual trajectory columns (V and gamma inertial) plus ROTATING_EXTRA_COLUMNS."""
        t, Y, theta = wp["t"], wp["Y"], wp["theta"]
        c = rotating_columns(self.problem, t, Y, AttitudeControl(t, theta), self.P, self.tab)
        c["elements"] = rotating.orbit_elements(c["r"][-1], c["v"][-1], self.P[P_MU])
        self._columns = c
        return dict(trajectory_columns(c), alpha_cmd=wp["alpha_cmd"])

    def figures(self, traj: dict) -> dict:
        """The rotating model's summary keys (inclination, azimuths, inertial and relative speeds, ...)."""
        f = rotating_figures(self.problem, self._columns, self.P)
        keep = ("final_inclination_deg", "inclination_error_deg", "target_inclination_deg", "launch_azimuth_deg",
                "inertial_azimuth_deg", "final_V_inertial_m_s", "final_V_relative_m_s", "final_gamma_inertial_deg",
                "liftoff_V_inertial_m_s", "final_raan_deg", "perigee_altitude_m", "apogee_altitude_m",
                "max_q_alpha_total", "max_sideslip_deg")
        out = {k: f[k] for k in keep}
        out.update(final_gamma_relative_deg=math.degrees(float(traj["gamma_rel"][-1])),
                   untrimmed_launch_azimuth_deg=math.degrees(self.azimuth0),
                   azimuth_trim_deg=math.degrees(self.azimuth - self.azimuth0), azimuth_trim=dict(self.trim_info),
                   bin_frame=BIN_FRAME)
        return out

    def resimulate(self, traj: dict) -> dict:
        """solve_ivp re-flight of the attitude history (solver.model.rotating_flight.resimulate_rotating)."""
        return resimulate_rotating(self.problem, traj, self.P, self.tab)
