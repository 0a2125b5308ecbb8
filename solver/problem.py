"""The problem definition: frozen dataclasses in SI units, validated on construction, loaded from TOML.

Angles are radians everywhere in code. TOML files give angles in degrees (keys end in `_deg` or are
documented as degrees) and are converted on load.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .constants import DEG, G0_M_S2, OMEGA_EARTH_RAD_S, R0_EARTH_M

ASSETS = Path(__file__).resolve().parent.parent / "assets"
DEFAULT_VEHICLE = ASSETS / "vehicles" / "default.toml"
MODES = ("paper", "dynamic")
SPACINGS = ("quadratic", "linear")
CONTROL_SETS = ("absolute", "program_offset")


class ProblemError(ValueError):
    """A bad input: names the field, the allowed range and the value it got."""

    def __init__(self, field_name: str, allowed: str, got: Any):
        self.field = field_name
        self.allowed = allowed
        self.got = got
        super().__init__(f"{field_name}: must be {allowed}, got {got!r}")


def _num(name: str, v: Any, lo: float | None = None, hi: float | None = None, *,
         lo_open: bool = False, hi_open: bool = False, integer: bool = False) -> float:
    """Check that v is a finite number (or integer) within [lo, hi]; return it."""
    kind = "an integer" if integer else "a finite number"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    rng = f"{kind} in {'(' if lo_open else '['}{lo_s}, {hi_s}{')' if hi_open else ']'}"
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ProblemError(name, rng, v)
    if not math.isfinite(float(v)):
        raise ProblemError(name, rng, v)
    if integer and (float(v) != int(v)):
        raise ProblemError(name, rng, v)
    x = float(v)
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ProblemError(name, rng, v)
    if hi is not None and (x > hi or (hi_open and x == hi)):
        raise ProblemError(name, rng, v)
    return x


def _choice(name: str, v: Any, options: tuple[str, ...]) -> None:
    if v not in options:
        raise ProblemError(name, "one of " + ", ".join(repr(o) for o in options), v)


@dataclass(frozen=True)
class Stage:
    """One solid stage with constant mass flow."""
    name: str
    propellant_mass: float      #: kg
    inert_mass: float           #: kg, dropped at burnout (stage 1)
    vacuum_thrust: float        #: N
    vacuum_isp: float           #: s
    nozzle_exit_area: float     #: m^2; T = T_vac - A_e P(h)

    def __post_init__(self):
        p = f"stage[{self.name}]"
        _num(f"{p}.propellant_mass", self.propellant_mass, 0, None, lo_open=True)
        _num(f"{p}.inert_mass", self.inert_mass, 0, None)
        _num(f"{p}.vacuum_thrust", self.vacuum_thrust, 0, None, lo_open=True)
        _num(f"{p}.vacuum_isp", self.vacuum_isp, 0, None, lo_open=True)
        _num(f"{p}.nozzle_exit_area", self.nozzle_exit_area, 0, None)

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

    def __post_init__(self):
        _num("vehicle.reference_diameter", self.reference_diameter, 0, None, lo_open=True)
        _num("vehicle.upper_mass", self.upper_mass, 0, None)
        if len(self.stages) != 2:
            raise ProblemError("stage", "exactly 2 [[stage]] tables", len(self.stages))

    @property
    def reference_area(self) -> float:
        """m^2."""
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
    """C_L and C_D on an (alpha, Mach) grid; alpha in rad, ascending; C_L increasing in alpha."""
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
        if np.any(np.diff(np.asarray(self.cl), axis=0) <= 0):
            raise ProblemError("aero.cl", "strictly increasing in alpha at every Mach (for the C_L -> alpha inversion)",
                               "a non-monotone table")


@dataclass(frozen=True, eq=False)
class AtmosphereTable:
    """U.S. 1976 rows above 86 km (geometric altitude), log-interpolated."""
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


@dataclass(frozen=True)
class Mission:
    """Initial and final conditions."""
    t0: float = 0.0                     #: s
    h0: float = 0.0                     #: m
    beta0: float = 0.0                  #: rad, range angle
    gamma0: float = 90.0 * DEG          #: rad, flight-path angle from the local horizontal
    latitude: float = 35.0 * DEG        #: rad, launch site
    longitude: float = 53.0 * DEG       #: rad, launch site (display only)
    azimuth: float = 90.0 * DEG         #: rad, launch azimuth from north (display only)
    v0: float | None = None             #: m/s; None: R0 omega_E cos(latitude)
    h_f: float = 250000.0               #: m, target circular-orbit altitude
    gamma_f: float = 0.0                #: rad
    R0: float = R0_EARTH_M              #: m
    g0: float = G0_M_S2                 #: m/s^2
    omega_e: float = OMEGA_EARTH_RAD_S  #: rad/s

    def __post_init__(self):
        _num("initial.time", self.t0, 0, None)
        _num("initial.altitude", self.h0, 0, 100e3)
        _num("initial.range_angle", self.beta0, 0, math.pi)
        _num("initial.flight_path_angle", self.gamma0, 0, math.pi / 2)
        _num("initial.launch_latitude", self.latitude, -math.pi / 2, math.pi / 2)
        _num("initial.launch_longitude", self.longitude, -2 * math.pi, 2 * math.pi)
        _num("initial.launch_azimuth", self.azimuth, -2 * math.pi, 2 * math.pi)
        if self.v0 is not None:
            _num("initial.speed", self.v0, 0, 20000, lo_open=True)
        _num("final.altitude", self.h_f, self.h0, 2000e3, lo_open=True)
        _num("final.flight_path_angle", self.gamma_f, -math.pi / 2, math.pi / 2)
        _num("constants.R0", self.R0, 1e3, None)
        _num("constants.g0", self.g0, 0, None, lo_open=True)
        _num("constants.omega_E", self.omega_e, 0, 1e-2)
        if self.initial_speed <= 0:
            raise ProblemError("initial.speed", "> 0 (set it, or use a latitude below 90 deg)", self.initial_speed)

    @property
    def mu(self) -> float:
        """m^3/s^2, mu = g0 R0^2."""
        return self.g0 * self.R0 ** 2

    @property
    def initial_speed(self) -> float:
        """m/s."""
        return self.v0 if self.v0 is not None else self.R0 * self.omega_e * math.cos(self.latitude)

    @property
    def v_f(self) -> float:
        """m/s, circular speed at h_f."""
        return math.sqrt(self.mu / (self.R0 + self.h_f))


@dataclass(frozen=True)
class Constraints:
    q_alpha_max: float = 5000.0         #: Pa rad, |q alpha| limit (eq 8)
    alpha_max: float = 20.0 * DEG       #: rad, |alpha| limit

    def __post_init__(self):
        _num("constraints.q_alpha_max", self.q_alpha_max, 0, 1e6, lo_open=True)
        _num("constraints.alpha_max", self.alpha_max, 0, math.pi / 2, lo_open=True)


@dataclass(frozen=True)
class AlphaProgram:
    """Eq 9: 0 until t0, then 4 A1 e^{-a(t-t0)}(e^{-a(t-t0)}-1) to t1, then the same with A2 from t1."""
    vertical_time: float = 5.0          #: s, t0
    alpha_max: float = 5.0 * DEG        #: rad, A1 (stage-1 hump peaks at -A1)
    time_constant: float = 20.0         #: s, 1/a
    stage2_amplitude: float = -5.0 * DEG  #: rad, A2 (signed)

    def __post_init__(self):
        _num("alpha_program.vertical_time", self.vertical_time, 0, 1000)
        _num("alpha_program.alpha_max", self.alpha_max, -math.pi / 2, math.pi / 2)
        _num("alpha_program.time_constant", self.time_constant, 0, 1e4, lo_open=True)
        _num("alpha_program.stage2_alpha_max", self.stage2_amplitude, -math.pi / 2, math.pi / 2)


@dataclass(frozen=True)
class Weights:
    """Cost weights, >= 0, summing to 1 (eq 11)."""
    W_t: float = 0.5
    W_V: float = 0.25
    W_gamma: float = 0.25

    def __post_init__(self):
        for n_ in ("W_t", "W_V", "W_gamma"):
            _num(f"weights.{n_}", getattr(self, n_), 0, 1)
        s = self.W_t + self.W_V + self.W_gamma
        if abs(s - 1.0) > 1e-6:
            raise ProblemError("weights", "W_t + W_V + W_gamma = 1 (within 1e-6)", round(s, 9))

    @staticmethod
    def normalised(w_t: float, w_v: float, w_gamma: float) -> "Weights":
        """Scale non-negative weights to sum to 1."""
        for n_, v in (("weights.W_t", w_t), ("weights.W_V", w_v), ("weights.W_gamma", w_gamma)):
            _num(n_, v, 0, None)
        s = w_t + w_v + w_gamma
        if s <= 0:
            raise ProblemError("weights", "at least one weight > 0", (w_t, w_v, w_gamma))
        return Weights(w_t / s, w_v / s, 1.0 - w_t / s - w_v / s)


@dataclass(frozen=True)
class Grid:
    """The layered network: n altitude layers, m range nodes a layer (paper mode), K arcs a node."""
    m: int = 4000                       #: range nodes per layer (paper mode)
    n: int = 200                        #: altitude layers, layer 1 = launch, layer n = target
    K: int = 300                        #: field of view: node (i, j) is fed by nodes i-K+1..i of layer j-1
    beta_spacing: str = "quadratic"     #: eq 29, or "linear"
    altitude_spacing: str = "quadratic"  #: eq 29, or "linear"
    beta_max: float = 39.94 * DEG       #: rad, last range node
    target_altitude: float | None = None  #: m, top layer; None: the mission's final altitude

    def __post_init__(self):
        _num("grid.m", self.m, 2, 100000, integer=True)
        _num("grid.n", self.n, 2, 10000, integer=True)
        _num("grid.K", self.K, 1, self.m, integer=True)
        _choice("grid.beta_spacing", self.beta_spacing, SPACINGS)
        _choice("grid.altitude_spacing", self.altitude_spacing, SPACINGS)
        _num("grid.beta_max", self.beta_max, 0, math.pi, lo_open=True)
        if self.target_altitude is not None:
            _num("grid.target_altitude", self.target_altitude, 0, 2000e3, lo_open=True)


@dataclass(frozen=True)
class DynamicSettings:
    """The `dynamic` mode's layers, arc model and label bins."""
    layers: int = 100                   #: altitude layers, launch to target
    altitude_spacing: str = "quadratic"  #: thin layers low down, where the ascent is sensitive; or "linear"
    n_controls: int = 21                #: angles of attack per label
    control_set: str = "absolute"       #: "absolute" (alpha in +-span) or "program_offset" (eq 9 + offsets)
    control_span: float = 20.0 * DEG    #: rad, the controls span [-span, +span], denser near 0
    gamma_bins: int = 256               #: flight-path-angle bins, fine near 0 and 90 deg
    speed_bin: float = 45.0             #: m/s, speed bin width
    dt_max: float = 0.5                 #: s, largest RK4 step in the atmosphere
    dt_max_high: float = 2.0            #: s, largest RK4 step above high_altitude (smooth, drag-free flight)
    high_altitude: float = 100e3        #: m
    max_labels: int = 60000             #: cap on labels kept per layer
    refine_arcs: int = 10               #: if no top label meets the tolerances, refine the last arcs' alpha (0: off)

    def __post_init__(self):
        _num("dynamic.layers", self.layers, 2, 10000, integer=True)
        _choice("dynamic.altitude_spacing", self.altitude_spacing, SPACINGS)
        _num("dynamic.n_controls", self.n_controls, 1, 1001, integer=True)
        _choice("dynamic.control_set", self.control_set, CONTROL_SETS)
        _num("dynamic.control_span", self.control_span, 0, math.pi / 2)
        _num("dynamic.gamma_bins", self.gamma_bins, 1, 10_000_000, integer=True)
        _num("dynamic.speed_bin", self.speed_bin, 1e-6, 1e4)
        _num("dynamic.dt_max", self.dt_max, 1e-3, 100)
        _num("dynamic.dt_max_high", self.dt_max_high, 1e-3, 100)
        _num("dynamic.high_altitude", self.high_altitude, 0, 1e7)
        _num("dynamic.max_labels", self.max_labels, 1, 10_000_000, integer=True)
        _num("dynamic.refine_arcs", self.refine_arcs, 0, 10000, integer=True)


