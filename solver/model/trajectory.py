"""A trajectory's reported columns and its terminal figures, shared by the network and the baselines."""
from __future__ import annotations

import math

import numpy as np

from .params import P_M_BURNOUT2
from .physics import flight_quantities
from .problem import Problem

#: Columns of a trajectory, in the CSV's order, and their units.
TRAJECTORY_COLUMNS = ("t", "h", "beta", "downrange", "V", "gamma", "m", "alpha", "alpha_cmd", "alpha_trim", "theta",
                      "theta_dot", "q", "q_alpha", "mach", "thrust", "drag", "lift", "stage")
UNITS = dict(t="s", h="m", beta="rad", downrange="m", V="m/s", gamma="rad", m="kg", alpha="rad", alpha_cmd="rad",
             alpha_trim="rad", theta="rad", theta_dot="rad/s", q="Pa", q_alpha="Pa rad", mach="-", thrust="N", drag="N", lift="N", stage="-")

#: Further columns of a rotating-Earth trajectory (model.dynamics = "rotating"; there V and gamma are inertial):
#: the ground track (geocentric), the ground-relative speed and flight-path angle, the inertial and relative
#: headings (azimuth from north), the sideslip out of the launch plane, the total angle of attack and its q
#: product (what the limits bind), and the ECI state. Planar trajectories do not have them.
ROTATING_EXTRA_COLUMNS = ("lat", "lon", "V_rel", "gamma_rel", "heading", "heading_rel", "sideslip", "alpha_total",
                          "q_alpha_total", "x", "y", "z", "vx", "vy", "vz")
ROTATING_EXTRA_UNITS = dict(lat="rad", lon="rad", V_rel="m/s", gamma_rel="rad", heading="rad", heading_rel="rad",
                            sideslip="rad", alpha_total="rad", q_alpha_total="Pa rad", x="m", y="m", z="m",
                            vx="m/s", vy="m/s", vz="m/s")


def build_trajectory(problem: Problem, wp: dict) -> dict:
    """All reported columns from the waypoints (t, V, gamma, m, r, beta, alpha[, alpha_trim, alpha_cmd, q_alpha])."""
    R0 = problem.mission.R0
    h = np.asarray(wp["r"]) - R0
    fq = flight_quantities(problem, wp["t"], h, wp["V"], wp["gamma"], wp["m"], wp["alpha"])
    beta = np.asarray(wp["beta"])
    traj = dict(t=np.asarray(wp["t"]), h=h, beta=beta, downrange=R0 * (beta - beta[0]), V=np.asarray(wp["V"]),
                gamma=np.asarray(wp["gamma"]), m=np.asarray(wp["m"]), alpha=np.asarray(wp["alpha"]),
                alpha_trim=np.asarray(wp.get("alpha_trim", wp["alpha"])),
                theta=np.asarray(wp["theta"]) if "theta" in wp else np.asarray(wp["alpha"]) + np.asarray(wp["gamma"]),
                q=fq["q"], q_alpha=fq["q_alpha"], mach=fq["mach"], thrust=fq["thrust"], drag=fq["drag"],
                lift=fq["lift"], stage=fq["stage"].astype(float))
    traj["alpha_cmd"] = np.asarray(wp.get("alpha_cmd", wp["alpha"]))
    traj["theta_dot"] = pitch_rate(traj["t"], traj["theta"])
    if "q_alpha" in wp:   # a mode that knows the q*alpha it flew (saturated controls) reports that
        traj["q_alpha"] = np.asarray(wp["q_alpha"])
    return traj


def pitch_rate(t, theta) -> np.ndarray:
    """rad/s, d theta/dt over the step from each point to the next (the last point repeats the last step's).

    Points at the same time (a staging instant) take the neighbouring step's rate.
    """
    t, theta = np.asarray(t, float), np.asarray(theta, float)
    if t.size < 2:
        return np.zeros_like(t)
    dt = np.diff(t)
    d = np.diff(theta)
    rate = np.where(dt > 0, d / np.where(dt > 0, dt, 1.0), np.nan)
    ok = np.isfinite(rate)
    if not ok.any():
        return np.zeros_like(t)
    idx = np.arange(rate.size)
    rate = np.interp(idx, idx[ok], rate[ok]) if not ok.all() else rate
    return np.append(rate, rate[-1])


def propellant_left(problem: Problem, P, t_f: float, m_f: float) -> float:
    """The last stage's propellant (kg) left at t_f with mass m_f (all of it before that stage ignites)."""
    v = problem.vehicle
    if t_f <= problem.mission.t0 + v.last_ignition:
        return float(v.stages[-1].propellant_mass)
    return float(max(m_f - P[P_M_BURNOUT2], 0.0))


def terminal_figures(problem: Problem, traj: dict, P) -> dict:
    """Flight time, final state, terminal errors, max q and |q alpha|, the last stage's propellant left (and its
    number, propellant_stage)."""
    mi = problem.mission
    t_f, m_f, V_f, g_f = traj["t"][-1], traj["m"][-1], traj["V"][-1], traj["gamma"][-1]
    left = propellant_left(problem, P, t_f, m_f)
    return dict(flight_time_s=float(t_f - traj["t"][0]), final_time_s=float(t_f), final_mass_kg=float(m_f),
                final_altitude_m=float(traj["h"][-1]), final_V_m_s=float(V_f), final_gamma_deg=math.degrees(g_f),
                propellant_left_kg=float(left), propellant_stage=len(problem.vehicle.stages),
                dV_m_s=float(V_f - mi.v_f), dV_rel=float((V_f - mi.v_f) / mi.v_f),
                dgamma_deg=math.degrees(g_f - mi.gamma_f), max_q_pa=float(np.max(traj["q"])),
                max_q_alpha=float(np.max(np.abs(traj["q_alpha"]))), q_alpha_limit=problem.constraints.q_alpha_max,
                downrange_m=float(traj["downrange"][-1]),
                max_pitch_rate_deg_s=math.degrees(float(np.max(np.abs(traj["theta_dot"])))) if "theta_dot" in traj
                else math.nan,
                pitch_rate_limit_deg_s=math.degrees(problem.constraints.pitch_rate_max)
                if problem.constraints.pitch_rate_max is not None else math.nan)
