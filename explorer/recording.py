"""Rerun recordings of a solve: a streaming `SolveRecorder` (the CLI) and `record_solution` (the explorer).

Everything goes through one explicit `rr.RecordingStream`; the global stream is never used.

Scene units: kilometres, Earth-centred, Earth-fixed axes at launch (x to longitude 0 on the equator,
z to the north pole; right-handed, Z up). The flight plane is set by the launch site (latitude,
longitude) and the launch azimuth: a point (r, beta) is at r * (cos(beta) u_site + sin(beta) u_downrange).
Nothing is exaggerated: the 250 km ascent is a thin ribbon over a 6378 km Earth, so the default camera
looks at the flight plane face-on.

Entities (see docs/RECORDINGS.md):
  static           world/earth, world/grid/nodes (a fixed-node mode: paper) or world/grid/layers (others),
                   world/target_orbit, world/launch_site, world/trajectory, world/resim_flight,
                   problem, summary (markdown), summary/values (AnyValues), series styles
  layer            world/labels (each layer's labels coloured by p), sweep/reached, sweep/best_p
  flight_time      world/vehicle, flight/* (h_km, V_m_s, gamma_deg, m_kg, alpha_deg, q_kPa,
                   q_alpha_Pa_rad, q_alpha_limit, mach, thrust_kN, drag_kN, theta_deg, theta_dot_deg_s,
                   pitch_rate_limit), resim/* (re-flight)
The final trajectory's waypoint where it crosses layer j (world/vehicle, flight/*) is also logged at
layer = j, so the plots are not empty on that timeline.

A rotating-Earth problem (model.dynamics = "rotating") is recorded in ECI (the Earth-fixed axes at lift-off,
as above): world/trajectory, world/vehicle and world/resim_flight from the flight's x, y, z (or t, lat, lon);
world/labels from the labels' (r, beta, out-of-plane angle, t) in the network's Earth-fixed launch plane turned
by omega_E (t - t_lift) (record_solution: from Solution.positions' (r, beta, xtrack, t); a file saved without
the last two gives each label the path's time at its radius); world/ground_track (static) the flight's lat/lon on the globe; world/target_orbit the circle at
h_f with the target inclination through the flight's final node.
"""
from __future__ import annotations

import ipaddress
import math
import re
import socket
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from solver import Problem, Solution, mode_of, summary_rows
from solver.network.layout import S_BETA, S_R, S_T, S_XTRACK
from solver.network.modes.polish import POLISH_ALTITUDE_TOL_M

from .panels import attitude, diagnosis_text, envelope_text
from .scene import (EARTH_TEXTURE, VIRIDIS_STOPS, Plane, RotatingFrame, eci_flight_xyz, flight_raan, is_eci_flight,
                    orbit_normal, path_time, ring)

APPLICATION_ID = "ascent_network"
KM = 1e3                          #: m per scene unit
DEFAULT_MAX_POINTS = 4000         #: labels (and grid nodes) logged per layer; more are decimated evenly
DEFAULT_CONNECT = "rerun+http://127.0.0.1:9876/proxy"   #: rerun 0.41's own default for connect_grpc
CONNECT_FLUSH_TIMEOUT_S = 30.0    #: wait at most this long for a viewer to take the stream

# (entity, trajectory column, scale from SI, label with units)
FLIGHT_SERIES = (
    ("h_km", "h", 1e-3, "altitude h (km)"),
    ("V_m_s", "V", 1.0, "speed V (m/s)"),
    ("gamma_deg", "gamma", 180 / math.pi, "flight-path angle gamma (deg)"),
    ("m_kg", "m", 1.0, "mass m (kg)"),
    ("alpha_deg", "alpha", 180 / math.pi, "angle of attack alpha (deg)"),
    ("q_kPa", "q", 1e-3, "dynamic pressure q (kPa)"),
    ("q_alpha_Pa_rad", "q_alpha", 1.0, "q*alpha (Pa rad)"),
    ("mach", "mach", 1.0, "Mach"),
    ("thrust_kN", "thrust", 1e-3, "thrust (kN)"),
    ("drag_kN", "drag", 1e-3, "drag (kN)"),
    ("theta_deg", "theta", 180 / math.pi, "pitch attitude theta (deg)"),
    ("theta_dot_deg_s", "theta_dot", 180 / math.pi, "pitch rate d theta/dt (deg/s)"),
)
RESIM_SERIES = (("h_km", "h", 1e-3), ("V_m_s", "V", 1.0), ("gamma_deg", "gamma", 180 / math.pi),
                ("m_kg", "m", 1.0), ("alpha_deg", "alpha", 180 / math.pi), ("theta_deg", "theta", 180 / math.pi))

