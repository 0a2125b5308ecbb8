"""Pack a Problem into plain float64 arrays for the Numba kernels (pure core, no objects inside)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import rotating
from .problem import Problem

# Indices into the packed parameter vector P.
P_R0 = 0           # m, Earth radius
P_MU = 1           # m^3/s^2, Mission.mu: constants.mu, or g0 R0^2
P_G0 = 2           # m/s^2, surface gravity mu / R0^2 (not the Isp's standard gravity)
P_S = 3            # m^2, reference area
P_T1 = 4           # s, stage-1 burnout and separation (absolute time)
P_T2 = 5           # s, the last burnout (absolute time)
P_QAMAX = 6        # Pa rad
P_AMAX = 7         # rad
P_AP_T0 = 8        # s, eq 9 t0 (absolute)
P_AP_A1 = 9        # rad
P_AP_TAU = 10      # s, 1/a
P_AP_A2 = 11       # rad
P_VF = 12          # m/s
P_GF = 13          # rad
P_RF = 14          # m, top-layer radius
P_WT = 15
P_WV = 16
P_WG = 17
P_TRIM = 18        # 1.0 if enforce_trim
P_DTMAX = 19       # s, dynamic-mode RK4 step
P_AERO_SCALE = 20  # 1.0 normally; 0.0 switches aerodynamic forces off (vacuum tests)
P_THRUST_SCALE = 21  # 1.0 normally; 0.0 switches thrust off (coast tests)
P_M_BURNOUT2 = 22  # kg, mass at the last burnout (upper mass + last stage's inert)
P_FA_H0 = 23       # m, first altitude of the fast atmosphere table
P_FA_DH = 24       # m, its spacing
P_DTMAX_HIGH = 25  # s, dynamic-mode RK4 step above P_H_HIGH
P_H_HIGH = 26      # m, altitude above which the long step applies
P_RATE = 27        # rad/s, pitch-rate limit; inf when off
P_HOLD_END = 28    # s, dynamic: the attitude is held until this time (vertical rise); -inf when off
P_RHO_SCALE = 29   # -, data.density_scale: multiplies the air density wherever the dynamics use it
# The rotating-Earth 3-DOF model (solver.model.rotating_eom); the planar kernels never read these.
P_OMEGA = 30       # rad/s, the Earth's rotation rate omega_E
P_J2 = 31          # -, J2 coefficient of the gravity; 0 when off (model.j2 false, or the planar model)
P_LPN_X = 32       # -, unit normal of the Earth-fixed launch plane, ECEF x (rotating model; 0 for planar)
P_LPN_Y = 33       # -, its y
P_LPN_Z = 34       # -, its z
P_T_LIFT = 35      # s, lift-off time, when ECI and ECEF coincide
N_PARAMS = 36

# The phase table (solver.model.phases), after the fixed slots: P[P_N_PHASES] phases, then one row of PH_WIDTH
# values each from P_PHASES, in time order. Phase k (from 1) burns over (t_end of k-1, t_end of k].
P_N_PHASES = N_PARAMS
P_PHASES = N_PARAMS + 1
PH_T_END = 0      # s, absolute time the phase ends
PH_TVAC = 1       # N, vacuum thrust of the motors burning
PH_AE = 2         # m^2, their nozzle exit area
PH_MDOT = 3       # kg/s, their mass flow
PH_DROP = 4       # kg, inert mass jettisoned at t_end
PH_STAGE = 5      # the stage in series burning (1-based), 0 in a coast
PH_WIDTH = 6

FAST_ATM_H0_M = -1000.0       # m
FAST_ATM_DH_M = 25.0          # m; log-linear interpolation error ~2e-6 relative (scale height >= 6 km)
FAST_ATM_TOP_M = 1_000_000.0  # m


class Tables(NamedTuple):
    """Atmosphere and aero tables, as contiguous float64 arrays (physics.atmosphere, physics.aero_coeffs)."""
    atm_h: np.ndarray       #: (n,) m, the atmosphere rows' altitudes, from where the closed-form layers end
    atm_t: np.ndarray       #: (n,) K
    atm_logp: np.ndarray    #: (n, 2) log p and its slope d log p / dh (1/m), the cubic between rows
    atm_logrho: np.ndarray  #: (n, 2) log rho and its slope
    aero_alpha: np.ndarray
    aero_mach: np.ndarray
    aero_cl: np.ndarray
    aero_cd: np.ndarray


def pack(problem: Problem) -> tuple[np.ndarray, Tables]:
    v, mi, c, ap, w = problem.vehicle, problem.mission, problem.constraints, problem.alpha_program, problem.weights
    phases = v.phases
    P = np.zeros(P_PHASES + PH_WIDTH * len(phases))
    P[P_R0] = mi.R0
    P[P_MU] = mi.mu
    P[P_G0] = mi.surface_gravity
    P[P_S] = v.reference_area
    P[P_T1] = mi.t0 + v.t1
    P[P_T2] = mi.t0 + v.t2
    P[P_N_PHASES] = len(phases)
    for k, ph in enumerate(phases):
        row = P_PHASES + PH_WIDTH * k
        P[row + PH_T_END] = mi.t0 + ph.t_end
        P[row + PH_TVAC], P[row + PH_AE], P[row + PH_MDOT] = ph.vacuum_thrust, ph.exit_area, ph.mass_flow
        P[row + PH_DROP], P[row + PH_STAGE] = ph.drop, ph.stage
    P[P_QAMAX] = c.q_alpha_max
    P[P_AMAX] = c.alpha_max
    P[P_AP_T0] = mi.t0 + ap.vertical_time
    P[P_AP_A1] = ap.alpha_max
    P[P_AP_TAU] = ap.time_constant
    P[P_AP_A2] = ap.stage2_amplitude
    P[P_VF] = mi.v_f
    P[P_GF] = mi.gamma_f
    P[P_RF] = mi.R0 + problem.target_altitude
    P[P_WT], P[P_WV], P[P_WG] = w.W_t, w.W_V, w.W_gamma
    P[P_TRIM] = 1.0 if problem.options.enforce_trim else 0.0
    P[P_DTMAX] = problem.dynamic.dt_max
    P[P_DTMAX_HIGH] = problem.dynamic.dt_max_high
    P[P_H_HIGH] = problem.dynamic.high_altitude
    P[P_HOLD_END] = P[P_AP_T0] if problem.dynamic.vertical_rise else -np.inf
    P[P_RATE] = c.pitch_rate_max if c.pitch_rate_max is not None else np.inf
    P[P_AERO_SCALE] = 1.0
    P[P_THRUST_SCALE] = 1.0
    P[P_RHO_SCALE] = problem.data.density_scale
    P[P_M_BURNOUT2] = v.burnout_mass
    P[P_FA_H0] = FAST_ATM_H0_M
    P[P_FA_DH] = FAST_ATM_DH_M
    P[P_OMEGA] = mi.omega_e
    P[P_T_LIFT] = mi.t0
    if problem.model.dynamics == "rotating":
        P[P_J2] = rotating.J2_EARTH if problem.model.j2 else 0.0
        az_rel, _ = rotating.launch_azimuths(mi)
        P[P_LPN_X:P_LPN_Z + 1] = rotating.launch_plane_normal(mi.latitude, mi.longitude, az_rel)
    a, at = problem.atmosphere, problem.aero
    f = lambda x: np.ascontiguousarray(x, dtype=np.float64)
    tables = Tables(f(a.altitude), f(a.temperature), f(a.log_pressure), f(a.log_density),
                    f(at.alpha), f(at.mach), f(at.cl), f(at.cd))
    return P, tables
