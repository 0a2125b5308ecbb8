"""The Solution every consumer reads, and its files: JSON (summary, trajectory), NPZ (full fields), CSV."""
from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.files import FileError, parse_json, read_text
from ..model.problem import Problem
from ..model.schema import ProblemError
from ..model.trajectory import ROTATING_EXTRA_COLUMNS, ROTATING_EXTRA_UNITS, TRAJECTORY_COLUMNS, UNITS

#: Every column a file may carry (a planar trajectory has the first ones only) and its unit.
FILE_COLUMNS = TRAJECTORY_COLUMNS + ROTATING_EXTRA_COLUMNS
FILE_UNITS = {**UNITS, **ROTATING_EXTRA_UNITS}

STATUSES = ("optimal", "unreachable", "undecided", "tolerance_not_met", "infeasible", "cancelled")
SOLUTION_JSON = "a solution .json file written by Solution.save"
SOLUTION_NPZ = "a solution .npz file written by Solution.save"
#: What reading a document that is not a solution raises: described, never quoted (files.py).
NOT_A_SOLUTION = (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError)


def _not_a_solution(path, expected: str, err: Exception) -> FileError:
    """A FileError for a readable file whose content is not a solution's (what is wrong, not what it holds)."""
    if isinstance(err, FileError):
        return err
    if isinstance(err, ProblemError):
        return FileError(path, expected, f"a problem that is not valid ({err.redacted()})")
    if isinstance(err, KeyError) and err.args and isinstance(err.args[0], str) and err.args[0].isidentifier():
        return FileError(path, expected, f"a document without its {err.args[0]!r} entry")   # one of our keys
    return FileError(path, expected, "a document whose fields are not a solution's")


