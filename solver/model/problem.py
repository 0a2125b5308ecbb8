"""The problem definition: frozen dataclasses in SI units (radians), validated on construction by the schema.

Every configurable field is defined once, in `schema.SPECS`. The vehicle file, the command line and the GUI
give values in the schema's units (degrees for angles) as dotted keys; `build_problem` turns them into a
Problem, and `flat_values` turns a Problem back into them.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from . import rotating, schema
from .aero import drag_only_grid
from .atmosphere import atmosphere, exponential_rows, log_interpolant
from .constants import (DEFAULT_GAMMA_TOLERANCE_RAD, DEFAULT_SPEED_TOLERANCE, DEG, G0_M_S2, OMEGA_EARTH_RAD_S,
                        P_SEA_LEVEL_PA, R0_EARTH_M, US1976_LAYERS_TOP_M)
from .files import FileError, check_column, parse_toml, read_csv, read_text, toml_line, where
from .resources import DATA_FOLDERS, DEFAULT_ATMOSPHERE, DEFAULT_AXIAL, DEFAULT_NORMAL_SLOPE, DEFAULT_VEHICLE
from .phases import LIFTOFF, Motor, Phase, compile_phases
from .schema import BOOSTER, STAGE, Described, ProblemError, UnknownKey, validate

__all__ = ["AeroTables", "AlphaProgram", "Booster", "Phase", "AtmosphereTable", "Constraints", "DataFiles", "DynamicSettings", "Grid",
           "Mission", "ModelOptions", "Options", "Problem", "ProblemError", "Stage", "Vehicle", "Weights",
           "build_problem", "check_data_path", "default_problem", "flat_values", "load_problem"]


ORBIT_MATCH_M = 1e-3       #: m, an insertion this close outside [r_p, r_a] is on the orbit (rounding of the keys)
ORBIT_MATCH_RAD = 1e-6     #: rad, a given final.flight_path_angle this close to the orbit's is the orbit's
#: m, the least climb from the launch to the top layer: with layers closer than this the arcs' landings are lost
#: in the radius's rounding (the replay of an arc no longer lands where the sweep's did)
MIN_CLIMB_M = 100.0


class _Motor:
    """What a stage and a booster group share: a motor's thrust and flow from either of two pairs of keys."""

    def _check_motor(self, key: str) -> None:
        """Exactly one of vacuum_isp / mass_flow_given and of nozzle_exit_area / sea_level_thrust (ProblemError)."""
        for a, b, a_key, b_key in ((self.vacuum_isp, self.mass_flow_given, "vacuum_isp", "mass_flow"),
                                   (self.nozzle_exit_area, self.sea_level_thrust, "nozzle_exit_area",
                                    "sea_level_thrust")):
            if a is None and b is None:
                raise ProblemError(f"{key}.{a_key}", f"present in the vehicle file, or {key}.{b_key} instead",
                                   Described("missing"))
            if a is not None and b is not None:
                raise ProblemError(f"{key}.{a_key}", f"auto when {key}.{b_key} is given (one of the two)", a)
        if self.sea_level_thrust is not None and self.sea_level_thrust > self.vacuum_thrust:
            raise ProblemError(f"{key}.sea_level_thrust", f"at most {key}.vacuum_thrust = {self.vacuum_thrust:g} N",
                               self.sea_level_thrust)

    @property
    def motor_flow(self) -> float:
        """kg/s of one motor: mass_flow, or T_vac / (Isp g0)."""
        if self.mass_flow_given is not None:
            return self.mass_flow_given
        return self.vacuum_thrust / (self.vacuum_isp * G0_M_S2)

    @property
    def exit_area(self) -> float:
        """m^2 of one motor: nozzle_exit_area, or (T_vac - T_sl) / p0 with p0 the standard sea-level pressure."""
        if self.nozzle_exit_area is not None:
            return self.nozzle_exit_area
        return (self.vacuum_thrust - self.sea_level_thrust) / P_SEA_LEVEL_PA

    @property
    def isp(self) -> float:
        """s, the vacuum Isp: vacuum_isp, or T_vac / (mdot g0)."""
        return self.vacuum_isp if self.vacuum_isp is not None else self.vacuum_thrust / (self.mass_flow_given * G0_M_S2)


@dataclass(frozen=True)
class Stage(_Motor):
    """One stage in series with constant mass flow. Checked by the Vehicle that holds it (it knows the number)."""
    name: str
    propellant_mass: float      #: kg
    inert_mass: float           #: kg, dropped at burnout (every stage but the last)
    vacuum_thrust: float        #: N
    vacuum_isp: float | None = None   #: s; None: from mass_flow_given
    nozzle_exit_area: float | None = None   #: m^2; T = T_vac - A_e P(h); None: from sea_level_thrust
    coast_before: float = 0.0   #: s, a coast from the previous stage's burnout to this stage's ignition
    mass_flow_given: float | None = None    #: kg/s, instead of vacuum_isp
    sea_level_thrust: float | None = None   #: N, instead of nozzle_exit_area

    @property
    def mass_flow(self) -> float:
        """kg/s, mdot = T_vac / (Isp g0) (or as given)."""
        return self.motor_flow

    @property
    def burn_time(self) -> float:
        """s."""
        return self.propellant_mass / self.mass_flow

    def motor(self, key: str) -> Motor:
        return Motor(self.name, key, self.vacuum_thrust, self.exit_area, self.mass_flow, self.burn_time,
                     self.inert_mass)


@dataclass(frozen=True)
class Booster(_Motor):
    """A group of identical strap-on motors, burning beside stage 1 and jettisoned together at burnout."""
    name: str
    count: int                  #: motors in the group
    propellant_mass: float      #: kg, each motor
    inert_mass: float           #: kg, each motor
    vacuum_thrust: float        #: N, each motor
    vacuum_isp: float | None = None   #: s; None: from mass_flow_given
    nozzle_exit_area: float | None = None   #: m^2, each motor; None: from sea_level_thrust
    ignition: str = LIFTOFF     #: "liftoff", or the name of a group listed before, at whose burnout it ignites
    mass_flow_given: float | None = None    #: kg/s, each motor, instead of vacuum_isp
    sea_level_thrust: float | None = None   #: N, each motor, instead of nozzle_exit_area

    @property
    def mass_flow(self) -> float:
        """kg/s, the group's."""
        return self.count * self.motor_flow

    @property
    def burn_time(self) -> float:
        """s."""
        return self.count * self.propellant_mass / self.mass_flow

    def motor(self, key: str) -> Motor:
        n = self.count
        return Motor(self.name, key, n * self.vacuum_thrust, n * self.exit_area, self.mass_flow,
                     self.burn_time, n * self.inert_mass)