NETWORK_COLOUR = (31, 119, 180)
RESIM_COLOUR = (255, 127, 14, 170)   # drawn thin and see-through: the network line shows where they agree
LIMIT_COLOUR = (214, 39, 40)


def check_viewer_address(url: str, *, allow_remote: bool = False, timeout_s: float = 2.0) -> tuple[str, int]:
    """Check a viewer's gRPC address (rerun+http://HOST:PORT/proxy): loopback host, and something listening.

    Raises ConnectionError (the CLI reports it as one line) for a malformed or, without allow_remote,
    non-loopback address, and when nothing accepts a TCP connection there. Returns (host, port).
    """
    parts = urlsplit(url)
    if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or parts.path.rstrip("/") != "/proxy" \
            or not parts.hostname:
        raise ConnectionError(f"a viewer address looks like {DEFAULT_CONNECT}, got {url!r}")
    host = parts.hostname
    port = parts.port or (80 if parts.scheme == "rerun+http" else 443)
    if not allow_remote:
        try:
            loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise ConnectionError(f"refusing to send the recording off this machine: {host!r} is not a loopback "
                                  "address (use 127.0.0.1, ::1 or localhost)")
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as e:
        raise ConnectionError(f"no Rerun viewer is listening at {url} ({e.strerror or e}); start one with "
                              f"`rerun` (it listens on port 9876), or write a file with --rrd FILE") from None
    return host, port


# ------------------------------------------------------------------ geometry (pure numpy)
def flight_plane(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (u_site, u_downrange) of the flight plane, Earth-centred Earth-fixed axes (rotating: the
    network's launch plane, at the launch azimuth the inclination gives)."""
    frame = RotatingFrame.from_problem(problem)
    plane = frame.plane if frame is not None else Plane.from_mission(problem.mission)
    return plane.site, plane.down


def flight_points(problem: Problem, tr: dict) -> np.ndarray:
    """(N, 3) scene positions (km) of a trajectory or re-flight: ECI for a rotating-model one, else in the plane."""
    mi = problem.mission
    if is_eci_flight(tr):
        return (eci_flight_xyz(tr, mi.R0, mi.omega_e, mi.t0) / KM).astype(np.float32)
    return plane_points(problem, mi.R0 + np.asarray(tr["h"], float), tr["beta"])


def target_orbit_points(problem: Problem, tr: dict | None = None, summary: dict | None = None) -> np.ndarray:
    """(721, 3) scene positions (km) of the target orbit: in the flight plane, or (rotating) at the target
    inclination through the flight's final node (before a flight: the node the launch geometry predicts)."""
    mi = problem.mission
    frame = RotatingFrame.from_problem(problem)
    if frame is None:
        circle = np.linspace(0, 2 * math.pi, 721)
        return plane_points(problem, np.full_like(circle, mi.R0 + mi.h_f), circle)
    raan = flight_raan(tr, summary) if tr is not None else None
    normal = frame.predicted_normal if raan is None else orbit_normal(frame.inclination, raan)
    return (ring(normal, mi.R0 + problem.target_altitude, 721) / KM).astype(np.float32)


def plane_points(problem: Problem, r, beta) -> np.ndarray:
    """(N, 3) scene positions (km) of flight-plane points at radius r (m) and range angle beta (rad)."""
    u_site, u_dr = flight_plane(problem)
    r = np.asarray(r, float).reshape(-1, 1) / KM
    beta = np.asarray(beta, float).reshape(-1, 1)
    return (r * (np.cos(beta) * u_site + np.sin(beta) * u_dr)).astype(np.float32)


LAYER_REACHED_TOL_M = POLISH_ALTITUDE_TOL_M   #: m, a waypoint this close below a layer has reached it
LAYER_ARC_SPAN_RAD = 0.7        # rad (40 deg), the layers drawn for a mode whose labels land anywhere


def layer_crossings(r: np.ndarray, radii: np.ndarray, n_path: int) -> tuple[np.ndarray, np.ndarray]:
    """(layer j, waypoint k) pairs: the first waypoint at or above each layer the trajectory reaches, to
    LAYER_REACHED_TOL_M (a polished ascent ends that close to the top layer, not always above it).

    With one waypoint per layer on the path (a fixed-node mode), waypoint j is layer j.
    """
    r = np.asarray(r, float)
    if r.size == n_path:
        return np.arange(r.size), np.arange(r.size)
    k = np.searchsorted(np.maximum.accumulate(r), np.asarray(radii, float) - LAYER_REACHED_TOL_M)
    j = np.flatnonzero(k < r.size)
    return j, k[j]


def uv_sphere(radius: float, n_lat: int = 64, n_lon: int = 128):
    """Positions, normals, texcoords and triangles of a sphere for an equirectangular texture.

    Texcoord (0, 0) is the image's top-left (north pole, longitude -180 deg); the seam column is
    duplicated so the texture wraps without a smear.
    """
    lat = np.linspace(math.pi / 2, -math.pi / 2, n_lat + 1)
    lon = np.linspace(-math.pi, math.pi, n_lon + 1)
    LA, LO = np.meshgrid(lat, lon, indexing="ij")
    normals = np.stack([np.cos(LA) * np.cos(LO), np.cos(LA) * np.sin(LO), np.sin(LA)], -1).reshape(-1, 3)
    uv = np.stack([(LO + math.pi) / (2 * math.pi), (math.pi / 2 - LA) / math.pi], -1).reshape(-1, 2)
    idx = np.arange((n_lat + 1) * (n_lon + 1)).reshape(n_lat + 1, n_lon + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, c, d], -1), np.stack([a, d, b], -1)])   # counter-clockwise from outside
    return ((radius * normals).astype(np.float32), normals.astype(np.float32), uv.astype(np.float32),
            tris.astype(np.uint32))


