"""The 3D scene, Earth-centred in metres: Earth, launch site, flight plane, target orbit, labels, trajectory.

Altitudes above R0 are scaled by the vertical exaggeration k for display only: r_shown = R0 + k (r - R0).
Points go to the browser as float32 (viser's float16 default is kilometres off at Earth scale).
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
import trimesh
from PIL import Image

from solver import mode_of
from solver.model.resources import EARTH_TEXTURE
POINT_BUDGET = 200_000          # labels shown at most; above it the field is decimated
DEFAULT_EXAGGERATION = 8.0      # the 250 km band is a hairline on the globe at 1x
DYNAMIC_FRAME_BETA = 0.3        # rad, framed before the first dynamic-mode result says how far it flies
MIN_FRAME_BETA = 0.05           # rad

# Colours (RGB 0-255).
TRAJ_GOOD = (255, 90, 30)
TRAJ_STALE = (150, 150, 150)    # the last good trajectory while the newest result is not good
RESIM = (40, 220, 255)
PROGRAM = (235, 90, 235)        # the eq 9 alpha program flown on its own (solver.model.program)
NOT_SWEPT = (95, 95, 110)       # nodes of layers the sweep has not reached yet
UNREACHED = (40, 40, 48)        # nodes the sweep passed without a feasible arc
ORBIT = (230, 230, 255)
# Viridis at 0, 1/8, ..., 1 (matplotlib's table, sampled).
VIRIDIS_STOPS = np.array([(68, 1, 84), (71, 44, 122), (59, 82, 139), (44, 114, 142), (33, 145, 140),
                     (39, 173, 129), (92, 200, 99), (170, 220, 50), (253, 231, 37)], float)


def viridis(x: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours for x in [0, 1] (clipped)."""
    x = np.clip(np.asarray(x, float), 0.0, 1.0) * (len(VIRIDIS_STOPS) - 1)
    xp = np.arange(len(VIRIDIS_STOPS))
    return np.stack([np.interp(x, xp, VIRIDIS_STOPS[:, c]) for c in range(3)], -1).astype(np.uint8)


def viridis_css() -> str:
    """A CSS linear-gradient of the colormap, for the legend."""
    stops = ", ".join(f"rgb({r:.0f},{g:.0f},{b:.0f}) {100 * i / (len(VIRIDIS_STOPS) - 1):.0f}%"
                      for i, (r, g, b) in enumerate(VIRIDIS_STOPS))
    return f"linear-gradient(to right, {stops})"


@dataclass(frozen=True)
class Plane:
    """The flight plane: a point (r, beta) is at r (cos(beta) site + sin(beta) down)."""
    R0: float
    site: np.ndarray            #: unit vector to the launch site (Earth-fixed, z to the north pole)
    down: np.ndarray            #: unit vector downrange at the site, along the launch azimuth

    @staticmethod
    def from_mission(mi) -> "Plane":
        lat, lon, az = mi.latitude, mi.longitude, mi.azimuth
        site = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
        east = np.array([-math.sin(lon), math.cos(lon), 0.0])
        north = np.array([-math.sin(lat) * math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat)])
        return Plane(mi.R0, site, math.cos(az) * north + math.sin(az) * east)

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.site, self.down)

    def xyz(self, r, beta, k: float = 1.0) -> np.ndarray:
        """(N, 3) float32 display positions; altitude scaled by k."""
        r = self.R0 + k * (np.asarray(r, float) - self.R0)
        beta = np.asarray(beta, float)
        out = (r * np.cos(beta))[:, None] * self.site + (r * np.sin(beta))[:, None] * self.down
        return out.astype(np.float32)


def polyline(xyz: np.ndarray) -> np.ndarray:
    """(N, 3) points -> (N-1, 2, 3) segments."""
    xyz = np.asarray(xyz, np.float32)
    if len(xyz) < 2:
        xyz = np.repeat(xyz[:1], 2, axis=0) if len(xyz) else np.zeros((2, 3), np.float32)
    return np.stack([xyz[:-1], xyz[1:]], axis=1)