@dataclass(frozen=True)
class Vehicle:
    """A launch vehicle: 1-5 stages in series, strap-on booster groups, an optional fairing."""
    name: str
    reference_diameter: float   #: m
    upper_mass: float           #: kg carried to orbit (payload, margin; the fairing too unless it has its own mass)
    stages: tuple[Stage, ...]
    boosters: tuple[Booster, ...] = ()
    fairing_mass: float = 0.0   #: kg, jettisoned at fairing_jettison_time; 0: none (or counted in upper_mass)
    fairing_jettison_time: float | None = None   #: s from lift-off
    reference_area_override: float | None = None  #: m^2, the reference area S; None: pi d^2 / 4

    def __post_init__(self):
        validate(self, "vehicle")
        if not 1 <= len(self.stages) <= schema.MAX_STAGES:
            raise ProblemError(STAGE, f"1 to {schema.MAX_STAGES} [[stage]] tables", len(self.stages))
        if len(self.boosters) > schema.MAX_BOOSTERS:
            raise ProblemError(BOOSTER, f"at most {schema.MAX_BOOSTERS} [[booster]] tables", len(self.boosters))
        for i, st in enumerate(self.stages):
            validate(st, STAGE, i + 1)
            st._check_motor(f"{STAGE}.{i + 1}")
        for i, b in enumerate(self.boosters):
            validate(b, BOOSTER, i + 1)
            b._check_motor(f"{BOOSTER}.{i + 1}")
        object.__setattr__(self, "_phases", compile_phases(
            [s.motor(f"{STAGE}.{i + 1}") for i, s in enumerate(self.stages)], [s.coast_before for s in self.stages],
            [b.motor(f"{BOOSTER}.{i + 1}") for i, b in enumerate(self.boosters)], [b.ignition for b in self.boosters],
            self.fairing_mass, self.fairing_jettison_time))

    @property
    def phases(self) -> tuple[Phase, ...]:
        """The burn phases from lift-off to the last burnout (solver.model.phases)."""
        return self._phases

    @property
    def reference_area(self) -> float:
        """m^2, S: vehicle.reference_area, or pi d^2 / 4 from the reference diameter."""
        if self.reference_area_override is not None:
            return self.reference_area_override
        return math.pi * (0.5 * self.reference_diameter) ** 2

    @property
    def liftoff_mass(self) -> float:
        """kg."""
        return (self.upper_mass + sum(s.propellant_mass + s.inert_mass for s in self.stages)
                + sum(b.count * (b.propellant_mass + b.inert_mass) for b in self.boosters) + self.fairing_mass)

    @property
    def burnout_mass(self) -> float:
        """kg at the last burnout: the upper mass and the last stage's inert mass."""
        return self.upper_mass + self.stages[-1].inert_mass

    @property
    def last_stage(self) -> int:
        """The number of the last stage (1-based): the propellant margin is that stage's."""
        return len(self.stages)

    @property
    def t1(self) -> float:
        """s, stage-1 burnout and separation (from lift-off)."""
        return self.stages[0].burn_time

    @property
    def t2(self) -> float:
        """s, the last burnout (from lift-off)."""
        return self.phases[-1].t_end

    @property
    def last_ignition(self) -> float:
        """s, the last stage's ignition (from lift-off)."""
        return next(p.t_start for p in self.phases if p.stage == len(self.stages))


@dataclass(frozen=True, eq=False)
class AeroTables:
    """C_L and C_D on an (alpha, Mach) grid; alpha in rad, ascending; C_L increasing in alpha, or 0 everywhere
    (aero.model "drag_only")."""
    alpha: np.ndarray           #: rad, shape (na,)
    mach: np.ndarray            #: -, shape (nm,)
    cl: np.ndarray              #: shape (na, nm)
    cd: np.ndarray              #: shape (na, nm)
    source: str = ""

    def __post_init__(self):
        a, m = np.asarray(self.alpha, float), np.asarray(self.mach, float)
        for nm_, arr in (("aero.alpha", a), ("aero.mach", m)):
            if arr.ndim != 1 or arr.size < 2 or not np.all(np.isfinite(arr)) or np.any(np.diff(arr) <= 0):
                raise ProblemError(nm_, "a strictly increasing finite 1-D array of >= 2 values", arr.tolist()[:5])
        for nm_, arr in (("aero.cl", self.cl), ("aero.cd", self.cd)):
            arr = np.asarray(arr, float)
            if arr.shape != (a.size, m.size) or not np.all(np.isfinite(arr)):
                raise ProblemError(nm_, f"a finite array of shape {(a.size, m.size)}", arr.shape)
        if self.lifting and np.any(np.diff(np.asarray(self.cl), axis=0) <= 0):
            raise ProblemError("aero.cl", "strictly increasing in alpha at every Mach (for the C_L -> alpha inversion), "
                               "or 0 everywhere (no lift)", "a non-monotone table")

    @property
    def lifting(self) -> bool:
        """False for a table without lift (C_L = 0 everywhere), which no C_L can be inverted in."""
        return bool(np.any(np.asarray(self.cl) != 0.0))


@dataclass(frozen=True, eq=False)
class AtmosphereTable:
    """Rows of the atmosphere by geometric altitude, from where it replaces the U.S. 1976 closed-form layers: the
    1976 standard's from 86 km, or the exponential model's from below the launch (atmosphere.model). Log p and
    log rho are interpolated by a monotone cubic (PCHIP) between them, T linearly (physics.atmosphere)."""
    altitude: np.ndarray        #: m
    temperature: np.ndarray     #: K
    pressure: np.ndarray        #: Pa
    density: np.ndarray         #: kg/m^3
    source: str = ""

    def __post_init__(self):
        h = np.asarray(self.altitude, float)
        if h.ndim != 1 or h.size < 2 or not np.all(np.isfinite(h)) or np.any(np.diff(h) <= 0):
            raise ProblemError("atmosphere.altitude", "a strictly increasing 1-D array", h.tolist()[:5])
        for nm_ in ("temperature", "pressure", "density"):
            v = np.asarray(getattr(self, nm_), float)
            if v.shape != h.shape or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise ProblemError(f"atmosphere.{nm_}", f"positive finite values, shape {h.shape}", v.tolist()[:5])

    @cached_property
    def log_pressure(self) -> np.ndarray:
        """(n, 2): log p and its cubic's slope d log p / dh (1/m) at each row (atmosphere.log_interpolant)."""
        return log_interpolant(self.altitude, self.pressure)

    @cached_property
    def log_density(self) -> np.ndarray:
        """(n, 2): log rho and its cubic's slope d log rho / dh (1/m) at each row."""
        return log_interpolant(self.altitude, self.density)


