"""Rotating-Earth geometry of the 3-DOF model: frames, the launch site, the launch azimuth, orbital elements.

Frames (docs/MODEL.md, "Rotating-Earth 3-DOF model"). ECEF turns with the Earth about its polar axis z at
omega_E; ECI is the ECEF frame at lift-off (t = initial.time), fixed from then on:
r_ECEF = R_z(-omega_E (t - t_lift)) r_ECI. x points at longitude 0 at lift-off, z at the north pole. Latitudes
are geocentric on the spherical Earth of radius R0; azimuths are from north, clockwise (east = 90 deg).

Pure numpy on purpose: problem.py imports this module to check a mission, so it imports no model module but
the schema (and `mission` arguments are duck-typed `problem.Mission`s).
"""
from __future__ import annotations

import math

import numpy as np

from .constants import DEG
from .schema import ProblemError

J2_EARTH = 1.08262668e-3    # -, the Earth's second zonal harmonic (WGS 84 / EGM96, unnormalised)
POLE_MARGIN_RAD = 1e-6      # rad; closer to a pole than this the site has no local north, so no azimuth
Z_AXIS = np.array([0.0, 0.0, 1.0])


# ------------------------------------------------------------------ mission: inclination and azimuth
def target_inclination(mission) -> float:
    """rad: final.inclination, or |latitude| (due east) when it is auto."""
    return abs(mission.latitude) if mission.inclination is None else mission.inclination


def inclination_range(latitude: float) -> tuple[float, float]:
    """rad, the inclinations a site at `latitude` (rad) reaches without a dog-leg: [|lat|, pi - |lat|]."""
    a = abs(latitude)
    return a, math.pi - a


def check_site(mission) -> None:
    """ProblemError unless the rotating model can fly `mission`: a site off the poles and a target
    inclination in the site's direct range (no dog-legs)."""
    lat = mission.latitude
    if abs(lat) > 0.5 * math.pi - POLE_MARGIN_RAD:
        raise ProblemError("initial.launch_latitude", "in (-90, 90) deg for the rotating model (at a pole the "
                           "launch azimuth is undefined)", lat / DEG)
    lo, hi = inclination_range(lat)
    i = target_inclination(mission)
    tol = 1e-9   # rad: an inclination typed as the latitude itself (due east) must pass
    if not lo - tol <= i <= hi + tol:
        where = f"{abs(lat) / DEG:.1f} deg {'N' if lat >= 0 else 'S'}"
        allowed = f"in [{lo / DEG:.1f}, {hi / DEG:.1f}] deg"
        raise ProblemError("final.inclination", allowed, i / DEG,
                           f"final.inclination: no dog-legs: the site at {where} reaches inclinations {allowed}, "
                           f"got {i / DEG:g}")


def inertial_azimuth(inclination: float, latitude: float, ascending: bool = True) -> float:
    """rad in [0, 2 pi): the azimuth of the orbit's ground track (inertial velocity) where it crosses `latitude`:
    sin(Az) = cos(i) / cos(lat) (spherical trigonometry); northbound on the ascending pass, southbound on the
    descending one."""
    s = min(1.0, max(-1.0, math.cos(inclination) / math.cos(latitude)))
    az = math.asin(s)
    return (az if ascending else math.pi - az) % (2.0 * math.pi)


def azimuth_inclination(azimuth: float, latitude: float) -> float:
    """rad, the inclination of the great circle through `latitude` at `azimuth`: cos(i) = cos(lat) sin(Az)."""
    return math.acos(min(1.0, max(-1.0, math.cos(latitude) * math.sin(azimuth))))


def relative_azimuth(az_inertial: float, v_orbit: float, v_site: float) -> float:
    """rad in [0, 2 pi): the Earth-relative azimuth whose velocity, added to the site's eastward speed v_site,
    points along az_inertial at the orbital speed v_orbit: tan(Az_rel) = (v sin Az - v_site) / (v cos Az)."""
    return math.atan2(v_orbit * math.sin(az_inertial) - v_site, v_orbit * math.cos(az_inertial)) % (2.0 * math.pi)


def site_speed(mission) -> float:
    """m/s, the pad's inertial (eastward) speed omega_E (R0 + h0) cos(latitude)."""
    return mission.omega_e * (mission.R0 + mission.h0) * math.cos(mission.latitude)


def launch_azimuths(mission) -> tuple[float, float]:
    """(relative, inertial) launch azimuths (rad) for the mission's inclination and pass.

    The relative one orients the Earth-fixed launch plane that the rotating model steers in: the thrust
    supplies the orbital velocity less the site's own eastward speed (the rotating-Earth correction, with
    the circular speed at final.altitude as the orbital speed)."""
    az_i = inertial_azimuth(target_inclination(mission), mission.latitude, mission.orbit_pass == "ascending")
    return relative_azimuth(az_i, mission.v_f, site_speed(mission)), az_i


# ------------------------------------------------------------------ frames
def rot_z(angle) -> np.ndarray:
    """Rotation matrices about z by `angle` (rad; scalar -> (3, 3), array (N,) -> (N, 3, 3))."""
    a = np.asarray(angle, float)
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.moveaxis(np.array([[c, -s, z], [s, c, z], [z, z, o]]), (0, 1), (-2, -1))


def eci_to_ecef(x, t, omega: float, t_lift: float = 0.0) -> np.ndarray:
    """ECI vectors x (..., 3) at times t (s) in ECEF: R_z(-omega (t - t_lift)) x."""
    R = rot_z(-omega * (np.asarray(t, float) - t_lift))
    return np.einsum("...ij,...j->...i", R, np.asarray(x, float))


