"""The GUI inputs, in one object, and their mapping to a Problem.

Callbacks never solve: `Controls.problem()` turns the current values into a validated, frozen Problem
(raising solver.ProblemError for bad values) that the app hands to the worker.
"""
from __future__ import annotations

import contextlib
import math
from pathlib import Path

from solver import MODES, Problem, ProblemError, Weights, build_problem, flat_values, load_problem, mode_of
from solver.model import rotating, schema
from solver.model.problem import data_folders_text
from solver.model.resources import DATA_FOLDERS, DEFAULT_VEHICLE, VEHICLES_DIR
from solver.model.phases import describe as describe_phases
from solver.model.schema import STAGE, Spec
from solver.network.modes import choices

WEIGHT_KEYS = ("weights.W_t", "weights.W_V", "weights.W_gamma")
#: Folder order (tables not named here follow in the schema's order).
FIRST_TABLES = ("options", "weights", "grid", "dynamic", "alpha_program", "constraints", "final", "initial")
EXPANDED = ("options", "weights")              # open at start (with the active mode's network)
TABLE_TITLES = {"options": "Mode and options", "weights": "Weights (shown normalised to sum 1)",
                "alpha_program": "Alpha program (eq 9)", "constraints": "Constraints", "initial": "Initial conditions",
                "final": "Target orbit", "constants": "Earth constants", "vehicle": "Vehicle", STAGE: "Stages",
                schema.BOOSTER: "Strap-on boosters", "data": "Data files and dispersion factors", "model": "Dynamics model",
                "atmosphere": "Atmosphere model", "aero": "Aerodynamics model"}
#: The Earth model and the orbit plane: a folder of their own at the top (open), out of their tables' folders.
ORBIT_KEYS = ("model.dynamics", "final.inclination", "final.pass", "model.j2")
ORBIT_TITLE = "Earth model and orbit plane"
#: Fields shown as a slider although their schema spec is a number box (often moved, narrow range).
SLIDER_KEYS = ("final.inclination",)
#: Tables a vehicle file brings with it when picked in the dropdown (the rest are the user's settings).
VEHICLE_TABLES = ("vehicle", STAGE, schema.BOOSTER, "initial", "final", "constants", "constraints", "alpha_program",
                  "data", "model", "atmosphere", "aero")


def vehicle_choices(extra: Path | None = None) -> dict[str, Path]:
    """Dropdown label -> TOML path for assets/vehicles/*.toml (plus a file given on the command line)."""
    out = {p.stem: p.resolve() for p in sorted(VEHICLES_DIR.glob("*.toml"))}
    if extra is not None and Path(extra).resolve() not in out.values():
        out[Path(extra).stem] = Path(extra).resolve()
    return out


PACKAGED_TABLE = "packaged table"   # the data dropdowns' entry for "" (the packaged file of each field)


class DataChoices:
    """The data files the GUI offers, by dropdown label: the packaged table, the CSV files of the --data-dir
    folders, and those of the folders of the files the start-up problem names (the owner chose them). The map
    from label to path stays on the server: a client sends a label, never a path."""

    def __init__(self, data_dirs=(), named=()):
        packaged = {d.resolve() for d in DATA_FOLDERS}
        named = [Path(p).resolve() for p in named if p]    # "" is the packaged table
        dirs = [Path(d).resolve() for d in data_dirs]
        for p in named:   # a start-up file's folder, unless it is packaged or listed already
            if p.parent not in packaged and p.parent not in dirs:
                dirs.append(p.parent)
        self.dirs = tuple(dirs)      #: the folders a data path may be in, besides the packaged ones
        self.paths: dict[str, str] = {PACKAGED_TABLE: ""}
        for p in named:   # a packaged table named by its path: its own entry
            if p.parent in packaged:
                self.paths.setdefault(f"packaged: {p.name}", str(p))
        for d in self.dirs:
            for f in sorted(d.glob("*.csv")):
                label, n = f"{d.name}/{f.name}", 2
                while label in self.paths:   # two folders of one name
                    label, n = f"{d.name} ({n})/{f.name}", n + 1
                self.paths[label] = str(f.resolve())
        for p in named:   # a named file the listing left out (not *.csv)
            if str(p) not in self.paths.values():
                self.paths[f"{p.parent.name}/{p.name}"] = str(p)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(self.paths)

    def allowed(self) -> str:
        return f"a packaged table or a CSV in --data-dir folders ({data_folders_text(self.dirs)})"

    def path(self, key: str, label) -> str:
        """The path of a dropdown label; any other value (a client that sent one) is a ProblemError."""
        try:
            return self.paths[label]
        except (KeyError, TypeError):
            raise ProblemError(key, self.allowed(), label) from None

    def label(self, key: str, path: str) -> str:
        """The label of a path (a vehicle file's data path), a ProblemError for a file the GUI does not offer."""
        want = str(Path(path).resolve()) if path else ""
        for label, p in self.paths.items():
            if p == want:
                return label
        raise ProblemError(key, self.allowed(), path)