@dataclass(frozen=True)
class Mission:
    """Initial and final conditions, and the Earth's constants ([initial], [final], [constants])."""
    t0: float = 0.0                     #: s
    h0: float = 0.0                     #: m
    beta0: float = 0.0                  #: rad, range angle
    gamma0: float = 90.0 * DEG          #: rad, flight-path angle from the local horizontal
    latitude: float = 35.0 * DEG        #: rad, launch site
    longitude: float = 53.0 * DEG       #: rad, launch site (planar: display only)
    azimuth: float = 90.0 * DEG         #: rad, launch azimuth from north (planar: display only)
    v0: float | None = None             #: m/s; None: R0 omega_E cos(latitude) (planar), at rest (rotating)
    h_f: float = 250000.0               #: m, the insertion altitude: the circular orbit's, or on the elliptic one
    flight_path_angle: float | None = None  #: rad at insertion; None: 0 (circular), the orbit's, climbing (elliptic)
    perigee_altitude: float | None = None   #: m, an elliptic target (with apogee_altitude); None: circular at h_f
    apogee_altitude: float | None = None    #: m
    semi_major_axis: float | None = None    #: m, the elliptic target by a and e instead (with eccentricity)
    eccentricity: float | None = None       #: -
    raan: float | None = None           #: rad, the target's right ascension of the ascending node; None: free
    argument_of_perigee: float | None = None  #: rad; None: free
    inclination: float | None = None    #: rad, target orbit (rotating model); None: |latitude| (due east)
    orbit_pass: str = "ascending"       #: "ascending" (northbound) or "descending": the pass the launch joins
    insertion: str = "altitude"         #: "altitude": at h_f; "free": anywhere on the target orbit
    R0: float = R0_EARTH_M              #: m
    g0: float = G0_M_S2                 #: m/s^2, surface gravity: mu = g0 R0^2 (unless mu_override)
    mu_override: float | None = None    #: m^3/s^2, the gravitational parameter; None: g0 R0^2
    omega_e: float = OMEGA_EARTH_RAD_S  #: rad/s

    def __post_init__(self):
        validate(self, "mission")
        if self.h_f < self.h0 + MIN_CLIMB_M:
            raise ProblemError("final.altitude", f"at least {MIN_CLIMB_M:g} m above the launch altitude initial.altitude "
                               f"= {self.h0:g} m", self.h_f)
        if self.initial_speed <= 0:
            raise ProblemError("initial.speed", "> 0 (set it, or use a latitude below 90 deg)", self.initial_speed)
        if self.mu_override is not None:   # the surface gravities constants.g0 may give, whatever R0
            g = schema.spec("constants.g0")
            r2 = self.R0 ** 2
            if not g.lo * r2 <= self.mu_override <= g.hi * r2:
                raise ProblemError("constants.mu", f"in [{g.lo * r2:g}, {g.hi * r2:g}] m^3/s^2 (a surface gravity "
                                   f"mu / R0^2 in [{g.lo:g}, {g.hi:g}] m/s^2 at R0 = {self.R0:.0f} m)", self.mu_override)
        self._check_orbit()

    def _check_orbit(self) -> None:
        """The target orbit's keys together: one pair or none, an orbit above the surface, the insertion on it."""
        by_alt = (self.perigee_altitude, self.apogee_altitude)
        by_ae = (self.semi_major_axis, self.eccentricity)
        keys = (("final.perigee_altitude", "final.apogee_altitude"), ("final.semi_major_axis", "final.eccentricity"))
        for pair, names, other in ((by_alt, keys[0], keys[1]), (by_ae, keys[1], keys[0])):
            given = [v is not None for v in pair]
            if any(given) and not all(given):
                missing = names[given.index(False)]
                raise ProblemError(missing, f"given with {names[given.index(True)]} (or both auto)", None)
        if all(v is not None for v in by_alt) and all(v is not None for v in by_ae):
            raise ProblemError("final.semi_major_axis", "auto when final.perigee_altitude and "
                               "final.apogee_altitude give the orbit", self.semi_major_axis)
        if not self.elliptic:
            return
        if self.perigee_altitude is not None and self.apogee_altitude < self.perigee_altitude:
            raise ProblemError("final.apogee_altitude", f"at least final.perigee_altitude = "
                               f"{self.perigee_altitude:g} m", self.apogee_altitude)
        r_p, r_a = self.orbit_radii
        if self.semi_major_axis is not None and not r_p > self.R0:
            raise ProblemError("final.eccentricity", f"an orbit with its perigee above the surface: below "
                               f"{1.0 - self.R0 / self.semi_major_axis:.6g} for final.semi_major_axis = "
                               f"{self.semi_major_axis:g} m", self.eccentricity)
        r = self.R0 + self.h_f
        if self.insertion == "free":
            return
        if not r_p - ORBIT_MATCH_M <= r <= r_a + ORBIT_MATCH_M:
            raise ProblemError("final.altitude", f"an insertion altitude on the target orbit, in "
                               f"[{r_p - self.R0:.0f}, {r_a - self.R0:.0f}] m", self.h_f)
        g = self.flight_path_angle
        if g is not None and min(abs(g - self.orbit_gamma), abs(g + self.orbit_gamma)) > ORBIT_MATCH_RAD:
            raise ProblemError("final.flight_path_angle", f"auto or +-{math.degrees(self.orbit_gamma):.6g} deg, the "
                               f"target orbit's at final.altitude", math.degrees(g))

    @property
    def mu(self) -> float:
        """m^3/s^2, the gravitational parameter: constants.mu, or g0 R0^2."""
        return self.mu_override if self.mu_override is not None else self.g0 * self.R0 ** 2

    @property
    def surface_gravity(self) -> float:
        """m/s^2, mu / R0^2: g0, or what constants.mu makes it (not the Isp's standard gravity, constants.G0_M_S2)."""
        return self.mu / self.R0 ** 2

    @property
    def initial_speed(self) -> float:
        """m/s."""
        return self.v0 if self.v0 is not None else self.R0 * self.omega_e * math.cos(self.latitude)

    @property
    def elliptic(self) -> bool:
        """True when the target orbit is given by its perigee and apogee or its a and e (else circular at h_f)."""
        return self.perigee_altitude is not None or self.semi_major_axis is not None

    @property
    def orbit_radii(self) -> tuple[float, float]:
        """(r_p, r_a) m of the target orbit."""
        if self.perigee_altitude is not None:
            return self.R0 + self.perigee_altitude, self.R0 + self.apogee_altitude
        if self.semi_major_axis is not None:
            a, e = self.semi_major_axis, self.eccentricity
            return a * (1.0 - e), a * (1.0 + e)
        r = self.R0 + self.h_f
        return r, r

    @property
    def orbit_a(self) -> float:
        """m, the target orbit's semi-major axis."""
        if self.semi_major_axis is not None:
            return self.semi_major_axis
        r_p, r_a = self.orbit_radii
        return 0.5 * (r_p + r_a)

    @property
    def orbit_e(self) -> float:
        """-, the target orbit's eccentricity."""
        if self.eccentricity is not None:
            return self.eccentricity
        r_p, r_a = self.orbit_radii
        return (r_a - r_p) / (r_a + r_p)

    @property
    def free_insertion(self) -> bool:
        """Whether the target is reached anywhere on the orbit (the energy-layered network's problems)."""
        return self.insertion == "free"

    @property
    def orbit_gamma(self) -> float:
        """rad >= 0, the flight-path angle of the target orbit at the insertion radius R0 + h_f."""
        if not self.elliptic:
            return 0.0
        r, a, e = self.R0 + self.h_f, self.orbit_a, self.orbit_e
        h = math.sqrt(self.mu * a * (1.0 - e * e))
        v = math.sqrt(self.mu * (2.0 / r - 1.0 / a))
        return math.acos(min(1.0, h / (r * v)))

    @property
    def gamma_f(self) -> float:
        """rad, the target flight-path angle at insertion: final.flight_path_angle, or auto's (0 circular; the
        orbit's, climbing, elliptic)."""
        if self.flight_path_angle is not None:
            return self.flight_path_angle
        return self.orbit_gamma

    @property
    def v_f(self) -> float:
        """m/s, the target's speed at h_f: circular, or the elliptic orbit's by vis-viva."""
        if not self.elliptic:
            return math.sqrt(self.mu / (self.R0 + self.h_f))
        return math.sqrt(self.mu * (2.0 / (self.R0 + self.h_f) - 1.0 / self.orbit_a))


