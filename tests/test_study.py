"""Studies (solver.study): the spec's checks and seeds, and the runs on Dask: 1 and 2 local workers give the
same table, a driver killed with SIGKILL resumes without recomputing a finished sample, a sample that raises
is recorded, and a scheduler and a worker started as separate processes run the same study.

Every run solves a tiny grid (20 layers, 32 gamma bins, 5 controls, no re-simulation, no verdict), 0.1-0.5 s
a sample, so the cost is mostly the clusters' start and the workers' Numba cache load.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from solver.model.problem import flat_values
from solver.study import StudyError, deterministic, load_spec, parse_spec, read_table, run_study
from solver.study.report import lower_bound, reach_statement
from solver.study.run import RAISE_ENV, Batcher
from solver.study.spec import Sample
from solver.study.store import JOURNAL, PARQUET, ResultStore, finished_rows

REPO = Path(__file__).resolve().parents[1]
TINY = {"dynamic.layers": 20, "dynamic.gamma_bins": 32, "dynamic.n_controls": 5, "options.resimulate": False}
SPEC = """\
[study]
name = "tiny"
vehicle = "assets/vehicles/default.toml"
seed = 5
samples = 6
verdict = false
overrides = {"dynamic.layers" = 20, "dynamic.gamma_bins" = 32, "dynamic.n_controls" = 5, "options.resimulate" = false}

[[vary]]
key = "vehicle.upper_mass"
values = [140.0, 160.0]

[[disperse]]
key = "stage.2.vacuum_isp"
distribution = "normal"
sigma_rel = 0.005

