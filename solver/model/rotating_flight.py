"""Continuous flight of the rotating-Earth 3-DOF model with solve_ivp (DOP853), and its reported columns.

`fly_rotating(problem, control)` flies from the pad (at rest on the rotating Earth, or a given state) under an
alpha(t) or a pitch-attitude control, split at every control break and stage event like the planar
`simulate.fly`, and returns the trajectory columns, the end state's orbital elements and figures.
"""
from __future__ import annotations

import math

import numpy as np

from . import rotating
from .constants import IMPACT_ALTITUDE_M, STALL_SPEED_M_S
from .params import P_AP_T0, P_LPN_X, P_LPN_Z, P_MU, P_OMEGA, P_R0, P_T2, P_T_LIFT, Tables, pack
from .physics import alpha_program, event_times, phase_v, stage_v
from .problem import Problem
from .rotating_eom import (CTL_ALPHA, CTL_ALPHA_SAT, CTL_THETA, D_ALPHA, D_ALPHA_TOTAL, D_DRAG, D_GAMMA_P, D_LIFT,
                           D_MACH, D_Q, D_SIDESLIP, D_THETA, D_THRUST, D_VREL, diagnostics, rhs)
from .schema import ProblemError
from .simulate import PiecewiseAlpha, PiecewiseAttitude, ProgramAlpha, divergence, integrate_segments
from .trajectory import pitch_rate, propellant_left

RTOL = 1e-10
ATOL = np.array([1e-5, 1e-5, 1e-5, 1e-8, 1e-8, 1e-8, 1e-7])   # r m, v m/s, m kg


# ------------------------------------------------------------------ controls
class AlphaControl:
    """The pitch angle of attack alpha(t) (rad) in the launch plane; `saturated` clips it at the |alpha| and
    |q alpha| limits inside every evaluation, as the planar ProgramAlpha(saturated=True) does.

    Until hold_until (s, absolute) the attitude is held at theta_hold (rad) instead: on the pad v_rel has no
    direction, and following it from rest is unstable (a tilt e grows as t^(g/a) while the speed is small;
    on the rotating Earth the centrifugal and Coriolis terms start one). None: fly_rotating holds until the
    eq 9 vertical-rise end (alpha_program.vertical_time after lift-off) at initial.flight_path_angle, which
    is what the planar model's alpha = 0 from a vertical start flies."""

    def __init__(self, alpha_of_t, saturated: bool = False, breaks=(), hold_until: float | None = None,
                 theta_hold: float | None = None):
        self.alpha_of_t = alpha_of_t
        self.saturated = saturated
        self.mode = CTL_ALPHA_SAT if saturated else CTL_ALPHA
        self.breaks = np.asarray(breaks, float)
        self.hold_until = hold_until
        self.theta_hold = theta_hold

    def __call__(self, t: float) -> float:
        return float(self.alpha_of_t(t))

    def mode_at(self, t: float) -> tuple[int, float]:
        """(CTL_* mode, control value) flown at time t."""
        if self.hold_until is not None and t < self.hold_until:
            return CTL_THETA, float(self.theta_hold)
        return self.mode, float(self.alpha_of_t(t))


class AttitudeControl:
    """The pitch attitude theta (rad above the local horizontal, in the launch plane), linear between knots:
    the dynamic mode's rate-limited attitude (its |d theta/dt| is the knots' slopes)."""
    mode = CTL_THETA

    def __init__(self, t_knots, theta):
        self.t = np.asarray(t_knots, float)
        self.theta = np.asarray(theta, float)
        self.breaks = self.t[1:-1] if self.t.size > 2 else np.empty(0)

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.t, self.theta))

    def mode_at(self, t: float) -> tuple[int, float]:
        return CTL_THETA, float(np.interp(t, self.t, self.theta))