@dataclass(frozen=True)
class ModelOptions:
    """Which equations of motion fly the vehicle ([model]), through which air ([atmosphere]) and with which
    aerodynamics ([aero])."""
    dynamics: str = "planar"            #: "planar" (2-DOF, eqs 1-5) or "rotating" (3-DOF over the rotating Earth)
    j2: bool = False                    #: rotating model: J2 in the gravity (ignored by the planar model)
    atmosphere: str = "us1976"          #: "us1976" or "exponential"
    density0: float = 1.225             #: kg/m^3, the exponential model's rho at h = 0
    scale_height: float = 7200.0        #: m, the exponential model's H
    aero: str = "tables"                #: "tables" (data.aero_*) or "drag_only"
    drag_coefficient: float = 0.5       #: -, the drag-only model's C_D

    def __post_init__(self):
        validate(self, "model")

    @property
    def table_key(self) -> tuple:
        """What the aero and atmosphere tables depend on here (with DataFiles.table_key): equal keys, same tables."""
        atm = (self.atmosphere, self.density0, self.scale_height) if self.atmosphere == "exponential" else ("us1976",)
        aero = (self.aero, self.drag_coefficient) if self.aero == "drag_only" else ("tables",)
        return atm + aero


@dataclass(frozen=True)
class Constraints:
    q_alpha_max: float = 5000.0         #: Pa rad, |q alpha| limit (eq 8)
    alpha_max: float = 20.0 * DEG       #: rad, |alpha| limit
    pitch_rate_max: float | None = 2.0 * DEG  #: rad/s, |d theta/dt| limit; None: no limit

    def __post_init__(self):
        validate(self, "constraints")


@dataclass(frozen=True)
class AlphaProgram:
    """Eq 9: 0 until t0, then 4 A1 e^{-a(t-t0)}(e^{-a(t-t0)}-1) to t1, then the same with A2 from t1."""
    vertical_time: float = 5.0          #: s, t0
    alpha_max: float = 5.0 * DEG        #: rad, A1 (stage-1 hump peaks at -A1)
    time_constant: float = 20.0         #: s, 1/a
    stage2_amplitude: float = -5.0 * DEG  #: rad, A2 (signed)

    def __post_init__(self):
        validate(self, "alpha_program")


@dataclass(frozen=True)
class Weights:
    """Cost weights, >= 0, summing to 1 (eq 11)."""
    W_t: float = 0.5
    W_V: float = 0.25
    W_gamma: float = 0.25

    def __post_init__(self):
        validate(self, "weights")
        s = self.W_t + self.W_V + self.W_gamma
        if abs(s - 1.0) > 1e-6:
            raise ProblemError("weights", "W_t + W_V + W_gamma = 1 (within 1e-6)", round(s, 9))

    @staticmethod
    def normalised(w_t: float, w_v: float, w_gamma: float) -> "Weights":
        """Scale non-negative weights to sum to 1."""
        for s, v in zip(schema.section_specs("weights"), (w_t, w_v, w_gamma)):
            dataclasses.replace(s, hi=None).check(v)
        total = w_t + w_v + w_gamma
        if total <= 0:
            raise ProblemError("weights", "at least one weight > 0", (w_t, w_v, w_gamma))
        # The third takes the rest so the sum is 1 exactly; rounding must not push it below 0.
        return Weights(w_t / total, w_v / total, max(0.0, 1.0 - w_t / total - w_v / total))


@dataclass(frozen=True)
class Grid:
    """The paper mode's layered network: n altitude layers, m range nodes a layer, K arcs a node."""
    m: int = 4000                       #: range nodes per layer
    n: int = 200                        #: altitude layers, layer 1 = launch, layer n = target
    K: int = 300                        #: field of view: node (i, j) is fed by nodes i-K+1..i of layer j-1
    beta_spacing: str = "quadratic"     #: eq 29, or "linear"
    altitude_spacing: str = "quadratic"  #: eq 29, or "linear"
    beta_max: float = 39.94 * DEG       #: rad, last range node
    target_altitude: float | None = None  #: m, top layer; None: the mission's final altitude

    def __post_init__(self):
        validate(self, "grid")
        if self.K > self.m:
            raise ProblemError("grid.K", f"an integer in [1, {self.m}] (K <= grid.m)", self.K)


