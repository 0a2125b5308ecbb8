"""Rerun recordings: write a small solve to .rrd, read it back with rerun.chunk.RrdReader, verify it."""
from __future__ import annotations

import dataclasses
import json
import math
import os

os.environ["RERUN_ANALYTICS"] = "0"     # before rerun is imported anywhere

import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from explorer import recording as R
from explorer.cli import EXIT_NO_VIEWER, STATUS_EXIT
from solver import default_problem
from solver.network.solve import solve  # the network's own answer (solver.solve certifies it too)
from solver import mode_of
from solver.network.layout import S_BETA, S_R

SMALL = dict(grid={"m": 200, "n": 30, "K": 30}, options={"mode": "paper"})
STATIC_ENTITIES = {"/world", "/world/earth", "/world/grid/nodes", "/world/target_orbit", "/world/launch_site",
                   "/world/trajectory", "/world/resim_flight", "/problem", "/summary", "/summary/values"}
TEMPORAL_ENTITIES = ({"/world/labels", "/world/vehicle", "/sweep/reached", "/flight/q_alpha_limit",
                      "/flight/pitch_rate_limit"}
                     | {f"/flight/{e}" for e, *_ in R.FLIGHT_SERIES} | {f"/resim/{e}" for e, *_ in R.RESIM_SERIES})


# ------------------------------------------------------------------ reading an .rrd back
class Rrd:
    """The recording store of an .rrd, grouped by entity."""

    def __init__(self, path):
        self.reader = RrdReader(path)
        self.chunks = self.reader.stream().to_chunks()
        self.by_entity: dict[str, list] = {}
        for c in self.chunks:
            self.by_entity.setdefault(c.entity_path, []).append(c)

    def timelines(self) -> set[str]:
        return {t for c in self.chunks for t in c.timeline_names}

    def rows(self, entity: str, column: str, timeline: str | None = None):
        """(times, values) of one component column over the entity's chunks, sorted by time (None: static)."""
        times, values = [], []
        for c in self.by_entity.get(entity, []):
            if (timeline is None) != c.is_static or (timeline is not None and timeline not in c.timeline_names):
                continue
            rb = c.to_record_batch()
            names = rb.schema.names
            if column not in names:
                continue
            col = rb.column(names.index(column)).to_pylist()
            if timeline is None:
                ts = [0] * len(col)
            else:
                tc = rb.column(names.index(timeline))
                ts = tc.cast(pa.int64()).to_pylist()
            for t, v in zip(ts, col):
                if v is not None:
                    times.append(t)
                    values.append(v)
        order = np.argsort(times, kind="stable")
        return [times[i] for i in order], [values[i] for i in order]


def rrd_verify(path: Path) -> subprocess.CompletedProcess:
    cli = shutil.which("rerun")
    cmd = [cli] if cli else [sys.executable, "-m", "rerun"]
    return subprocess.run([*cmd, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "RERUN_ANALYTICS": "0"})


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def streamed(tmp_path_factory):
    """A small paper-mode solve streamed layer by layer through SolveRecorder (as the CLI does)."""
    prob = default_problem().replace(**SMALL)
    path = tmp_path_factory.mktemp("rrd") / "small.rrd"
    rec = R.SolveRecorder(prob, path=path)
    layers = {}

    def on_layer(j, p, reached, state):
        layers[j] = (p.copy(), reached.copy(), state.copy())
        rec.on_layer(j, p, reached, state)
    sol = solve(prob, on_layer=on_layer)
    where = rec.finish(sol)
    return dict(prob=prob, sol=sol, path=path, where=where, layers=layers, rrd=Rrd(path))


@pytest.fixture(scope="module")
def replayed(streamed, tmp_path_factory):
    """The same Solution written afterwards by record_solution (the explorer's button)."""
    path = tmp_path_factory.mktemp("rrd") / "replay.rrd"
    out = R.record_solution(streamed["sol"], path)
    return dict(out=out, path=path, rrd=Rrd(path))