@dataclass(frozen=True)
class Options:
    mode: str = "dynamic"               #: "dynamic" (flyable, ours) or "paper" (the method as published)
    enforce_trim: bool = False          #: paper mode: also require |alpha_trim| <= alpha_max
    speed_tolerance: float | None = 0.005  #: fraction of V_f; None: no terminal filter on V
    gamma_tolerance: float | None = 0.5 * DEG  #: rad; None: no terminal filter on gamma
    resimulate: bool = True             #: re-simulate the result with solve_ivp
    paper_cost: str = "absolute"        #: eq 26 as |V_f - V|, |gamma_f - gamma|; "signed" as printed; "chord": test cost

    def __post_init__(self):
        _choice("options.mode", self.mode, MODES)
        _choice("options.paper_cost", self.paper_cost, ("absolute", "signed", "chord"))
        if not isinstance(self.enforce_trim, bool):
            raise ProblemError("options.enforce_trim", "true or false", self.enforce_trim)
        if not isinstance(self.resimulate, bool):
            raise ProblemError("options.resimulate", "true or false", self.resimulate)
        if self.speed_tolerance is not None:
            _num("options.speed_tolerance", self.speed_tolerance, 0, 1, lo_open=True)
        if self.gamma_tolerance is not None:
            _num("options.gamma_tolerance", self.gamma_tolerance, 0, math.pi, lo_open=True)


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
    source: str = ""                    #: the vehicle file it came from

    @property
    def n_layers(self) -> int:
        """Layers of the active mode's network."""
        return self.dynamic.layers if self.options.mode == "dynamic" else self.grid.n

    @property
    def target_altitude(self) -> float:
        """m, the top layer's altitude."""
        g = self.grid.target_altitude
        return self.mission.h_f if g is None else g

    def replace(self, **sections: Any) -> "Problem":
        """A copy with whole sections replaced, or updated from dicts: replace(grid={"m": 100})."""
        kw = {}
        for name, value in sections.items():
            if not hasattr(self, name):
                raise ProblemError(name, "a Problem section", name)
            cur = getattr(self, name)
            if isinstance(value, dict):
                valid = {f.name for f in dataclasses.fields(cur)}
                for k in value:
                    if k not in valid:
                        raise ProblemError(f"{name}.{k}", "one of " + ", ".join(sorted(valid)), k)
                value = dataclasses.replace(cur, **value)
            kw[name] = value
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
        return Problem(vehicle=veh, aero=aero, atmosphere=atm, mission=Mission(**d["mission"]),
                       constraints=Constraints(**d["constraints"]), alpha_program=AlphaProgram(**d["alpha_program"]),
                       weights=Weights(**d["weights"]), grid=Grid(**d["grid"]), dynamic=DynamicSettings(**d["dynamic"]),
                       options=Options(**d["options"]), source=d.get("source", ""))