def earth_mesh(R0: float, texture=EARTH_TEXTURE, n_lat: int = 64, n_lon: int = 128) -> trimesh.Trimesh:
    """A UV sphere of radius R0 with the equirectangular texture (lon -180..180 left to right)."""
    lat = np.linspace(-math.pi / 2, math.pi / 2, n_lat + 1)
    lon = np.linspace(-math.pi, math.pi, n_lon + 1)     # the seam column is duplicated for the UVs
    LON, LAT = np.meshgrid(lon, lat)
    verts = R0 * np.stack([np.cos(LAT) * np.cos(LON), np.cos(LAT) * np.sin(LON), np.sin(LAT)], -1).reshape(-1, 3)
    uv = np.stack([(LON + math.pi) / (2 * math.pi), (LAT + math.pi / 2) / math.pi], -1).reshape(-1, 2)
    w = n_lon + 1
    a = (np.arange(n_lat)[:, None] * w + np.arange(n_lon)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + w + 1], -1), np.stack([a, a + w + 1, a + w], -1)])
    visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.open(texture))
    return trimesh.Trimesh(verts, faces, visual=visual, process=False)


class LabelField:
    """The labels of one solve as display points, filled layer by layer, decimated to a budget.

    A mode with fixed grid nodes (ArcModel.grid_nodes: layer radius x range angle) shows every node,
    coloured as not yet swept / unreached / reached. Other modes have labels at their landed positions:
    only reached labels exist.
    """

    def __init__(self, problem, budget: int = POINT_BUDGET):
        mode = mode_of(problem)
        self.n, self.budget = mode.layers(problem), budget
        nodes = mode.grid_nodes(problem)
        self.fixed = nodes is not None
        self.total = 0          #: labels (or nodes) the full field has
        if self.fixed:
            m, n = len(nodes), self.n
            self.stride = max(1, math.ceil(m * n / budget))
            cols = np.arange(0, m, self.stride)
            self._cols, nc = cols, len(cols)
            self.r = np.repeat(mode.layer_radii(problem), nc)
            self.beta = np.tile(nodes[cols], n)
            self.p = np.full(n * nc, np.inf)
            self.swept = np.zeros(n * nc, bool)
            self.total = m * n
        else:
            self.stride = 1
            self._parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
            self.r = self.beta = self.p = np.zeros(0)
            self.swept = np.zeros(0, bool)
            self._dirty = False
            self._stride = 0        # 0: choose per layer
        self.layers_done = 0

    def add_layer(self, j: int, p: np.ndarray, reached: np.ndarray, r: np.ndarray, beta: np.ndarray) -> None:
        if self.fixed:
            nc = len(self._cols)
            sl = slice(j * nc, (j + 1) * nc)
            self.p[sl] = p[self._cols]
            self.swept[sl] = True
        else:
            idx = np.flatnonzero(reached)
            self.total += len(idx)
            # While streaming, the field's size is unknown: guess it from this layer's count.
            s = self._stride or max(1, math.ceil(len(idx) * self.n / self.budget))
            self.stride = max(self.stride, s)
            idx = idx[::s]
            self._parts.append((np.asarray(r)[idx], np.asarray(beta)[idx], np.asarray(p)[idx]))
            self._dirty = True
        self.layers_done = max(self.layers_done, j + 1)

    @staticmethod
    def from_solution(sol, budget: int = POINT_BUDGET) -> "LabelField":
        f = LabelField(sol.problem, budget)
        if not f.fixed:   # the whole field is known: one stride for every layer
            f._stride = max(1, math.ceil(int(np.isfinite(sol.labels).sum()) / budget))
        for j in range(sol.labels.shape[0]):
            p = sol.labels[j]
            reached = np.isfinite(p)
            if not f.fixed and not reached.any():
                continue
            f.add_layer(j, p, reached, sol.positions[j, :, 0], sol.positions[j, :, 1])
        return f

    def arrays(self):
        """(r, beta, p, swept) of the shown points; p is inf where unreached."""
        if not self.fixed and self._dirty:
            if self._parts:
                self.r, self.beta, self.p = (np.concatenate([x[i] for x in self._parts]) for i in range(3))
            self.swept = np.ones(len(self.p), bool)
            self._dirty = False
        return self.r, self.beta, self.p, self.swept

    def colors(self) -> tuple[np.ndarray, float, float]:
        """(N, 3) uint8 colours and the colormap's (min, max) label value."""
        _, _, p, swept = self.arrays()
        ok = np.isfinite(p)
        lo, hi = (float(p[ok].min()), float(p[ok].max())) if ok.any() else (math.nan, math.nan)
        col = np.empty((len(p), 3), np.uint8)
        col[:] = NOT_SWEPT
        col[swept & ~ok] = UNREACHED
        if ok.any():
            col[ok] = viridis((p[ok] - lo) / (hi - lo) if hi > lo else np.zeros(int(ok.sum())))
        return col, lo, hi

    @property
    def shown(self) -> int:
        return len(self.arrays()[2])