def as_control(control, P: np.ndarray, problem: Problem):
    """An AlphaControl (its hold filled in from the problem) or AttitudeControl from one, from the planar
    simulate.ProgramAlpha / PiecewiseAlpha / PiecewiseAttitude (the same control in both models), or from a
    callable alpha(t) (rad)."""
    if isinstance(control, AttitudeControl):
        return control
    if isinstance(control, PiecewiseAttitude):
        return AttitudeControl(control.t, control.theta)
    if isinstance(control, AlphaControl):
        ctl = control
    elif isinstance(control, ProgramAlpha):
        ctl = AlphaControl(lambda t: alpha_program(t, P), control.saturated, control.breaks)
    elif isinstance(control, PiecewiseAlpha):
        tk, ak = control.t, control.a
        held = lambda t: ak[min(max(int(np.searchsorted(tk, t, side="right") - 1), 0), ak.size - 1)]
        ctl = AlphaControl(held, control.saturated, control.breaks)
    elif callable(control):
        ctl = AlphaControl(control)
    else:
        raise TypeError(f"fly_rotating: a control is an AlphaControl, AttitudeControl, a planar ProgramAlpha, "
                        f"PiecewiseAlpha or PiecewiseAttitude, or a callable alpha(t); got {type(control).__name__}")
    if ctl.hold_until is None or ctl.theta_hold is None:
        ctl = AlphaControl(ctl.alpha_of_t, ctl.saturated, ctl.breaks,
                           float(P[P_AP_T0]) if ctl.hold_until is None else ctl.hold_until,
                           problem.mission.gamma0 if ctl.theta_hold is None else ctl.theta_hold)
    return ctl


def _breaks(ctl) -> np.ndarray:
    hold = getattr(ctl, "hold_until", None)
    return np.concatenate([ctl.breaks, [] if hold is None else [hold]])


# ------------------------------------------------------------------ states
def _require_rotating(problem: Problem, what: str) -> None:
    if problem.model.dynamics != "rotating":
        raise ProblemError("model.dynamics", f"'rotating' for {what}", problem.model.dynamics)


def launch_plane_state(problem: Problem, V: float, gamma: float, m: float, r: float, beta: float = 0.0,
                       t: float | None = None, relative: bool = True) -> np.ndarray:
    """The ECI state (7) at time t (default lift-off) at radius r, range angle beta from the site along the
    Earth-fixed launch plane, with speed V at flight-path angle gamma along that plane: relative to the
    ground (v = v_rel + omega_E z x r) or, with relative False, inertial."""
    _require_rotating(problem, "a launch-plane state")
    mi = problem.mission
    t = mi.t0 if t is None else t
    az, _ = rotating.launch_azimuths(mi)
    up0 = rotating.radial(mi.latitude, mi.longitude)
    d0 = rotating.horizontal(az, up0)
    up = math.cos(beta) * up0 + math.sin(beta) * d0          # ECEF; the plane's along-track direction there:
    ahead = -math.sin(beta) * up0 + math.cos(beta) * d0
    vel = V * (math.sin(gamma) * up + math.cos(gamma) * ahead)
    pos = rotating.ecef_to_eci(r * up, t, mi.omega_e, mi.t0)
    vel = rotating.ecef_to_eci(vel, t, mi.omega_e, mi.t0)
    if relative:
        vel = vel + mi.omega_e * np.cross(rotating.Z_AXIS, pos)
    return np.concatenate([pos, vel, [m]])


def initial_state(problem: Problem) -> np.ndarray:
    """The lift-off state: at rest on the pad (latitude, longitude, initial.altitude; v = omega_E z x r), or,
    when initial.speed is set, moving at that speed relative to the ground along initial.flight_path_angle in
    the launch plane, initial.range_angle from the site."""
    mi = problem.mission
    return launch_plane_state(problem, mi.v0 or 0.0, mi.gamma0, problem.vehicle.liftoff_mass, mi.R0 + mi.h0, mi.beta0)