def on_step(v: float, spec: Spec) -> float:
    """v rounded to the field's GUI step (a slider shows no value between its steps)."""
    return round(v / spec.step) * spec.step if spec.step else v


class Controls:
    """Owns every input handle. Build it inside the GUI context it should appear in."""

    def __init__(self, gui, problem: Problem, data_dirs=()):
        self.gui = gui
        self.start_problem = problem
        d = problem.data
        self.data = DataChoices(data_dirs, (d.aero_axial, d.aero_normal_slope, d.atmosphere))
        self._suspended = 0
        self._change_cbs: list = []
        self._vehicle_cache: dict[Path, Problem] = {}
        src = Path(problem.source) if problem.source else DEFAULT_VEHICLE
        self.vehicles = vehicle_choices(src)
        self._vehicle_cache[src.resolve()] = problem
        self.inputs: list = []          # every input whose change asks for a new solve
        self.fields: dict[str, FieldInput] = {}   # schema key -> its input
        self.presets: list = []         # (button, mode class, "interactive" | "file")

    # ------------------------------------------------------------------ building
    def build_solve(self) -> None:
        g = self.gui
        self.auto = g.add_checkbox("Auto re-solve", True,
                                   hint="re-solve on any change (changes in quick succession: 150 ms after the last)")
        self.solve_btn = g.add_button("Solve", icon="player-play", hint="solve now with the current values")
        self.cancel_btn = g.add_button("Cancel", color="red", icon="player-stop", hint="stop the running solve")

    def build_output(self) -> None:
        self.save_btn = self.gui.add_button("Save result", icon="device-floppy",
                                            hint="write solution.json / .npz / .csv into the output folder")
        self.record_btn = self.gui.add_button("Record to Rerun", icon="movie",
                                              hint="write a Rerun .rrd of the shown solution into the output folder")

    def build_display(self, exaggeration: float, point_size_km: float) -> None:
        g = self.gui
        self.exaggeration = g.add_slider("Vertical exaggeration (x)", min=1.0, max=20.0, step=0.5,
                                         initial_value=exaggeration,
                                         hint="altitude above R0 scaled for display: grid, labels, trajectory, orbit")
        self.point_size = g.add_slider("Label point size (km)", min=1.0, max=50.0, step=0.5,
                                       initial_value=point_size_km)
        self.show_nodes = g.add_checkbox("Show label field", True)
        self.show_resim = g.add_checkbox("Overlay re-simulated flight", False,
                                         hint="the continuous re-flight (solve_ivp) of the network's alpha history")
        self.show_program = g.add_checkbox("Show eq 9 program flight", True,
                                           hint="the [alpha_program] inputs flown on their own (saturated eq 9, "
                                                "lift-off to the target altitude or burnout): 3D line and plots")

    def build_problem(self) -> None:
        """One input per schema field, in folders by vehicle-file table; each mode's network folder has its
        presets. Labels carry the unit, hints the TOML key and the range."""
        p, g = self.start_problem, self.gui
        values = flat_values(p)
        active = mode_of(p)
        by_table: dict[str, list] = {}
        # The start vehicle's stages and booster groups (a vehicle file of another shape is loaded whole).
        shown_specs = schema.all_specs(len(p.vehicle.stages), len(p.vehicle.boosters))
        specs_by_key = {s.key: s for s in shown_specs}
        with g.add_folder(ORBIT_TITLE, expand_by_default=True):
            for key in ORBIT_KEYS:
                if key in specs_by_key:
                    self._add_field(specs_by_key[key], values, p)
            self.orbit_note = g.add_markdown("")
        for s in shown_specs:
            if s.key in ORBIT_KEYS:
                continue
            by_table.setdefault(s.key.split(".")[0], []).append(s)
        network_of = {m.settings: m for m in MODES.values()}
        for table in (*(t for t in FIRST_TABLES if t in by_table), *(t for t in by_table if t not in FIRST_TABLES)):
            specs = by_table[table]
            mode = network_of.get(table)
            title = f"{mode.name}-mode network [{table}]" if mode else TABLE_TITLES.get(table, f"[{table}]")
            expand = table in EXPANDED or (mode is active)
            with g.add_folder(title, expand_by_default=expand):
                if table == "vehicle":
                    self._build_vehicle_choice(p)
                for s in specs:
                    if table in schema.ARRAYS and s.key.endswith(".name"):
                        g.add_markdown(f"**{table} {schema.item_of(s.key)[1]}**")
                    self._add_field(s, values, p)
                if table == "weights":
                    self.w_note = g.add_markdown("")
                if mode is not None:
                    self._build_presets(mode)
        self._note_weights()
        self._note_vehicle(p)
        self.note_orbit(p)

    def _add_field(self, s: Spec, values: dict, p: Problem) -> None:
        slider = s.key in SLIDER_KEYS
        # An auto inclination is the launch latitude (due east): the slider starts there.
        none_value = on_step(abs(math.degrees(p.mission.latitude)), s) if s.key == "final.inclination" else None
        self.fields[s.key] = FieldInput(self.gui, s, values[s.key], choices(s), self._changed, slider=slider,
                                        none_value=none_value, data=self.data)
        self.inputs.extend(self.fields[s.key].handles)

    def note_orbit(self, prob: Problem | None, err: Exception | None = None) -> None:
        """The line under the orbit-plane inputs: the reachable inclinations and the launch azimuth the current
        values give (rotating model), or why they are not valid."""
        if getattr(self, "orbit_note", None) is None:
            return
        if prob is None:
            self.orbit_note.content = f"**invalid:** {err}" if err is not None else ""
            return
        mi = prob.mission
        box = self.fields.get("final.inclination")
        if box is not None and box.value is None:   # auto: due east, so the slider shows the latitude
            box.none_value = on_step(abs(math.degrees(mi.latitude)), box.spec)
            with self.suspended():
                box.handle.value = box.none_value
        lo, hi = (math.degrees(x) for x in rotating.inclination_range(mi.latitude))
        reach = f"from {abs(math.degrees(mi.latitude)):.1f} deg latitude: inclinations {lo:.1f}-{hi:.1f} deg"
        if prob.model.dynamics != "rotating":
            self.orbit_note.content = (f"planar model: the inclination and pass are not flown (the flight plane "
                                       f"follows initial.launch_azimuth); {reach}")
            return
        try:
            az, az_i = rotating.launch_azimuths(mi)
            inc = rotating.target_inclination(mi)
        except (ArithmeticError, ValueError) as e:
            self.orbit_note.content = f"**invalid:** {e}"
            return
        self.orbit_note.content = (f"i = **{math.degrees(inc):.1f} deg** ({mi.orbit_pass}): launch azimuth "
                                   f"**{math.degrees(az):.2f} deg** from north (relative to the ground; inertial "
                                   f"{math.degrees(az_i):.2f}); {reach}")

    def _build_vehicle_choice(self, p: Problem) -> None:
        g = self.gui
        src = Path(p.source).resolve() if p.source else DEFAULT_VEHICLE.resolve()
        name = next((k for k, v in self.vehicles.items() if v == src), next(iter(self.vehicles)))
        self.vehicle = g.add_dropdown("Vehicle file (packaged vehicles)", tuple(self.vehicles), initial_value=name,
                                      hint="loads the file's vehicle, stages, initial and final conditions, constants, constraints, alpha "
                                           "program and data files; weights, networks and options stay")
        self.vehicle_note = g.add_markdown("")
        self.inputs.append(self.vehicle)   # its handler (the app's) reloads values first, then asks to solve

    def _build_presets(self, mode) -> None:
        """Two buttons for a mode's network: its interactive settings, and the vehicle file's own."""
        sec = mode.settings
        fast = ", ".join(f"{k} {v:g}" for k, v in mode.interactive.get(sec, {}).items())
        b1 = self.gui.add_button(f"Interactive network ({fast})", hint=f"[{sec}] sized for interactive solves")
        b2 = self.gui.add_button("Vehicle file's network", hint=f"the [{sec}] values the selected vehicle file gives")
        self.presets += [(b1, mode, "interactive"), (b2, mode, "file")]

    # ------------------------------------------------------------------ change handling
    def on_change(self, cb) -> None:
        """cb(event) after any problem input changes (not while values are set programmatically)."""
        self._change_cbs.append(cb)

    def _changed(self, event) -> None:
        if any(event.target is self.fields[k].handle for k in WEIGHT_KEYS):
            self._note_weights()
        if self._suspended:
            return
        for cb in self._change_cbs:
            cb(event)

    @contextlib.contextmanager
    def suspended(self):
        """Set many values without a change event per value."""
        self._suspended += 1
        try:
            yield
        finally:
            self._suspended -= 1

    def _note_weights(self) -> None:
        try:
            w = Weights.normalised(*(self.fields[k].value for k in WEIGHT_KEYS))
            self.w_note.content = f"normalised: W_t **{w.W_t:.3f}**, W_V **{w.W_V:.3f}**, W_gamma **{w.W_gamma:.3f}**"
        except (ValueError, TypeError) as e:
            self.w_note.content = f"**invalid:** {e}"

    def _note_vehicle(self, prob: Problem) -> None:
        v, mi = prob.vehicle, prob.mission
        self.vehicle_note.content = (
            f"{v.name}: lift-off {v.liftoff_mass:,.0f} kg; {describe_phases(v.phases)}; "
            f"target h_f = {mi.h_f / 1e3:.0f} km, V_f = {mi.v_f:,.1f} m/s")

    # ------------------------------------------------------------------ values <-> Problem
    def vehicle_path(self) -> Path:
        """The selected vehicle file; a name the dropdown does not list (a client that sent one) is a ProblemError."""
        try:
            return self.vehicles[self.vehicle.value]
        except (KeyError, TypeError):
            raise ProblemError("vehicle file", "one of " + ", ".join(map(repr, self.vehicles)), self.vehicle.value) \
                from None

    def base_problem(self) -> Problem:
        """The selected vehicle file's problem (cached)."""
        path = self.vehicle_path()
        if path not in self._vehicle_cache:
            self._vehicle_cache[path] = load_problem(path)
        return self._vehicle_cache[path]

    def file_problem(self) -> Problem:
        """The selected vehicle file's problem as the file gives it (base_problem may carry command-line flags)."""
        return load_problem(self.vehicle_path())

    def problem(self) -> Problem:
        """A validated Problem from the current values; raises solver.ProblemError. A data path must be one the
        dropdowns offer (build_problem checks it against the allowed folders too)."""
        values = {key: f.value for key, f in self.fields.items()}
        return build_problem(values, base=self.base_problem(), relative_to=Path.cwd(), data_dirs=self.data.dirs)

    def set_values(self, values: dict) -> None:
        """Set inputs from {dotted key: value in the field's unit} without a change event per value (values
        are only validated together, in problem())."""
        with self.suspended():
            for key, v in values.items():
                if key in self.fields:
                    self.fields[key].set(v)

    def set_section(self, section: str, si_values: dict) -> None:
        """Set the inputs of one Problem section from SI values (as Problem.replace takes them)."""
        specs = {s.attr: s for s in schema.section_specs(section)}
        self.set_values({specs[k].key: specs[k].from_si(v) for k, v in si_values.items() if k in specs})

    def load_vehicle_values(self, prob: Problem) -> None:
        """Show a newly picked vehicle file's own vehicle, mission, constraints, alpha program and data files;
        the network settings, weights and options stay as they are."""
        self.set_values({k: v for k, v in flat_values(prob).items() if k.split(".")[0] in VEHICLE_TABLES})
        self._note_vehicle(prob)