class SceneView:
    """Owns the scene nodes. Thread-safe: the worker and GUI callbacks both call it."""

    def __init__(self, server, problem):
        self.server = server
        self.scene = server.scene
        self.k = DEFAULT_EXAGGERATION
        self._lock = threading.RLock()
        self._key = None
        self.field: LabelField | None = None
        self.traj: dict | None = None
        self.traj_good = True
        self.flight: dict | None = None
        self.show_resim = False
        self.program: dict | None = None   #: the eq 9 program flight's trajectory columns
        self.program_visible = True
        self._program_text = "eq 9 program"
        self.show_nodes = True
        self.point_size = 9e3          # m; about one grid spacing at the default grid
        R0 = problem.mission.R0
        # Sent once: the Earth never changes (the texture is the largest message).
        self.earth = self.scene.add_mesh_trimesh("/earth", earth_mesh(R0), cast_shadow=False, receive_shadow=False)
        one = np.zeros((1, 3), np.float32)
        seg = np.zeros((1, 2, 3), np.float32)
        self.labels = self.scene.add_point_cloud("/field/labels", one, colors=NOT_SWEPT, point_size=self.point_size,
                                                 point_shape="circle", precision="float32", point_shading="flat")
        self.orbit = self.scene.add_line_segments("/orbit", seg, ORBIT, thickness=1.5, thickness_units="screen")
        self.track = self.scene.add_line_segments("/ground_track", seg, (255, 255, 255), thickness=1.0,
                                                  thickness_units="screen")
        self.site = self.scene.add_icosphere("/site", radius=35e3, color=(255, 40, 40))
        self.site_label = self.scene.add_label("/site/label", "launch site", anchor="top-right")
        self.traj_line = self.scene.add_line_segments("/trajectory/network", seg, TRAJ_GOOD, thickness=5.0,
                                                      thickness_units="screen", visible=False)
        self.resim_line = self.scene.add_line_segments("/trajectory/resim", seg, RESIM, thickness=2.5,
                                                       thickness_units="screen", visible=False)
        self.program_line = self.scene.add_line_segments("/trajectory/program", seg, PROGRAM, thickness=2.5,
                                                         thickness_units="screen", visible=False)
        self.program_end = self.scene.add_icosphere("/trajectory/program_end", radius=22e3, color=PROGRAM,
                                                    visible=False)
        self.program_label = self.scene.add_label("/trajectory/program_end/label", "eq 9 program", anchor="top-left",
                                                  visible=False)
        self.staging = self.scene.add_icosphere("/trajectory/staging", radius=30e3, color=(255, 220, 0),
                                                visible=False)
        self.staging_label = self.scene.add_label("/trajectory/staging/label", "stage 1->2", anchor="bottom-left",
                                                  visible=False)
        self.goal = self.scene.add_icosphere("/trajectory/goal", radius=30e3, color=(60, 255, 90), visible=False)
        self.goal_label = self.scene.add_label("/trajectory/goal/label", "goal", anchor="bottom-left", visible=False)
        self.curtain = self.scene.add_line_segments("/plane_edges", seg, (120, 170, 255), thickness=1.5,
                                                    thickness_units="screen")
        self.set_problem(problem)

    # ------------------------------------------------------------------ geometry
    def set_problem(self, problem) -> None:
        """Place the site, plane, orbit (mission) and an empty label field (grid) for `problem`."""
        with self._lock:
            mi = problem.mission
            key = (mi.latitude, mi.longitude, mi.azimuth, mi.R0, problem.target_altitude, mi.h0,
                   mode_of(problem).range_extent(problem))
            self.problem = problem
            self.plane = Plane.from_mission(mi)
            self.t1 = problem.vehicle.t1
            if key != self._key:
                self._key = key
                self._draw_static()

    def _draw_static(self) -> None:
        pl, mi, k = self.plane, self.problem.mission, self.k
        th = np.linspace(0.0, 2 * math.pi, 361)
        h_f = self.problem.target_altitude
        with self.server.atomic():
            self.orbit.points = polyline(pl.xyz(np.full_like(th, mi.R0 + h_f), th, k))
            self.track.points = polyline(pl.xyz(np.full_like(th, mi.R0 + 2e3), th))
            self.site.position = tuple(pl.xyz([mi.R0], [0.0])[0])
            lat, lon = math.degrees(mi.latitude), math.degrees(mi.longitude)
            self.site_label.text = (f"launch site {abs(lat):.1f} deg {'N' if lat >= 0 else 'S'}, "
                                    f"{abs(lon):.1f} deg {'E' if lon >= 0 else 'W'}; azimuth "
                                    f"{math.degrees(mi.azimuth):.0f} deg")
            self._draw_curtain()

    def _draw_curtain(self) -> None:
        """Radial edges of the flight plane's grid region: launch, and the grid's last range node (a mode
        with a fixed range extent).

        Lines, not a translucent fill: a fill coplanar with the labels hides them in the depth test.
        """
        pl, mi, prob = self.plane, self.problem.mission, self.problem
        extent = mode_of(prob).range_extent(prob)
        b = [mi.beta0] + ([mi.beta0 + extent] if extent is not None else [])
        lo = pl.xyz(np.full(len(b), mi.R0 + mi.h0), b, self.k)
        hi = pl.xyz(np.full(len(b), mi.R0 + prob.target_altitude), b, self.k)
        self.curtain.points = np.stack([lo, hi], axis=1)

    # ------------------------------------------------------------------ labels
    def show_field(self, field: LabelField | None = None, *, positions: bool = True) -> tuple[float, float]:
        """Push the label field (positions too when they may have changed); return the colour range."""
        with self._lock:
            if field is not None:
                positions = positions or field is not self.field
                self.field = field
            field = self.field
            if field is None:
                return math.nan, math.nan
            r, beta, _, _ = field.arrays()
            col, lo, hi = field.colors()
            with self.server.atomic():
                if len(r) == 0:
                    self.labels.visible = False
                    return lo, hi
                if positions or not field.fixed or len(self.labels.points) != len(r):
                    self.labels.points = self.plane.xyz(r, beta, self.k)
                self.labels.colors = col
                self.labels.visible = self.show_nodes
            return lo, hi

    # ------------------------------------------------------------------ trajectory
    def show_trajectory(self, traj: dict | None = None, flight: dict | None = None, *, good: bool = True) -> None:
        """Draw the network trajectory (grey when it is a stale, last-good one) and the re-flight."""
        with self._lock:
            if traj is not None:
                self.traj, self.flight = traj, flight
            self.traj_good = good
            self._draw_trajectory()

    def show_program(self, traj: dict | None, label: str = "eq 9 program") -> None:
        """Draw the eq 9 program's flight (None: hide it), labelled at its end point."""
        with self._lock:
            self.program = traj
            self._program_text = label
            self._draw_program()

    def set_program_visible(self, on: bool) -> None:
        with self._lock:
            self.program_visible = bool(on)
            self._draw_program()

    def _draw_program(self) -> None:
        tr = self.program
        with self.server.atomic():
            if tr is None or len(tr.get("t", ())) < 2:
                self.program_line.visible = self.program_end.visible = self.program_label.visible = False
                return
            xyz = self.plane.xyz(self.plane.R0 + np.asarray(tr["h"], float), tr["beta"], self.k)
            self.program_line.points = polyline(xyz)
            self.program_end.position = tuple(xyz[-1])
            self.program_label.text = self._program_text
            self.program_line.visible = self.program_end.visible = self.program_label.visible = self.program_visible

    def set_stale(self, stale: bool) -> None:
        with self._lock:
            self.traj_good = not stale
            self._draw_trajectory()

    def _draw_trajectory(self) -> None:
        tr, pl, k = self.traj, self.plane, self.k
        if tr is None:
            return
        R0 = pl.R0
        xyz = pl.xyz(R0 + np.asarray(tr["h"]), tr["beta"], k)
        with self.server.atomic():
            self.traj_line.points = polyline(xyz)
            self.traj_line.colors = np.asarray(TRAJ_GOOD if self.traj_good else TRAJ_STALE, np.uint8)
            self.traj_line.visible = True
            t = np.asarray(tr["t"])
            self.goal.position = tuple(xyz[-1])
            self.goal.visible = self.goal_label.visible = True
            self.goal_label.text = f"goal: t = {t[-1]:.1f} s, h = {tr['h'][-1] / 1e3:.1f} km"
            has_stage = t[0] <= self.t1 <= t[-1]
            if has_stage:
                h1 = np.interp(self.t1, t, tr["h"])
                b1 = np.interp(self.t1, t, tr["beta"])
                p1 = tuple(pl.xyz([R0 + h1], [b1], k)[0])
                self.staging.position = p1     # the label is its child: it follows
                self.staging_label.text = f"stage 1->2: t1 = {self.t1:.1f} s, h = {h1 / 1e3:.1f} km"
            self.staging.visible = self.staging_label.visible = has_stage
            fl = self.flight
            if fl is not None and len(fl.get("t", ())) >= 2:
                self.resim_line.points = polyline(pl.xyz(R0 + np.asarray(fl["h"]), fl["beta"], k))
                self.resim_line.visible = self.show_resim
            else:
                self.resim_line.visible = False

    # ------------------------------------------------------------------ display options
    def set_exaggeration(self, k: float) -> None:
        with self._lock:
            self.k = float(k)
            self._draw_static()
            self.show_field(positions=True)
            self._draw_trajectory()
            self._draw_program()

    def set_resim_visible(self, on: bool) -> None:
        with self._lock:
            self.show_resim = bool(on)
            self._draw_trajectory()

    def set_nodes_visible(self, on: bool) -> None:
        with self._lock:
            self.show_nodes = bool(on)
            self.labels.visible = on and self.field is not None and self.field.shown > 0

    def set_point_size(self, size_m: float) -> None:
        with self._lock:
            self.point_size = float(size_m)
            self.labels.point_size = self.point_size

    # ------------------------------------------------------------------ camera
    def frame_range(self) -> float:
        """rad, the range angle the camera frames: the grid's, or the shown flight's downrange."""
        prob = self.problem
        extent = mode_of(prob).range_extent(prob)
        if extent is not None:
            return extent
        if self.traj is not None:
            return max(1.3 * float(np.nanmax(self.traj["beta"]) - prob.mission.beta0), MIN_FRAME_BETA)
        return DYNAMIC_FRAME_BETA

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, look_at, up): side-on to the flight plane (downrange to the right), over the framed range."""
        pl, prob = self.plane, self.problem
        span = self.frame_range()
        bm = prob.mission.beta0 + 0.55 * span
        up = math.cos(bm) * pl.site + math.sin(bm) * pl.down
        look = pl.xyz([pl.R0 + 0.5 * prob.target_altitude], [bm], self.k)[0].astype(float)
        view = -0.93 * pl.normal + 0.37 * up       # from -normal, downrange runs left to right
        dist = 1.8 * pl.R0 * span + 1.2 * self.k * prob.target_altitude
        return look + dist * view / np.linalg.norm(view), look, up