# ------------------------------------------------------------------ flight
def fly_rotating(problem: Problem, control, t_span: tuple[float, float] | None = None, y0=None, *, t_eval=None,
                 stop_altitude: float | None = None, P: np.ndarray | None = None, tab: Tables | None = None,
                 rtol: float = RTOL, atol=ATOL, max_step: float = np.inf, inertial_plane: bool = False) -> dict:
    """Fly the 3-DOF model under `control` (see as_control) over t_span (default lift-off to stage-2 burnout)
    from y0 (default initial_state). Stops early at impact, when |v_rel| falls below STALL_SPEED_M_S, or at
    stop_altitude (m). P (and tab) override the packed parameters (e.g. P[P_AERO_SCALE] = 0 for vacuum).
    inertial_plane: the launch plane's normal P[P_LPN_*] is an ECI one, fixed in inertial space (the energy
    network's), instead of turning with the Earth.

    Returns a dict: status ("ok", "target_altitude", "impact", "stalled", "failed"), the columns of
    `rotating_columns` (t, r, v, m, h, lat, lon, ...), elements (orbit_elements at the end) and figures."""
    _require_rotating(problem, "fly_rotating")
    if P is None:
        P, tab = pack(problem)
    elif tab is None:
        _, tab = pack(problem)
    ctl = as_control(control, P, problem)
    mi = problem.mission
    t_start, t_end = (mi.t0, float(P[P_T2])) if t_span is None else (float(t_span[0]), float(t_span[1]))
    if not (math.isfinite(t_start) and math.isfinite(t_end) and t_end > t_start):
        raise ValueError(f"fly_rotating: t_span must be finite and increasing, got {(t_start, t_end)}")
    y = initial_state(problem) if y0 is None else np.array(y0, float)
    if y.shape != (7,) or not np.all(np.isfinite(y)):
        raise ValueError(f"fly_rotating: y0 must be 7 finite numbers (r, v ECI, m), got {y0!r}")
    R0, omega = P[P_R0], P[P_OMEGA]
    breaks = [b for b in np.concatenate([_breaks(ctl), event_times(P)]) if t_start < b < t_end]
    edges = np.unique(np.concatenate([[t_start], breaks, [t_end]]))
    t_eval = None if t_eval is None else np.asarray(t_eval, float)

    def ev_impact(t, y):
        return math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2) - R0 - IMPACT_ALTITUDE_M
    ev_impact.terminal, ev_impact.direction = True, -1

    def ev_stall(t, y):
        return math.sqrt((y[3] + omega * y[1]) ** 2 + (y[4] - omega * y[0]) ** 2 + y[5] ** 2) - STALL_SPEED_M_S
    ev_stall.terminal, ev_stall.direction = True, -1

    def ev_target(t, y):
        return math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2) - R0 - stop_altitude
    ev_target.terminal, ev_target.direction = True, 1
    events = [ev_impact, ev_stall] + ([ev_target] if stop_altitude is not None else [])

    t_lift = float(P[P_T_LIFT])

    def make_fun(a, b, stage):
        mode, u_mid = ctl.mode_at(0.5 * (a + b))   # the hold's end is a break: one mode a segment
        if inertial_plane:   # the plane's normal as it is at lift-off (rotating_eom.plane_normal), at any t
            if mode != ctl.mode:
                return lambda t, yy, _s=stage, _u=u_mid: rhs(t_lift, yy, _u, CTL_THETA, _s, P, *tab)
            return lambda t, yy, _s=stage: rhs(t_lift, yy, ctl(t), ctl.mode, _s, P, *tab)
        if mode != ctl.mode:   # held attitude
            return lambda t, yy, _s=stage, _u=u_mid: rhs(t, yy, _u, CTL_THETA, _s, P, *tab)
        return lambda t, yy, _s=stage: rhs(t, yy, ctl(t), ctl.mode, _s, P, *tab)
    t, Y, status = integrate_segments(make_fun, edges, y, t_start, events, t_eval, P, mass_index=6,
                                      drop_at_start=False, rtol=rtol, atol=atol, max_step=max_step)
    out = rotating_columns(problem, t, Y, ctl, P, tab, inertial_plane)
    out["status"] = status
    out["elements"] = rotating.orbit_elements(out["r"][-1], out["v"][-1], P[P_MU])
    out["figures"] = rotating_figures(problem, out, P)
    return out