def write_atomically(path: str | Path, write, fsync: bool = False) -> Path:
    """write(temp path) in the same folder (optionally fsynced), then rename it onto path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        if fsync:
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write(path: str | Path, data: bytes | str) -> Path:
    """Write a file via a temp file in the same folder, then rename it into place."""
    payload = data.encode() if isinstance(data, str) else data
    return write_atomically(path, lambda tmp: Path(tmp).write_bytes(payload))


def jsonable(x, drop: tuple = ()):
    """x as JSON values: arrays as lists, numpy scalars as Python ones, non-finite floats as null; dict keys
    in drop are left out at every depth."""
    if isinstance(x, dict):
        return {str(k): jsonable(v, drop) for k, v in x.items() if k not in drop}
    if isinstance(x, (list, tuple)):
        return [jsonable(v, drop) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist(), drop)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def trajectory_csv(traj: dict) -> str:
    """A trajectory's columns (FILE_COLUMNS order: a rotating one's ground track and ECI state after the planar
    columns; those present) as CSV text, headers with units."""
    buf = io.StringIO()
    w = csv.writer(buf)
    cols = [c for c in FILE_COLUMNS if c in traj]
    w.writerow([f"{c} [{FILE_UNITS[c]}]" for c in cols])
    for row in zip(*(np.asarray(traj[c]) for c in cols)):
        w.writerow([repr(float(x)) for x in row])
    return buf.getvalue()


#: Summary keys of older files, by their current name (the last stage's margin was stage 2's when every vehicle had two).
RENAMED = {"stage2_propellant_left_kg": "propellant_left_kg"}


@dataclass(frozen=True, eq=False)
class Solution:
    """A solve's result. Arrays are per waypoint (trajectory) or per layer and label (fields)."""
    problem: Problem
    status: str
    message: str
    trajectory: dict                         #: TRAJECTORY_COLUMNS -> arrays, SI units (see UNITS)
    summary: dict                            #: scalars: see `summary_rows`
    resim: dict = field(default_factory=dict)  #: divergence summary; resim["flight"] holds the continuous flight
    labels: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))     #: p[j, i]; inf where unreached
    parent: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))  #: (r m, beta rad[, xtrack rad, t s]) per label (ArcModel.position_columns)
    path: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))     #: label index per layer
    #: envelope (solver.network.envelope) of the top layer and, when no label met the tolerances, the
    #: evidence: the envelope at a second grid, the binding limits and what relaxing each does
    verdict: dict = field(default_factory=dict)
    #: while its margin polish is pending (solve(..., polish=False)): the path's label rows ("states") and the
    #: launch azimuth flown (rad, rotating; else None); not written to files
    pending_polish: dict | None = None
    #: a non-optimal solve's next-closest top labels' trajectories (after the reported one, closest first): the
    #: certification's seeds; not written to files
    seeds: tuple = ()

    @property
    def reached(self) -> np.ndarray:
        return np.isfinite(self.labels)

    @property
    def ok(self) -> bool:
        return self.status == "optimal"

    # -------------------------------------------------------------- files
    def to_json_dict(self) -> dict:
        res = {k: v for k, v in self.resim.items() if k != "flight"}
        return jsonable(dict(status=self.status, message=self.message, summary=self.summary, resim=res,
                              trajectory={k: self.trajectory[k] for k in FILE_COLUMNS if k in self.trajectory},
                              units={k: FILE_UNITS[k] for k in FILE_COLUMNS if k in self.trajectory}, path=self.path, problem=self.problem.to_dict(), verdict=self.verdict))

    def to_json(self, path: str | Path) -> Path:
        return atomic_write(path, json.dumps(self.to_json_dict(), indent=1))

    def to_csv(self, path: str | Path) -> Path:
        return atomic_write(path, trajectory_csv(self.trajectory))

    def to_npz(self, path: str | Path) -> Path:
        arrays = {f"traj_{k}": np.asarray(v) for k, v in self.trajectory.items()}
        for k, v in self.resim.get("flight", {}).items():
            arrays[f"resim_{k}"] = np.asarray(v)
        meta = {k: v for k, v in self.to_json_dict().items() if k != "trajectory"}
        buf = io.BytesIO()
        np.savez_compressed(buf, labels=self.labels, parent=self.parent, positions=self.positions, path=self.path,
                            meta=np.array(json.dumps(meta)), **arrays)
        return atomic_write(Path(path), buf.getvalue())

    def save(self, folder: str | Path, stem: str = "solution") -> dict:
        """Write JSON, NPZ and CSV into folder; return their paths."""
        folder = Path(folder)
        return dict(json=self.to_json(folder / f"{stem}.json"), npz=self.to_npz(folder / f"{stem}.npz"),
                    csv=self.to_csv(folder / f"{stem}.csv"))

    @staticmethod
    def _from_meta(meta: dict, trajectory: dict, **arrays) -> "Solution":
        prob = Problem.from_dict(meta["problem"])
        fix = lambda d: {RENAMED.get(k, k): (math.nan if v is None else v) for k, v in d.items()}
        return Solution(problem=prob, status=meta["status"], message=meta["message"], trajectory=trajectory,
                        summary=fix(meta["summary"]), resim=fix(meta.get("resim", {})),
                        verdict=meta.get("verdict") or {}, **arrays)

    @staticmethod
    def load(path: str | Path) -> "Solution":
        """A saved solution, .npz or .json by the file's suffix (from_npz, from_json)."""
        return Solution.from_npz(path) if Path(path).suffix.lower() == ".npz" else Solution.from_json(path)

    @staticmethod
    def from_json(path: str | Path) -> "Solution":
        """A solution from its .json; a file that is not one is a FileError naming the file (and the line of a
        JSON error), never quoting it."""
        d = parse_json(read_text(path, SOLUTION_JSON), path, SOLUTION_JSON)
        try:
            traj = {k: np.array([math.nan if x is None else x for x in v], float) for k, v in d["trajectory"].items()}
            return Solution._from_meta(d, traj, path=np.asarray(d.get("path", []), np.int64))
        except NOT_A_SOLUTION as e:
            raise _not_a_solution(path, SOLUTION_JSON, e) from None

    @staticmethod
    def from_npz(path: str | Path) -> "Solution":
        """A solution from its .npz (no pickles are loaded); a file that is not one is a FileError."""
        try:
            z = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise FileError(path, SOLUTION_NPZ, "no such file") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            raise FileError(path, SOLUTION_NPZ, "a file that is not a NumPy .npz archive") from None
        if not isinstance(z, np.lib.npyio.NpzFile):   # a bare .npy array
            raise FileError(path, SOLUTION_NPZ, "a single array, not an .npz archive")
        try:
            with z:
                meta = parse_json(str(z["meta"]), f"{path} (its meta array)", "the solution's JSON summary")
                traj = {k[5:]: z[k] for k in z.files if k.startswith("traj_")}
                flight = {k[6:]: z[k] for k in z.files if k.startswith("resim_")}
                sol = Solution._from_meta(meta, traj, labels=z["labels"], parent=z["parent"],
                                          positions=z["positions"], path=z["path"])
        except (*NOT_A_SOLUTION, OSError, EOFError, zipfile.BadZipFile) as e:
            raise _not_a_solution(path, SOLUTION_NPZ, e) from None
        if flight:
            sol.resim["flight"] = flight
        return sol


