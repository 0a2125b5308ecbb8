"""Every loader's error names the file, the line (where one applies) and what was expected, and never quotes the
file: each test feeds a file holding a recognisable secret line and looks for any 6-character piece of it."""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from explorer.cli import main
from solver import ProblemError, Solution, default_problem, load_problem
from solver.model.problem import DataFiles, load_tables
from solver.model.resources import DEFAULT_VEHICLE
from solver.study import StudyError, load_spec
from solver.study.store import JOURNAL, META, PARQUET, ResultStore

REPO = Path(__file__).resolve().parent.parent
SECRET = "root:x:0:0:SECRET-MARKER:/root:/bin/bash"
PASSWD = SECRET + "\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\nbin:x:2:2:bin:/bin:/usr/sbin/nologin\n"
BINARY = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + SECRET.encode() + b"\xff\xfe\n"
FRAGMENT = 6     # characters: no piece of a secret line this long may appear in a message


def fragments(line: str, n: int = FRAGMENT) -> set[str]:
    return {line[i:i + n] for i in range(len(line) - n + 1)}


def check(err: BaseException, path: Path, secrets, line: int | None = None) -> str:
    """err's message is one line, names path (and `line`), and holds no piece of the secret lines."""
    msg = str(err)
    assert "\n" not in msg, msg
    assert str(path) in msg, msg
    rest = msg.replace(str(path), "<file>")   # the file's own name may share letters with its text
    for s in secrets:
        leaked = [f for f in fragments(s) if f in rest]
        assert not leaked, f"{msg!r} quotes {leaked[:3]} of the file"
    if line is not None:
        assert f"<file>, line {line}" in rest, msg
    return msg


def secret_lines(text: str) -> list[str]:
    return [ln for ln in text.split("\n") if "SECRET" in ln or ln.startswith(("daemon", "bin:"))]


@pytest.fixture
def passwd(tmp_path) -> Path:
    p = tmp_path / "passwd"
    p.write_text(PASSWD)
    return p


@pytest.fixture
def binary(tmp_path) -> Path:
    p = tmp_path / "image.png"
    p.write_bytes(BINARY)
    return p


def vehicle_with(tmp_path: Path, old: str, new: str, name: str = "vehicle.toml") -> Path:
    text = DEFAULT_VEHICLE.read_text()
    assert old in text, old
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


def line_of(path: Path, needle: str) -> int:
    return next(i for i, ln in enumerate(path.read_text().split("\n"), 1) if needle in ln)


# ------------------------------------------------------------------ the vehicle TOML (load_problem)

def test_vehicle_file_that_is_not_toml(passwd):
    with pytest.raises(ProblemError) as e:
        load_problem(passwd)
    check(e.value, passwd, secret_lines(PASSWD), line=1)


def test_vehicle_file_that_is_binary(binary):
    with pytest.raises(ProblemError) as e:
        load_problem(binary)
    msg = check(e.value, binary, [SECRET], line=1)
    assert "not UTF-8" in msg


@pytest.mark.parametrize("old,new,needle", [
    ("reference_diameter = 1.5", f'reference_diameter = "{SECRET}"', "reference_diameter"),    # a text value
    ("[vehicle]", f'[vehicle]\n"{SECRET}" = 1.0', "SECRET"),                                     # a key
    ("[vehicle]", f'["{SECRET}"]\nx = 1\n\n[vehicle]', "SECRET"),                                # a table
    ("reference_diameter = 1.5", f'reference_diameter = ["{SECRET}", 2]', "reference_diameter"),  # an array
    ("[vehicle]", f'[vehicle.x]\n"{SECRET}" = 1', "[vehicle.x]"),                               # a table in a table
])
def test_vehicle_file_values_and_keys_are_described_not_quoted(tmp_path, old, new, needle):
    path = vehicle_with(tmp_path, old, new)
    with pytest.raises(ProblemError) as e:
        load_problem(path)
    check(e.value, path, [SECRET], line=line_of(path, needle))


def test_vehicle_file_toml_errors_that_name_a_key(tmp_path):
    """tomllib's own message quotes the key declared twice; ours says what it is."""
    path = tmp_path / "twice.toml"
    path.write_text(f'["{SECRET}"]\na = 1\n["{SECRET}"]\n')
    with pytest.raises(ProblemError) as e:
        load_problem(path)
    assert "declared twice" in check(e.value, path, [SECRET], line=3)