# ------------------------------------------------------------------ columns
#: The columns fly_rotating reports (arrays over time; r, v, r_ecef are (N, 3)) and their units.
ROTATING_UNITS = dict(t="s", r="m", v="m/s", r_ecef="m", m="kg", h="m", lat="rad", lon="rad", beta="rad",
                      downrange="m", V_inertial="m/s", V_relative="m/s", gamma_relative="rad", gamma_inertial="rad",
                      heading_relative="rad", heading_inertial="rad", alpha="rad", alpha_total="rad", sideslip="rad",
                      theta="rad", theta_dot="rad/s", gamma_plane="rad", q="Pa", q_alpha="Pa rad", mach="-",
                      thrust="N", drag="N", lift="N", stage="-")


def rotating_columns(problem: Problem, t, Y, control, P, tab, inertial_plane: bool = False) -> dict:
    """The reported columns at the rows (t, Y) of a 3-DOF flight.

    lat, lon: the ground track (geocentric, ECEF); beta: the range angle of the ECEF position's projection on
    the launch plane, from the site (inertial_plane: of the ECI position on the plane fixed in inertial space,
    fly_rotating); gamma_*, heading_*: the flight-path angle and the azimuth from north of
    v_relative (ground-relative) and v (inertial); alpha: the pitch angle of attack in the launch plane
    (theta - gamma_plane); alpha_total: the angle between body axis and v_rel (what the aerodynamics see);
    sideslip: v_rel's angle out of the launch plane (towards its normal positive); q_alpha: q * alpha."""
    mi = problem.mission
    ctl = as_control(control, P, problem)
    t = np.asarray(t, float)
    Y = np.ascontiguousarray(Y, dtype=float)
    r, v, m = Y[:, :3], Y[:, 3:6], Y[:, 6]
    omega = P[P_OMEGA]
    r_ecef = rotating.eci_to_ecef(r, t, omega, P[P_T_LIFT])
    v_rel = v - omega * np.cross(rotating.Z_AXIS, r)
    lat, lon = rotating.lat_lon(r_ecef)
    up0, d0 = _site_axes(mi, P)
    pos = r if inertial_plane else r_ecef
    beta = np.arctan2(pos @ d0, pos @ up0)
    phases = phase_v(t, P)
    MU = np.array([ctl.mode_at(x) for x in t])
    t_plane = np.full_like(t, P[P_T_LIFT]) if inertial_plane else t   # when the plane's normal is read
    D = diagnostics(t_plane, Y, MU[:, 1].copy(), MU[:, 0].astype(np.int64), phases, P, *tab)
    rn = np.linalg.norm(r, axis=1)
    q = D[:, D_Q]
    return dict(t=t, r=r, v=v, r_ecef=r_ecef, m=m, h=rn - P[P_R0], lat=lat, lon=lon, beta=beta,
                downrange=P[P_R0] * beta, V_inertial=np.linalg.norm(v, axis=1), V_relative=D[:, D_VREL],
                gamma_relative=rotating.elevation_of(v_rel, r), gamma_inertial=rotating.elevation_of(v, r),
                heading_relative=rotating.azimuth_of(v_rel, r), heading_inertial=rotating.azimuth_of(v, r),
                alpha=D[:, D_ALPHA], alpha_total=D[:, D_ALPHA_TOTAL], sideslip=D[:, D_SIDESLIP],
                theta=D[:, D_THETA], theta_dot=pitch_rate(t, D[:, D_THETA]), gamma_plane=D[:, D_GAMMA_P], q=q,
                q_alpha=q * D[:, D_ALPHA], mach=D[:, D_MACH], thrust=D[:, D_THRUST], drag=D[:, D_DRAG],
                lift=D[:, D_LIFT], stage=stage_v(t, P).astype(float))