def colormap(p: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 viridis colours for values p, scaled to their own finite min..max (all-equal: the middle)."""
    p = np.asarray(p, float)
    out = np.zeros((p.size, 3), np.uint8)
    fin = np.isfinite(p)
    if not fin.any():
        return out
    lo, hi = float(p[fin].min()), float(p[fin].max())
    s = np.where(fin, (p - lo) / (hi - lo) if hi > lo else 0.5, 0.0)
    x = np.clip(s, 0, 1) * (len(VIRIDIS_STOPS) - 1)
    i = np.minimum(x.astype(int), len(VIRIDIS_STOPS) - 2)
    f = (x - i)[:, None]
    out[:] = np.round(VIRIDIS_STOPS[i] * (1 - f) + VIRIDIS_STOPS[i + 1] * f).astype(np.uint8)
    return out


def decimate(count: int, max_points: int | None) -> np.ndarray:
    """Indices of at most max_points of range(count), evenly spread and always keeping the first and last."""
    if max_points is None or max_points <= 0 or count <= max_points:
        return np.arange(count)
    if max_points == 1:
        return np.array([count - 1])
    return np.unique(np.round(np.linspace(0, count - 1, max_points)).astype(np.int64))


# ------------------------------------------------------------------ text
def _fmt(v) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.6g}"
    if isinstance(v, (list, tuple)) and len(v) > 8:
        return f"[{len(v)} values]"
    return str(v)


def network_name(problem: Problem) -> str:
    """The mode and its network size, e.g. 'paper mode, m 4000 x n 200, K 300'."""
    return mode_of(problem).describe(problem)


def problem_markdown(problem: Problem) -> str:
    """The problem as markdown tables, one per section (SI units, radians; long tables summarised)."""
    d = problem.to_dict()
    lines = ["# Problem", "", f"Source: `{d.get('source') or 'built in'}`. SI units, angles in radians.", ""]
    for sec, val in d.items():
        if not isinstance(val, dict):
            continue
        lines += [f"## {sec}", "", "| field | value |", "|---|---|"]
        for k, v in val.items():
            if isinstance(v, list) and v and isinstance(v[0], dict):
                for i, item in enumerate(v):
                    lines.append(f"| {k}[{i}] | " + ", ".join(f"{a}={_fmt(b)}" for a, b in item.items()) + " |")
            else:
                lines.append(f"| {k} | {_fmt(v)} |")
        lines.append("")
    return "\n".join(lines)


def summary_markdown(sol: Solution) -> str:
    lines = ["# Solve summary", "", f"**{sol.status}**: {sol.message}", "", "| quantity | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in summary_rows(sol)]
    cnt = sol.summary.get("counters") or {}
    if cnt:
        lines += ["", "## Arc counters", "", "| counter | arcs |", "|---|---|"]
        lines += [f"| {k} | {int(v):,} |" for k, v in cnt.items()]
    verdict = sol.verdict if isinstance(getattr(sol, "verdict", None), dict) else {}
    if verdict:
        env = verdict.get("envelope") if isinstance(verdict.get("envelope"), dict) else None
        lines += ["", "## Verdict", "", f"Reachable envelope: {envelope_text(env)}."]
        diag = diagnosis_text(verdict.get("diagnosis"))
        if diag:
            lines += ["", f"Diagnosis: {diag}"]
    lines += ["", f"Network: {network_name(sol.problem)}. "
              "Scene in km, Earth-centred; `layer` replays the sweep, `flight_time` flies the result."]
    return "\n".join(lines)


def _summary_values(sol: Solution) -> dict:
    vals = {"status": sol.status, "message": sol.message}
    for src, prefix in ((sol.summary, ""), (sol.resim, "resim_")):
        for k, v in src.items():
            if isinstance(v, dict):
                for k2, v2 in v.items():
                    if isinstance(v2, (int, float, np.integer, np.floating)) and not isinstance(v2, bool):
                        vals[f"{prefix}{k}_{k2}"] = float(v2)
            elif isinstance(v, (bool, np.bool_)):
                vals[prefix + k] = bool(v)
            elif isinstance(v, (int, float, np.integer, np.floating)):
                vals[prefix + k] = float(v)
            elif isinstance(v, str):
                vals[prefix + k] = v
    return {re.sub(r"[^A-Za-z0-9_]", "_", k): v for k, v in vals.items()}


# ------------------------------------------------------------------ blueprint
def default_blueprint(problem: Problem, timeline: str = "flight_time",
                      beta_range: tuple[float, float] | None = None) -> rrb.Blueprint:
    """3D view of the flight plane, Figures 2-6 (h, V, m, alpha, q*alpha vs t), the pitch attitude and its
    rate (with the limit), and the summary text.

    The 3D camera looks at the flight plane face-on, framing beta_range (rad; default: the grid's range).
    The time panel opens on `timeline`, following (the cursor at the end: the whole sweep, the whole flight).
    """
    u_site, u_dr = flight_plane(problem)
    mi = problem.mission
    b0, b1 = beta_range if beta_range is not None else (mi.beta0, mi.beta0 + problem.grid.beta_max)
    bmid, bspan = (b0 + b1) / 2, max(abs(b1 - b0), 0.02)
    mid_dir = math.cos(bmid) * u_site + math.sin(bmid) * u_dr
    target = mid_dir * (mi.R0 + problem.target_altitude / 2) / KM
    normal = np.cross(u_site, u_dr)
    span = max(mi.R0 * bspan, 2 * problem.target_altitude) / KM
    look = normal + 0.2 * mid_dir
    eye = target + 1.3 * span * look / np.linalg.norm(look)
    sweep_range = rrb.VisibleTimeRange("layer", start=rrb.TimeRangeBoundary.infinite(),
                                       end=rrb.TimeRangeBoundary.cursor_relative())
    scene = rrb.Spatial3DView(
        name="Flight plane (km, Earth-centred)", origin="/world",
        eye_controls=rrb.EyeControls3D(position=eye.tolist(), look_target=target.tolist(), eye_up=mid_dir.tolist()),
        line_grid=rrb.LineGrid3D(visible=False), time_ranges=[sweep_range])

    whole = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())

    def plot(name, *entities):
        return rrb.TimeSeriesView(name=name, origin="/", contents=[f"+ /{e}" for e in entities],
                                  axis_x=rrb.TimeAxis(view_range=whole))
    figures = rrb.Grid(
        plot("Fig 2: altitude h (km)", "flight/h_km", "resim/h_km"),
        plot("Fig 3: speed V (m/s)", "flight/V_m_s", "resim/V_m_s"),
        plot("Fig 4: mass m (kg)", "flight/m_kg", "resim/m_kg"),
        plot("Fig 5: angle of attack alpha (deg)", "flight/alpha_deg", "resim/alpha_deg"),
        plot("Fig 6: q*alpha (Pa rad)", "flight/q_alpha_Pa_rad", "flight/q_alpha_limit"),
        rrb.Tabs(
            plot("gamma (deg)", "flight/gamma_deg", "resim/gamma_deg"),
            plot("q (kPa)", "flight/q_kPa"),
            plot("Mach", "flight/mach"),
            plot("thrust and drag (kN)", "flight/thrust_kN", "flight/drag_kN"),
            plot("sweep: labels reached, best p", "sweep/reached", "sweep/best_p"),
            name="more"),
        plot("pitch attitude theta (deg)", "flight/theta_deg", "resim/theta_deg"),
        plot("pitch rate d theta/dt (deg/s)", "flight/theta_dot_deg_s", "flight/pitch_rate_limit"),
        grid_columns=2, name="Figures 2-6")
    text = rrb.Tabs(rrb.TextDocumentView(name="Summary", origin="/summary", contents="/summary"),
                    rrb.TextDocumentView(name="Problem", origin="/problem"), name="text")
    layout = rrb.Horizontal(rrb.Vertical(scene, text, row_shares=[3, 1]), figures, column_shares=[3, 2])
    return rrb.Blueprint(layout, rrb.TimePanel(state="collapsed", timeline=timeline),
                         rrb.SelectionPanel(state="collapsed"), rrb.BlueprintPanel(state="collapsed"),
                         collapse_panels=False)


# ------------------------------------------------------------------ the recorder
class SolveRecorder:
    """Streams a solve into a Rerun recording: the static scene now, each layer as it lands, the result at the end.

    path: write an .rrd file; connect: a running viewer's gRPC address (e.g. rerun+http://127.0.0.1:9876/proxy,
    loopback only unless allow_remote); pass either or both. With connect, a viewer that is not listening
    raises ConnectionError here, before the solve. max_points: labels and grid nodes logged per layer
    (None or 0: all). timeline: the one the viewer opens on ("flight_time" or "layer"). For the explorer's
    button see `record_solution`.
    """

    def __init__(self, problem: Problem, path: str | Path | None = None, connect: str | None = None, *,
                 max_points: int | None = DEFAULT_MAX_POINTS, application_id: str = APPLICATION_ID,
                 recording_id: str | None = None, allow_remote: bool = False, timeline: str = "flight_time"):
        if path is None and connect is None:
            raise ValueError("SolveRecorder: give path= (an .rrd file), connect= (a viewer address) or both")
        self.problem = problem
        self.max_points = max_points
        self.timeline = timeline
        self.path = Path(path) if path is not None else None
        self.connect = connect
        self.layers_logged: list[int] = []
        self._finished = False
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        # only the two timelines of the design; every temporal row is sent with explicit time columns
        self.rec.set_log_tick_enabled(False)
        self.rec.set_log_time_enabled(False)
        sinks = []
        if connect is not None:
            check_viewer_address(connect, allow_remote=allow_remote)
            sinks.append(rr.GrpcSink(connect))
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(self.path))
        self.rec.set_sinks(*sinks, default_blueprint=default_blueprint(problem, timeline))
        self.rec.send_recording_name(network_name(problem))
        self._log_static_scene()

    # -- static
    def _log_static_scene(self) -> None:
        rec, prob = self.rec, self.problem
        mi = prob.mission
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        from PIL import Image
        with Image.open(EARTH_TEXTURE) as im:
            tex = np.asarray(im.convert("RGB"))
        pos, nrm, uv, tris = uv_sphere(mi.R0 / KM)
        rec.log("world/earth", rr.Mesh3D(vertex_positions=pos, vertex_normals=nrm, vertex_texcoords=uv,
                                         triangle_indices=tris, albedo_texture=tex), static=True)
        mode = mode_of(prob)
        radii = mode.layer_radii(prob)
        nodes = mode.grid_nodes(prob)
        if nodes is not None:
            betas = nodes[decimate(len(nodes), self.max_points)]
            R, B = np.meshgrid(radii, betas, indexing="ij")
            rec.log("world/grid/nodes", rr.Points3D(plane_points(prob, R.ravel(), B.ravel()),
                                                    radii=rr.Radius.ui_points(1.0), colors=(150, 150, 150, 90)),
                    static=True)
        else:   # labels land anywhere on a layer: show the layers as arcs
            b = np.linspace(mi.beta0, mi.beta0 + (mode.range_extent(prob) or LAYER_ARC_SPAN_RAD), 181)
            strips = [plane_points(prob, np.full_like(b, r), b) for r in radii]
            rec.log("world/grid/layers", rr.LineStrips3D(strips, colors=(150, 150, 150, 40),
                                                          radii=rr.Radius.ui_points(0.3)), static=True)
        self._log_target_orbit()
        frame = RotatingFrame.from_problem(prob)
        az = frame.azimuth if frame is not None else mi.azimuth
        site = plane_points(prob, [mi.R0 + mi.h0], [mi.beta0])
        rec.log("world/launch_site", rr.Points3D(site, colors=(255, 60, 60), radii=rr.Radius.ui_points(6.0),
                                                 labels=[f"launch site {math.degrees(mi.latitude):.2f} N "
                                                         f"{math.degrees(mi.longitude):.2f} E, az "
                                                         f"{math.degrees(az):.1f} deg"]), static=True)
        rec.log("problem", rr.TextDocument(problem_markdown(prob), media_type=rr.MediaType.MARKDOWN), static=True)
        for ent, _, _, label in FLIGHT_SERIES:
            colour = LIMIT_COLOUR if ent == "drag_kN" else NETWORK_COLOUR   # drag shares a plot with thrust
            rec.log(f"flight/{ent}", rr.SeriesLines(colors=colour, names=f"network: {label}", widths=2.5),
                    static=True)
        rec.log("flight/q_alpha_limit", rr.SeriesLines(colors=[LIMIT_COLOUR, LIMIT_COLOUR], widths=[1, 1],
                                                       names=["+|q*alpha| limit", "-|q*alpha| limit"]), static=True)
        if prob.constraints.pitch_rate_max is not None:
            rec.log("flight/pitch_rate_limit", rr.SeriesLines(colors=[LIMIT_COLOUR, LIMIT_COLOUR], widths=[1, 1],
                                                              names=["+|d theta/dt| limit", "-|d theta/dt| limit"]),
                    static=True)
        for ent, col, _ in RESIM_SERIES:
            rec.log(f"resim/{ent}", rr.SeriesLines(colors=RESIM_COLOUR, names=f"re-flight: {col}", widths=1),
                    static=True)
        rec.log("world/labels", rr.Points3D.from_fields(radii=rr.Radius.ui_points(2.0)), static=True)
        rec.log("sweep/reached", rr.SeriesLines(colors=NETWORK_COLOUR, names="labels reached"), static=True)
        rec.log("sweep/best_p", rr.SeriesLines(colors=RESIM_COLOUR, names="best label p"), static=True)
        rec.log("summary", rr.TextDocument("# Solving...\n\nThe summary appears when the solve ends.",
                                           media_type=rr.MediaType.MARKDOWN), static=True)

    def _log_target_orbit(self, tr: dict | None = None, summary: dict | None = None) -> None:
        mi = self.problem.mission
        text = f"target orbit {mi.h_f / 1e3:.0f} km"
        frame = RotatingFrame.from_problem(self.problem)
        if frame is not None:
            text += f", i = {math.degrees(frame.inclination):.1f} deg"
        self.rec.log("world/target_orbit", rr.LineStrips3D([target_orbit_points(self.problem, tr, summary)],
                                                           colors=(255, 215, 0), radii=rr.Radius.ui_points(1.5),
                                                           labels=[text]), static=True)

    # -- per layer
    def on_layer(self, j: int, p: np.ndarray, reached: np.ndarray, state: np.ndarray) -> None:
        """Log layer j's reached labels (positions from state[:, S_R], state[:, S_BETA]; rotating: also
        S_XTRACK and S_T, in ECI), coloured by p."""
        p = np.asarray(p, float)
        ok = np.flatnonzero(np.asarray(reached, bool) & np.isfinite(p))
        best = float(np.min(p[ok])) if ok.size else math.nan
        ok = ok[decimate(ok.size, self.max_points)]
        frame = RotatingFrame.from_problem(self.problem)
        if not ok.size:
            pos = np.zeros((0, 3), np.float32)
        elif frame is not None:
            pos = frame.labels_xyz(state[ok, S_R], state[ok, S_BETA], state[ok, S_XTRACK], state[ok, S_T]) / KM
        else:
            pos = plane_points(self.problem, state[ok, S_R], state[ok, S_BETA])
        self._send_layer(int(j), pos, colormap(p[ok]), int(np.count_nonzero(reached)), best)

    def _send_layer(self, j: int, pos: np.ndarray, colours: np.ndarray, n_reached: int, best: float) -> None:
        t = rr.TimeColumn("layer", sequence=[j])
        self.rec.send_columns("world/labels", indexes=[t],
                              columns=rr.Points3D.columns(positions=pos, colors=colours).partition([len(pos)]))
        self.rec.send_columns("sweep/reached", indexes=[t], columns=rr.Scalars.columns(scalars=[float(n_reached)]))
        if math.isfinite(best):
            self.rec.send_columns("sweep/best_p", indexes=[t], columns=rr.Scalars.columns(scalars=[best]))
        self.layers_logged.append(j)

    # -- result
    def log_solution(self, sol: Solution) -> None:
        """The final trajectory (static line, and per waypoint on flight_time), its re-flight, and the summary."""
        rec, prob, tr = self.rec, self.problem, sol.trajectory
        t = np.asarray(tr.get("t", []), float)
        if t.size and ("theta" not in tr or "theta_dot" not in tr) and "gamma" in tr and "alpha" in tr:
            tr = dict(tr)   # a trajectory from an older file: the attitude from gamma + alpha
            tr["theta"], tr["theta_dot"] = attitude(tr)
        if t.size:
            pts = flight_points(prob, tr)
            if is_eci_flight(tr) and "lat" in tr and "lon" in tr:
                frame = RotatingFrame.from_problem(prob)
                if frame is not None:
                    rec.log("world/ground_track", rr.LineStrips3D(
                        [frame.ground_xyz(tr["lat"], tr["lon"]) / KM], colors=(255, 200, 0),
                        radii=rr.Radius.ui_points(2.0), labels=["ground track"]), static=True)
                    self._log_target_orbit(tr, sol.summary)
            rec.log("world/trajectory", rr.LineStrips3D([pts], colors=NETWORK_COLOUR, radii=rr.Radius.ui_points(2.5),
                                                        labels=["network trajectory"]), static=True)
            r = prob.mission.R0 + np.asarray(tr["h"], float)
            layer_j, wp_k = layer_crossings(r, mode_of(prob).layer_radii(prob), len(sol.path))
            # every waypoint on flight_time; the waypoint where the path crosses layer j also at layer = j
            for idx, k in (([rr.TimeColumn("flight_time", duration=t)], slice(None)),
                           ([rr.TimeColumn("layer", sequence=layer_j)], wp_k)):
                nk = len(t[k])
                if not nk:
                    continue
                rec.send_columns("world/vehicle", indexes=idx, columns=rr.Points3D.columns(
                    positions=pts[k], colors=np.tile(np.array([[255, 255, 255]], np.uint8), (nk, 1)),
                    radii=np.full(nk, rr.Radius.ui_points(7.0), np.float32)))
                for ent, col, scale, _ in FLIGHT_SERIES:
                    if col in tr:
                        rec.send_columns(f"flight/{ent}", indexes=idx,
                                         columns=rr.Scalars.columns(scalars=np.asarray(tr[col], float)[k] * scale))
            lim = prob.constraints.q_alpha_max       # +-limit lines at the first and last waypoint
            limits = rr.Scalars.columns(scalars=np.array([lim, -lim, lim, -lim])).partition([2, 2])
            rec.send_columns("flight/q_alpha_limit", indexes=[rr.TimeColumn("flight_time", duration=[t[0], t[-1]])],
                             columns=limits)
            if layer_j.size:
                rec.send_columns("flight/q_alpha_limit", columns=limits,
                                 indexes=[rr.TimeColumn("layer", sequence=[layer_j[0], layer_j[-1]])])
            rate = prob.constraints.pitch_rate_max   # deg/s lines, as the rate is plotted
            if rate is not None:
                r_deg = math.degrees(rate)
                rate_lines = rr.Scalars.columns(scalars=np.array([r_deg, -r_deg, r_deg, -r_deg])).partition([2, 2])
                rec.send_columns("flight/pitch_rate_limit", columns=rate_lines,
                                 indexes=[rr.TimeColumn("flight_time", duration=[t[0], t[-1]])])
                if layer_j.size:
                    rec.send_columns("flight/pitch_rate_limit", columns=rate_lines,
                                     indexes=[rr.TimeColumn("layer", sequence=[layer_j[0], layer_j[-1]])])
        fl = sol.resim.get("flight") if isinstance(sol.resim, dict) else None
        if fl and len(fl.get("t", [])):
            ft = np.asarray(fl["t"], float)
            if "theta" not in fl and "gamma" in fl and "alpha" in fl:
                fl = dict(fl, theta=np.asarray(fl["gamma"], float) + np.asarray(fl["alpha"], float))
            rec.log("world/resim_flight", rr.LineStrips3D(
                [flight_points(prob, fl)],
                colors=RESIM_COLOUR, radii=rr.Radius.ui_points(1.0)), static=True)
            for ent, col, scale in RESIM_SERIES:
                if col in fl:
                    rec.send_columns(f"resim/{ent}", indexes=[rr.TimeColumn("flight_time", duration=ft)],
                                     columns=rr.Scalars.columns(scalars=np.asarray(fl[col], float) * scale))
        beta = np.asarray(tr.get("beta", []), float)
        if beta.size and np.all(np.isfinite(beta)):   # frame the flown trajectory, now that it is known
            rec.send_blueprint(default_blueprint(prob, self.timeline, (float(beta.min()), float(beta.max()))))
        rec.log("summary", rr.TextDocument(summary_markdown(sol), media_type=rr.MediaType.MARKDOWN), static=True)
        rec.log("summary/values", rr.AnyValues(**_summary_values(sol)), static=True)

    def finish(self, sol: Solution) -> str:
        """Log the result, flush and close the sinks; return the .rrd path (if any), else the viewer address."""
        if not self._finished:
            self.log_solution(sol)
            self.close()
        return str(self.path) if self.path is not None else str(self.connect)

    def close(self) -> None:
        """Flush and close the sink (the .rrd gets its footer). Safe to call twice."""
        if self._finished:
            return
        self._finished = True
        if self.connect is None:
            self.rec.flush()
            self.rec.disconnect()     # finalises the file: the .rrd gets its footer
            return
        try:
            self.rec.flush(timeout_sec=CONNECT_FLUSH_TIMEOUT_S)
        except RuntimeError as e:     # the viewer went away (or never accepted the stream)
            raise ConnectionError(f"the recording did not reach the Rerun viewer at {self.connect}: {e}") from e
        finally:
            self.rec.disconnect()

    def __enter__(self) -> "SolveRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def record_solution(sol: Solution, path: str | Path, *, max_points: int | None = DEFAULT_MAX_POINTS,
                    timeline: str = "flight_time") -> Path:
    """Write a finished Solution to an .rrd file (the layer replay from sol.labels / sol.positions); return its path.

    The file is written in place (its folder is created); open it with `rerun FILE.rrd`.
    """
    path = Path(path)
    with SolveRecorder(sol.problem, path=path, max_points=max_points, timeline=timeline) as recorder:
        labels = np.asarray(sol.labels, float)
        pos = np.asarray(sol.positions, float)
        n_layers = int(sol.summary.get("layers_done", labels.shape[0])) if labels.size else 0
        t_at = path_time(sol)
        for j in range(min(n_layers, labels.shape[0])):
            p = labels[j]
            state = np.zeros((p.shape[0], max(S_R, S_BETA, S_T, S_XTRACK) + 1))
            state[:, S_R], state[:, S_BETA] = pos[j, :, 0], pos[j, :, 1]
            if pos.shape[-1] >= 4:   # (r, beta, xtrack, t): a rotating field with its label times
                state[:, S_XTRACK], state[:, S_T] = pos[j, :, 2], pos[j, :, 3]
            elif t_at is not None:
                state[:, S_T] = t_at(np.where(np.isfinite(pos[j, :, 0]), pos[j, :, 0], 0.0))
            recorder.on_layer(j, p, np.isfinite(p), state)
        recorder.log_solution(sol)
    return path