SPEED_BIN_PER_V_F = 0.0058   # the dynamic mode's default speed bin, as a fraction of the orbital speed


@dataclass(frozen=True)
class DynamicSettings:
    """The `dynamic` mode's layers, arc model and label bins."""
    layers: int = 100                   #: altitude layers, launch to target
    altitude_spacing: str = "quadratic"  #: thin layers low down, where the ascent is sensitive; or "linear"
    n_controls: int = 21                #: angles of attack per label
    control_set: str = "absolute"       #: "absolute" (alpha in +-span) or "program_offset" (eq 9 + offsets)
    control_span: float | None = None   #: rad, the controls span [-span, +span], denser near 0; None: alpha_max
    alpha_bins: int = 1                 #: angle-of-attack bins in each (gamma, V) bin
    gamma_bins: int = 256               #: flight-path-angle bins, fine near 0 and 90 deg
    speed_bin: float | None = None      #: m/s, speed bin width; None: V_f * SPEED_BIN_PER_V_F (45 m/s at 7758 m/s)
    dt_max: float = 0.5                 #: s, largest RK4 step in the atmosphere
    dt_max_high: float = 2.0            #: s, largest RK4 step above high_altitude (smooth, drag-free flight)
    high_altitude: float = 100e3        #: m
    max_labels: int = 400               #: labels a layer, at most: past that its bins widen until they fit
    vertical_rise: bool = False         #: hold the attitude (alpha = 0) until the alpha program's t0
    refine_arcs: int = 10               #: if no top label meets the tolerances, refine the last arcs' alpha (0: off)
    polish_knots: int = 8               #: margin polish: smooth alpha corrections (hat functions in time) (0: off)

    def __post_init__(self):
        validate(self, "dynamic")


@dataclass(frozen=True)
class Options:
    mode: str = "dynamic"               #: a registered arc model: "dynamic" (flyable, ours) or "paper"
    enforce_trim: bool = False          #: paper mode: also require |alpha_trim| <= alpha_max
    speed_tolerance: float | None = DEFAULT_SPEED_TOLERANCE  #: fraction of V_f; None: no terminal filter on V
    gamma_tolerance: float | None = DEFAULT_GAMMA_TOLERANCE_RAD  #: rad; None: no terminal filter on gamma
    resimulate: bool = True             #: re-simulate the result with solve_ivp
    paper_cost: str = "absolute"        #: eq 26 as |V_f - V|, |gamma_f - gamma|; "signed" as printed; "chord": test cost
    objective: str = "min_time"         #: "min_time" (= "max_final_mass" here), or "max_payload"

    def __post_init__(self):
        validate(self, "options")


@dataclass(frozen=True)
class DataFiles:
    """The data files the tables were read from ("" is the packaged file), and two dispersion factors."""
    aero_axial: str = ""
    aero_normal_slope: str = ""
    atmosphere: str = ""
    aero_axial_scale: float = 1.0       #: -, multiplies C_A(Mach) before C_L and C_D are built (Problem.aero)
    density_scale: float = 1.0          #: -, multiplies rho wherever the dynamics use it (params.P_RHO_SCALE)

    def __post_init__(self):
        validate(self, "data")

    @property
    def table_key(self) -> tuple:
        """What the aero and atmosphere tables depend on: equal keys, same tables (density_scale is not in
        them; it is applied to rho through P)."""
        return self.aero_axial, self.aero_normal_slope, self.aero_axial_scale, self.atmosphere


