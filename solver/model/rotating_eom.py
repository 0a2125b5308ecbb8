"""The rotating-Earth 3-DOF equations of motion, callable from Numba (docs/MODEL.md, "Rotating-Earth 3-DOF model").

State y = (r_ECI 3 (m), v_ECI 3 (m/s), m (kg)). Gravity is inverse-square (+ J2 when P[P_J2] != 0). The air
turns with the Earth: the aerodynamics see v_rel = v - omega_E z x r. Thrust and the body axis lie in the
Earth-fixed launch plane (unit normal P[P_LPN_*] in ECEF, turned into ECI at time t), at the pitch attitude
theta above the local horizontal; the control is theta, or the pitch angle of attack alpha = theta - gamma_p
(gamma_p: the flight-path angle of v_rel's projection on that plane). The aerodynamics are axisymmetric: they
use the total angle alpha_t between the body axis and v_rel, with lift in the plane of the two. Atmosphere,
aero tables, thrust, staging and the limits are the planar model's (solver.model.physics).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .constants import NUMBA_OPTS
from .params import (P_AERO_SCALE, P_J2, P_LPN_X, P_LPN_Y, P_LPN_Z, P_MU, P_OMEGA, P_R0, P_RHO_SCALE, P_S,
                     P_T_LIFT)
from .physics import aero_coeffs, atmosphere, saturation_limit, thrust_mdot

CTL_ALPHA = 0        # the control u is the pitch angle of attack alpha (rad), flown as given
CTL_ALPHA_SAT = 1    # u is alpha, clipped so that the total angle meets the |alpha| and |q alpha| limits
CTL_THETA = 2        # u is the pitch attitude theta (rad) above the local horizontal, in the launch plane
VREL_MIN_M_S = 1e-6  # m/s; below this v_rel has no direction (on the pad): gamma_p is taken as 90 deg
N_STATE = 7
# Fields of the diagnostics `derivs` writes.
(D_ALPHA, D_ALPHA_TOTAL, D_SIDESLIP, D_THETA, D_GAMMA_P, D_Q, D_MACH, D_THRUST, D_DRAG, D_LIFT, D_VREL,
 D_MDOT) = range(12)
N_DIAG = 12


@njit(**NUMBA_OPTS)
def plane_normal(t, P):
    """The launch plane's unit normal in ECI at time t (the Earth-fixed normal turned by omega_E (t - t_lift))."""
    a = P[P_OMEGA] * (t - P[P_T_LIFT])
    c, s = math.cos(a), math.sin(a)
    nx, ny = P[P_LPN_X], P[P_LPN_Y]
    return c * nx - s * ny, s * nx + c * ny, P[P_LPN_Z]


@njit(**NUMBA_OPTS)
def gravity(x, y, z, P):
    """m/s^2: -mu r / |r|^3, plus the J2 term -(3/2) J2 mu R0^2 / r^5 (x (1 - 5 z^2/r^2), y (1 - 5 z^2/r^2),
    z (3 - 5 z^2/r^2))."""
    r2 = x * x + y * y + z * z
    k = -P[P_MU] / (r2 * math.sqrt(r2))
    if P[P_J2] == 0.0:
        return k * x, k * y, k * z
    f = 1.5 * P[P_J2] * P[P_R0] * P[P_R0] / r2
    zz = 5.0 * z * z / r2
    return k * x * (1.0 + f * (1.0 - zz)), k * y * (1.0 + f * (1.0 - zz)), k * z * (1.0 + f * (3.0 - zz))


@njit(**NUMBA_OPTS)
def derivs(t, y, u, mode, phase, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, dy, diag):
    """dy/dt of the 3-DOF model into dy (7) under control u (CTL_* mode) on `phase`; diag (N_DIAG) gets alpha,
    alpha_total, sideslip, theta, gamma_p (rad), q (Pa), Mach, thrust, drag, lift (N), |v_rel| (m/s), mdot."""
    r = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    rho, p, a_snd, _ = atmosphere(r - P[P_R0], atm_h, atm_t, atm_logp, atm_logrho)
    derivs_air(t, y, u, mode, phase, P, rho * P[P_RHO_SCALE], p, a_snd, aa, am, acl, acd, dy, diag)