class FieldInput:
    """The GUI input of one schema field: a slider, number box, dropdown, checkbox or text, plus an
    'auto'/'off' checkbox for an optional field; values in the field's unit. A data file is a dropdown of
    the DataChoices `data`, never free text."""

    def __init__(self, gui, spec: Spec, value, opts: tuple, on_change, *, slider: bool = False,
                 none_value: float | None = None, data: DataChoices | None = None):
        self.spec = spec
        self.data = data if data is not None else DataChoices()
        self.none_value = none_value   #: the number shown while an optional's box is ticked
        unit = f" ({spec.unit})"
        label = f"{spec.label}{unit}" if spec.kind in ("float", "int") else spec.label
        hint = f"[{spec.key}] {spec.help + '. ' if spec.help else ''}{spec.range_text() if not opts else ''}".strip()
        self.none_box = None
        if spec.optional and not spec.zero_is_none:
            self.none_box = gui.add_checkbox(f"{spec.label}: {spec.optional}", value is None, hint=hint)
        if spec.kind == "bool":
            h = gui.add_checkbox(label, bool(value), hint=hint)
        elif spec.kind == "choice":
            h = gui.add_dropdown(label, opts, initial_value=value, hint=hint)
        elif spec.kind == "path":
            h = gui.add_dropdown(label, self.data.labels, initial_value=self.data.label(spec.key, value or ""),
                                 hint=f"[{spec.key}] {spec.help}; {self.data.allowed()} (--data-dir DIR adds a folder)")
        elif spec.kind == "str":
            h = gui.add_text(label, value or "", hint=hint)
        else:
            v = self._start_value(value)
            kw = dict(min=spec.lo, max=spec.hi, step=spec.step or (1 if spec.kind == "int" else None))
            if spec.slider or slider:
                h = gui.add_slider(label, initial_value=v, hint=hint, **kw)
            else:
                h = gui.add_number(label, v, hint=hint, **kw)
        self.handle = h
        self.handles = [x for x in (self.none_box, h) if x is not None]
        if self.none_box is not None and spec.kind in ("float", "int"):
            h.on_update(self._user_set)   # first: the solve the change asks for sees the box unticked
        for x in self.handles:
            x.on_update(on_change)

    def _user_set(self, event) -> None:
        """A number an optional's user moves is meant: untick its 'auto'/'off' box (not for values set from code)."""
        if event.client is not None and self.none_box.value:
            self.none_box.value = False

    def _start_value(self, value) -> float:
        """A number to show: the value, or (an optional's None) the low end of the range. A float also for an
        integer field: viser casts what a client sends to the handle's type, and an int handle would hold 1e300
        as a 301-digit int, which msgpack cannot send on to the other tabs (their connections would fail)."""
        s = self.spec
        if value is None:
            value = self.none_value if self.none_value is not None else 0.0 if s.zero_is_none else (s.lo or 0.0)
        return float(value)

    @property
    def value(self):
        """The value in the field's unit; None where the optional's box is ticked (or a 0 means off)."""
        if self.none_box is not None and self.none_box.value:
            return None
        v = self.handle.value
        if self.spec.kind == "path":
            return self.data.path(self.spec.key, v)
        if self.spec.kind == "int" and math.isfinite(v) and v == int(v):
            return int(v)   # any other number stays as it is, for Spec.check to refuse
        return v

    def set(self, v) -> None:
        if self.none_box is not None:
            self.none_box.value = v is None
            if v is None:
                return
        if self.spec.kind in ("float", "int"):
            self.handle.value = self._start_value(v)
        elif self.spec.kind == "path":
            self.handle.value = self.data.label(self.spec.key, v or "")
        elif self.spec.kind == "str":
            self.handle.value = v or ""
        else:
            self.handle.value = v