def _propellant_label(problem) -> str:
    """"propellant left" with the stage it is in: the last, by number and name."""
    st = problem.vehicle.stages
    return f"propellant left (stage {len(st)}, {st[-1].name})"


def _polish_row(s: dict) -> list[tuple[str, str]]:
    """The margin polish's row: pending, what it gained, or nothing (no row when it is off)."""
    info = s.get("polish") or {}
    if s.get("polished"):
        return [("margin polish", f"+{info.get('gain_kg', math.nan):.1f} kg ({info.get('path_flights', 0)} path flights)")]
    if info.get("status"):
        return [("margin polish", str(info["status"]))]
    return []


def _certificate_rows(s: dict) -> list[tuple[str, str]]:
    """The certification's rows (solver.certify): whether the answer is certified, the collocation's margin and
    status, and the network's share of it; none when it was not asked for."""
    c = s.get("certificate")
    if not c:
        return []
    col, share = c.get("collocation_margin_kg"), c.get("network_share")
    status = c.get("status", "")
    if status == "pending":
        return [("certified", "pending (collocation from the network's path)")]
    if status == "not run":
        return [("certified", f"not run: {c.get('reason', '')}")]
    rows = [("certified", {"certified": "yes: the collocation from the network's path confirms it",
                           "improved": "yes: the collocation's flight, better than the network's",
                           "found": "yes: the collocation's flight (the network found none)"}.get(
        status, f"no ({status})")),
        ("answer from", str(s.get("source", "network")))]
    if col is not None:
        rows.append(("collocation margin", f"{col:.1f} kg ({c.get('collocation_status', '')})"
                     + (f"; the network's {100 * share:.1f} % of it" if share is not None else "")))
    elif c.get("collocation_status"):
        rows.append(("collocation", str(c["collocation_status"])))
    return rows


def _target_text(s: dict, target: str, error: str, fmt: str, err_fmt: str) -> str:
    """' (target X, error Y)' of a summary's element when it has a target (the energy network's), else ''."""
    t, e = s.get(target), s.get(error)
    if t is None or e is None or not math.isfinite(t) or not math.isfinite(e):
        return " (free)" if target in s else ""
    return f" (target {format(t, fmt)}, error {format(e, err_fmt)})"