[[disperse]]
key = "stage.1.inert_mass"
distribution = "uniform"
half_width = 20.0
"""
N_SAMPLES = 12


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != RAISE_ENV}
    env.update(extra)
    return env


def _kill_group(p: subprocess.Popen) -> None:
    """SIGKILL a process started with start_new_session and everything in its process group."""
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait(timeout=30)


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("spec") / "tiny.toml"
    p.write_text(SPEC)
    return p


@pytest.fixture(scope="module")
def reference(spec_file, tmp_path_factory):
    """The study run once, uninterrupted, on one local worker."""
    out = tmp_path_factory.mktemp("ref")
    res = run_study(load_spec(spec_file), out, workers=1, progress=False)
    return res, out


def _doc(**tables) -> dict:
    doc = {"study": {"seed": 1, "samples": 4, "overrides": dict(TINY)},
           "disperse": [{"key": "stage.2.vacuum_isp", "sigma_rel": 0.005}]}
    doc.update(tables)
    return doc


# ---------------------------------------------------------------------------------------------- the spec

@pytest.mark.parametrize("change, text", [
    (dict(vary=[{"key": "vehicle.upper_mas", "values": [1.0]}]),
     "[[vary]] 1 key: unknown key (did you mean 'vehicle.upper_mass'?)"),
    (dict(vary=[{"key": "final.altitude", "values": [2e5, -1.0]}]),
     "[[vary]] 1 values[1]: final.altitude: must be a finite number in (0, 2e+06] m, got -1.0"),
    (dict(vary=[{"key": "final.altitude", "values": []}]), "[[vary]] 1 values: must be a non-empty list"),
    (dict(disperse=[{"key": "stage.2.vacuum_isp", "distribution": "gauss", "sigma": 1.0}]),
     "[[disperse]] 1 distribution: must be one of 'normal', 'uniform', got a string of 5 characters"),
    (dict(disperse=[{"key": "stage.2.vacuum_isp", "half_width": 1.0}]),
     "[[disperse]] 1 half_width: does not apply to a normal distribution"),
    (dict(disperse=[{"key": "stage.2.vacuum_isp", "sigma": 1.0, "sigma_rel": 0.1}]),
     "takes exactly one of sigma_rel (relative to the base value) or sigma (in s), got sigma_rel, sigma"),
    (dict(disperse=[{"key": "stage.2.vacuum_isp", "sigma_rel": -0.1}]), "[[disperse]] 1 sigma_rel: must be a finite"),
    (dict(disperse=[{"key": "dynamic.layers", "sigma": 1.0}]), "'dynamic.layers' is an integer field"),
    (dict(disperse=[{"key": "stage.2.vacuum_isp", "sigma": 1.0, "bins": 3}]),
     "[[disperse]] 1: unknown key (known: key, distribution, "),
    (dict(study={"samples": 4, "sede": 3}), "[study]: unknown key (did you mean 'seed'?)"),
    (dict(study={"samples": 0}), "[study] samples: must be an integer >= 1, got 0"),
    (dict(study={}), "[study] samples: missing"),
    (dict(study={"samples": 2, "vehicle": "no/such.toml"}), "[study] vehicle: no such file (looked in"),
    (dict(study={"samples": 2, "overrides": {"dynamic": {"layerz": 3}}}),
     "[study] overrides: unknown key (did you mean 'dynamic.layers'?)"),
    (dict(study={"samples": 2, "overrides": {"dynamic.layers": 1}}),
     "[study] overrides: dynamic.layers: must be an integer in [2, 10000], got 1"),
    (dict(study={"samples": 2, "batch_size": 0}), "[study] batch_size: must be an integer >= 1, got 0"),
    (dict(grid={}), "spec: unknown key (known: study, vary, disperse)"),
])
def test_spec_errors_name_the_field(change, text):
    with pytest.raises(StudyError) as e:
        parse_spec(_doc(**change))
    assert text in str(e.value)


def test_spec_without_trade_or_dispersion():
    with pytest.raises(StudyError, match=r"needs \[\[vary\]\] entries .* \[\[disperse\]\] entries"):
        parse_spec({"study": {}})
    with pytest.raises(StudyError, match=r"\[study\] samples: needs \[\[disperse\]\]"):
        parse_spec({"study": {"samples": 3}, "vary": [{"key": "final.altitude", "values": [2e5]}]})


def test_cli_bad_spec_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[vary]]\nkey = "vehicle.upper_mas"\nvalues = [1.0]\n')
    r = subprocess.run([sys.executable, str(REPO / "launch.py"), "study", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120, env=_env())
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.strip() == (f"error: [[vary]] 1 key: unknown key (did you mean 'vehicle.upper_mass'?) "
                                f"({bad}, line 2)")


def test_packaged_specs_parse():
    for name in ("example", "trade_altitude_mass", "dispersion_default"):
        spec = load_spec(REPO / "assets" / "studies" / f"{name}.toml")
        assert spec.n_samples == {"example": 40, "trade_altitude_mass": 40, "dispersion_default": 500}[name]
        assert not any(s.invalid for s in spec.build_samples())


def test_example_resolves_from_any_folder(tmp_path, monkeypatch):
    """The example names assets/vehicles/default.toml: from another folder it is the packaged file."""
    monkeypatch.chdir(tmp_path)
    spec = load_spec(REPO / "assets" / "studies" / "example.toml")
    assert spec.vehicle.name == "default.toml" and spec.vehicle.is_file()


def test_seeds_depend_only_on_seed_and_index():
    a = parse_spec(_doc(vary=[{"key": "vehicle.upper_mass", "values": [140.0, 160.0]}]))
    b = parse_spec(_doc(study={"seed": 1, "samples": 7, "overrides": dict(TINY)},
                        vary=[{"key": "vehicle.upper_mass", "values": [140.0, 160.0, 180.0]}]))
    sa, sb = a.build_samples(), b.build_samples()
    assert [s.id for s in sa] == list(range(8)) and [(s.trade_index, s.mc_index) for s in sa[3:5]] == [(0, 3), (1, 0)]
    draws = lambda samples: {(s.trade_index, s.mc_index): s.values["stage.2.vacuum_isp"] for s in samples}
    da, db = draws(sa), draws(sb)
    assert all(da[k] == db[k] for k in da)          # more samples or trade points leave each draw as it was
    base = flat_values(a.base)["stage.2.vacuum_isp"]
    for (t, k), v in da.items():                    # and the draw is numpy's generator seeded (seed, t, k)
        assert v == base * (1 + 0.005 * np.random.default_rng([1, t, k]).standard_normal())
    c = parse_spec(_doc(study={"seed": 2, "samples": 4, "overrides": dict(TINY)}))
    assert draws(c.build_samples()) != draws(parse_spec(_doc()).build_samples())
    assert [s.values for s in a.build_samples()] == [s.values for s in sa]


def test_spreads_relative_absolute_and_invalid_draws():
    doc = _doc(study={"seed": 3, "samples": 200, "overrides": dict(TINY)},
               vary=[{"key": "vehicle.upper_mass", "values": [100.0, 200.0]}],
               disperse=[{"key": "vehicle.upper_mass", "distribution": "uniform", "half_width_rel": 0.1},
                         {"key": "stage.2.inert_mass", "distribution": "normal", "sigma": 250.0}])
    spec = parse_spec(doc)
    samples = spec.build_samples()
    for t, centre in enumerate((100.0, 200.0)):     # relative to the trade point's value
        m = np.array([s.values["vehicle.upper_mass"] for s in samples if s.trade_index == t])
        assert np.all(np.abs(m - centre) <= 0.1 * centre) and np.ptp(m) > 0.15 * centre
    inert = np.array([s.values["stage.2.inert_mass"] for s in samples])
    assert 150 < inert.std() < 350 and abs(inert.mean() - 400) < 50
    bad = [s for s in samples if s.invalid]         # 400 kg - 1.6 sigma < 0: about 5 % of the draws
    assert bad and all(s.values["stage.2.inert_mass"] < 0 for s in bad)
    assert "stage.2.inert_mass: must be a finite number in [0, 1e+07] kg" in bad[0].invalid


def test_confidence_bound():
    assert lower_bound(230, 230) >= 0.99 > lower_bound(229, 229)
    from scipy.stats import beta
    assert lower_bound(95, 100) == pytest.approx(beta.ppf(0.10, 95, 6))
    assert lower_bound(0, 10) == 0.0
    assert reach_statement(230, 230).startswith("reaches orbit in >= 99.0 % of cases at 90 % confidence")


def test_batches_aim_at_ten_seconds():
    samples = [Sample(i, 0, i, {}) for i in range(1000)]
    b = Batcher(samples, slots=2)
    assert len(b.next()) == 1                                 # untimed: one sample a task
    b.observe([{"wall_time_s": 0.5}] * 3)
    assert len(b.next()) == 20                                # 10 s / 0.5 s
    b = Batcher(samples[:30], slots=2)
    b.observe([{"wall_time_s": 0.1}])
    assert len(b.next()) == 7                                 # a fair share of what is left, not 100
    assert len(Batcher(samples, slots=2, fixed=5).next()) == 5


def test_store_refuses_other_results(tmp_path, spec_file):
    spec = load_spec(spec_file)
    store = ResultStore(tmp_path, spec)
    store.add([{"sample_id": 0, "trade_index": 0, "mc_index": 0, "status": "optimal"}])
    with pytest.raises(StudyError, match="holds the results of a study already"):
        ResultStore(tmp_path, spec)
    other = parse_spec(_doc())
    with pytest.raises(StudyError, match="are of another study"):
        ResultStore(tmp_path, other, resume=True)
    assert ResultStore(tmp_path, spec, resume=True).done == {0}


# ---------------------------------------------------------------------------------------------- running

def test_table_and_report(reference):
    res, out = reference
    t = res.table
    assert t.num_rows == N_SAMPLES and t.column("sample_id").to_pylist() == list(range(N_SAMPLES))
    assert {"vehicle.upper_mass", "stage.2.vacuum_isp", "stage.1.inert_mass", "status", "message",
            "propellant_left_kg", "flight_time_s", "dV_rel", "dgamma_deg", "max_q_pa", "max_q_alpha",
            "max_pitch_rate_deg_s", "solve_time_s", "envelope_inside", "binding", "resim_final_dh_m"} <= set(t.column_names)
    assert set(t.column("status").to_pylist()) <= {"optimal", "tolerance_not_met", "infeasible"}
    assert t.column("status").to_pylist().count("optimal") >= N_SAMPLES // 2
    assert pq.read_table(out / PARQUET).equals(t)
    assert (out / "results.csv").read_text().count("\n") == N_SAMPLES + 1
    assert not (out / JOURNAL).exists()
    md = (out / "report.md").read_text()
    assert "reaches orbit in >=" in md and "at 90 % confidence" in md and "P1" in md
    for png in ("trade.png", "dispersion.png"):
        assert (out / png).stat().st_size > 10_000 and f"]({png})" in md


def test_one_and_two_workers_give_the_same_table(reference, spec_file, tmp_path):
    res1, _ = reference
    res2 = run_study(load_spec(spec_file), tmp_path, workers=2, batch_size=2, progress=False)
    assert res2.workers == 2
    assert len(set(res2.table.column("worker").to_pylist())) == 2      # both solved samples
    assert deterministic(res2.table).equals(deterministic(res1.table))


def test_sigkill_then_resume(reference, spec_file, tmp_path):
    """SIGKILL the driver (and its workers) mid-study; --resume recomputes only the unfinished samples."""
    out = tmp_path / "out"
    cmd = [sys.executable, str(REPO / "launch.py"), "study", str(spec_file), "--out", str(out), "--workers", "1",
           "--batch-size", "1", "--quiet"]
    p = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=_env())
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and p.poll() is None:
            if (out / PARQUET).exists() and pq.read_metadata(out / PARQUET).num_rows >= 2:
                break
            time.sleep(0.05)
        assert p.poll() is None, p.stdout.read().decode()
    finally:
        _kill_group(p)                       # the driver and its worker processes (one session)
    before = finished_rows(out)
    assert 2 <= len(before) < N_SAMPLES, len(before)
    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300, env=_env())
    assert r.returncode == 0, r.stdout + r.stderr
    t = read_table(out)
    assert deterministic(t).equals(deterministic(reference[0].table))
    rows = {r["sample_id"]: r for r in t.to_pylist()}
    for i, old in before.items():                                 # finished samples kept, not recomputed
        assert (rows[i]["run_id"], rows[i]["finished_at"]) == (old["run_id"], old["finished_at"])
    new_runs = {rows[i]["run_id"] for i in rows if i not in before}
    assert len(new_runs) == 1 and not new_runs & {r["run_id"] for r in before.values()}
    assert f"{N_SAMPLES} samples ({N_SAMPLES - len(before)} run now)" in r.stdout


def test_a_sample_that_raises_is_recorded(tmp_path, monkeypatch):
    doc = _doc(study={"seed": 11, "samples": 6, "verdict": False, "overrides": dict(TINY)},
               disperse=[{"key": "stage.2.inert_mass", "distribution": "uniform", "half_width": 800.0}])
    spec = parse_spec(doc)
    samples = spec.build_samples()
    invalid = [s.id for s in samples if s.invalid]
    valid = [s.id for s in samples if not s.invalid]
    assert invalid and len(valid) >= 2, [s.values for s in samples]
    monkeypatch.setenv(RAISE_ENV, str(valid[0]))                 # the workers inherit it
    res = run_study(spec, tmp_path, workers=1, progress=False)
    rows = res.table.to_pylist()
    assert len(rows) == 6
    assert rows[valid[0]]["status"] == "error"
    assert rows[valid[0]]["message"] == f"RuntimeError: injected failure of sample {valid[0]} ({RAISE_ENV})"
    assert all(rows[i]["status"] == "invalid" and "stage.2.inert_mass" in rows[i]["message"] for i in invalid)
    assert all(rows[i]["status"] not in ("error", "invalid") for i in valid[1:])
    md = (tmp_path / "report.md").read_text()
    assert "injected failure" in md and "error 1" in md


def test_existing_scheduler_and_worker(reference, spec_file, tmp_path):
    """`dask scheduler` and `dask worker` as separate processes on loopback; the study sent with --scheduler."""
    sched_file = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    procs = []
    try:
        procs.append(subprocess.Popen(dask + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                              "--scheduler-file", str(sched_file)],
                                      start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(dask + ["worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                                      start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env=_env()))
        out = tmp_path / "out"
        r = subprocess.run([sys.executable, str(REPO / "launch.py"), "study", str(spec_file), "--out", str(out),
                            "--scheduler", address, "--quiet"], capture_output=True, text=True, timeout=300, env=_env())
        assert r.returncode == 0, r.stdout + r.stderr
        assert "on 1 worker thread(s)" in r.stdout
        assert deterministic(read_table(out)).equals(deterministic(reference[0].table))
    finally:
        for p in procs:
            _kill_group(p)