def ecef_to_eci(x, t, omega: float, t_lift: float = 0.0) -> np.ndarray:
    """ECEF vectors x (..., 3) at times t (s) in ECI: R_z(omega (t - t_lift)) x."""
    R = rot_z(omega * (np.asarray(t, float) - t_lift))
    return np.einsum("...ij,...j->...i", R, np.asarray(x, float))


def radial(latitude: float, longitude: float) -> np.ndarray:
    """The unit vector at geocentric (latitude, longitude) (rad), in the frame whose x is at longitude 0."""
    cl = math.cos(latitude)
    return np.array([cl * math.cos(longitude), cl * math.sin(longitude), math.sin(latitude)])


def local_axes(r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(up, east, north) unit vectors at positions r (..., 3), in r's frame (z the polar axis)."""
    r = np.asarray(r, float)
    up = r / np.linalg.norm(r, axis=-1, keepdims=True)
    east = np.cross(Z_AXIS, up)
    east /= np.linalg.norm(east, axis=-1, keepdims=True)
    return up, east, np.cross(up, east)


def horizontal(azimuth: float, r) -> np.ndarray:
    """The local horizontal unit vector at azimuth (rad) at position r."""
    _, east, north = local_axes(r)
    return math.cos(azimuth) * north + math.sin(azimuth) * east


def azimuth_of(vec, r) -> np.ndarray:
    """rad in [0, 2 pi), the azimuth of vec's horizontal part at positions r (rows)."""
    _, east, north = local_axes(r)
    return np.arctan2(np.sum(vec * east, axis=-1), np.sum(vec * north, axis=-1)) % (2.0 * math.pi)


def elevation_of(vec, r) -> np.ndarray:
    """rad, the angle of vec above the local horizontal at positions r (rows); 0 for a zero vector."""
    up = np.asarray(r, float) / np.linalg.norm(r, axis=-1, keepdims=True)
    vert = np.sum(vec * up, axis=-1)
    return np.arctan2(vert, np.linalg.norm(vec - vert[..., None] * up, axis=-1))


def lat_lon(r) -> tuple[np.ndarray, np.ndarray]:
    """Geocentric (latitude, longitude) (rad; longitude in (-pi, pi]) of positions r (..., 3)."""
    r = np.asarray(r, float)
    return (np.arcsin(r[..., 2] / np.linalg.norm(r, axis=-1)), np.arctan2(r[..., 1], r[..., 0]))


def launch_plane_normal(latitude: float, longitude: float, azimuth: float) -> np.ndarray:
    """The unit normal u x d (ECEF) of the great circle leaving the site along azimuth (rad): d = n x u there."""
    up = radial(latitude, longitude)
    return np.cross(up, horizontal(azimuth, up))


# ------------------------------------------------------------------ orbits
def orbit_elements(r, v, mu: float) -> dict:
    """Osculating elements of inertial states r (m), v (m/s) (shape (3,) or (N, 3)): a (m), e, inclination,
    raan, arg_perigee, true_anomaly, arg_latitude (rad), energy (J/kg), h (m^2/s, the angular momentum vector),
    r_perigee and r_apogee (m; apogee inf for an open orbit). The node is undefined for an equatorial orbit
    (raan 0 there, arg_latitude from x); the perigee is for a circular one (arg_perigee 0, true_anomaly =
    arg_latitude)."""
    r, v = np.asarray(r, float), np.asarray(v, float)
    rn, vn = np.linalg.norm(r, axis=-1), np.linalg.norm(v, axis=-1)
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=-1)
    energy = 0.5 * vn ** 2 - mu / rn
    with np.errstate(divide="ignore", invalid="ignore"):
        a = -mu / (2.0 * energy)
        e_vec = ((vn ** 2 - mu / rn)[..., None] * r - np.sum(r * v, axis=-1)[..., None] * v) / mu
        e = np.linalg.norm(e_vec, axis=-1)
        inc = np.arccos(np.clip(h[..., 2] / hn, -1.0, 1.0))
        node = np.cross(Z_AXIS, h)
        nn = np.linalg.norm(node, axis=-1)
        equatorial = nn < 1e-12 * hn
        node = np.where(equatorial[..., None], np.array([1.0, 0.0, 0.0]),
                        node / np.where(equatorial, 1.0, nn)[..., None])
        raan = np.where(equatorial, 0.0, np.arctan2(node[..., 1], node[..., 0]) % (2.0 * math.pi))
        hu = h / hn[..., None]
        m_axis = np.cross(hu, node)          # in the orbit plane, 90 deg past the node
        u_lat = np.arctan2(np.sum(r * m_axis, axis=-1), np.sum(r * node, axis=-1)) % (2.0 * math.pi)
        circular = e < 1e-10
        w = np.arctan2(np.sum(e_vec * m_axis, axis=-1), np.sum(e_vec * node, axis=-1)) % (2.0 * math.pi)
        w = np.where(circular, 0.0, w)
        nu = (u_lat - w) % (2.0 * math.pi)
        p = hn ** 2 / mu
        r_p = p / (1.0 + e)
        r_a = np.where(e < 1.0, p / (1.0 - e), np.inf)
    out = dict(a=a, e=e, inclination=inc, raan=raan, arg_perigee=w, true_anomaly=nu, arg_latitude=u_lat,
               energy=energy, h=h, r_perigee=r_p, r_apogee=r_a)
    return {k: (float(x) if np.ndim(x) == 0 else x) for k, x in out.items()}