def _site_axes(mi, P) -> tuple[np.ndarray, np.ndarray]:
    """(up, launch direction) at the site, ECEF, of the launch plane that P flies (n x u = d for n = u x d)."""
    up0 = rotating.radial(mi.latitude, mi.longitude)
    d0 = np.cross(P[P_LPN_X:P_LPN_Z + 1], up0)
    return up0, d0 / np.linalg.norm(d0)


def rotating_figures(problem: Problem, fl: dict, P) -> dict:
    """Terminal and path figures of a 3-DOF flight (the units in the names; angles in degrees)."""
    mi = problem.mission
    el = fl["elements"]
    up0, d0 = _site_axes(mi, P)
    az_rel, az_in = float(rotating.azimuth_of(d0, up0)), rotating.launch_azimuths(mi)[1]
    i_goal = rotating.target_inclination(mi)
    t_f, m_f = float(fl["t"][-1]), float(fl["m"][-1])
    deg = math.degrees
    return dict(flight_time_s=t_f - float(fl["t"][0]), final_time_s=t_f, final_mass_kg=m_f,
                propellant_left_kg=propellant_left(problem, P, t_f, m_f),
                final_altitude_m=float(fl["h"][-1]), final_V_inertial_m_s=float(fl["V_inertial"][-1]),
                final_V_relative_m_s=float(fl["V_relative"][-1]),
                final_gamma_inertial_deg=deg(fl["gamma_inertial"][-1]), dV_rel=float(fl["V_inertial"][-1] / mi.v_f - 1),
                liftoff_V_inertial_m_s=float(fl["V_inertial"][0]), launch_azimuth_deg=deg(az_rel),
                inertial_azimuth_deg=deg(az_in), target_inclination_deg=deg(i_goal),
                final_inclination_deg=deg(el["inclination"]), inclination_error_deg=deg(el["inclination"] - i_goal),
                final_raan_deg=deg(el["raan"]), perigee_altitude_m=float(el["r_perigee"] - mi.R0),
                apogee_altitude_m=float(el["r_apogee"] - mi.R0), max_q_pa=float(np.max(fl["q"])),
                max_q_alpha=float(np.max(np.abs(fl["q_alpha"]))),
                max_q_alpha_total=float(np.max(np.abs(fl["q"] * fl["alpha_total"]))),
                max_sideslip_deg=deg(float(np.max(np.abs(fl["sideslip"])))),
                max_pitch_rate_deg_s=deg(float(np.max(np.abs(fl["theta_dot"])))))