# ---------------------------------------------------------------------------------------------
# Loading

AERO_ALPHA_SPAN = 30.0 * DEG     # rad, half-span of the built C_L/C_D table
AERO_ALPHA_POINTS = 121          # 0.5 deg steps


def _read_csv(path: Path, ncols: int) -> np.ndarray:
    try:
        rows = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        data = np.array([[float(x) for x in ln.split(",")] for ln in rows[1:]])
    except FileNotFoundError:
        raise ProblemError(str(path), "an existing CSV file", "missing file") from None
    except ValueError as e:
        raise ProblemError(str(path), f"a CSV with a header and {ncols} numeric columns", str(e)) from None
    if data.ndim != 2 or data.shape[1] != ncols:
        raise ProblemError(str(path), f"a CSV with {ncols} numeric columns", data.shape)
    return data


def build_aero(axial_csv: Path, normal_csv: Path, span: float = AERO_ALPHA_SPAN,
               points: int = AERO_ALPHA_POINTS) -> AeroTables:
    """C_L, C_D(alpha, Mach) from C_A(M) and C_N_alpha(M) (per degree), as MODEL.md states."""
    ax = _read_csv(axial_csv, 2)
    nr = _read_csv(normal_csv, 2)
    mach = np.union1d(ax[:, 0], nr[:, 0])
    ca = np.interp(mach, ax[:, 0], ax[:, 1])
    cna = np.interp(mach, nr[:, 0], nr[:, 1]) / DEG   # per rad
    alpha = np.linspace(-span, span, points)
    cn = alpha[:, None] * cna[None, :]
    cl = cn * np.cos(alpha)[:, None] - ca[None, :] * np.sin(alpha)[:, None]
    cd = cn * np.sin(alpha)[:, None] + ca[None, :] * np.cos(alpha)[:, None]
    return AeroTables(alpha=alpha, mach=mach, cl=cl, cd=cd,
                      source=f"C_A: {axial_csv.name}; C_N_alpha: {normal_csv.name}")


