"""The 3D scene, Earth-centred in metres: Earth, launch site, flight plane, target orbit, labels, trajectory.

Altitudes above R0 are scaled by the vertical exaggeration k for display only: r_shown = R0 + k (r - R0).
Points go to the browser as float32 (viser's float16 default is kilometres off at Earth scale).

A rotating-Earth problem (model.dynamics = "rotating") is drawn in ECI, the Earth-fixed frame at lift-off (the
globe is shown as it is at lift-off): the flight from its x, y, z columns, the labels where their arcs landed
(the network's Earth-fixed launch plane turned by omega_E (t - t_lift)), the ground track (lat, lon) on the
globe, and the target orbit as a ring at the target inclination through the flight's final node.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
import trimesh
from PIL import Image

from solver import mode_of
from solver.model import rotating as rot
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
GROUND_TRACK = (255, 200, 0)    # rotating: the flight's ground track on the globe
GROUND_LIFT_M = 3e3             # m, the ground track is drawn this far above the globe (no depth fighting)
ORBIT_RING = (110, 190, 255)    # rotating: the target orbit (the planar ring is ORBIT, in the flight plane)
LAUNCH_PLANE = (110, 110, 130)  # rotating: the network's Earth-fixed launch plane on the globe (a guide)
ROT_FRAME_BETA = 0.15           # rad, framed before the first rotating result says how far it flies
# The rotating view: from above the inertial flight plane (ROT_VIEW_UP of the view direction along the local
# vertical), ROT_VIEW_DIST_R0 Earth radii off; it looks ROT_LOOK_SHIFT of that distance downrange of the
# flight's middle, so the flight sits left of centre (the control panel covers the right of the canvas).
ROT_VIEW_UP, ROT_VIEW_DIST_R0, ROT_LOOK_SHIFT, ROT_LOOK_ALT = 0.6, 1.4, 0.14, 0.3
ROT_LABEL_BACK = 20             # ring points (deg) behind the flight's end where the ring's name sits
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


def is_rotating(problem) -> bool:
    return getattr(getattr(problem, "model", None), "dynamics", "planar") == "rotating"


def scale_altitude(xyz, R0: float, k: float) -> np.ndarray:
    """(N, 3) float32: points moved radially so their altitude above R0 is scaled by k."""
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    r = np.linalg.norm(xyz, axis=1)
    f = np.where(r > 0, (R0 + k * (r - R0)) / np.where(r > 0, r, 1.0), 1.0)
    return (xyz * f[:, None]).astype(np.float32)


def ring(normal, radius: float, n: int = 361) -> np.ndarray:
    """(n, 3) points of the circle of `radius` about the origin in the plane with unit `normal`, from its
    ascending node (z x normal; x for an equatorial plane)."""
    nrm = np.asarray(normal, float) / np.linalg.norm(normal)
    node = np.cross([0.0, 0.0, 1.0], nrm)
    node = node / np.linalg.norm(node) if np.linalg.norm(node) > 1e-12 else np.array([1.0, 0.0, 0.0])
    ahead = np.cross(nrm, node)
    u = np.linspace(0.0, 2 * math.pi, n)
    return radius * (np.cos(u)[:, None] * node + np.sin(u)[:, None] * ahead)


#: rad, the range angle past the launch where the planar scene puts an elliptic target's insertion point (the flight
#: sets the real one; the default problem's ends about 20 deg downrange)
ELLIPSE_INSERTION_RANGE_RAD = math.radians(20.0)


def orbit_radii(mission, angle_from_perigee) -> np.ndarray:
    """m, the target orbit's radius at angles from its perigee (a circle for a circular target)."""
    a, e = mission.orbit_a, mission.orbit_e
    return a * (1.0 - e * e) / (1.0 + e * np.cos(np.asarray(angle_from_perigee, float)))


def insertion_anomaly(mission) -> float:
    """rad, the target orbit's true anomaly at the insertion radius R0 + h_f (climbing; 0 for a circle)."""
    if not mission.elliptic:
        return 0.0
    a, e, r = mission.orbit_a, mission.orbit_e, mission.R0 + mission.h_f
    c = (a * (1.0 - e * e) / r - 1.0) / e
    nu = math.acos(min(1.0, max(-1.0, c)))
    return nu if mission.gamma_f >= 0 else -nu