@njit(**NUMBA_OPTS)
def derivs_air(t, y, u, mode, phase, P, rho, p, a_snd, aa, am, acl, acd, dy, diag):
    """`derivs` with the air at the state given: density rho (kg/m^3, data.density_scale applied), pressure p
    (Pa) and speed of sound a_snd (m/s), so a caller may read them from another atmosphere table (the
    network's fast one, solver.model.physics.atmosphere_fast)."""
    rx, ry, rz, vx, vy, vz, m = y[0], y[1], y[2], y[3], y[4], y[5], y[6]
    r = math.sqrt(rx * rx + ry * ry + rz * rz)
    ux, uy, uz = rx / r, ry / r, rz / r
    w = P[P_OMEGA]
    # air-relative velocity: the atmosphere turns with the Earth (omega_E z x r = omega_E (-ry, rx, 0))
    wx, wy, wz = vx + w * ry, vy - w * rx, vz
    vrel = math.sqrt(wx * wx + wy * wy + wz * wz)
    # along-track horizontal e = n x u / |n x u| and cross-plane c = u x e (about the plane normal)
    nx, ny, nz = plane_normal(t, P)
    ex, ey, ez = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
    en = math.sqrt(ex * ex + ey * ey + ez * ez)
    ex, ey, ez = ex / en, ey / en, ez / en
    cx, cy, cz = uy * ez - uz * ey, uz * ex - ux * ez, ux * ey - uy * ex
    v_up = wx * ux + wy * uy + wz * uz
    v_al = wx * ex + wy * ey + wz * ez
    v_cr = wx * cx + wy * cy + wz * cz
    gamma_p = math.atan2(v_up, v_al) if math.hypot(v_up, v_al) > VREL_MIN_M_S else 0.5 * math.pi
    sideslip = math.asin(min(1.0, max(-1.0, v_cr / vrel))) if vrel > VREL_MIN_M_S else 0.0
    q = 0.5 * rho * vrel * vrel   # 0.5 rho scale v^2 as before the split, to the bit (0.5 scales exactly)
    if mode == CTL_THETA:
        theta = u
    else:
        alpha = u
        if mode == CTL_ALPHA_SAT:
            # The limits bound the total angle alpha_t, cos(alpha_t) = cos(alpha) cos(sideslip): clip alpha so
            # that alpha_t <= lim (with no sideslip this is the planar |alpha| <= lim).
            lim = saturation_limit(q, P)
            if sideslip != 0.0:
                lim = math.acos(min(1.0, math.cos(lim) / math.cos(sideslip)))
            alpha = min(max(alpha, -lim), lim)
        theta = gamma_p + alpha
    st, ct = math.sin(theta), math.cos(theta)
    bx, by, bz = st * ux + ct * ex, st * uy + ct * ey, st * uz + ct * ez
    T, md = thrust_mdot(phase, p, P)
    ax, ay, az = T * bx / m, T * by / m, T * bz / m
    alpha_t = 0.0
    drag = 0.0
    lift = 0.0
    if vrel > VREL_MIN_M_S:
        evx, evy, evz = wx / vrel, wy / vrel, wz / vrel
        cb = bx * evx + by * evy + bz * evz
        px, py, pz = bx - cb * evx, by - cb * evy, bz - cb * evz     # body axis normal to v_rel: lift's direction
        sb = math.sqrt(px * px + py * py + pz * pz)
        alpha_t = math.atan2(sb, cb)
        cl, cd = aero_coeffs(alpha_t, vrel / a_snd, aa, am, acl, acd)
        qs = q * P[P_S] * P[P_AERO_SCALE]
        drag, lift = qs * cd, qs * cl
        ax -= drag * evx / m
        ay -= drag * evy / m
        az -= drag * evz / m
        if sb > 1e-15:
            ax += lift * px / (sb * m)
            ay += lift * py / (sb * m)
            az += lift * pz / (sb * m)
    gx, gy, gz = gravity(rx, ry, rz, P)
    dy[0], dy[1], dy[2] = vx, vy, vz
    dy[3], dy[4], dy[5] = ax + gx, ay + gy, az + gz
    dy[6] = -md
    diag[D_ALPHA] = theta - gamma_p
    diag[D_ALPHA_TOTAL] = alpha_t
    diag[D_SIDESLIP] = sideslip
    diag[D_THETA] = theta
    diag[D_GAMMA_P] = gamma_p
    diag[D_Q] = q
    diag[D_MACH] = vrel / a_snd
    diag[D_THRUST] = T
    diag[D_DRAG] = drag
    diag[D_LIFT] = lift
    diag[D_VREL] = vrel
    diag[D_MDOT] = md


@njit(**NUMBA_OPTS)
def rhs(t, y, u, mode, phase, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd):
    """dy/dt (a new array of 7)."""
    dy = np.empty(N_STATE)
    diag = np.empty(N_DIAG)
    derivs(t, y, u, mode, phase, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, dy, diag)
    return dy


@njit(**NUMBA_OPTS)
def diagnostics(t, Y, U, modes, phases, P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd):
    """(N, N_DIAG) diagnostics at the rows of Y (N, 7) with controls U, CTL_* modes and phases (N,) each."""
    n = Y.shape[0]
    out = np.empty((n, N_DIAG))
    dy = np.empty(N_STATE)
    for k in range(n):
        derivs(t[k], Y[k], U[k], modes[k], phases[k], P, atm_h, atm_t, atm_logp, atm_logrho, aa, am, acl, acd, dy,
               out[k])
    return out