def test_vehicle_file_naming_a_data_file_that_is_not_a_table(tmp_path, passwd):
    path = vehicle_with(tmp_path, "[vehicle]", f'[data]\naero_axial = "{passwd}"\n\n[vehicle]')
    with pytest.raises(ProblemError) as e:
        load_problem(path)
    # the first line is taken for the header: the second is the first row that is not 2 numbers
    check(e.value, passwd, secret_lines(PASSWD), line=2)


def test_cli_with_a_data_file_that_is_not_a_table(passwd, tmp_path, capsys):
    assert main(["solve", "--data.aero_axial", str(passwd), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
    check(err.strip(), passwd, secret_lines(PASSWD), line=2)


# ------------------------------------------------------------------ the data CSV tables

def tables(**paths) -> DataFiles:
    return DataFiles(**{k: str(v) for k, v in paths.items()})


@pytest.mark.parametrize("field", ["aero_axial", "aero_normal_slope", "atmosphere"])
def test_csv_that_is_not_a_table(passwd, binary, field):
    with pytest.raises(ProblemError) as e:
        load_tables(tables(**{field: passwd}))
    check(e.value, passwd, secret_lines(PASSWD), line=2)
    with pytest.raises(ProblemError) as e:
        load_tables(tables(**{field: binary}))
    check(e.value, binary, [SECRET], line=1)


@pytest.mark.parametrize("rows,line,what", [
    (["0.5,0.3", f"1.0,{SECRET}"], 3, "not a number"),
    (["0.5,0.3", f"{SECRET},1,2"], 3, "3 fields"),
    (["0.5,0.3", "0.4,0.2", f"# {SECRET}", "nan,1"], 5, "not finite"),
    (["0.5,0.3", "0.4,0.2"], 3, "strictly increasing"),
    ([f"0.5,0.3"], None, "1 row"),
])
def test_csv_rows_name_their_line(tmp_path, rows, line, what):
    p = tmp_path / "ca.csv"
    p.write_text("\n".join(["Mach,C_A", *rows]) + "\n")
    with pytest.raises(ProblemError) as e:
        load_tables(tables(aero_axial=p))
    assert what in check(e.value, p, [SECRET], line=line)


def test_atmosphere_rows_must_be_positive(tmp_path):
    p = tmp_path / "atm.csv"
    p.write_text(f"# {SECRET}\nh,T,p,rho\n86000,186.9,0.37,6.9e-6\n90000,186.9,-0.18,3.4e-6\n")
    with pytest.raises(ProblemError) as e:
        load_tables(tables(atmosphere=p))
    assert "positive" in check(e.value, p, [SECRET], line=4)


# ------------------------------------------------------------------ study specs (load_spec)

def test_study_spec_that_is_not_toml(passwd, binary):
    with pytest.raises(StudyError) as e:
        load_spec(passwd)
    check(e.value, passwd, secret_lines(PASSWD), line=1)
    with pytest.raises(StudyError) as e:
        load_spec(binary)
    check(e.value, binary, [SECRET], line=1)


@pytest.mark.parametrize("body,needle", [
    (f'[study]\nvehicle = "{SECRET}"\n[[vary]]\nkey = "final.altitude"\nvalues = [2e5]\n', "vehicle ="),
    (f'[study]\nseed = 1\n[[vary]]\nkey = "{SECRET}"\nvalues = [1.0]\n', "key ="),
    (f'[[vary]]\nkey = "final.altitude"\nvalues = ["{SECRET}"]\n', "values ="),
    (f'[study]\nsamples = 2\n[[disperse]]\nkey = "stage.2.vacuum_isp"\ndistribution = "{SECRET}"\nsigma = 1\n',
     "distribution ="),
    (f'[study]\noverrides = {{"dynamic.layers" = "{SECRET}"}}\n[[vary]]\nkey = "final.altitude"\nvalues = [2e5]\n',
     "overrides ="),
    (f'[study]\nname = "x"\n"{SECRET}" = 3\n', "[study]"),
])
def test_study_spec_values_are_described_not_quoted(tmp_path, body, needle):
    p = tmp_path / "spec.toml"
    p.write_text(body)
    with pytest.raises(StudyError) as e:
        load_spec(p)
    check(e.value, p, [SECRET], line=line_of(p, needle))


# ------------------------------------------------------------------ saved solutions (Solution.load)

@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A real solution's files, to damage."""
    from solver import solve
    prob = default_problem(options={"mode": "paper", "resimulate": False}, grid={"m": 60, "n": 12, "K": 12})
    return solve(prob).save(tmp_path_factory.mktemp("saved"))


def test_solution_files_that_are_not_solutions(passwd, binary, tmp_path):
    for name, data in (("a.json", PASSWD.encode()), ("b.npz", PASSWD.encode()), ("c.json", BINARY),
                       ("d.npz", BINARY)):
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(ProblemError) as e:
            Solution.load(p)
        check(e.value, p, secret_lines(PASSWD), line=1 if name in ("a.json", "c.json") else None)


def test_solution_json_with_foreign_content(saved, tmp_path):
    d = json.loads(Path(saved["json"]).read_text())
    cases = {"status.json": dict(d, trajectory={"t": [SECRET]}),
             "problem.json": dict(d, problem=dict(d["problem"], vehicle={SECRET: 1})),
             "value.json": dict(d, problem=dict(d["problem"], grid=dict(d["problem"]["grid"], m=SECRET))),
             "list.json": [SECRET]}
    for name, doc in cases.items():
        p = tmp_path / name
        p.write_text(json.dumps(doc, indent=1))
        with pytest.raises(ProblemError) as e:
            Solution.load(p)
        check(e.value, p, [SECRET])
    p = tmp_path / "cut.json"
    text = json.dumps(d, indent=1)
    p.write_text(text[: len(text) // 2])      # cut off mid-document
    with pytest.raises(ProblemError) as e:
        Solution.load(p)
    assert "JSON error" in check(e.value, p, [SECRET])
    assert Solution.load(saved["json"]).status == Solution.load(saved["npz"]).status   # the real ones still load


def test_solution_npz_with_foreign_content(saved, tmp_path):
    with np.load(saved["npz"]) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    for name, meta_text in (("text.npz", SECRET), ("problem.npz", json.dumps(dict(meta, problem=SECRET)))):
        buf = io.BytesIO()
        np.savez(buf, **dict(arrays, meta=np.array(meta_text)))
        p = tmp_path / name
        p.write_bytes(buf.getvalue())
        with pytest.raises(ProblemError) as e:
            Solution.load(p)
        check(e.value, p, [SECRET])


# ------------------------------------------------------------------ the study store (journal, study.json)

@pytest.fixture
def spec():
    return load_spec(REPO / "assets" / "studies" / "example.toml")


def test_store_meta_that_is_not_json(spec, tmp_path):
    for meta in (SECRET, json.dumps({"fingerprint": SECRET}), json.dumps([SECRET])):
        (tmp_path / META).write_text(meta)
        (tmp_path / JOURNAL).write_text("")
        with pytest.raises(StudyError) as e:
            ResultStore(tmp_path, spec, resume=True)
        msg = check(e.value, tmp_path, [SECRET])
        assert "another study" in msg


def _resumable(spec, folder: Path) -> None:
    """A study folder whose study.json is this spec's, so a resume reads its rows."""
    ResultStore(folder, spec)
    (folder / JOURNAL).write_text("")


def test_store_journal_rows_name_their_line(spec, tmp_path):
    _resumable(spec, tmp_path)
    good = json.dumps([{"sample_id": 0, "status": "optimal"}])
    for bad in (json.dumps([{"sample_id": SECRET}]), json.dumps([SECRET]), json.dumps({SECRET: 1})):
        (tmp_path / JOURNAL).write_text(f"{good}\n{bad}\n{good}\n")
        with pytest.raises(StudyError) as e:
            ResultStore(tmp_path, spec, resume=True)
        check(e.value, tmp_path / JOURNAL, [SECRET], line=2)
    # a line cut off by a kill, or not UTF-8: skipped (its samples run again), the others are kept
    (tmp_path / JOURNAL).write_bytes(f"{good}\n".encode() + BINARY + b"\n" + b'[{"sample_id": 1, "sta')
    assert ResultStore(tmp_path, spec, resume=True).done == {0}


def test_store_parquet_that_is_not_parquet(spec, tmp_path):
    _resumable(spec, tmp_path)
    (tmp_path / PARQUET).write_bytes(BINARY)
    with pytest.raises(StudyError) as e:
        ResultStore(tmp_path, spec, resume=True)
    check(e.value, tmp_path / PARQUET, [SECRET])