@dataclass(frozen=True, eq=False)
class Problem:
    vehicle: Vehicle
    aero: AeroTables
    atmosphere: AtmosphereTable
    mission: Mission = field(default_factory=Mission)
    constraints: Constraints = field(default_factory=Constraints)
    alpha_program: AlphaProgram = field(default_factory=AlphaProgram)
    weights: Weights = field(default_factory=Weights)
    grid: Grid = field(default_factory=Grid)
    dynamic: DynamicSettings = field(default_factory=DynamicSettings)
    options: Options = field(default_factory=Options)
    data: DataFiles = field(default_factory=DataFiles)
    model: ModelOptions = field(default_factory=ModelOptions)
    source: str = ""                    #: the vehicle file it came from

    def __post_init__(self):
        h0 = self.mission.h0
        if self.target_altitude < h0 + MIN_CLIMB_M:   # the layers between would be one altitude
            raise ProblemError("grid.target_altitude", f"at least {MIN_CLIMB_M:g} m above the launch altitude "
                               f"initial.altitude = {h0:g} m", self.grid.target_altitude)
        # The arc integrators cut a step at the vertical rise's end before they look for a staging event: a rise
        # that ends at or after the first one would let a step cross it without its mass drop or thrust change.
        t_event = self.vehicle.phases[0].t_end
        if not self.alpha_program.vertical_time < t_event:
            what = "stage 1's burn time" if len(self.vehicle.phases) == 1 or t_event == self.vehicle.t1 else \
                "the first staging event"
            raise ProblemError("alpha_program.vertical_time", f"below {what} ({t_event:.2f} s)",
                               self.alpha_program.vertical_time)
        self._check_liftoff()
        # Cross-section rule: the rotating model flies to final.inclination, which the site must reach directly.
        if self.model.dynamics == "rotating":
            rotating.check_site(self.mission)

    def _check_liftoff(self) -> None:
        """ProblemError naming vehicle.upper_mass when the lift-off thrust does not exceed the weight on the pad."""
        v, mi, a = self.vehicle, self.mission, self.atmosphere
        p0 = atmosphere(mi.h0, np.ascontiguousarray(a.altitude, float), np.ascontiguousarray(a.temperature, float),
                        np.ascontiguousarray(a.log_pressure), np.ascontiguousarray(a.log_density))[1]
        ph = v.phases[0]
        thrust = max(ph.vacuum_thrust - ph.exit_area * p0, 0.0)
        g = mi.mu / (mi.R0 + mi.h0) ** 2
        weight = v.liftoff_mass * g
        if thrust <= weight:
            most = thrust / g - (v.liftoff_mass - v.upper_mass)
            raise ProblemError("vehicle.upper_mass", f"a mass the lift-off thrust can raise: {thrust / 1e3:.1f} kN "
                               f"against a weight of {weight / 1e3:.1f} kN on the pad (upper mass below "
                               f"{max(most, 0.0):.0f} kg)", v.upper_mass)

    @property
    def target_altitude(self) -> float:
        """m, the top layer's altitude."""
        g = self.grid.target_altitude
        return self.mission.h_f if g is None else g

    @property
    def control_span(self) -> float:
        """rad, the dynamic mode's control span (constraints.alpha_max unless set)."""
        s = self.dynamic.control_span
        return self.constraints.alpha_max if s is None else s

    @property
    def speed_bin(self) -> float:
        """m/s, the dynamic mode's speed bin width (a fixed fraction of V_f unless set)."""
        s = self.dynamic.speed_bin
        return self.mission.v_f * SPEED_BIN_PER_V_F if s is None else s

    @property
    def tolerances(self) -> tuple[float, float]:
        """(speed fraction of V_f, flight-path rad) the margin is measured within: the options', or the defaults
        where a filter is off."""
        o = self.options
        return (o.speed_tolerance if o.speed_tolerance is not None else DEFAULT_SPEED_TOLERANCE,
                o.gamma_tolerance if o.gamma_tolerance is not None else DEFAULT_GAMMA_TOLERANCE_RAD)

    def replace(self, **sections: Any) -> "Problem":
        """A copy with whole sections replaced, or updated from dicts of SI values: replace(grid={"m": 100}).
        A `data` or `model` change that the tables depend on (a path, aero_axial_scale, the atmosphere or aero
        model) builds them again."""
        kw = {}
        for name, value in sections.items():
            if name not in _SECTIONS:
                raise UnknownKey(name, list(_SECTIONS), "Problem section")
            cur = getattr(self, name)
            if isinstance(value, dict):
                valid = [f.name for f in dataclasses.fields(cur)]
                for k in value:
                    if k not in valid:
                        raise UnknownKey(f"{name}.{k}", [f"{name}.{v}" for v in valid])
                value = dataclasses.replace(cur, **value)
            kw[name] = value
        data, model = kw.get("data", self.data), kw.get("model", self.model)
        if tables_key(data, model) != tables_key(self.data, self.model):
            kw["aero"], kw["atmosphere"] = load_tables(data, model)
        return dataclasses.replace(self, **kw)

    def to_dict(self) -> dict:
        """A JSON-friendly description (SI units, radians)."""
        def conv(x):
            if isinstance(x, np.ndarray):
                return x.tolist()
            if dataclasses.is_dataclass(x):
                return {f.name: conv(getattr(x, f.name)) for f in dataclasses.fields(x)}
            if isinstance(x, (list, tuple)):
                return [conv(v) for v in x]
            return x
        return conv(self)

    @staticmethod
    def from_dict(d: dict) -> "Problem":
        st = tuple(Stage(**s) for s in d["vehicle"]["stages"])
        bo = tuple(Booster(**b) for b in d["vehicle"].get("boosters", ()))
        veh = Vehicle(**{**d["vehicle"], "stages": st, "boosters": bo})
        aero = AeroTables(**{k: (np.asarray(v) if k != "source" else v) for k, v in d["aero"].items()})
        atm = AtmosphereTable(**{k: (np.asarray(v) if k != "source" else v) for k, v in d["atmosphere"].items()})
        sections = dict(d)
        if "mission" in d and "gamma_f" in d["mission"]:   # files written before the elliptic targets
            mission = dict(d["mission"])
            mission["flight_path_angle"] = mission.pop("gamma_f")
            sections["mission"] = mission
        kw = {name: cls(**sections[name]) for name, cls in _SECTIONS.items() if name != "vehicle" and name in d}
        return Problem(vehicle=veh, aero=aero, atmosphere=atm, source=d.get("source", ""), **kw)


#: Problem sections built from the schema, and their dataclasses.
_SECTIONS = dict(vehicle=Vehicle, mission=Mission, constraints=Constraints, alpha_program=AlphaProgram,
                 weights=Weights, grid=Grid, dynamic=DynamicSettings, options=Options, data=DataFiles,
                 model=ModelOptions)
#: Fields a vehicle file must give (the rest have defaults): the vehicle's, and these of each stage and booster group.
REQUIRED = ("vehicle.reference_diameter", "vehicle.upper_mass")
#: (vacuum_isp or mass_flow, and nozzle_exit_area or sea_level_thrust, are checked by the Vehicle: one of each pair)
REQUIRED_ITEM = {STAGE: ("propellant_mass", "inert_mass", "vacuum_thrust"),
                 BOOSTER: ("count", "propellant_mass", "inert_mass", "vacuum_thrust")}


# ---------------------------------------------------------------------------------------------
# Values (schema units, dotted keys) <-> Problem

def _items(problem: Problem, array: str) -> tuple:
    return problem.vehicle.stages if array == STAGE else problem.vehicle.boosters


def flat_values(problem: Problem) -> dict[str, Any]:
    """Every field of `problem` as {dotted key: value in the schema's unit} (None for an optional's None)."""
    out = {}
    for s in schema.all_specs(len(problem.vehicle.stages), len(problem.vehicle.boosters)):
        it = schema.item_of(s.key)
        obj = _items(problem, it[0])[it[1] - 1] if it is not None else getattr(problem, s.section)
        out[s.key] = s.from_si(getattr(obj, s.attr))
    return out


def _item_counts(keys) -> dict[str, int]:
    """How many stages and booster groups a set of dotted keys describes (the largest N of each)."""
    n = {STAGE: 0, BOOSTER: 0}
    for key in keys:
        it = schema.item_of(key)
        if it is not None:
            n[it[0]] = max(n[it[0]], it[1])
    return n


def _data_path(value: str, base: Path | None) -> str:
    """A data file's path as the Problem keeps it: absolute, or "" for the packaged file."""
    if not value:
        return ""
    p = Path(value).expanduser()
    if not p.is_absolute() and base is not None:
        p = base / p
    return str(p.resolve())


PATH_SHOWN_CHARS = 200   # a refused path longer than this is cut in the message


def data_folders_text(data_dirs: Sequence[Path]) -> str:
    """The allowed data folders by name, for messages (a remote user learns no more of the server's disk)."""
    return ", ".join(["packaged", *(Path(d).name or str(d) for d in data_dirs)])