def orbit_normal(inclination: float, raan: float) -> np.ndarray:
    """The unit angular-momentum vector of an orbit (ECI): (sin i sin RAAN, -sin i cos RAAN, cos i)."""
    si = math.sin(inclination)
    return np.array([si * math.sin(raan), -si * math.cos(raan), math.cos(inclination)])


@dataclass(frozen=True)
class RotatingFrame:
    """The rotating model's display geometry. ECI is ECEF at lift-off (x at longitude 0, z north).

    The network flies in the Earth-fixed launch plane at the relative launch azimuth (solver.network.modes.
    rotating.site_axes): a label at (r, beta, xtrack) is at r (cos xtrack (cos beta site + sin beta down) +
    sin xtrack normal) in ECEF at its time t; in ECI that turns by omega_E (t - t_lift) about z.
    """
    plane: Plane                #: the Earth-fixed launch plane (ECEF)
    omega: float                #: rad/s
    t_lift: float               #: s
    inclination: float          #: rad, the target orbit's
    azimuth: float              #: rad, the relative launch azimuth (the plane's)
    azimuth_inertial: float     #: rad

    @staticmethod
    def from_problem(problem) -> "RotatingFrame | None":
        """The frame of a rotating problem, None for a planar one."""
        if not is_rotating(problem):
            return None
        mi = problem.mission
        az, az_i = rot.launch_azimuths(mi)
        site = rot.radial(mi.latitude, mi.longitude)
        return RotatingFrame(Plane(mi.R0, site, rot.horizontal(az, site)), mi.omega_e, mi.t0,
                             rot.target_inclination(mi), az, az_i)

    @property
    def predicted_normal(self) -> np.ndarray:
        """The target orbit's normal before a flight says where its node is: the great circle leaving the
        site at lift-off along the inertial azimuth."""
        s = self.plane.site
        return np.cross(s, rot.horizontal(self.azimuth_inertial, s))

    def to_eci(self, xyz, t) -> np.ndarray:
        """ECEF points (N, 3) at times t (s) in ECI."""
        return rot.ecef_to_eci(np.asarray(xyz, float), np.asarray(t, float), self.omega, self.t_lift)

    def labels_xyz(self, r, beta, xtrack, t, k: float = 1.0) -> np.ndarray:
        """(N, 3) float32 ECI display positions of labels; altitude scaled by k."""
        pl = self.plane
        r = pl.R0 + k * (np.asarray(r, float) - pl.R0)
        b, d = np.asarray(beta, float), np.asarray(xtrack, float)
        ecef = (r * np.cos(d))[:, None] * (np.cos(b)[:, None] * pl.site + np.sin(b)[:, None] * pl.down) \
            + (r * np.sin(d))[:, None] * pl.normal
        return self.to_eci(ecef, t).astype(np.float32)

    def flight_xyz(self, tr: dict, k: float = 1.0) -> np.ndarray:
        """(N, 3) float32 ECI display positions of a trajectory (eci_flight_xyz)."""
        return eci_flight_xyz(tr, self.plane.R0, self.omega, self.t_lift, k)

    def ground_xyz(self, lat, lon) -> np.ndarray:
        """(N, 3) float32 points on the (Earth-fixed) globe at geocentric lat, lon (rad)."""
        lat, lon = np.asarray(lat, float), np.asarray(lon, float)
        r = self.plane.R0 + GROUND_LIFT_M
        return (r * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)).astype(np.float32)


def is_eci_flight(tr: dict) -> bool:
    """Whether a trajectory (or re-flight) is a rotating-model one: x, y, z columns, or lat and lon."""
    return all(c in tr for c in ("x", "y", "z")) or ("lat" in tr and "lon" in tr)


def eci_flight_xyz(tr: dict, R0: float, omega: float, t_lift: float, k: float = 1.0) -> np.ndarray:
    """(N, 3) float32 ECI display positions of a rotating-model flight: its x, y, z columns, else (a
    re-flight) from t, lat, lon (Earth-fixed) and h; altitude scaled by k."""
    if all(c in tr for c in ("x", "y", "z")):
        xyz = np.stack([np.asarray(tr[c], float) for c in ("x", "y", "z")], -1)
    else:
        lat, lon = np.asarray(tr["lat"], float), np.asarray(tr["lon"], float)
        r = R0 + np.asarray(tr["h"], float)
        ecef = r[:, None] * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)
        xyz = rot.ecef_to_eci(ecef, np.asarray(tr["t"], float), omega, t_lift)
    return scale_altitude(xyz, R0, k)