def load_atmosphere(csv: Path) -> AtmosphereTable:
    d = _read_csv(csv, 4)
    return AtmosphereTable(altitude=d[:, 0], temperature=d[:, 1], pressure=d[:, 2], density=d[:, 3],
                           source=csv.name)


def _get(tbl: dict, key: str, where: str, default: Any = dataclasses.MISSING):
    if key in tbl:
        return tbl[key]
    if default is dataclasses.MISSING:
        raise ProblemError(f"{where}.{key}", "present in the vehicle file", "missing")
    return default


def _deg(v: Any, name: str) -> float:
    return _num(name, v) * DEG


def load_problem(path: str | Path | None = None, **sections: Any) -> Problem:
    """Load a vehicle/mission TOML (degrees in the file) into a Problem; sections override as in replace()."""
    path = Path(path) if path is not None else DEFAULT_VEHICLE
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ProblemError("vehicle file", "an existing TOML file", str(path)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ProblemError(f"vehicle file {path}", "valid TOML", f"parse error: {e}") from None
    if not isinstance(doc.get("vehicle"), dict):
        raise ProblemError("vehicle", "a [vehicle] table", "missing")
    v = doc["vehicle"]
    stages = doc.get("stage")
    if not isinstance(stages, list):
        raise ProblemError("stage", "a list of [[stage]] tables", "missing")
    st = tuple(Stage(name=str(s.get("name", f"stage-{i + 1}")),
                     propellant_mass=_get(s, "propellant_mass", f"stage[{i}]"),
                     inert_mass=_get(s, "inert_mass", f"stage[{i}]"),
                     vacuum_thrust=_get(s, "vacuum_thrust", f"stage[{i}]"),
                     vacuum_isp=_get(s, "vacuum_isp", f"stage[{i}]"),
                     nozzle_exit_area=_get(s, "nozzle_exit_area", f"stage[{i}]")) for i, s in enumerate(stages))
    vehicle = Vehicle(name=str(v.get("name", path.stem)), reference_diameter=_get(v, "reference_diameter", "vehicle"),
                      upper_mass=_get(v, "upper_mass", "vehicle"), stages=st)
    files = doc.get("data", {})
    base = path.parent
    def data_path(key: str, default: Path) -> Path:
        return (base / files[key]).resolve() if key in files else default
    aero = build_aero(data_path("aero_axial", ASSETS / "aero" / "aero_axial.csv"),
                      data_path("aero_normal_slope", ASSETS / "aero" / "aero_normal_slope.csv"))
    atm = load_atmosphere(data_path("atmosphere", ASSETS / "atmosphere" / "us1976_above_86km.csv"))
    ini, fin, con = doc.get("initial", {}), doc.get("final", {}), doc.get("constants", {})
    mkw: dict[str, Any] = {}
    for key, name, conv in (("time", "t0", None), ("altitude", "h0", None), ("range_angle", "beta0", "deg"),
                            ("flight_path_angle", "gamma0", "deg"), ("launch_latitude", "latitude", "deg"),
                            ("launch_longitude", "longitude", "deg"), ("launch_azimuth", "azimuth", "deg"),
                            ("speed", "v0", None)):
        if key in ini:
            mkw[name] = _deg(ini[key], f"initial.{key}") if conv else ini[key]
    if "altitude" in fin:
        mkw["h_f"] = fin["altitude"]
    if "flight_path_angle" in fin:
        mkw["gamma_f"] = _deg(fin["flight_path_angle"], "final.flight_path_angle")
    for key, name in (("R0", "R0"), ("g0", "g0"), ("omega_E", "omega_e")):
        if key in con:
            mkw[name] = con[key]
    mission = Mission(**mkw)
    c = doc.get("constraints", {})
    constraints = Constraints(q_alpha_max=c.get("q_alpha_max", Constraints.q_alpha_max),
                              alpha_max=_deg(c["alpha_max"], "constraints.alpha_max") if "alpha_max" in c
                              else Constraints.alpha_max)
    a = doc.get("alpha_program", {})
    ap = AlphaProgram(
        vertical_time=a.get("vertical_time", AlphaProgram.vertical_time),
        alpha_max=_deg(a["alpha_max"], "alpha_program.alpha_max") if "alpha_max" in a else AlphaProgram.alpha_max,
        time_constant=a.get("time_constant", AlphaProgram.time_constant),
        stage2_amplitude=_deg(a["stage2_alpha_max"], "alpha_program.stage2_alpha_max")
        if "stage2_alpha_max" in a else AlphaProgram.stage2_amplitude)
    prob = Problem(vehicle=vehicle, aero=aero, atmosphere=atm, mission=mission, constraints=constraints,
                   alpha_program=ap, source=str(path))
    extra = {}
    for sec in ("weights", "grid", "dynamic", "options"):
        if isinstance(doc.get(sec), dict):
            extra[sec] = _toml_section(sec, doc[sec])
    if extra:
        prob = prob.replace(**extra)
    return prob.replace(**sections) if sections else prob


_DEG_KEYS = {("grid", "beta_max_deg"): "beta_max", ("dynamic", "control_span_deg"): "control_span",
             ("options", "gamma_tolerance_deg"): "gamma_tolerance"}


def _toml_section(sec: str, tbl: dict) -> dict:
    out = {}
    for k, v in tbl.items():
        if (sec, k) in _DEG_KEYS:
            out[_DEG_KEYS[(sec, k)]] = _deg(v, f"{sec}.{k}")
        else:
            out[k] = v
    return out


def default_problem(**sections: Any) -> Problem:
    """The default vehicle and mission, with section overrides."""
    return load_problem(None, **sections)
