"""One definition of every configurable field: its TOML key, unit, range, label and help.

The vehicle file, the command line and the GUI all speak the *user's* units of this table (degrees for
angles, SI otherwise); the Python API and the solver speak SI (radians). A field's SI value is
`scale * value`. The same `Spec.check` validates a value from any of them, so a range is written once.

Why no schema library: the Problem is a tree of frozen dataclasses that the solver, the baselines and
every consumer already read, and validation must name the TOML key, the range in the user's unit and the
value. A table of specs keyed by the TOML key, checked by one function, does that in about 350 lines
and drives the loader, argparse and viser without a second type layer (pydantic, msgspec and cattrs
would each add one; tyro would own the CLI but not the GUI or the file).
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .constants import DEG

STAGE = "stage"          # the TOML array of tables, one per stage; keys read stage.N.field, N from 1
BOOSTER = "booster"      # the TOML array of tables, one per strap-on booster group; keys booster.N.field
ARRAYS = (STAGE, BOOSTER)  # the vehicle file's arrays of tables
MAX_STAGES = 5
MAX_BOOSTERS = 5
DEFAULT_STAGES, DEFAULT_BOOSTERS = 2, 0   # the default vehicle's shape: what a field list shows without a problem
AUTO, OFF = "auto", "off"  # the words a file or the command line uses for an optional field's None


MAX_DIGITS_SHOWN = 30      # an integer with more digits is described by its length (repr of a huge int raises)


class Described(str):
    """A description the code wrote in place of a value ("missing"): shown as it is, never redacted."""


def value_text(v: Any) -> str:
    """repr(v), except that an integer too long to print is described by its size."""
    if isinstance(v, int) and not isinstance(v, bool) and v.bit_length() > MAX_DIGITS_SHOWN / math.log10(2):
        return f"an integer of about {int(v.bit_length() * math.log10(2))} digits"
    if isinstance(v, (list, tuple)):
        inner = ", ".join(value_text(x) for x in v)
        return f"[{inner}]" if isinstance(v, list) else f"({inner}{',' if len(v) == 1 else ''})"
    return repr(v)


def shown(v: Any) -> str:
    """A value read from a file, as an error may show it: numbers and booleans as they are; text, tables and
    arrays by their kind and size only (a file's text is never quoted back to whoever named the file)."""
    if isinstance(v, (np.bool_, np.integer, np.floating)):
        v = v.item()
    if v is None or isinstance(v, (Described, bool, int, float)):
        return value_text(v)
    if isinstance(v, str):
        return f"a string of {len(v)} characters"
    if isinstance(v, dict):
        return f"a table of {len(v)} keys"
    if isinstance(v, (list, tuple)):
        if len(v) <= 5 and all(isinstance(x, (bool, int, float)) for x in v):
            return value_text(v)
        return f"an array of {len(v)} values"
    return f"a {type(v).__name__} value"


class ProblemError(ValueError):
    """A bad input: names the field, the allowed range and the value it got."""

    def __init__(self, field_name: str, allowed: str, got: Any, message: str | None = None):
        self.field = field_name
        self.allowed = allowed
        self.got = got
        self.explained = message is not None   #: a message of the solver's own, not the template
        super().__init__(message or f"{field_name}: must be {allowed}, got {value_text(got)}")

    def redacted(self) -> str:
        """The message with the value described by `shown` (for a value read from a file). A message of the solver's
        own about a number (it explains the range, e.g. the inclinations a launch site reaches) is kept: a number
        quotes no line of a file."""
        if self.explained and isinstance(self.got, (int, float)) and not isinstance(self.got, bool):
            return str(self)
        return f"{self.field}: must be {self.allowed}, got {shown(self.got)}"


class UnknownKey(ProblemError):
    """A key or table that no field has; the message names the closest known one."""

    def __init__(self, key: str, known: list[str], what: str = "key"):
        close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
        if close:
            hint = f" (did you mean {close[0]!r}?)"
        else:   # no near miss: list the known names beside it
            prefix = key.rsplit(".", 1)[0] + "." if "." in key else ""
            near = [k[len(prefix):] for k in known if k.startswith(prefix)] or known
            hint = f" (known: {', '.join(near)})"
        self.what, self.hint = what, hint
        super().__init__(key, f"a known {what}", key, f"{key}: unknown {what}{hint}")

    def redacted(self) -> str:
        """Without the key itself (a file's key is its text); its table and the closest known key are the schema's."""
        table = self.field.rsplit(".", 1)[0] if "." in self.field else ""
        known = table in TABLES or item_of(table + ".x") is not None
        return f"unknown {self.what}" + (f" in [{table.split('.')[0]}]" if known else "") + self.hint


@dataclass(frozen=True)
class Spec:
    """One configurable field. `key` is the dotted TOML key; stage fields use N for the stage number."""
    key: str                    #: "final.altitude", "stage.N.vacuum_isp"
    section: str                #: Problem attribute holding it: "mission", "vehicle", "stage", ...
    attr: str                   #: the dataclass field
    kind: str = "float"         #: float, int, bool, choice, str, path
    unit: str = "-"             #: the unit of the file, CLI and GUI value
    scale: float = 1.0          #: SI value = scale * value
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()         #: for kind "choice"; empty with `registry` set: the registry's names
    registry: str = ""          #: "modes": the choices are the network's registered modes
    optional: str = ""          #: "": required value; AUTO or OFF: None is allowed and means that
    zero_is_none: bool = False  #: 0 means None (a tolerance of 0 is off)
    label: str = ""
    help: str = ""
    step: float | None = None   #: GUI step in the field's unit
    slider: bool = False        #: GUI: a slider (a narrow, often-moved range) instead of a number box

    # -------------------------------------------------------------- text
    def range_text(self) -> str:
        if self.kind == "bool":
            return "true or false"
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "str":
            return "a string"
        if self.kind == "path":
            return "a file path (a string without NUL characters)"
        kind = "an integer" if self.kind == "int" else "a finite number"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        unit = "" if self.unit == "-" else f" {self.unit}"
        rng = f"{kind} in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}{unit}"
        if self.optional:
            rng += f", or {self.optional!r}" + (" (or 0)" if self.zero_is_none else "")
        return rng

    def flag(self) -> str:
        return "--" + self.key

    def for_stage(self, n: int) -> "Spec":
        """The template of a stage or booster field for item n (from 1)."""
        return replace(self, key=self.key.replace(".N.", f".{n}."), label=f"{self.section} {n} {self.label}")

    # -------------------------------------------------------------- values
    def check(self, v: Any, choices: tuple | None = None) -> Any:
        """v in this field's unit, checked: returns it normalised (float, int, bool, str or None)."""
        if v is None or (isinstance(v, str) and self.optional and v.strip().lower() == self.optional):
            if self.optional:
                return None
            raise ProblemError(self.key, self.range_text(), v)
        if self.kind == "bool":
            if not isinstance(v, (bool, np.bool_)):
                raise ProblemError(self.key, self.range_text(), v)
            return bool(v)
        if self.kind == "choice":
            opts = choices if choices is not None else self.choices
            if opts and v not in opts:
                raise ProblemError(self.key, "one of " + ", ".join(repr(c) for c in opts), v)
            if not isinstance(v, str) or not v:
                raise ProblemError(self.key, "a non-empty string", v)
            return v
        if self.kind in ("str", "path"):
            # A NUL cannot be in a file name (the OS call would raise ValueError).
            if not isinstance(v, str) or (self.kind == "path" and "\x00" in v):
                raise ProblemError(self.key, self.range_text(), v)
            return v
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ProblemError(self.key, self.range_text(), v)
        try:
            x = float(v)
        except OverflowError:   # an integer beyond any float: out of every range
            raise ProblemError(self.key, self.range_text(), v) from None
        if not math.isfinite(x):
            raise ProblemError(self.key, self.range_text(), v)
        if self.zero_is_none and x == 0.0:
            return None
        if self.kind == "int" and x != int(x):
            raise ProblemError(self.key, self.range_text(), v)
        if self.lo is not None and (x < self.lo or (self.lo_open and x == self.lo)):
            raise ProblemError(self.key, self.range_text(), v)
        if self.hi is not None and (x > self.hi or (self.hi_open and x == self.hi)):
            raise ProblemError(self.key, self.range_text(), v)
        return int(x) if self.kind == "int" else x

    def to_si(self, v: Any, choices: tuple | None = None) -> Any:
        x = self.check(v, choices)
        return x * self.scale if self.kind == "float" and x is not None and self.scale != 1.0 else x

    def from_si(self, x: Any) -> Any:
        """The SI value x in this field's unit (None stays None)."""
        if self.kind != "float" or x is None or self.scale == 1.0:
            return x
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
            return x
        return float(x) / self.scale


def _f(key, section, attr, unit, lo, hi, label, help="", *, scale=1.0, lo_open=False, hi_open=False,
       step=None, slider=False, optional="", zero_is_none=False, kind="float") -> Spec:
    return Spec(key, section, attr, kind, unit, scale, lo, hi, lo_open, hi_open, optional=optional,
                zero_is_none=zero_is_none, label=label, help=help, step=step, slider=slider)


def _i(key, section, attr, lo, hi, label, help="", *, step=1, slider=False) -> Spec:
    return Spec(key, section, attr, "int", "-", 1.0, lo, hi, label=label, help=help, step=step, slider=slider)


def _c(key, section, attr, choices, label, help="", registry="") -> Spec:
    return Spec(key, section, attr, "choice", choices=tuple(choices), registry=registry, label=label, help=help)


def _b(key, section, attr, label, help="") -> Spec:
    return Spec(key, section, attr, "bool", label=label, help=help)


SPACINGS = ("quadratic", "linear")
CONTROL_SETS = ("absolute", "program_offset")
PAPER_COSTS = ("absolute", "signed", "chord")
DYNAMICS = ("planar", "rotating")
PASSES = ("ascending", "descending")
INSERTIONS = ("altitude", "free")
OBJECTIVES = ("min_time", "max_final_mass", "max_payload")
ATMOSPHERE_MODELS = ("us1976", "exponential")
AERO_MODELS = ("tables", "drag_only")
MIN_TOLERANCE = 1e-9     # the smallest terminal tolerance (a fraction of V_f; deg)

#: Every field, in the order the GUI and --help show them.
SPECS: tuple[Spec, ...] = (
    # [vehicle] and [[stage]]
    Spec("vehicle.name", "vehicle", "name", "str", label="vehicle name"),
    _f("vehicle.reference_diameter", "vehicle", "reference_diameter", "m", 0, 20, "reference diameter",
       "sets the aerodynamic reference area S = pi d^2 / 4 unless vehicle.reference_area is set", lo_open=True,
       step=0.01),
    _f("vehicle.reference_area", "vehicle", "reference_area_override", "m^2", 0, 1000, "reference area",
       "the aerodynamic reference area S; auto: pi d^2 / 4 from vehicle.reference_diameter", lo_open=True,
       step=0.01, optional=AUTO),
    _f("vehicle.upper_mass", "vehicle", "upper_mass", "kg", 0, 1e6, "upper mass",
       "carried to orbit: payload, margin, fairing", step=1.0),
    _f("vehicle.fairing_mass", "vehicle", "fairing_mass", "kg", 0, 1e6, "fairing mass",
       "jettisoned at vehicle.fairing_jettison_time; 0: no separate fairing (in the upper mass)", step=1.0),
    _f("vehicle.fairing_jettison_time", "vehicle", "fairing_jettison_time", "s", 0, 1e5, "fairing jettison time",
       "from lift-off, before the last burnout", lo_open=True, step=1.0, optional=OFF),
    Spec("stage.N.name", STAGE, "name", "str", label="name"),
    _f("stage.N.propellant_mass", STAGE, "propellant_mass", "kg", 0, 1e7, "propellant mass", lo_open=True, step=10.0),
    _f("stage.N.inert_mass", STAGE, "inert_mass", "kg", 0, 1e7, "inert mass", "dropped at the stage's burnout",
       step=10.0),
    # From 1 N: a thrust near 0 gives a mass flow of 0 and a burn of infinite length.
    _f("stage.N.vacuum_thrust", STAGE, "vacuum_thrust", "N", 1, 1e8, "vacuum thrust", "T = T_vac - A_e p(h)",
       step=1000.0),
    _f("stage.N.vacuum_isp", STAGE, "vacuum_isp", "s", 0, 1000, "vacuum Isp",
       "mass flow T_vac / (Isp g0), constant; auto: from stage.N.mass_flow (give one of the two)", lo_open=True,
       step=0.5, optional=AUTO),
    _f("stage.N.mass_flow", STAGE, "mass_flow_given", "kg/s", 0, 1e6, "mass flow",
       "constant, instead of stage.N.vacuum_isp; auto: T_vac / (Isp g0)", lo_open=True, step=1.0, optional=AUTO),
    _f("stage.N.nozzle_exit_area", STAGE, "nozzle_exit_area", "m^2", 0, 100, "nozzle exit area",
       "auto: (T_vac - T_sl) / 101325 Pa from stage.N.sea_level_thrust (give one of the two)", step=0.01,
       optional=AUTO),
    _f("stage.N.sea_level_thrust", STAGE, "sea_level_thrust", "N", 0, 1e8, "sea-level thrust",
       "instead of stage.N.nozzle_exit_area", step=1000.0, optional=AUTO),
    _f("stage.N.coast_before", STAGE, "coast_before", "s", 0, 1e5, "coast before ignition",
       "an unpowered coast from the previous stage's burnout to this stage's ignition (stage 1: 0)", step=1.0),
    # [[booster]]: strap-on groups of identical motors beside stage 1
    Spec("booster.N.name", BOOSTER, "name", "str", label="name"),
    _i("booster.N.count", BOOSTER, "count", 1, 100, "motors", "identical motors in the group, jettisoned together"),
    _f("booster.N.propellant_mass", BOOSTER, "propellant_mass", "kg", 0, 1e7, "propellant mass", "of each motor",
       lo_open=True, step=10.0),
    _f("booster.N.inert_mass", BOOSTER, "inert_mass", "kg", 0, 1e7, "inert mass", "of each motor, dropped at burnout",
       step=10.0),
    _f("booster.N.vacuum_thrust", BOOSTER, "vacuum_thrust", "N", 1, 1e8, "vacuum thrust", "of each motor",
       step=1000.0),
    _f("booster.N.vacuum_isp", BOOSTER, "vacuum_isp", "s", 0, 1000, "vacuum Isp",
       "auto: from booster.N.mass_flow (give one of the two)", lo_open=True, step=0.5, optional=AUTO),
    _f("booster.N.mass_flow", BOOSTER, "mass_flow_given", "kg/s", 0, 1e6, "mass flow", "of each motor, instead of "
       "booster.N.vacuum_isp", lo_open=True, step=1.0, optional=AUTO),
    _f("booster.N.nozzle_exit_area", BOOSTER, "nozzle_exit_area", "m^2", 0, 100, "nozzle exit area",
       "of each motor; auto: from booster.N.sea_level_thrust (give one of the two)", step=0.01, optional=AUTO),
    _f("booster.N.sea_level_thrust", BOOSTER, "sea_level_thrust", "N", 0, 1e8, "sea-level thrust",
       "of each motor, instead of booster.N.nozzle_exit_area", step=1000.0, optional=AUTO),
    Spec("booster.N.ignition", BOOSTER, "ignition", "str", label="ignition",
         help="'liftoff', or the name of a group listed before this one: it ignites at that group's burnout"),
    # [initial]
    _f("initial.time", "mission", "t0", "s", 0, 1e5, "lift-off time", step=1.0),
    _f("initial.altitude", "mission", "h0", "m", 0, 100e3, "launch altitude", step=10.0),
    _f("initial.range_angle", "mission", "beta0", "deg", 0, 180, "initial range angle", scale=DEG, step=0.1),
    _f("initial.flight_path_angle", "mission", "gamma0", "deg", 0, 90, "initial flight-path angle",
       "from the local horizontal; 90 is a vertical launch", scale=DEG, step=0.1),
    _f("initial.launch_latitude", "mission", "latitude", "deg", -90, 90, "launch latitude",
       "planar model: sets the initial speed R0 omega_E cos(latitude) when initial.speed is auto; rotating "
       "model: the site's (geocentric) latitude", scale=DEG, step=0.1),
    _f("initial.launch_longitude", "mission", "longitude", "deg", -360, 360, "launch longitude",
       "planar model: display only; rotating model: the site's longitude", scale=DEG, step=0.1),
    _f("initial.launch_azimuth", "mission", "azimuth", "deg", -360, 360, "launch azimuth",
       "from north; orients the flight plane on the globe (planar model, display only; the rotating model "
       "computes it from final.inclination)", scale=DEG, step=0.5),
    _f("initial.speed", "mission", "v0", "m/s", 0, 20000, "initial speed",
       "along the initial flight path; planar auto: R0 omega_E cos(latitude); rotating model: relative to the "
       "ground, auto: at rest on the pad", lo_open=True, step=1.0, optional=AUTO),
    # [final]
    _f("final.altitude", "mission", "h_f", "m", 0, 2000e3, "target altitude",
       "of the circular orbit, or the insertion altitude on an elliptic one; above the launch", lo_open=True,
       step=1000.0),
    _f("final.flight_path_angle", "mission", "flight_path_angle", "deg", -90, 90, "final flight-path angle",
       "at insertion; auto: 0 on a circular orbit, the elliptic orbit's at final.altitude (climbing), whose sign "
       "a given value may flip", scale=DEG, step=0.1, optional=AUTO),
    _f("final.perigee_altitude", "mission", "perigee_altitude", "m", 0, 1e9, "perigee altitude",
       "an elliptic target, with final.apogee_altitude; auto: circular at final.altitude, the insertion altitude",
       lo_open=True, step=1000.0, optional=AUTO),
    _f("final.apogee_altitude", "mission", "apogee_altitude", "m", 0, 1e9, "apogee altitude", lo_open=True,
       step=1000.0, optional=AUTO),
    _f("final.semi_major_axis", "mission", "semi_major_axis", "m", 1e3, 1e10, "semi-major axis a",
       "an elliptic target by a and e (with final.eccentricity), instead of its perigee and apogee", step=1000.0,
       optional=AUTO),
    _f("final.eccentricity", "mission", "eccentricity", "-", 0, 1, "eccentricity e", hi_open=True, step=0.001,
       optional=AUTO),
    _f("final.raan", "mission", "raan", "deg", 0, 360, "right ascension of the ascending node",
       "of the target orbit, from the inertial x axis (the launch meridian at lift-off, initial.launch_longitude "
       "east of it); off: free", scale=DEG, hi_open=True, step=0.1, optional=OFF),
    _f("final.argument_of_perigee", "mission", "argument_of_perigee", "deg", 0, 360, "argument of perigee",
       "of the target orbit; off: free", scale=DEG, hi_open=True, step=0.1, optional=OFF),
    _f("final.inclination", "mission", "inclination", "deg", 0, 180, "orbit inclination",
       "rotating model: sets the launch azimuth; reachable directly in [|latitude|, 180 - |latitude|]; auto: the "
       "launch latitude (due east)", scale=DEG, step=0.5, optional=AUTO),
    _c("final.insertion", "mission", "insertion", INSERTIONS, "insertion point",
       "altitude: at final.altitude (the network's top layer); free: anywhere on the target orbit (the "
       "energy-layered network, rotating model; and the multi-phase collocation)"),
    _c("final.pass", "mission", "orbit_pass", PASSES, "orbit pass",
       "rotating model: launch into the orbit's ascending (northbound) or descending (southbound) pass"),
    # [constants]
    _f("constants.R0", "mission", "R0", "m", 1e3, 1e8, "Earth radius", step=1.0),
    # From 1e-3 m/s^2: a g0 near 0 gives an orbital speed V_f near 0, which every relative error divides by.
    _f("constants.g0", "mission", "g0", "m/s^2", 1e-3, 100, "surface gravity",
       "sets mu = g0 R0^2 when constants.mu is auto; the Isp's standard gravity stays 9.80665", step=0.001),
    # Up to 1e17 m^3/s^2, Saturn's 3.8e16 within it; Mission also checks that mu / R0^2 is in g0's range.
    _f("constants.mu", "mission", "mu_override", "m^3/s^2", 1e3, 1e17, "gravitational parameter",
       "mu of the inverse-square gravity; auto: g0 R0^2; set, it replaces constants.g0 (surface gravity mu / R0^2)",
       step=1e9, optional=AUTO),
    _f("constants.omega_E", "mission", "omega_e", "rad/s", 0, 1e-2, "Earth rotation rate",
       "sets only the initial speed in the planar model; the Earth's spin in the rotating model", step=1e-7),
    # [model]
    _c("model.dynamics", "model", "dynamics", DYNAMICS, "dynamics",
       "planar: 2-DOF in a plane over a non-rotating Earth (the paper's); rotating: 3-DOF over the rotating Earth"),
    _b("model.j2", "model", "j2", "J2 gravity", "rotating model only: add the Earth's oblateness term J2 to gravity"),
    # [atmosphere] and [aero]: which models the tables are built from (docs/MODEL.md sections 4 and 5)
    _c("atmosphere.model", "model", "atmosphere", ATMOSPHERE_MODELS, "atmosphere model",
       "us1976: U.S. Standard Atmosphere 1976 (closed form to 86 km, the data.atmosphere rows above); exponential: "
       "rho = density0 exp(-h / scale_height), isothermal, p = 101325 Pa rho / density0"),
    _f("atmosphere.density0", "model", "density0", "kg/m^3", 1e-6, 1000, "sea-level density",
       "exponential model: rho at h = 0", step=0.001),
    # From 2 km: the fast atmosphere table reaches 1000 km, where a shorter scale height's density underflows a double.
    _f("atmosphere.scale_height", "model", "scale_height", "m", 2000, 1e6, "scale height",
       "exponential model: H", step=10.0),
    _c("aero.model", "model", "aero", AERO_MODELS, "aerodynamics model",
       "tables: C_L, C_D(alpha, Mach) built from the data.aero_* curves; drag_only: C_D = aero.drag_coefficient, no "
       "lift (not in the paper mode, whose trim inverts C_L)"),
    _f("aero.drag_coefficient", "model", "drag_coefficient", "-", 0, 100, "drag coefficient",
       "drag_only model: C_D at every alpha and Mach (times data.aero_axial_scale)", step=0.01),
    # [constraints]
    _f("constraints.q_alpha_max", "constraints", "q_alpha_max", "Pa rad", 0, 1e6, "(q alpha)_max",
       "|q alpha| limit (eq 8)", lo_open=True, step=100.0, slider=True),
    _f("constraints.alpha_max", "constraints", "alpha_max", "deg", 0, 90, "alpha_max, |alpha| limit", scale=DEG,
       lo_open=True, step=0.5, slider=True),
    _f("constraints.pitch_rate_max", "constraints", "pitch_rate_max", "deg/s", 0, 90, "pitch-rate limit",
       "|d theta/dt| limit on the attitude theta = gamma + alpha; 0 or off: no limit", scale=DEG, lo_open=True,
       step=0.1, slider=True, optional=OFF, zero_is_none=True),
    # [alpha_program]
    _f("alpha_program.vertical_time", "alpha_program", "vertical_time", "s", 0, 1000, "t0, vertical rise",
       "eq 9: alpha = 0 until t0", step=0.5, slider=True),
    _f("alpha_program.alpha_max", "alpha_program", "alpha_max", "deg", -90, 90, "A1, stage-1 amplitude",
       "eq 9's stage-1 hump peaks at -A1", scale=DEG, step=0.1, slider=True),
    _f("alpha_program.time_constant", "alpha_program", "time_constant", "s", 0, 1e4, "time constant 1/a",
       lo_open=True, step=0.5, slider=True),
    _f("alpha_program.stage2_alpha_max", "alpha_program", "stage2_amplitude", "deg", -90, 90,
       "A2, stage-2 amplitude (signed)", scale=DEG, step=0.1, slider=True),
    # [weights]
    _f("weights.W_t", "weights", "W_t", "-", 0, 1, "W_t, time weight", "the three weights are scaled to sum 1",
       step=0.01, slider=True),
    _f("weights.W_V", "weights", "W_V", "-", 0, 1, "W_V, speed weight", step=0.01, slider=True),
    _f("weights.W_gamma", "weights", "W_gamma", "-", 0, 1, "W_gamma, flight-path-angle weight", step=0.01, slider=True),
    # [grid]: the paper mode's network
    _i("grid.m", "grid", "m", 2, 100000, "m, range nodes a layer", step=10, slider=False),
    _i("grid.n", "grid", "n", 2, 10000, "n, altitude layers", "layer 1 is the launch, layer n the target", slider=False),
    _i("grid.K", "grid", "K", 1, 100000, "K, field of view", "node (i, j) is fed by nodes i-K+1..i below; K <= m",
       slider=False),
    _c("grid.beta_spacing", "grid", "beta_spacing", SPACINGS, "range spacing", "eq 29 (quadratic) or linear"),
    _c("grid.altitude_spacing", "grid", "altitude_spacing", SPACINGS, "altitude spacing", "eq 29 (quadratic) or linear"),
    _f("grid.beta_max", "grid", "beta_max", "deg", 0, 180, "beta_max, last range node", scale=DEG, lo_open=True,
       step=0.01, slider=True),
    _f("grid.target_altitude", "grid", "target_altitude", "m", 0, 2000e3, "top-layer altitude",
       "auto: the target altitude final.altitude", lo_open=True, step=1000.0, optional=AUTO),
    # [dynamic]: the dynamic mode's network
    _i("dynamic.layers", "dynamic", "layers", 2, 10000, "layers", "altitude layers, launch to target", slider=False),
    _c("dynamic.altitude_spacing", "dynamic", "altitude_spacing", SPACINGS, "layer spacing",
       "quadratic: thin layers low down, where the ascent is sensitive"),
    _i("dynamic.n_controls", "dynamic", "n_controls", 1, 1001, "controls", "angles of attack flown from each label",
       slider=True),
    _c("dynamic.control_set", "dynamic", "control_set", CONTROL_SETS, "control set",
       "absolute alpha in +-span, or offsets to the eq 9 program"),
    _f("dynamic.control_span", "dynamic", "control_span", "deg", 0, 90, "control span",
       "the controls span +-this, denser near 0; auto: constraints.alpha_max", scale=DEG, step=0.5, optional=AUTO),
    _i("dynamic.alpha_bins", "dynamic", "alpha_bins", 1, 1000, "alpha bins",
       "angle-of-attack bins a (gamma, V) bin splits into, so labels of different attitude survive", slider=False),
    _i("dynamic.gamma_bins", "dynamic", "gamma_bins", 1, 10_000_000, "gamma bins", "flight-path-angle bins a layer",
       slider=False),
    # From 1e-6 m/s (bins that part every flight: tests/test_dynamic.py): the speed bins of any V_f in range stay
    # countable in an int64, also times the 3-D model's gamma bins.
    _f("dynamic.speed_bin", "dynamic", "speed_bin", "m/s", 1e-6, 10000, "speed bin",
       "width of a label's speed bin; auto: 0.58 % of the orbital speed V_f (45 m/s for 250 km)",
       step=1.0, slider=False, optional=AUTO),
    # At most 50 s: the 3-D arcs' batch and replay integrators part at a 100 s step in the atmosphere.
    _f("dynamic.dt_max", "dynamic", "dt_max", "s", 1e-3, 50, "RK4 step, atmosphere",
       "largest arc integration step below dynamic.high_altitude", step=0.05, slider=False),
    _f("dynamic.dt_max_high", "dynamic", "dt_max_high", "s", 1e-3, 100, "RK4 step, high",
       "largest arc integration step above dynamic.high_altitude (smooth, drag-free flight)", step=0.25, slider=False),
    _f("dynamic.high_altitude", "dynamic", "high_altitude", "m", 0, 1e7, "long-step altitude", step=1000.0),
    _i("dynamic.max_labels", "dynamic", "max_labels", 1, 10_000_000, "labels a layer, at most", step=100),
    _b("dynamic.vertical_rise", "dynamic", "vertical_rise", "vertical rise to t0",
       "hold the attitude (alpha = 0) until alpha_program.vertical_time, for tower clearance"),
    _i("dynamic.refine_arcs", "dynamic", "refine_arcs", 0, 10000, "refined arcs",
       "if no top label meets the tolerances, refine the last arcs' alpha (0: off)"),
    _i("dynamic.polish_knots", "dynamic", "polish_knots", 0, 1000, "margin polish knots",
       "after an optimal solve, correct the whole ascent's alpha smoothly (this many hat functions in time, then "
       "finer stages) for the largest margin ending exactly on the orbit; also tried from the closest labels when none "
       "meets the tolerances (0: off)"),
    # [options]
    _c("options.mode", "options", "mode", (), "arc model", "dynamic: flyable arcs (ours); paper: the method as published",
       registry="modes"),
    _b("options.enforce_trim", "options", "enforce_trim", "enforce trim", "paper mode: also require |alpha_trim| <= alpha_max"),
    # Tolerances from 1e-9: the errors are measured in tolerance units, which a tolerance near 0 makes infinite.
    _f("options.speed_tolerance", "options", "speed_tolerance", "-", MIN_TOLERANCE, 1, "speed tolerance",
       "|V - V_f| / V_f at the goal; 0 or off: no filter", step=0.0005, slider=True, optional=OFF,
       zero_is_none=True),
    _f("options.gamma_tolerance", "options", "gamma_tolerance", "deg", MIN_TOLERANCE, 180, "flight-path tolerance",
       "|gamma - gamma_f| at the goal; 0 or off: no filter", scale=DEG, step=0.05, slider=True,
       optional=OFF, zero_is_none=True),
    _b("options.resimulate", "options", "resimulate", "re-simulate", "re-fly the result with solve_ivp"),
    _c("options.objective", "options", "objective", OBJECTIVES, "objective",
       "min_time: reach the target soonest, which with the last stage burning at constant flow to a free cutoff "
       "is max_final_mass (the network's label cost); max_payload: the largest upper mass that reaches the target, "
       "searched by whole solves"),
    _c("options.paper_cost", "options", "paper_cost", PAPER_COSTS, "paper cost",
       "paper mode: eq 26 with |errors|, as printed (signed), or the chord-length test cost"),
    # [data]
    Spec("data.aero_axial", "data", "aero_axial", "path", label="C_A(Mach) table",
         help="CSV, Mach and C_A; empty: the packaged table"),
    Spec("data.aero_normal_slope", "data", "aero_normal_slope", "path", label="C_N_alpha(Mach) table",
         help="CSV, Mach and dC_N/dalpha per degree; empty: the packaged table"),
    Spec("data.atmosphere", "data", "atmosphere", "path", label="atmosphere above 86 km",
         help="CSV, altitude m, T K, p Pa, rho kg/m^3, from at most 86 km up (atmosphere.model us1976); empty: the "
              "packaged U.S. 1976 rows"),
    # Dispersion factors (Monte Carlo studies): 1 is the tabulated model.
    _f("data.aero_axial_scale", "data", "aero_axial_scale", "-", 0, 10, "C_A scale",
       "multiplies the C_A(Mach) table, so C_D and C_L built from it (drag_only: aero.drag_coefficient); 1: as "
       "tabulated", lo_open=True, step=0.01),
    _f("data.density_scale", "data", "density_scale", "-", 0, 10, "air density scale",
       "multiplies rho in q, drag, lift and the q alpha limit; pressure and speed of sound unchanged; 1: the "
       "standard atmosphere", lo_open=True, step=0.01),
)

_TEMPLATES = {s.key: s for s in SPECS}
TABLES = tuple(dict.fromkeys(s.key.split(".")[0] for s in SPECS))   #: the vehicle file's tables, in order


def item_of(key: str) -> tuple[str, int] | None:
    """(array, N) of a key stage.N.field or booster.N.field (None for other keys)."""
    parts = key.split(".")
    if parts[0] in ARRAYS and len(parts) == 3 and parts[1].isdigit():
        return parts[0], int(parts[1])
    return None


def stage_number(key: str) -> int | None:
    """N of a key stage.N.field (None for other keys)."""
    it = item_of(key)
    return it[1] if it is not None and it[0] == STAGE else None


def _max_items(array: str) -> int:
    return MAX_STAGES if array == STAGE else MAX_BOOSTERS


def spec(key: str) -> Spec:
    """The Spec of a dotted key; an unknown key or table is an UnknownKey error naming the closest one."""
    it = item_of(key)
    if it is not None:
        t = _TEMPLATES.get(f"{it[0]}.N.{key.split('.')[2]}")
        if t is not None and 1 <= it[1] <= _max_items(it[0]):
            return t.for_stage(it[1])
    elif key in _TEMPLATES and ".N." not in key:
        return _TEMPLATES[key]
    table = key.split(".")[0]
    if table not in TABLES:
        raise UnknownKey(table, list(TABLES), "table")
    raise UnknownKey(key, all_keys())


def all_specs(n_stages: int = MAX_STAGES, n_boosters: int = MAX_BOOSTERS) -> list[Spec]:
    """Every concrete field, the stage and booster templates expanded to stage.1 .. stage.n_stages and
    booster.1 .. booster.n_boosters (by default as many as a vehicle may have)."""
    out = []
    for s in SPECS:
        if s.section in ARRAYS:
            continue
        out.append(s)
        if s.key == "vehicle.fairing_jettison_time":   # the stages and boosters follow the vehicle's own fields
            for array, n_items in ((STAGE, n_stages), (BOOSTER, n_boosters)):
                out += [t.for_stage(n) for n in range(1, n_items + 1) for t in SPECS if t.section == array]
    return out


def all_keys() -> list[str]:
    return [s.key for s in all_specs()]


def section_specs(section: str) -> list[Spec]:
    """The templates of one Problem section ("stage" for the per-stage fields)."""
    return [s for s in SPECS if s.section == section]


def validate(obj: Any, section: str, stage: int | None = None) -> None:
    """Check every field of a section's dataclass (SI values) against its spec; raise ProblemError. stage: the
    item number of a stage or booster."""
    for s in section_specs(section):
        if stage is not None:
            s = s.for_stage(stage)
        if s.registry:        # checked against the registry by the network, which owns it
            s.check(getattr(obj, s.attr), choices=())
            continue
        s.check(s.from_si(getattr(obj, s.attr)))