def check_data_path(key: str, path: str, data_dirs: Sequence[Path]) -> None:
    """ProblemError unless `path` is "" (the packaged table) or a file directly in a packaged data folder or one
    of data_dirs, links followed: the explorer reads no other file, whatever a client sends."""
    if not path:
        return
    folders = {Path(d).resolve() for d in (*DATA_FOLDERS, *data_dirs)}
    if Path(path).resolve().parent in folders:
        return
    got = path if len(path) <= PATH_SHOWN_CHARS else path[:PATH_SHOWN_CHARS] + "..."
    raise ProblemError(key, f"a packaged table or a CSV in --data-dir folders ({data_folders_text(data_dirs)})", got)


def build_problem(values: Mapping[str, Any], base: Problem | None = None, *, source: str | None = None,
                  relative_to: Path | None = None, data_dirs: Sequence[Path] | None = None) -> Problem:
    """A Problem from {dotted key: value in the schema's unit}, over `base` (or over the defaults).

    An unknown key is an error naming the closest known key; every value is checked against its spec.
    The weights are scaled to sum 1. Data paths are resolved against `relative_to` (the vehicle file's
    folder), and the tables are built again only when what they depend on changed (tables_key). data_dirs
    (the explorer's): a data path given in `values` must be a packaged table or a CSV in one of these folders
    (check_data_path); None: any file.
    """
    flat = flat_values(base) if base is not None else {}
    for key, v in values.items():
        s = schema.spec(key)            # raises UnknownKey
        if s.kind == "path":
            v = _data_path(s.check(v), relative_to)
            if data_dirs is not None:
                check_data_path(key, v, data_dirs)
        flat[key] = v
    weights = [k for k in values if k.startswith("weights.")]
    if weights:   # scaled to sum 1 first: the inputs need only be >= 0 (each is checked in [0, 1] after)
        keys = ("weights.W_t", "weights.W_V", "weights.W_gamma")
        d = dataclasses.asdict(Weights())
        w = Weights.normalised(*(flat.get(k, d[k.split(".")[1]]) for k in keys))
        flat.update(zip(keys, (w.W_t, w.W_V, w.W_gamma)))
    counts = _item_counts(flat)
    if base is None:
        for key in REQUIRED:
            if key not in flat:
                raise ProblemError(key, "present in the vehicle file", Described("missing"))
    for array, n_items in counts.items():   # a stage or group the base lacks must be given whole
        have = len(_items(base, array)) if base is not None else 0
        for n in range(have + 1, n_items + 1):
            for k in REQUIRED_ITEM[array]:
                if f"{array}.{n}.{k}" not in flat:
                    raise ProblemError(f"{array}.{n}.{k}", "present in the vehicle file", Described("missing"))
    kw: dict[str, dict] = {name: {} for name in _SECTIONS}
    items: dict[str, dict[int, dict]] = {a: {n: {} for n in range(1, counts[a] + 1)} for a in counts}
    for key, v in flat.items():
        s = schema.spec(key)
        x = s.to_si(v, choices=() if s.registry else None)
        it = schema.item_of(key)
        if it is not None:
            items[it[0]][it[1]][s.attr] = x
        else:
            kw[s.section][s.attr] = x
    for array, by_n in items.items():
        for n, st in by_n.items():
            st.setdefault("name", f"{array}-{n}")
    stages = items[STAGE]
    kw["vehicle"].setdefault("name", Path(source).stem if source else "vehicle")
    vehicle = Vehicle(stages=tuple(Stage(**stages[n]) for n in sorted(stages)),
                      boosters=tuple(Booster(**items[BOOSTER][n]) for n in sorted(items[BOOSTER])), **kw.pop("vehicle"))
    data = DataFiles(**kw.pop("data"))
    sections = {name: _SECTIONS[name](**v) for name, v in kw.items()}
    model = sections["model"]
    if base is not None and tables_key(data, model) == tables_key(base.data, base.model):
        aero, atm = base.aero, base.atmosphere
    else:
        aero, atm = load_tables(data, model)
    src = source if source is not None else (base.source if base is not None else "")
    return Problem(vehicle=vehicle, aero=aero, atmosphere=atm, data=data, source=src, **sections)


# ---------------------------------------------------------------------------------------------
# Data tables

AERO_ALPHA_SPAN = 30.0 * DEG     # rad, half-span of the built C_L/C_D table
AERO_ALPHA_POINTS = 121          # 0.5 deg steps


AXIAL_COLUMNS = "Mach, C_A"
NORMAL_COLUMNS = "Mach, C_N_alpha per degree"
ATMOSPHERE_COLUMNS = "altitude m, T K, p Pa, rho kg/m^3"


def _read_csv(path: Path, ncols: int, what: str = "") -> np.ndarray:
    """The numeric rows of a data CSV (files.read_csv: errors name the file and line, never its text)."""
    return read_csv(path, ncols, what or f"{ncols} columns")[0]


def _read_table(path: Path, columns: str, ncols: int) -> np.ndarray:
    """A data table whose first column increases strictly down the file (Mach, altitude): it is interpolated."""
    data, lines = read_csv(path, ncols, columns)
    check_column(path, data, lines, 0, "increasing", columns)
    return data


def build_aero(axial_csv: Path, normal_csv: Path, span: float = AERO_ALPHA_SPAN,
               points: int = AERO_ALPHA_POINTS, axial_scale: float = 1.0) -> AeroTables:
    """C_L, C_D(alpha, Mach) from C_A(M) and C_N_alpha(M) (per degree): C_N = C_N_alpha alpha,
    C_L = C_N cos(alpha) - C_A sin(alpha), C_D = C_N sin(alpha) + C_A cos(alpha) (docs/MODEL.md);
    C_A is first multiplied by axial_scale (data.aero_axial_scale)."""
    ax = _read_table(axial_csv, AXIAL_COLUMNS, 2)
    nr = _read_table(normal_csv, NORMAL_COLUMNS, 2)
    mach = np.union1d(ax[:, 0], nr[:, 0])
    ca = np.interp(mach, ax[:, 0], ax[:, 1]) * axial_scale
    cna = np.interp(mach, nr[:, 0], nr[:, 1]) / DEG   # per rad
    alpha = np.linspace(-span, span, points)
    cn = alpha[:, None] * cna[None, :]
    cl = cn * np.cos(alpha)[:, None] - ca[None, :] * np.sin(alpha)[:, None]
    cd = cn * np.sin(alpha)[:, None] + ca[None, :] * np.cos(alpha)[:, None]
    scaled = f" x {axial_scale:g}" if axial_scale != 1.0 else ""
    try:
        return AeroTables(alpha=alpha, mach=mach, cl=cl, cd=cd,
                          source=f"C_A: {Path(axial_csv).name}{scaled}; C_N_alpha: {Path(normal_csv).name}")
    except ProblemError as e:   # a property of the two tables together: both files are named
        raise ProblemError(e.field, e.allowed, e.got, f"{e} (built from {axial_csv} and {normal_csv})") from None