# ------------------------------------------------------------------ the recording
def test_finish_returns_the_path(streamed):
    assert streamed["where"] == str(streamed["path"])
    assert streamed["path"].stat().st_size > 100_000


def test_entities_present(streamed):
    rrd = streamed["rrd"]
    missing = (STATIC_ENTITIES | TEMPORAL_ENTITIES) - set(rrd.by_entity)
    assert not missing, missing
    for e in STATIC_ENTITIES:
        assert all(c.is_static for c in rrd.by_entity[e]), e


def test_both_timelines_and_no_others(streamed):
    assert streamed["rrd"].timelines() == {"layer", "flight_time"}


def test_one_recording_and_a_blueprint(streamed):
    rd = streamed["rrd"].reader
    assert len(rd.recordings()) == 1 and rd.recordings()[0].application_id == R.APPLICATION_ID
    bps = rd.blueprints()       # the default one sent first, and the one framing the flown trajectory at the end
    assert 1 <= len(bps) <= 2
    bp = bps[-1]
    names = set()
    for c in rd.stream(store=bp).to_chunks():
        rb = c.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            for v in rb.column(rb.schema.names.index("ViewBlueprint:display_name")).to_pylist():
                names.update(v if isinstance(v, list) else [v])
    for want in ("Flight plane (km, Earth-centred)", "Fig 2: altitude h (km)", "Fig 3: speed V (m/s)",
                 "Fig 4: mass m (kg)", "Fig 5: angle of attack alpha (deg)", "Fig 6: q*alpha (Pa rad)",
                 "Summary"):
        assert want in names, (want, names)


def test_layer_count_equals_n(streamed):
    rrd, n = streamed["rrd"], streamed["prob"].grid.n
    times, pos = rrd.rows("/world/labels", "Points3D:positions", "layer")
    assert streamed["sol"].summary["layers_done"] == n
    assert times == list(range(n))
    # each layer logs exactly its reached labels (m = 200 < max_points: no decimation)
    for j, pts in zip(times, pos):
        p, reached, _ = streamed["layers"][j]
        assert len(pts) == int(np.count_nonzero(reached & np.isfinite(p)))
    _, cols = rrd.rows("/world/labels", "Points3D:colors", "layer")
    assert [len(c) for c in cols] == [len(p) for p in pos]


def test_label_positions_are_on_the_flight_plane(streamed):
    rrd, prob = streamed["rrd"], streamed["prob"]
    times, pos = rrd.rows("/world/labels", "Points3D:positions", "layer")
    j = times[-1]
    p, reached, state = streamed["layers"][j]
    ok = np.flatnonzero(reached & np.isfinite(p))
    got = np.asarray(pos[-1], float)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), state[ok, S_R] / 1e3, rtol=1e-6)
    u_site, u_dr = R.flight_plane(prob)
    np.testing.assert_allclose(np.arctan2(got @ u_dr, got @ u_site), state[ok, S_BETA], atol=1e-6)


def test_sweep_progress_scalars(streamed):
    times, vals = streamed["rrd"].rows("/sweep/reached", "Scalars:scalars", "layer")
    assert times == list(range(streamed["prob"].grid.n))
    want = [int(np.count_nonzero(streamed["layers"][j][1])) for j in times]
    assert [v[0] for v in vals] == want
    times, best = streamed["rrd"].rows("/sweep/best_p", "Scalars:scalars", "layer")
    for j, b in zip(times, best):
        p, reached, _ = streamed["layers"][j]
        assert b[0] == np.min(p[reached & np.isfinite(p)])


