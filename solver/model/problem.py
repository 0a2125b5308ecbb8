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
from .atmosphere import exponential_rows, log_interpolant
from .constants import (DEFAULT_GAMMA_TOLERANCE_RAD, DEFAULT_SPEED_TOLERANCE, DEG, G0_M_S2, OMEGA_EARTH_RAD_S,
                        R0_EARTH_M, US1976_LAYERS_TOP_M)
from .files import FileError, check_column, parse_toml, read_csv, read_text, toml_line, where
from .resources import DATA_FOLDERS, DEFAULT_ATMOSPHERE, DEFAULT_AXIAL, DEFAULT_NORMAL_SLOPE, DEFAULT_VEHICLE
from .schema import STAGE, Described, ProblemError, UnknownKey, validate

__all__ = ["AeroTables", "AlphaProgram", "AtmosphereTable", "Constraints", "DataFiles", "DynamicSettings", "Grid",
           "Mission", "ModelOptions", "Options", "Problem", "ProblemError", "Stage", "Vehicle", "Weights",
           "build_problem", "check_data_path", "default_problem", "flat_values", "load_problem"]


#: m, the least climb from the launch to the top layer: with layers closer than this the arcs' landings are lost
#: in the radius's rounding (the replay of an arc no longer lands where the sweep's did)
MIN_CLIMB_M = 100.0


@dataclass(frozen=True)
class Stage:
    """One solid stage with constant mass flow. Checked by the Vehicle that holds it (it knows the number)."""
    name: str
    propellant_mass: float      #: kg
    inert_mass: float           #: kg, dropped at burnout (stage 1)
    vacuum_thrust: float        #: N
    vacuum_isp: float           #: s
    nozzle_exit_area: float     #: m^2; T = T_vac - A_e P(h)

    @property
    def mass_flow(self) -> float:
        """kg/s, mdot = T_vac / (Isp g0)."""
        return self.vacuum_thrust / (self.vacuum_isp * G0_M_S2)

    @property
    def burn_time(self) -> float:
        """s."""
        return self.propellant_mass / self.mass_flow


@dataclass(frozen=True)
class Vehicle:
    """A two-stage launch vehicle."""
    name: str
    reference_diameter: float   #: m
    upper_mass: float           #: kg carried to orbit (payload, margin, fairing)
    stages: tuple[Stage, ...]
    reference_area_override: float | None = None  #: m^2, the reference area S; None: pi d^2 / 4

    def __post_init__(self):
        validate(self, "vehicle")
        if len(self.stages) != schema.N_STAGES:
            raise ProblemError(STAGE, f"exactly {schema.N_STAGES} [[stage]] tables", len(self.stages))
        for i, st in enumerate(self.stages):
            validate(st, STAGE, i + 1)

    @property
    def reference_area(self) -> float:
        """m^2, S: vehicle.reference_area, or pi d^2 / 4 from the reference diameter."""
        if self.reference_area_override is not None:
            return self.reference_area_override
        return math.pi * (0.5 * self.reference_diameter) ** 2

    @property
    def liftoff_mass(self) -> float:
        """kg."""
        return self.upper_mass + sum(s.propellant_mass + s.inert_mass for s in self.stages)

    @property
    def t1(self) -> float:
        """s, stage-1 burnout and separation (from lift-off)."""
        return self.stages[0].burn_time

    @property
    def t2(self) -> float:
        """s, stage-2 burnout (no coast between stages)."""
        return self.stages[0].burn_time + self.stages[1].burn_time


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
    h_f: float = 250000.0               #: m, target circular-orbit altitude
    gamma_f: float = 0.0                #: rad
    inclination: float | None = None    #: rad, target orbit (rotating model); None: |latitude| (due east)
    orbit_pass: str = "ascending"       #: "ascending" (northbound) or "descending": the pass the launch joins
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
    def v_f(self) -> float:
        """m/s, circular speed at h_f."""
        return math.sqrt(self.mu / (self.R0 + self.h_f))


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
        # The arc integrators cut a step at the vertical rise's end before they look for stage-1 separation: a rise
        # that ends at or after it would let a step cross the separation without dropping the stage-1 inert mass.
        t1 = self.vehicle.t1
        if not self.alpha_program.vertical_time < t1:
            raise ProblemError("alpha_program.vertical_time", f"below stage 1's burn time ({t1:.2f} s)",
                               self.alpha_program.vertical_time)
        # Cross-section rule: the rotating model flies to final.inclination, which the site must reach directly.
        if self.model.dynamics == "rotating":
            rotating.check_site(self.mission)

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
        veh = Vehicle(**{**d["vehicle"], "stages": st})
        aero = AeroTables(**{k: (np.asarray(v) if k != "source" else v) for k, v in d["aero"].items()})
        atm = AtmosphereTable(**{k: (np.asarray(v) if k != "source" else v) for k, v in d["atmosphere"].items()})
        kw = {name: cls(**d[name]) for name, cls in _SECTIONS.items() if name != "vehicle" and name in d}
        return Problem(vehicle=veh, aero=aero, atmosphere=atm, source=d.get("source", ""), **kw)


#: Problem sections built from the schema, and their dataclasses.
_SECTIONS = dict(vehicle=Vehicle, mission=Mission, constraints=Constraints, alpha_program=AlphaProgram,
                 weights=Weights, grid=Grid, dynamic=DynamicSettings, options=Options, data=DataFiles,
                 model=ModelOptions)
#: Fields a vehicle file must give (the rest have defaults).
REQUIRED = ("vehicle.reference_diameter", "vehicle.upper_mass") + tuple(
    f"{STAGE}.{n}.{k}" for n in range(1, schema.N_STAGES + 1)
    for k in ("propellant_mass", "inert_mass", "vacuum_thrust", "vacuum_isp", "nozzle_exit_area"))


# ---------------------------------------------------------------------------------------------
# Values (schema units, dotted keys) <-> Problem

def flat_values(problem: Problem) -> dict[str, Any]:
    """Every field of `problem` as {dotted key: value in the schema's unit} (None for an optional's None)."""
    out = {}
    for s in schema.all_specs():
        n = schema.stage_number(s.key)
        obj = problem.vehicle.stages[n - 1] if n is not None else getattr(problem, s.section)
        out[s.key] = s.from_si(getattr(obj, s.attr))
    return out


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
    if base is None:
        for key in REQUIRED:
            if key not in flat:
                raise ProblemError(key, "present in the vehicle file", Described("missing"))
    kw: dict[str, dict] = {name: {} for name in _SECTIONS}
    stages: dict[int, dict] = {n: {} for n in range(1, schema.N_STAGES + 1)}
    for key, v in flat.items():
        s = schema.spec(key)
        x = s.to_si(v, choices=() if s.registry else None)
        n = schema.stage_number(key)
        if n is not None:
            stages[n][s.attr] = x
        else:
            kw[s.section][s.attr] = x
    for n, st in stages.items():
        st.setdefault("name", f"stage-{n}")
    kw["vehicle"].setdefault("name", Path(source).stem if source else "vehicle")
    vehicle = Vehicle(stages=tuple(Stage(**stages[n]) for n in sorted(stages)), **kw.pop("vehicle"))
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
        if table == STAGE:
            if not isinstance(body, list):
                raise ProblemError(STAGE, "a list of [[stage]] tables", Described(f"a {type(body).__name__}"))
            items = [(f"{STAGE}.{i + 1}", t) for i, t in enumerate(body)]
            if len(body) != schema.N_STAGES:
                raise ProblemError(STAGE, f"exactly {schema.N_STAGES} [[stage]] tables", len(body))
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