def load_atmosphere(csv: Path) -> AtmosphereTable:
    """The U.S. 1976 model's rows above the closed-form layers, which the table replaces from its first row up."""
    d, lines = read_csv(csv, 4, ATMOSPHERE_COLUMNS)
    check_column(csv, d, lines, 0, "increasing", ATMOSPHERE_COLUMNS)
    for col in (1, 2, 3):   # T, p and rho: their logarithms are interpolated
        check_column(csv, d, lines, col, "positive", ATMOSPHERE_COLUMNS)
    if d[0, 0] > US1976_LAYERS_TOP_M:   # above 86 km the seven layers are no longer the standard
        raise FileError(csv, f"a first row at or below {US1976_LAYERS_TOP_M:g} m, where the closed-form U.S. 1976 "
                        f"layers end ({ATMOSPHERE_COLUMNS})", "a row above it", line=int(lines[0]))
    return AtmosphereTable(altitude=d[:, 0], temperature=d[:, 1], pressure=d[:, 2], density=d[:, 3],
                           source=Path(csv).name)


def exponential_atmosphere(density0: float, scale_height: float) -> AtmosphereTable:
    """The exponential model's table (atmosphere.exponential_rows): below the launch, so it is all of the air."""
    return AtmosphereTable(**exponential_rows(density0, scale_height),
                           source=f"exponential: rho0 = {density0:g} kg/m^3, H = {scale_height:g} m")


def drag_only_aero(drag_coefficient: float, axial_scale: float = 1.0) -> AeroTables:
    """The drag-only model's table (aero.drag_only_grid): C_L = 0, C_D = drag_coefficient x axial_scale (the
    C_A dispersion factor data.aero_axial_scale: without lift, C_D is the axial coefficient)."""
    scaled = f" x {axial_scale:g}" if axial_scale != 1.0 else ""
    return AeroTables(**drag_only_grid(drag_coefficient * axial_scale),
                      source=f"drag only: C_D = {drag_coefficient:g}{scaled}, C_L = 0")


def tables_key(data: DataFiles, model: ModelOptions) -> tuple:
    """What load_tables(data, model) depends on: equal keys, same tables."""
    return data.table_key + model.table_key


def load_tables(data: DataFiles, model: ModelOptions | None = None) -> tuple[AeroTables, AtmosphereTable]:
    """The aero and atmosphere tables of the models `model` selects (the default ModelOptions when None): the
    files a DataFiles names (C_A scaled by its aero_axial_scale), or the drag-only and exponential models."""
    model = ModelOptions() if model is None else model
    pick = lambda p, default: Path(p) if p else default
    if model.aero == "drag_only":
        aero = drag_only_aero(model.drag_coefficient, data.aero_axial_scale)
    else:
        aero = build_aero(pick(data.aero_axial, DEFAULT_AXIAL), pick(data.aero_normal_slope, DEFAULT_NORMAL_SLOPE),
                          axial_scale=data.aero_axial_scale)
    if model.atmosphere == "exponential":
        atm = exponential_atmosphere(model.density0, model.scale_height)
    else:
        atm = load_atmosphere(pick(data.atmosphere, DEFAULT_ATMOSPHERE))
    return aero, atm


# ---------------------------------------------------------------------------------------------
# Vehicle files

def toml_values(doc: dict) -> dict[str, Any]:
    """A parsed vehicle file as {dotted key: value}; an unknown table or key is an error naming it."""
    out: dict[str, Any] = {}
    for table, body in doc.items():
        if table not in schema.TABLES:
            raise UnknownKey(table, list(schema.TABLES), "table")
        if table in schema.ARRAYS:
            if not isinstance(body, list):
                raise ProblemError(table, f"a list of [[{table}]] tables", Described(f"a {type(body).__name__}"))
            items = [(f"{table}.{i + 1}", t) for i, t in enumerate(body)]
            most = schema.MAX_STAGES if table == STAGE else schema.MAX_BOOSTERS
            if not (1 if table == STAGE else 0) <= len(body) <= most:
                raise ProblemError(table, f"{'1' if table == STAGE else '0'} to {most} [[{table}]] tables", len(body))
        else:
            items = [(table, body)]
        for prefix, tbl in items:
            if not isinstance(tbl, dict):
                raise ProblemError(prefix, "a table", tbl)
            for k, v in tbl.items():
                key = f"{prefix}.{k}"
                schema.spec(key)   # unknown keys fail here, with the closest known one
                out[key] = v
    return out


VEHICLE_FILE = "a vehicle TOML file"


def _in_file(err: ProblemError, path: Path, text: str) -> ProblemError:
    """err about a value of the vehicle file: its message with the value described, not quoted, and where it is."""
    return ProblemError(err.field, err.allowed, err.got, f"{err.redacted()} ({where(path, toml_line(text, err.field))})")


def load_problem(path: str | Path | None = None, **sections: Any) -> Problem:
    """Load a vehicle/mission TOML (the schema's units: degrees for angles) into a Problem; `sections`
    then override whole sections with SI values, as in Problem.replace(). An error names the file and the
    line, and never quotes the file's text (files.py)."""
    path = Path(path) if path is not None else DEFAULT_VEHICLE
    if not path.is_file():
        raise ProblemError("vehicle file", "an existing TOML file", str(path))
    text = read_text(path, VEHICLE_FILE)
    doc = parse_toml(text, path, f"{VEHICLE_FILE} (valid TOML)")
    try:
        if not isinstance(doc.get("vehicle"), dict):
            raise ProblemError("vehicle", "a [vehicle] table", Described("missing"))
        if not isinstance(doc.get(STAGE), list):
            raise ProblemError(STAGE, "a list of [[stage]] tables", Described("missing"))
        prob = build_problem(toml_values(doc), source=str(path), relative_to=path.parent)
    except FileError:     # a data table's error names that file and its line
        raise
    except ProblemError as e:
        raise _in_file(e, path, text) from None
    return prob.replace(**sections) if sections else prob


def default_problem(**sections: Any) -> Problem:
    """The default vehicle and mission, with section overrides."""
    return load_problem(None, **sections)
