"""Continuous re-simulation of eqs 1-5 with scipy's solve_ivp, the same vehicle, atmosphere, aero and staging.

The integration is split at every control switch and at the staging events of the phase table (an inert mass
dropped, the thrust changed; the last burnout), so the integrator never steps across a discontinuity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .constants import IMPACT_ALTITUDE_M, NUMBA_OPTS, STALL_SPEED_M_S
from .params import P_R0, P_RHO_SCALE, P_T1, Tables, pack
from .physics import alpha_program, atmosphere, eom, event_drops, event_times, phase_at, saturation_limit
from .problem import Problem

RTOL = 1e-10
ATOL = np.array([1e-7, 1e-11, 1e-7, 1e-5, 1e-13])   # V m/s, gamma rad, m kg, r m, beta rad


def saturate(alpha: float, r: float, V: float, P: np.ndarray, tab: Tables) -> float:
    """Clip alpha to |alpha| <= alpha_max and |q alpha| <= (q alpha)_max."""
    rho = atmosphere(r - P[P_R0], tab.atm_h, tab.atm_t, tab.atm_logp, tab.atm_logrho)[0] * P[P_RHO_SCALE]
    lim = saturation_limit(0.5 * rho * V * V, P)
    return max(-lim, min(lim, alpha))


def initial_state(problem: Problem) -> np.ndarray:
    """y0 = (V, gamma, m, r, beta) at lift-off."""
    mi = problem.mission
    return np.array([mi.initial_speed, mi.gamma0, problem.vehicle.liftoff_mass, mi.R0 + mi.h0, mi.beta0])


class PiecewiseAlpha:
    """alpha[k] held on [t[k], t[k+1]); optionally saturated at the q*alpha boundary (dynamic mode)."""

    def __init__(self, t_knots, alpha, saturated: bool = False):
        self.t = np.asarray(t_knots, float)
        self.a = np.asarray(alpha, float)
        self.saturated = saturated
        self.breaks = self.t[1:-1] if self.t.size > 2 else np.empty(0)

    def __call__(self, t, y, P, tab):
        k = int(np.searchsorted(self.t, t, side="right") - 1)
        a = self.a[min(max(k, 0), self.a.size - 1)]
        return saturate(a, y[3], y[0], P, tab) if self.saturated else a


class PiecewiseAttitude:
    """Pitch attitude theta linear in time between knots; alpha = theta - gamma (the dynamic mode's flight)."""

    def __init__(self, t_knots, theta):
        self.t = np.asarray(t_knots, float)
        self.theta = np.asarray(theta, float)
        self.breaks = self.t[1:-1] if self.t.size > 2 else np.empty(0)

    def __call__(self, t, y, P, tab):
        return float(np.interp(t, self.t, self.theta)) - y[1]

    def rhs(self, P, tab, stage):
        """The right-hand side under this attitude, compiled (the re-simulation's cost is its calls)."""
        tk, thk = self.t, self.theta
        return lambda t, y: _attitude_rhs(t, y, tk, thk, stage, P, *tab)


@njit(**NUMBA_OPTS)
def _attitude_rhs(t, y, tk, thk, stage, P, atm_h, atm_t, atm_logp, atm_logrho, aero_alpha, aero_mach, aero_cl,
                  aero_cd):
    """Eqs 1-5 at the attitude interpolated linearly in time between knots (alpha = theta - gamma)."""
    out = np.empty(5)
    out[0], out[1], out[2], out[3], out[4] = eom(t, y[0], y[1], y[2], y[3], np.interp(t, tk, thk) - y[1], stage, P,
                                                 atm_h, atm_t, atm_logp, atm_logrho, aero_alpha, aero_mach, aero_cl,
                                                 aero_cd)
    return out


class ProgramAlpha:
    """The eq 9 alpha program, optionally saturated."""

    def __init__(self, P, saturated: bool = False):
        self.saturated = saturated
        self.breaks = np.array([P[P_T1]])

    def __call__(self, t, y, P, tab):
        a = alpha_program(t, P)
        return saturate(a, y[3], y[0], P, tab) if self.saturated else a


@dataclass
class Flight:
    """A continuous flight: arrays over time; y columns are V, gamma, m, r, beta."""
    t: np.ndarray
    y: np.ndarray
    alpha: np.ndarray
    status: str              # "ok", "target_altitude", "impact", "stalled", "failed"
    R0: float

    @property
    def h(self):
        return self.y[:, 3] - self.R0


def _rhs_factory(control, P, tab, phase):
    if hasattr(control, "rhs"):
        return control.rhs(P, tab, phase)

    def rhs(t, y):
        a = control(t, y, P, tab)
        return eom(t, y[0], y[1], y[2], y[3], a, phase, P, *tab)
    return rhs


EVENT_NAMES = ("impact", "stalled", "target_altitude")   #: the terminal events of a flight, in that order


def integrate_segments(make_fun, edges, y0, t_start: float, events, t_eval, P, *, mass_index: int,
                       drop_at_start: bool, rtol: float, atol, max_step: float):
    """solve_ivp (DOP853) over the segments between edges: one right-hand side a segment (make_fun(a, b,
    phase)), a staging event's inert mass dropped from y[mass_index] where a segment starts at it (at t_start too
    with drop_at_start), stopped at the first terminal event (events: impact, stall[, target altitude]).

    With t_eval only those times are kept (and an event's point). Returns (t, Y, status) in time order,
    status "ok", an EVENT_NAMES entry or "failed".
    """
    # Here, not at the top: scipy.integrate (with scipy.optimize and scipy.special, a few tenths of a second) is
    # then loaded by what re-flies a trajectory, not by `import solver`.
    from scipy.integrate import solve_ivp
    y = np.asarray(y0, float).copy()
    ts, ys = [np.array([t_start])], [y[None, :].copy()]
    status = "ok"
    staging = list(zip(event_times(P), event_drops(P)))
    for a, b in zip(edges[:-1], edges[1:]):
        for te, drop in staging:
            at_event = abs(a - te) < 1e-12 if drop_at_start else (a > t_start and a == te)
            if at_event and a > t_start - 1e-12 and drop:
                y = y.copy()
                y[mass_index] -= drop
        stage = phase_at(0.5 * (a + b), P)
        te = None if t_eval is None else t_eval[(t_eval > a) & (t_eval <= b)]
        # The segment's end is always evaluated, so the next segment starts exactly there. Where it is the only
        # time asked for (a waypoint a segment, the re-simulation's case), the last step lands on it: no dense
        # output (three more right-hand sides a segment with DOP853).
        ends_only = te is not None and te.size <= 1 and (te.size == 0 or te[0] == b)
        te_run = None if te is None or ends_only else np.union1d(te, [b])
        # A segment is at most a few of the network's steps long, over which the flight is smooth: its first
        # step tries all of it (the default first-step estimate costs two right-hand sides and starts small).
        sol = solve_ivp(make_fun(a, b, stage), (a, b), y, method="DOP853", rtol=rtol, atol=atol, t_eval=te_run,
                        events=events, max_step=max_step, dense_output=False, first_step=min(b - a, max_step))
        st, sy = np.asarray(sol.t, float), np.asarray(sol.y, float).reshape(y.size, -1)
        if ends_only:
            keep = slice(st.size - 1, None) if te.size and sol.status == 0 else slice(0, 0)
        else:
            keep = slice(1, None) if te is None else np.isin(st, te)
        ts.append(st[keep])
        ys.append(sy[:, keep].T)
        if sol.status == 1:
            for k, name in enumerate(EVENT_NAMES):
                if k < len(sol.t_events) and sol.t_events[k].size:
                    status = name
                    if te is not None:
                        ts.append(sol.t_events[k][:1])
                        ys.append(np.asarray(sol.y_events[k][:1], float).reshape(1, y.size))
                    break
            break
        if not sol.success:
            status = "failed"
            break
        y = sy[:, -1].copy()
    t = np.concatenate(ts)
    Y = np.concatenate(ys)
    order = np.argsort(t, kind="stable")
    return t[order], Y[order], status


def fly(problem: Problem, control, t_start: float, y0, t_end: float, *, t_eval=None,
        stop_altitude: float | None = None, P=None, tab=None, max_step: float = np.inf) -> Flight:
    """Integrate from (t_start, y0) to t_end; stop early at impact, at V <= 0 or at stop_altitude (m)."""
    if P is None:
        P, tab = pack(problem)
    R0 = P[P_R0]
    breaks = [b for b in np.concatenate([control.breaks, event_times(P)]) if t_start < b < t_end]
    edges = np.unique(np.concatenate([[t_start], breaks, [t_end]]))
    t_eval = None if t_eval is None else np.asarray(t_eval, float)

    def ev_impact(t, y):
        return y[3] - R0 - IMPACT_ALTITUDE_M
    ev_impact.terminal, ev_impact.direction = True, -1

    def ev_stall(t, y):
        return y[0] - STALL_SPEED_M_S
    ev_stall.terminal, ev_stall.direction = True, -1

    def ev_target(t, y):
        return y[3] - R0 - stop_altitude
    ev_target.terminal, ev_target.direction = True, 1
    events = [ev_impact, ev_stall] + ([ev_target] if stop_altitude is not None else [])

    def make_fun(a, b, stage):
        return _rhs_factory(control, P, tab, stage)
    t, Y, status = integrate_segments(make_fun, edges, y0, t_start, events, t_eval, P, mass_index=2,
                                      drop_at_start=True, rtol=RTOL, atol=ATOL, max_step=max_step)
    alpha = np.array([control(tt, yy, P, tab) for tt, yy in zip(t, Y)])
    return Flight(t=t, y=Y, alpha=alpha, status=status, R0=R0)


def resimulate(problem: Problem, traj: dict, flown: str = "alpha") -> dict:
    """Re-fly a network trajectory with its control history; report the divergence.

    traj holds arrays t, h, V, gamma, m, beta and alpha (held from point k to k+1) or, with flown
    "attitude", theta (linear from point k to k+1).
    """
    P, tab = pack(problem)
    t = np.asarray(traj["t"], float)
    out = dict(status="not run", final_dh_m=math.nan, final_dV_m_s=math.nan, final_dgamma_deg=math.nan,
               final_dm_kg=math.nan, final_dV_rel=math.nan, max_dh_m=math.nan, max_dV_m_s=math.nan,
               max_dgamma_deg=math.nan, t_end_s=math.nan)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        out["status"] = "no trajectory to re-simulate"
        return out
    t_end = float(t[-1])
    if t_end - t[0] > 1e5:
        out["status"] = f"network flight time {t_end:.3g} s is not physical; re-simulated to 1e5 s"
        t_end = float(t[0] + 1e5)
    y0 = np.array([traj["V"][0], traj["gamma"][0], traj["m"][0], problem.mission.R0 + traj["h"][0], traj["beta"][0]])
    ctl = PiecewiseAttitude(t, traj["theta"]) if flown == "attitude" else PiecewiseAlpha(t, traj["alpha"])
    fl = fly(problem, ctl, float(t[0]), y0, t_end, t_eval=t[(t > t[0]) & (t <= t_end)], P=P, tab=tab)
    R0 = problem.mission.R0
    # Compare at the network's own waypoint times that the flight reached.
    idx = np.searchsorted(fl.t, t)
    ok = idx < fl.t.size
    ok[ok] &= fl.t[idx[ok]] == t[ok]
    n = int(ok.sum())
    if n < 2:
        out["status"] = f"re-simulation ended early ({fl.status}) before the second waypoint"
        return out
    net = np.column_stack([traj["V"], traj["gamma"], traj["m"], np.asarray(traj["h"]) + R0])[ok]
    sim = fl.y[idx[ok], :4]
    out.update(divergence(sim - net, net[-1, 0]),
               status=fl.status if out["status"] == "not run" else out["status"] + f"; {fl.status}",
               t_end_s=float(fl.t[-1]), points_compared=int(n), reached_end=bool(ok[-1]))
    out["flight"] = flight_arrays(fl)
    return out


def divergence(d: np.ndarray, V_ref_end: float) -> dict:
    """final_* and max_* divergence figures from rows d = re-flight - reference of (V, gamma, m, r)."""
    return dict(final_dh_m=float(d[-1, 3]), final_dV_m_s=float(d[-1, 0]), final_dgamma_deg=float(np.degrees(d[-1, 1])),
                final_dm_kg=float(d[-1, 2]), final_dV_rel=float(d[-1, 0] / max(abs(V_ref_end), 1e-9)),
                max_dh_m=float(np.max(np.abs(d[:, 3]))), max_dV_m_s=float(np.max(np.abs(d[:, 0]))),
                max_dgamma_deg=float(np.degrees(np.max(np.abs(d[:, 1])))))


def flight_arrays(fl: "Flight") -> dict:
    """A re-flight's columns as a Solution's resim["flight"] holds them (h above R0)."""
    return dict(t=fl.t, h=fl.y[:, 3] - fl.R0, V=fl.y[:, 0], gamma=fl.y[:, 1], m=fl.y[:, 2], beta=fl.y[:, 4],
                alpha=fl.alpha)