@pytest.mark.parametrize("ent,col,scale,_label", R.FLIGHT_SERIES)
def test_flight_scalars_match_the_solution(streamed, ent, col, scale, _label):
    tr = streamed["sol"].trajectory
    times, vals = streamed["rrd"].rows(f"/flight/{ent}", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose(np.asarray(times) * 1e-9, tr["t"], atol=1e-6)
    np.testing.assert_allclose([v[0] for v in vals], np.asarray(tr[col]) * scale, rtol=1e-12, atol=1e-12)


def test_flight_scalars_in_si_after_unit_conversion(streamed):
    tr = streamed["sol"].trajectory
    _, h = streamed["rrd"].rows("/flight/h_km", "Scalars:scalars", "flight_time")
    _, a = streamed["rrd"].rows("/flight/alpha_deg", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose([v[0] * 1e3 for v in h], tr["h"])
    np.testing.assert_allclose([math.radians(v[0]) for v in a], tr["alpha"], atol=1e-15)


def test_pitch_attitude_and_rate_with_the_limit(streamed):
    """theta (deg) and d theta/dt (deg/s) per waypoint, the +-pitch_rate_max lines, and the re-flight's theta."""
    sol, rrd = streamed["sol"], streamed["rrd"]
    tr = sol.trajectory
    _, th = rrd.rows("/flight/theta_deg", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose([v[0] for v in th], np.degrees(tr["theta"]))
    _, rate = rrd.rows("/flight/theta_dot_deg_s", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose([v[0] for v in rate], np.degrees(tr["theta_dot"]))
    times, lim = rrd.rows("/flight/pitch_rate_limit", "Scalars:scalars", "flight_time")
    r = math.degrees(sol.problem.constraints.pitch_rate_max)
    assert len(times) == 2 and all(sorted(v) == pytest.approx([-r, r]) for v in lim)
    fl = sol.resim["flight"]
    _, rth = rrd.rows("/resim/theta_deg", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose([v[0] for v in rth], np.degrees(fl["gamma"] + fl["alpha"]))
    _, texts = rrd.rows("/summary", "TextDocument:text")
    text = texts[-1][0] if isinstance(texts[-1], list) else texts[-1]
    assert "## Verdict" in text and "Reachable envelope" in text


def test_no_pitch_rate_limit_lines_when_it_is_off(streamed, tmp_path):
    sol = streamed["sol"]
    off = dataclasses.replace(sol, problem=sol.problem.replace(constraints={"pitch_rate_max": None}))
    rrd = Rrd(R.record_solution(off, tmp_path / "off.rrd"))
    assert "/flight/pitch_rate_limit" not in rrd.by_entity
    assert rrd.rows("/flight/theta_deg", "Scalars:scalars", "flight_time")[0]


def test_waypoints_are_also_on_the_layer_timeline(streamed):
    sol = streamed["sol"]
    times, vals = streamed["rrd"].rows("/flight/V_m_s", "Scalars:scalars", "layer")
    assert times == list(range(len(sol.path)))
    np.testing.assert_allclose([v[0] for v in vals], sol.trajectory["V"])


def test_vehicle_and_trajectory(streamed):
    rrd, sol, prob = streamed["rrd"], streamed["sol"], streamed["prob"]
    times, pos = rrd.rows("/world/vehicle", "Points3D:positions", "flight_time")
    assert len(times) == len(sol.trajectory["t"])
    r_km = np.linalg.norm(np.asarray([p[0] for p in pos]), axis=1)
    np.testing.assert_allclose(r_km, (prob.mission.R0 + sol.trajectory["h"]) / 1e3, rtol=1e-6)
    _, strips = rrd.rows("/world/trajectory", "LineStrips3D:strips")
    assert len(strips[-1][0]) == len(sol.trajectory["t"])


def test_resim_series_match(streamed):
    fl = streamed["sol"].resim["flight"]
    times, vals = streamed["rrd"].rows("/resim/V_m_s", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose(np.asarray(times) * 1e-9, fl["t"], atol=1e-6)
    np.testing.assert_allclose([v[0] for v in vals], fl["V"])


def test_static_scene(streamed):
    rrd, prob = streamed["rrd"], streamed["prob"]
    _, verts = rrd.rows("/world/earth", "Mesh3D:vertex_positions")
    np.testing.assert_allclose(np.linalg.norm(np.asarray(verts[-1]), axis=1), prob.mission.R0 / 1e3, rtol=1e-6)
    _, uv = rrd.rows("/world/earth", "Mesh3D:vertex_texcoords")
    assert len(uv[-1]) == len(verts[-1])
    _, fmt = rrd.rows("/world/earth", "Mesh3D:albedo_texture_format")
    assert fmt, "the Earth mesh carries its texture"
    _, nodes = rrd.rows("/world/grid/nodes", "Points3D:positions")
    assert len(nodes[-1]) == prob.grid.m * prob.grid.n
    _, orbit = rrd.rows("/world/target_orbit", "LineStrips3D:strips")
    np.testing.assert_allclose(np.linalg.norm(np.asarray(orbit[-1][0]), axis=1),
                               (prob.mission.R0 + prob.mission.h_f) / 1e3, rtol=1e-6)
    _, site = rrd.rows("/world/launch_site", "Points3D:positions")
    u_site, _ = R.flight_plane(prob)
    np.testing.assert_allclose(np.asarray(site[-1][0]), u_site * prob.mission.R0 / 1e3, rtol=1e-6)


def test_summary_text(streamed):
    rrd, sol = streamed["rrd"], streamed["sol"]
    _, texts = rrd.rows("/summary", "TextDocument:text")
    text = texts[-1][0] if isinstance(texts[-1], list) else texts[-1]
    assert sol.status in text and "Solve summary" in text and "flight time" in text
    _, ptexts = rrd.rows("/problem", "TextDocument:text")
    ptext = ptexts[-1][0] if isinstance(ptexts[-1], list) else ptexts[-1]
    assert "## grid" in ptext and "| m | 200 |" in ptext
    names = {c for ch in rrd.by_entity["/summary/values"] for c in ch.to_record_batch().schema.names}
    assert any("flight_time_s" in c for c in names) and any("status" in c for c in names)


def test_rrd_verify_passes(streamed, replayed):
    for path in (streamed["path"], replayed["path"]):
        res = rrd_verify(path)
        assert res.returncode == 0, res.stdout + res.stderr


# ------------------------------------------------------------------ record_solution (the explorer's button)
def test_record_solution_replays_the_same_layers(streamed, replayed):
    assert replayed["out"] == replayed["path"] and replayed["path"].exists()
    a = streamed["rrd"].rows("/world/labels", "Points3D:positions", "layer")
    b = replayed["rrd"].rows("/world/labels", "Points3D:positions", "layer")
    assert a[0] == b[0] == list(range(streamed["prob"].grid.n))
    for pa_, pb_ in zip(a[1], b[1]):
        np.testing.assert_allclose(np.asarray(pa_, float).reshape(-1, 3), np.asarray(pb_, float).reshape(-1, 3))
    assert replayed["rrd"].timelines() == {"layer", "flight_time"}
    ta, va = streamed["rrd"].rows("/flight/q_alpha_Pa_rad", "Scalars:scalars", "flight_time")
    tb, vb = replayed["rrd"].rows("/flight/q_alpha_Pa_rad", "Scalars:scalars", "flight_time")
    assert ta == tb and va == vb


def test_record_solution_after_a_save_round_trip(streamed, tmp_path):
    """A Solution read back from NPZ (as the explorer may hold it) records the same layers."""
    sol = streamed["sol"]
    files = sol.save(tmp_path)
    from solver import Solution
    back = Solution.from_npz(files["npz"])
    out = R.record_solution(back, tmp_path / "back.rrd")
    times, _ = Rrd(out).rows("/world/labels", "Points3D:positions", "layer")
    assert times == list(range(sol.problem.grid.n))


def test_record_solution_from_json_has_no_sweep_but_the_flight(streamed, tmp_path):
    """JSON keeps the trajectory and summary, not the label field: the recording has the flight only."""
    from solver import Solution
    back = Solution.from_json(streamed["sol"].to_json(tmp_path / "s.json"))
    rrd = Rrd(R.record_solution(back, tmp_path / "json.rrd"))
    assert rrd.rows("/world/labels", "Points3D:positions", "layer") == ([], [])
    _, v = rrd.rows("/flight/V_m_s", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose([x[0] for x in v], streamed["sol"].trajectory["V"])


def test_decimation_caps_points_per_layer(streamed, tmp_path):
    out = R.record_solution(streamed["sol"], tmp_path / "dec.rrd", max_points=25)
    rrd = Rrd(out)
    times, pos = rrd.rows("/world/labels", "Points3D:positions", "layer")
    assert len(times) == streamed["prob"].grid.n
    assert max(len(p) for p in pos) == 25
    _, nodes = rrd.rows("/world/grid/nodes", "Points3D:positions")
    assert len(nodes[-1]) == 25 * streamed["prob"].grid.n
    assert out.stat().st_size < streamed["path"].stat().st_size


def test_cli_solve_writes_rrd(tmp_path, capsys):
    from explorer.cli import main
    path = tmp_path / "cli.rrd"
    rc = main(["solve", "--mode", "paper", "--grid.m", "120", "--grid.n", "12", "--grid.K", "20", "--quiet", "--no-resim",
               "--out", str(tmp_path / "out"), "--rrd", str(path), "--rrd-max-points", "40"])
    status = json.loads((tmp_path / "out" / "solution.json").read_text())["status"]
    assert rc == STATUS_EXIT[status]
    assert f"wrote RRD  {path}" in capsys.readouterr().out
    rrd = Rrd(path)
    times, pos = rrd.rows("/world/labels", "Points3D:positions", "layer")
    assert len(times) >= 1 and max(len(p) for p in pos) <= 40
    assert rrd.rows("/resim/V_m_s", "Scalars:scalars", "flight_time") == ([], [])   # --no-resim: no re-flight


def test_dynamic_mode_recording(tmp_path):
    """Dynamic mode: varying labels per layer, dense waypoints (indexed on `layer` at each layer crossing)."""
    dyn = {"n_controls": 7, "gamma_bins": 48, "speed_bin": 90.0, "layers": 16}
    prob = default_problem().replace(options={"mode": "dynamic", "resimulate": False}, dynamic=dyn)
    path = tmp_path / "dyn.rrd"
    rec = R.SolveRecorder(prob, path=path, max_points=60)
    counts = {}

    def on_layer(j, p, reached, state):
        counts[j] = int(np.count_nonzero(reached & np.isfinite(p)))
        rec.on_layer(j, p, reached, state)
    sol = solve(prob, on_layer=on_layer)
    rec.finish(sol)
    rrd = Rrd(path)
    assert rrd.timelines() == {"layer", "flight_time"}
    assert "/world/grid/layers" in rrd.by_entity and "/world/grid/nodes" not in rrd.by_entity
    _, arcs = rrd.rows("/world/grid/layers", "LineStrips3D:strips")
    assert len(arcs[-1]) == len(mode_of(prob).layer_radii(prob))
    times, pos = rrd.rows("/world/labels", "Points3D:positions", "layer")
    assert times == sorted(counts) and [len(p) for p in pos] == [min(counts[j], 60) for j in times]
    ft, h = rrd.rows("/flight/h_km", "Scalars:scalars", "flight_time")
    np.testing.assert_allclose([v[0] for v in h], sol.trajectory["h"] / 1e3)
    lt, hl = rrd.rows("/flight/h_km", "Scalars:scalars", "layer")
    assert lt == list(range(len(lt))) and len(lt) == len(sol.path)
    radii_km = mode_of(prob).layer_radii(prob)[: len(lt)] / 1e3
    # at or above each layer, to layer_crossings' tolerance (a polished end lies within 1 m of the top layer)
    assert np.all(np.asarray([v[0] for v in hl]) + prob.mission.R0 / 1e3 >= radii_km - R.LAYER_REACHED_TOL_M / 1e3)
    assert rrd_verify(path).returncode == 0


# ------------------------------------------------------------------ --connect
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connect_refuses_non_loopback_and_dead_ports():
    with pytest.raises(ConnectionError, match="loopback"):
        R.check_viewer_address("rerun+http://10.1.2.3:9876/proxy")
    with pytest.raises(ConnectionError, match="looks like"):
        R.check_viewer_address("http://127.0.0.1:9876")
    with pytest.raises(ConnectionError, match="no Rerun viewer"):
        R.check_viewer_address(f"rerun+http://127.0.0.1:{_free_port()}/proxy")


def test_cli_connect_without_viewer_is_a_clean_error(tmp_path, capsys):
    from explorer.cli import main
    rc = main(["solve", "--mode", "paper", "--grid.m", "50", "--grid.n", "5", "--grid.K", "10", "--quiet", "--no-resim",
               "--out", str(tmp_path), "--connect", f"rerun+http://127.0.0.1:{_free_port()}/proxy"])
    assert rc == EXIT_NO_VIEWER and "no Rerun viewer" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("rerun") is None, reason="needs the rerun CLI")
@pytest.mark.filterwarnings("ignore:RRD file has no footer")     # `rerun --save` stops on SIGINT without one
def test_connect_streams_to_a_listening_viewer(tmp_path):
    """`rerun --save FILE` stands in for a viewer: it listens on gRPC and writes what it receives."""
    port, out = _free_port(), tmp_path / "received.rrd"
    srv = subprocess.Popen(["rerun", "--bind", "127.0.0.1", "--port", str(port), "--save", str(out)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           env={**os.environ, "RERUN_ANALYTICS": "0"})
    try:
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        for _ in range(100):
            try:
                R.check_viewer_address(url)
                break
            except ConnectionError:
                time.sleep(0.1)
        prob = default_problem().replace(grid={"m": 60, "n": 8, "K": 15},
                                         options={"mode": "paper", "resimulate": False})
        rec = R.SolveRecorder(prob, connect=url)
        sol = solve(prob, on_layer=rec.on_layer)
        assert rec.finish(sol) == url
        time.sleep(1.0)
    finally:
        srv.send_signal(signal.SIGINT)
        try:
            srv.wait(timeout=20)
        except subprocess.TimeoutExpired:
            srv.kill()
            srv.wait()
    rrd = Rrd(out)
    times, _ = rrd.rows("/world/labels", "Points3D:positions", "layer")
    assert times == list(range(sol.summary["layers_done"]))
    assert "/flight/h_km" in rrd.by_entity


# ------------------------------------------------------------------ geometry helpers
def test_flight_plane_is_orthonormal_and_points_downrange():
    prob = default_problem()
    u_site, u_dr = R.flight_plane(prob)
    assert abs(np.linalg.norm(u_site) - 1) < 1e-12 and abs(np.linalg.norm(u_dr) - 1) < 1e-12
    assert abs(u_site @ u_dr) < 1e-12
    mi = prob.mission
    np.testing.assert_allclose(u_site, [math.cos(mi.latitude) * math.cos(mi.longitude),
                                        math.cos(mi.latitude) * math.sin(mi.longitude), math.sin(mi.latitude)])
    # azimuth 90 deg (east): downrange has no north component and points east
    east = np.array([-math.sin(mi.longitude), math.cos(mi.longitude), 0.0])
    np.testing.assert_allclose(u_dr, east, atol=1e-12)
    north = default_problem().replace(mission={"azimuth": 0.0})
    assert R.flight_plane(north)[1][2] > 0
    p = R.plane_points(prob, [mi.R0, mi.R0], [0.0, math.pi / 2])
    np.testing.assert_allclose(p[0], u_site * mi.R0 / 1e3, rtol=1e-6, atol=1e-3)
    np.testing.assert_allclose(p[1], u_dr * mi.R0 / 1e3, rtol=1e-6, atol=1e-3)


def test_uv_sphere_maps_the_equirectangular_texture():
    pos, nrm, uv, tris = R.uv_sphere(2.0, n_lat=8, n_lon=16)
    assert pos.shape == nrm.shape == (9 * 17, 3) and uv.shape == (9 * 17, 2) and tris.shape == (2 * 8 * 16, 3)
    np.testing.assert_allclose(np.linalg.norm(pos, axis=1), 2.0, rtol=1e-6)
    assert uv.min() >= 0 and uv.max() <= 1
    top = np.argmax(pos[:, 2])
    assert uv[top, 1] == 0.0            # north pole is the image's top row
    # lon 0 on the equator (+x) is the image's middle column
    i = np.argmin(np.linalg.norm(pos - [2, 0, 0], axis=1))
    np.testing.assert_allclose(uv[i], [0.5, 0.5], atol=1e-6)
    # outward-facing (counter-clockwise) triangles
    a, b, c = pos[tris[:, 0]], pos[tris[:, 1]], pos[tris[:, 2]]
    n = np.cross(b - a, c - a)
    big = np.linalg.norm(n, axis=1) > 1e-9
    assert np.all(np.einsum("ij,ij->i", n[big], (a + b + c)[big]) > 0)


def test_colormap_and_decimate():
    c = R.colormap(np.array([0.0, 0.5, 1.0, np.inf]))
    assert c.dtype == np.uint8 and c.shape == (4, 3)
    np.testing.assert_array_equal(c[0], [68, 1, 84])
    np.testing.assert_array_equal(c[2], [253, 231, 37])
    assert R.colormap(np.array([3.0, 3.0])).shape == (2, 3)
    assert R.colormap(np.array([])).shape == (0, 3)
    np.testing.assert_array_equal(R.decimate(5, None), np.arange(5))
    np.testing.assert_array_equal(R.decimate(5, 0), np.arange(5))
    d = R.decimate(1000, 10)
    assert len(d) == 10 and d[0] == 0 and d[-1] == 999 and np.all(np.diff(d) > 0)


def test_recorder_needs_a_sink():
    with pytest.raises(ValueError):
        R.SolveRecorder(default_problem())


def test_solver_does_not_import_rerun():
    code = "import sys, solver; from solver import solve; print('rerun' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parent.parent, env={**os.environ, "RERUN_ANALYTICS": "0"})
    assert res.stdout.strip() == "False", res.stderr


# ------------------------------------------------------------------ the paper grid
@pytest.mark.slow
def test_paper_grid_recording_is_practical(tmp_path):
    prob = default_problem().replace(options={"mode": "paper"})
    assert (prob.grid.m, prob.grid.n, prob.grid.K) == (4000, 200, 300)
    path = tmp_path / "paper.rrd"
    spent = [0.0]
    t0 = time.perf_counter()
    rec = R.SolveRecorder(prob, path=path)
    spent[0] += time.perf_counter() - t0

    def on_layer(j, p, reached, state):
        t = time.perf_counter()
        rec.on_layer(j, p, reached, state)
        spent[0] += time.perf_counter() - t
    sol = solve(prob, on_layer=on_layer)
    t = time.perf_counter()
    rec.finish(sol)
    spent[0] += time.perf_counter() - t
    size_mb = path.stat().st_size / 1e6
    print(f"paper grid: {size_mb:.1f} MB, recording {spent[0]:.2f} s, solve {sol.summary['solve_time_s']:.1f} s")
    assert size_mb < 60 and spent[0] < 10
    times, _ = Rrd(path).rows("/world/labels", "Points3D:positions", "layer")
    assert len(times) == sol.summary["layers_done"]
    assert rrd_verify(path).returncode == 0