def flight_raan(tr: dict, summary: dict | None = None) -> float | None:
    """rad, the flight's final node: summary final_raan_deg, else from the final r x v; None if neither."""
    v = (summary or {}).get("final_raan_deg")
    if isinstance(v, (int, float)) and math.isfinite(v):
        return math.radians(v)
    try:
        r = np.array([float(tr[c][-1]) for c in ("x", "y", "z")])
        v = np.array([float(tr[c][-1]) for c in ("vx", "vy", "vz")])
    except (KeyError, IndexError, TypeError, ValueError):
        return None
    h = np.cross(r, v)
    if not np.all(np.isfinite(h)) or math.hypot(h[0], h[1]) < 1e-9 * np.linalg.norm(h):
        return None
    return math.atan2(h[0], -h[1]) % (2 * math.pi)


def path_time(sol):
    """Rotating: r -> the path's time (s) at radius r (m), for labels without their own times; None for a
    planar solution or one without a trajectory."""
    if not is_rotating(sol.problem):
        return None
    tr = sol.trajectory
    try:
        t = np.asarray(tr["t"], float)
        r = np.maximum.accumulate(sol.problem.mission.R0 + np.asarray(tr["h"], float))
    except (KeyError, TypeError, ValueError):
        return None
    return (lambda x: np.interp(x, r, t)) if t.size >= 2 and t.size == r.size else None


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
        self.problem = problem
        self.n, self.budget = mode.layers(problem), budget
        nodes = mode.grid_nodes(problem)
        self.fixed = nodes is not None
        #: a rotating problem's labels carry their angle out of the launch plane and their time (ECI display)
        self.frame = RotatingFrame.from_problem(problem)
        self.approximate = False   #: rotating, from a Solution without label times: t and xtrack estimated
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
            self._parts: list[tuple[np.ndarray, ...]] = []
            self.r = self.beta = self.p = np.zeros(0)
            self.swept = np.zeros(0, bool)
            self._dirty = False
            self._stride = 0        # 0: choose per layer
        self.xtrack = self.t = np.zeros(len(self.r))
        self.layers_done = 0

    @property
    def rotating(self) -> bool:
        return self.frame is not None

    def add_layer(self, j: int, p: np.ndarray, reached: np.ndarray, r: np.ndarray, beta: np.ndarray,
                  xtrack: np.ndarray | None = None, t: np.ndarray | None = None) -> None:
        """Layer j's labels: cost p, reached mask, radius r and range angle beta (rotating: also the angle out
        of the launch plane xtrack and the arrival time t; 0 where not given)."""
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
            zero = np.zeros(len(idx))
            self._parts.append((np.asarray(r)[idx], np.asarray(beta)[idx], np.asarray(p)[idx],
                                zero if xtrack is None else np.asarray(xtrack, float)[idx],
                                zero if t is None else np.asarray(t, float)[idx]))
            self._dirty = True
        self.layers_done = max(self.layers_done, j + 1)

    def matches(self, sol) -> bool:
        """Whether this (streamed) field holds every label of sol: same layers, all swept, same count."""
        try:
            return (not self.fixed and self.n == sol.labels.shape[0] and self.layers_done == self.n
                    and self.total == int(np.isfinite(sol.labels).sum()))
        except (AttributeError, IndexError, TypeError):
            return False

    @staticmethod
    def from_solution(sol, budget: int = POINT_BUDGET) -> "LabelField":
        f = LabelField(sol.problem, budget)
        if not f.fixed:   # the whole field is known: one stride for every layer
            f._stride = max(1, math.ceil(int(np.isfinite(sol.labels).sum()) / budget))
        pos = np.asarray(sol.positions, float)
        t_of_r = None
        if f.rotating and pos.shape[-1] < 4:
            # Solution.positions holds (r, beta) only: place each label at the path's time at its radius and in
            # the launch plane (the labels' own times spread over tens of seconds: the ECI field is approximate).
            f.approximate = True
            t0 = sol.problem.mission.t0
            t_of_r = path_time(sol) or (lambda r: np.full(np.shape(r), t0))
        for j in range(sol.labels.shape[0]):
            p = sol.labels[j]
            reached = np.isfinite(p)
            if not f.fixed and not reached.any():
                continue
            r, beta = pos[j, :, 0], pos[j, :, 1]
            if not f.rotating:
                f.add_layer(j, p, reached, r, beta)
            elif pos.shape[-1] >= 4:   # (r, beta, xtrack, t)
                f.add_layer(j, p, reached, r, beta, pos[j, :, 2], pos[j, :, 3])
            else:
                f.add_layer(j, p, reached, r, beta, None, t_of_r(np.where(np.isfinite(r), r, 0.0)))
        return f

    def arrays(self):
        """(r, beta, p, swept) of the shown points; p is inf where unreached."""
        if not self.fixed and self._dirty:
            if self._parts:
                self.r, self.beta, self.p, self.xtrack, self.t = (
                    np.concatenate([x[i] for x in self._parts]) for i in range(5))
            self.swept = np.ones(len(self.p), bool)
            self._dirty = False
        return self.r, self.beta, self.p, self.swept

    def xyz(self, plane: Plane, k: float) -> np.ndarray:
        """(N, 3) float32 display positions of the shown points: in `plane`, or (rotating) in ECI."""
        r, beta, _, _ = self.arrays()
        if self.frame is not None:
            return self.frame.labels_xyz(r, beta, self.xtrack, self.t, k)
        return plane.xyz(r, beta, k)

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
        self.summary: dict = {}            #: the shown trajectory's summary (rotating: its final node)
        self._raan: tuple | None = None    #: (scene key, rad): the target ring's node from a flight of that problem
        self.rot: RotatingFrame | None = None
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
        # Rotating Earth only: the flight's ground track on the globe and the target orbit's name.
        self.ground_track = self.scene.add_line_segments("/flight_ground_track", seg, GROUND_TRACK, thickness=4.0,
                                                         thickness_units="screen", visible=False)
        self.orbit_label = self.scene.add_label("/orbit_label", "target orbit", anchor="bottom-left", visible=False)
        self.set_problem(problem)

    # ------------------------------------------------------------------ geometry
    def set_problem(self, problem) -> None:
        """Place the site, plane, orbit (mission) and an empty label field (grid) for `problem`."""
        with self._lock:
            mi = problem.mission
            key = (mi.latitude, mi.longitude, mi.azimuth, mi.R0, problem.target_altitude, mi.h0,
                   mode_of(problem).range_extent(problem), problem.model.dynamics, mi.inclination, mi.orbit_pass,
                   mi.omega_e, mi.t0, mi.v_f)
            self.problem = problem
            self.rot = RotatingFrame.from_problem(problem)
            # Rotating: the network's Earth-fixed launch plane (the relative azimuth comes from the inclination).
            self.plane = self.rot.plane if self.rot is not None else Plane.from_mission(mi)
            self.t1 = problem.vehicle.t1
            if key != self._key:
                self._key = key
                self._draw_static()

    def _draw_static(self) -> None:
        pl, mi, k = self.plane, self.problem.mission, self.k
        th = np.linspace(0.0, 2 * math.pi, 361)
        h_f = self.problem.target_altitude
        with self.server.atomic():
            self.track.points = polyline(pl.xyz(np.full_like(th, mi.R0 + 2e3), th))
            self.site.position = tuple(pl.xyz([mi.R0], [0.0])[0])
            lat, lon = math.degrees(mi.latitude), math.degrees(mi.longitude)
            where = f"launch site {abs(lat):.1f} deg {'N' if lat >= 0 else 'S'}, {abs(lon):.1f} deg {'E' if lon >= 0 else 'W'}"
            self.track.colors = np.asarray((255, 255, 255) if self.rot is None else LAUNCH_PLANE, np.uint8)
            if self.rot is None:
                # An elliptic target: its insertion point downrange, its perigee behind by the insertion anomaly.
                th_p = ELLIPSE_INSERTION_RANGE_RAD - insertion_anomaly(mi) if mi.elliptic else 0.0
                radii = orbit_radii(mi, th - th_p) if mi.elliptic else np.full_like(th, mi.R0 + h_f)
                self.orbit.points = polyline(pl.xyz(radii, th, k))
                self.orbit.colors = np.asarray(ORBIT, np.uint8)
                self.site_label.text = f"{where}; azimuth {math.degrees(mi.azimuth):.0f} deg"
                self.ground_track.visible = self.orbit_label.visible = False
            else:
                ro = self.rot
                # Short: the label sits left of the site, towards the docked plots (the inclination is on the ring).
                self.site_label.text = f"{where}; azimuth {math.degrees(ro.azimuth):.1f} deg"
                self._draw_orbit()
            self._draw_curtain()
            self._draw_program()   # the program line lies in the flight plane, which may have turned

    def _draw_orbit(self) -> None:
        """Rotating: the target orbit ring (radius R0 + k h_f, the target inclination) through the node of the
        shown flight of this problem, else through the node the launch geometry predicts."""
        ro, mi = self.rot, self.problem.mission
        if ro is None:
            return
        raan = self._raan[1] if self._raan is not None and self._raan[0] == self._key else None
        if raan is None and mi.raan is not None:
            raan = mi.raan
        normal = ro.predicted_normal if raan is None else orbit_normal(ro.inclination, raan)
        R = mi.R0 + self.k * self.problem.target_altitude
        pts = ring(normal, R)
        if mi.elliptic:   # the ring's points are at arguments of latitude u from the node: r(u - argp)
            u = np.linspace(0.0, 2 * math.pi, len(pts))
            argp = mi.argument_of_perigee if mi.argument_of_perigee is not None else 0.0
            pts = pts / np.linalg.norm(pts, axis=1)[:, None] * (mi.R0 + self.k * (orbit_radii(mi, u - argp)
                                                                                   - mi.R0))[:, None]
        self.orbit.points = polyline(pts.astype(np.float32))
        self.orbit.colors = np.asarray(ORBIT_RING, np.uint8)
        # The name sits a little ahead of the flight's end (or of the site) along the ring.
        ref = self.plane.site if self.traj is None or "x" not in self.traj else \
            np.array([float(self.traj[c][-1]) for c in ("x", "y", "z")])
        i = int(np.argmax(pts @ ref))
        self.orbit_label.position = tuple(pts[(i - ROT_LABEL_BACK) % (len(pts) - 1)])
        node = "" if raan is None else f", node {math.degrees(raan):.1f} deg"
        if mi.elliptic:
            r_p, r_a = mi.orbit_radii
            size = f"{(r_p - mi.R0) / 1e3:.0f} x {(r_a - mi.R0) / 1e3:.0f} km"
        else:
            size = f"{self.problem.target_altitude / 1e3:.0f} km"
        self.orbit_label.text = f"target orbit: {size}, i = {math.degrees(ro.inclination):.1f} deg{node}"
        self.orbit_label.visible = True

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
                    self.labels.points = field.xyz(self.plane, self.k)
                self.labels.colors = col
                self.labels.visible = self.show_nodes
            return lo, hi

    # ------------------------------------------------------------------ trajectory
    def show_trajectory(self, traj: dict | None = None, flight: dict | None = None, *, good: bool = True,
                        summary: dict | None = None) -> None:
        """Draw the network trajectory (grey when it is a stale, last-good one) and the re-flight. summary:
        the solution's (rotating: its final_raan_deg places the target ring; it is of the current problem)."""
        with self._lock:
            if traj is not None:
                self.traj, self.flight = traj, flight
                self.summary = dict(summary or {})
                raan = flight_raan(traj, summary) if self.rot is not None else None
                self._raan = None if raan is None else (self._key, raan)
            self.traj_good = good
            self._draw_trajectory()
            if traj is not None and self.rot is not None:
                with self.server.atomic():
                    self._draw_orbit()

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

    def _xyz(self, tr: dict) -> np.ndarray:
        """Display positions of a trajectory: ECI (its x, y, z, or t, lat, lon, h) for a rotating flight, else
        (r, beta) in the flight plane."""
        if is_eci_flight(tr):   # also a stale rotating flight shown while the problem is planar
            mi = self.problem.mission
            return eci_flight_xyz(tr, mi.R0, mi.omega_e, mi.t0, self.k)
        return self.plane.xyz(self.plane.R0 + np.asarray(tr["h"], float), tr["beta"], self.k)

    def _draw_ground_track(self) -> None:
        tr = self.traj
        show = self.rot is not None and tr is not None and "lat" in tr and "lon" in tr and len(tr["lat"]) >= 2
        if show:
            self.ground_track.points = polyline(self.rot.ground_xyz(tr["lat"], tr["lon"]))
            self.ground_track.colors = np.asarray(GROUND_TRACK if self.traj_good else TRAJ_STALE, np.uint8)
        self.ground_track.visible = show

    def _draw_trajectory(self) -> None:
        tr, pl, k = self.traj, self.plane, self.k
        if tr is None:
            return
        R0 = pl.R0
        eci = is_eci_flight(tr)
        xyz = self._xyz(tr)
        with self.server.atomic():
            self._draw_ground_track()
            self.traj_line.points = polyline(xyz)
            self.traj_line.colors = np.asarray(TRAJ_GOOD if self.traj_good else TRAJ_STALE, np.uint8)
            self.traj_line.visible = True
            t = np.asarray(tr["t"])
            self.goal.position = tuple(xyz[-1])
            self.goal.visible = self.goal_label.visible = True
            goal = f"goal: t = {t[-1]:.1f} s, h = {tr['h'][-1] / 1e3:.1f} km"
            inc = self.summary.get("final_inclination_deg")
            if eci and isinstance(inc, (int, float)) and math.isfinite(inc):
                goal += f", i = {inc:.2f} deg"
            self.goal_label.text = goal
            has_stage = t[0] <= self.t1 <= t[-1]
            if has_stage:
                h1 = np.interp(self.t1, t, tr["h"])
                if eci:
                    p1 = tuple(float(np.interp(self.t1, t, xyz[:, c])) for c in range(3))
                else:
                    p1 = tuple(pl.xyz([R0 + h1], [np.interp(self.t1, t, tr["beta"])], k)[0])
                self.staging.position = p1     # the label is its child: it follows
                self.staging_label.text = f"stage 1->2: t1 = {self.t1:.1f} s, h = {h1 / 1e3:.1f} km"
            self.staging.visible = self.staging_label.visible = has_stage
            fl = self.flight
            if fl is not None and len(fl.get("t", ())) >= 2:
                self.resim_line.points = polyline(self._xyz(fl))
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
        """(position, look_at, up): side-on to the flight plane (downrange to the right), over the framed range.
        Rotating: from above and behind the flight's (inertial) plane, so the ground track on the globe, the
        ascent and the target ring are all in view."""
        if self.rot is not None:
            return self._camera_rotating()
        pl, prob = self.plane, self.problem
        span = self.frame_range()
        bm = prob.mission.beta0 + 0.55 * span
        up = math.cos(bm) * pl.site + math.sin(bm) * pl.down
        look = pl.xyz([pl.R0 + 0.5 * prob.target_altitude], [bm], self.k)[0].astype(float)
        view = -0.93 * pl.normal + 0.37 * up       # from -normal, downrange runs left to right
        dist = 1.8 * pl.R0 * span + 1.2 * self.k * prob.target_altitude
        return look + dist * view / np.linalg.norm(view), look, up

    def _camera_rotating(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        prob, R0 = self.problem, self.plane.R0
        site = self.plane.site
        start, normal, span = site, self.rot.predicted_normal, ROT_FRAME_BETA
        tr = self.traj
        if tr is not None and "x" in tr and len(tr["x"]) >= 2:
            a = np.array([float(tr[c][0]) for c in ("x", "y", "z")])
            b = np.array([float(tr[c][-1]) for c in ("x", "y", "z")])
            n = np.cross(a, b)
            if np.all(np.isfinite(n)) and np.linalg.norm(n) > 1e-9 * np.linalg.norm(a) * np.linalg.norm(b):
                start, normal = a / np.linalg.norm(a), n / np.linalg.norm(n)
                span = max(math.atan2(np.linalg.norm(n), float(a @ b)), MIN_FRAME_BETA)
        ahead = np.cross(normal, start)
        bm = 0.5 * span
        up = math.cos(bm) * start + math.sin(bm) * ahead
        downrange = -math.sin(bm) * start + math.cos(bm) * ahead
        dist = ROT_VIEW_DIST_R0 * R0 + 1.8 * R0 * span
        look = up * (R0 + ROT_LOOK_ALT * self.k * prob.target_altitude) + ROT_LOOK_SHIFT * dist * downrange
        view = -math.sqrt(1 - ROT_VIEW_UP ** 2) * normal + ROT_VIEW_UP * up   # from above, downrange to the right
        return look + dist * view, look, up