def summary_rows(sol: Solution) -> list[tuple[str, str]]:
    """(label, value with units) rows for tables in the CLI and the GUI."""
    s, r = sol.summary, sol.resim

    def f(v, fmt):
        return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)
    # A rotating-Earth solve: the orbit plane, the node, the inertial / relative speeds (V and gamma below are
    # inertial) and the orbit reached.
    trim = s.get("azimuth_trim_deg")
    orbit = [] if "final_inclination_deg" not in s else [
        ("launch azimuth", f(s.get("launch_azimuth_deg"), ".2f") + " deg from north (relative to the ground; inertial "
         + f(s.get("inertial_azimuth_deg"), ".2f") + (f"; trimmed {trim:+.3f}" if trim else "") + ")"),
        ("inclination", f(s.get("final_inclination_deg"), ".3f") + " deg (target " + f(s.get("target_inclination_deg"), ".2f")
         + ", error " + f(s.get("inclination_error_deg"), "+.4f") + ")"),
        ("orbit node (RAAN)", f(s.get("final_raan_deg"), ".2f") + " deg east of longitude 0 at lift-off"
         + _target_text(s, "target_raan_deg", "raan_error_deg", ".2f", "+.4f")),
        ("final V inertial / relative", f(s.get("final_V_inertial_m_s"), ".1f") + " / " + f(s.get("final_V_relative_m_s"), ".1f")
         + " m/s"),
        ("perigee / apogee", f(s.get("perigee_altitude_m", math.nan) / 1e3, ".1f") + " / "
         + f(s.get("apogee_altitude_m", math.nan) / 1e3, ".1f") + " km"),
    ]
    # An insertion anywhere on the orbit (the energy-layered network): the orbit's shape against the target's in
    # place of the speed and flight-path angle errors at an insertion altitude.
    terminal = [
        ("V error (V - V_f)", f(s.get("dV_m_s"), ".1f") + " m/s (" + f(100 * s.get("dV_rel", math.nan), ".3f") + " %)"),
        ("gamma error", f(s.get("dgamma_deg"), ".3f") + " deg"),
    ] if "eccentricity_error" not in s else [
        ("semi-major axis", f(s.get("final_semi_major_axis_m", math.nan) / 1e3, ".3f") + " km (target "
         + f(s.get("target_semi_major_axis_m", math.nan) / 1e3, ".3f") + ", error "
         + f(s.get("semi_major_axis_error_m"), "+.3f") + " m)"),
        ("eccentricity", f(s.get("final_eccentricity"), ".6f") + " (target " + f(s.get("target_eccentricity"), ".6f")
         + ", error " + f(s.get("eccentricity_error"), "+.2e") + ")"),
        ("argument of perigee", f(s.get("final_argument_of_perigee_deg"), ".4f") + " deg"
         + _target_text(s, "target_argument_of_perigee_deg", "argument_of_perigee_error_deg", ".2f", "+.5f")),
        ("insertion V / gamma", f(s.get("final_V_m_s"), ".1f") + " m/s / " + f(s.get("final_gamma_deg"), ".3f")
         + " deg (inertial)"),
    ]
    resim_end = [] if "final_dr_m" not in r else [
        ("re-sim final |dr| / |dv|", f(r.get("final_dr_m"), ".3f") + " m / " + f(r.get("final_dv_m_s"), ".4f")
         + " m/s")]
    return [
        ("status", sol.status),
        ("mode", str(s.get("mode", "")) + (f" ({s['network']})" if s.get("network") else "")),
        *orbit,
        ("flight time", f(s.get("flight_time_s"), ".2f") + " s"),
        ("final altitude", f(s.get("final_altitude_m", math.nan) / 1e3, ".3f") + " km"),
        ("final mass", f(s.get("final_mass_kg"), ".1f") + " kg"),
        (_propellant_label(sol.problem), f(s.get("propellant_left_kg"), ".1f") + " kg"),
        *_polish_row(s),
        *_certificate_rows(s),
        *terminal,
        ("max q", f(s.get("max_q_pa", math.nan) / 1e3, ".2f") + " kPa"),
        ("max |q alpha|", f(s.get("max_q_alpha", math.nan), ".0f") + " Pa rad (limit "
         + f(sol.problem.constraints.q_alpha_max, ".0f") + ")"),
        ("max |d theta/dt|", f(s.get("max_pitch_rate_deg_s"), ".3f") + " deg/s (limit "
         + ("off" if sol.problem.constraints.pitch_rate_max is None
            else f(math.degrees(sol.problem.constraints.pitch_rate_max), ".2f")) + ")"),
        ("re-sim final dV", f(r.get("final_dV_m_s"), ".2f") + " m/s (" + f(100 * r.get("final_dV_rel", math.nan), ".3f")
         + " %)"),
        ("re-sim final dh / dgamma", f(r.get("final_dh_m", math.nan) / 1e3, ".3f") + " km / "
         + f(r.get("final_dgamma_deg"), ".3f") + " deg"),
        ("re-sim max dh / dV", f(r.get("max_dh_m", math.nan) / 1e3, ".3f") + " km / " + f(r.get("max_dV_m_s"), ".1f")
         + " m/s"),
        *resim_end,
        ("solve time", f(s.get("solve_time_s"), ".3f") + " s"),
        ("arcs evaluated", f(s.get("arcs_evaluated"), ",d")),
        ("arcs per second", f(s.get("arcs_per_s", math.nan) / 1e6, ".1f") + " M/s"),
        ("labels reached", f(s.get("labels_reached"), ",d")),
    ]