# ------------------------------------------------------------------ re-simulation of a network trajectory
def resimulate_rotating(problem: Problem, traj: dict, P: np.ndarray | None = None, tab: Tables | None = None,
                        inertial_plane: bool = False) -> dict:
    """Re-fly a rotating network trajectory with solve_ivp under its attitude history (theta linear between the
    points, AttitudeControl) from its first state, and report the divergence at its points as
    simulate.resimulate does (V and gamma inertial), plus the re-flight's final inclination and, with the ECI
    state in traj, the distance and speed difference between the two ends (final_dr_m, final_dv_m_s).

    traj: t, h, V, gamma, m, theta and, for the start, the ECI state x, y, z, vx, vy, vz (else the pad's
    initial_state). P: the packed parameters the network flew (its launch plane, after an azimuth trim);
    inertial_plane: that plane is fixed in inertial space (fly_rotating)."""
    _require_rotating(problem, "resimulate_rotating")
    if P is None:
        P, tab = pack(problem)
    elif tab is None:
        _, tab = pack(problem)
    t = np.asarray(traj["t"], float)
    out = dict(status="not run", final_dh_m=math.nan, final_dV_m_s=math.nan, final_dgamma_deg=math.nan,
               final_dm_kg=math.nan, final_dV_rel=math.nan, max_dh_m=math.nan, max_dV_m_s=math.nan,
               max_dgamma_deg=math.nan, t_end_s=math.nan, final_inclination_deg=math.nan,
               inclination_error_deg=math.nan)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        out["status"] = "no trajectory to re-simulate"
        return out
    eci = all(k in traj for k in ("x", "y", "z", "vx", "vy", "vz"))
    if eci:
        y0 = np.array([traj[k][0] for k in ("x", "y", "z", "vx", "vy", "vz")] + [traj["m"][0]], float)
    else:
        y0 = initial_state(problem)
    fl = fly_rotating(problem, AttitudeControl(t, traj["theta"]), (float(t[0]), float(t[-1])), y0,
                      t_eval=t[t > t[0]], P=P, tab=tab, inertial_plane=inertial_plane)
    idx = np.searchsorted(fl["t"], t)
    ok = idx < fl["t"].size
    ok[ok] &= fl["t"][idx[ok]] == t[ok]
    if int(ok.sum()) < 2:
        out["status"] = f"re-simulation ended early ({fl['status']}) before the second waypoint"
        return out
    R0 = P[P_R0]
    net = np.column_stack([traj["V"], traj["gamma"], traj["m"], np.asarray(traj["h"]) + R0])[ok]
    k = idx[ok]
    sim = np.column_stack([fl["V_inertial"][k], fl["gamma_inertial"][k], fl["m"][k], fl["h"][k] + R0])
    fig = fl["figures"]
    out.update(divergence(sim - net, net[-1, 0]), status=fl["status"], t_end_s=float(fl["t"][-1]),
               points_compared=int(ok.sum()), reached_end=bool(ok[-1]),
               final_inclination_deg=fig["final_inclination_deg"], inclination_error_deg=fig["inclination_error_deg"],
               final_V_inertial_m_s=fig["final_V_inertial_m_s"], max_sideslip_deg=fig["max_sideslip_deg"])
    if eci and ok[-1]:
        end = [float(traj[c][-1]) for c in ("x", "y", "z", "vx", "vy", "vz")]
        out.update(final_dr_m=float(np.linalg.norm(fl["r"][k[-1]] - end[:3])),
                   final_dv_m_s=float(np.linalg.norm(fl["v"][k[-1]] - end[3:])))
    out["flight"] = dict(t=fl["t"], h=fl["h"], V=fl["V_inertial"], gamma=fl["gamma_inertial"], m=fl["m"],
                         beta=fl["beta"], alpha=fl["alpha"], lat=fl["lat"], lon=fl["lon"])
    return out


def trajectory_columns(c: dict) -> dict:
    """The reported trajectory columns of a 3-DOF flight from rotating_columns' output c: TRAJECTORY_COLUMNS with V
    and gamma inertial, plus ROTATING_EXTRA_COLUMNS (lat, lon, V_rel, ..., the ECI state x .. vz). The network and
    the 3-D collocation report the same."""
    r, v = c["r"], c["v"]
    return dict(t=c["t"], h=c["h"], beta=c["beta"], downrange=c["downrange"], V=c["V_inertial"],
                gamma=c["gamma_inertial"], m=c["m"], alpha=c["alpha"], alpha_trim=c["alpha"], theta=c["theta"],
                theta_dot=c["theta_dot"], q=c["q"], q_alpha=c["q_alpha"], mach=c["mach"], thrust=c["thrust"],
                drag=c["drag"], lift=c["lift"], stage=c["stage"], lat=c["lat"], lon=c["lon"], V_rel=c["V_relative"],
                gamma_rel=c["gamma_relative"], heading=c["heading_inertial"], heading_rel=c["heading_relative"],
                sideslip=c["sideslip"], alpha_total=c["alpha_total"], q_alpha_total=c["q"] * c["alpha_total"],
                x=r[:, 0], y=r[:, 1], z=r[:, 2], vx=v[:, 0], vy=v[:, 1], vz=v[:, 2])
