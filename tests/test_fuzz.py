"""Fuzzing the two ways in: random values on every GUI input through the callbacks a browser's change runs, and
random vehicle files through load_problem and the CLI. No stubs: the real server, worker and loader.

The GUI must never raise (no traceback logged or printed), never hang past its budget, and answer every change
with a request, an `invalid input` or a `refused` line; a vehicle file must load or raise ProblemError with one
line. The vehicle files come from Hypothesis, derandomized; the GUI's changes from a fixed seed (its server keeps
state from change to change, which Hypothesis's replays cannot reproduce): CI runs the same cases every time.
FUZZ_SEED and FUZZ_GUI_CHANGES run other and more GUI changes, to hunt locally.
"""
from __future__ import annotations

import contextlib
import datetime as dt
import io
import json
import logging
import math
import os
import random
import time
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from explorer.app import ExplorerApp, start_problem
from explorer.cli import build_parser, main
from solver import Budget, ProblemError, estimate, flat_values, load_problem
from solver.model import schema
from solver.model.resources import DEFAULT_AXIAL, DEFAULT_VEHICLE
from viser_client import RawClient, wait_for

N_VEHICLES = 500            # random vehicle files through load_problem
CLI_EVERY = 20              # every 20th also through `solve` (25 runs)
DEFAULT_DOC = tomllib.loads(DEFAULT_VEHICLE.read_text())
HUGE_INT = 10 ** 400        # beyond every float


def fuzz(n: int) -> settings:
    """n examples, derandomized (the same ones every run), no shrinking (a failure shows its example as drawn)."""
    return settings(max_examples=n, deadline=None, derandomize=True, phases=(Phase.explicit, Phase.generate),
                    suppress_health_check=list(HealthCheck), database=None)


# ------------------------------------------------------------------ values near and beyond each field's range

def edge_numbers(s: schema.Spec) -> list:
    """A field's range ends, just inside and outside them, and far outside (in its unit)."""
    out = [0, -1, 1, 0.5, 1e300, -1e300, 5e-324, math.nan, math.inf, -math.inf, HUGE_INT, -HUGE_INT]
    for end in (s.lo, s.hi):
        if end is None:
            continue
        step = max(abs(end), 1.0) * 1e-9
        out += [end, end - step, end + step, end * 2 + 1, end - 1e6, math.nextafter(end, math.inf),
                math.nextafter(end, -math.inf)]
    if s.kind == "int":
        out += [int(x) for x in out if isinstance(x, float) and math.isfinite(x) and abs(x) < 1e18] + [2.5]
    return out


def value_for(s: schema.Spec):
    """Random values for field s: in range, at and beyond its ends, and of every other TOML type."""
    numbers = st.one_of(st.sampled_from(edge_numbers(s)),
                        st.floats(min_value=s.lo if s.lo is not None else -1e7,
                                  max_value=s.hi if s.hi is not None else 1e7)
                        .map(lambda x: int(x) if s.kind == "int" else x))
    words = st.sampled_from(["auto", "off", "", "nan", "paper", "dynamic", "planar", "rotating", "quadratic",
                             *s.choices])
    return st.one_of(numbers, words, any_value(), st.booleans())


def any_value():
    """Any TOML value: numbers of every size, text, arrays, tables, dates."""
    scalars = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 30, 10 ** 30),
                        st.sampled_from([HUGE_INT, -HUGE_INT]), st.booleans(), st.text(max_size=12),
                        st.datetimes(min_value=dt.datetime(1, 1, 1), max_value=dt.datetime(9999, 1, 1)))
    return st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                          st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                        max_leaves=5)


# ------------------------------------------------------------------ vehicle documents

def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return "9" * 400 if v >= HUGE_INT else "-" + "9" * 400 if v <= -HUGE_INT else str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)       # a JSON string is a TOML basic string
    if isinstance(v, dt.datetime):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(doc: dict) -> str:
    """doc as TOML: top-level values first, then tables, [[stage]] as an array of tables."""
    head = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in doc.items()
            if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))]
    body = []
    for k, v in doc.items():
        if isinstance(v, dict):
            body += [f"[{json.dumps(k)}]", *(f"{json.dumps(a)} = {toml_value(b)}" for a, b in v.items()), ""]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for t in v:
                body += [f"[[{json.dumps(k)}]]", *(f"{json.dumps(a)} = {toml_value(b)}" for a, b in t.items()), ""]
    return "\n".join(head + [""] + body)


KNOWN = schema.all_specs()


@st.composite
def vehicle_docs(draw) -> dict:
    """The default vehicle with 1-4 mutations: a table or key removed, a value of any type (or near and beyond its
    range), unknown keys and tables, a table that is not one, another number of stages."""
    doc = json.loads(json.dumps(DEFAULT_DOC))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["set", "set", "set", "drop_key", "drop_table", "unknown_key", "unknown_table",
                                   "not_a_table", "stages"]))
        if op == "set":
            s = draw(st.sampled_from(KNOWN))
            n = schema.stage_number(s.key)
            table, name = s.key.split(".")[0], s.key.split(".")[-1]
            if n is None:
                target = doc.get(table)
                if not isinstance(target, dict):
                    target = doc[table] = {}
            else:
                stages = doc.get("stage")
                if not isinstance(stages, list) or not stages or not all(isinstance(x, dict) for x in stages):
                    stages = doc["stage"] = [{}]
                target = stages[min(n, len(stages)) - 1]
            target[name] = draw(value_for(s))
        elif op == "drop_key":
            tables = [t for t in doc.values() if isinstance(t, dict) and t]
            if tables:
                t = draw(st.sampled_from(tables))
                t.pop(draw(st.sampled_from(sorted(t))))
        elif op == "drop_table":
            doc.pop(draw(st.sampled_from(sorted(doc))), None)
        elif op == "unknown_key":
            t = doc.setdefault(draw(st.sampled_from(schema.TABLES)), {})
            if isinstance(t, dict):
                t[draw(st.text(min_size=1, max_size=10))] = draw(any_value())
            elif isinstance(t, list) and t and isinstance(t[0], dict):
                t[0][draw(st.text(min_size=1, max_size=10))] = draw(any_value())
        elif op == "unknown_table":
            doc[draw(st.text(min_size=1, max_size=10))] = {"x": draw(any_value())}
        elif op == "not_a_table":
            doc[draw(st.sampled_from(schema.TABLES))] = draw(any_value())
        else:
            k = draw(st.integers(0, 3))
            doc["stage"] = json.loads(json.dumps((DEFAULT_DOC["stage"] * 2)[:k]))   # copies: DEFAULT_DOC stays
    return doc


@st.composite
def vehicle_texts(draw) -> bytes:
    """A mutated vehicle document as TOML, sometimes broken: cut off, a character or byte inserted or removed."""
    text = toml_text(draw(vehicle_docs())).encode()
    how = draw(st.sampled_from(["as is", "as is", "cut", "insert", "delete", "bytes"]))
    if how == "as is" or not text:
        return text
    i = draw(st.integers(0, len(text) - 1))
    if how == "cut":
        return text[:i]
    if how == "insert":
        return text[:i] + draw(st.sampled_from([b"[", b"]", b"=", b'"', b"\n", b"\x00", b"\xff", b"{", b"'''",
                                                b"[[stage]]\n", b"\\u"])) + text[i:]
    if how == "delete":
        return text[:i] + text[i + 1:]
    return draw(st.binary(max_size=64))


def test_random_vehicle_files_load_or_fail_in_one_line(tmp_path):
    seen = {"loaded": 0, "refused": 0}
    cli_files: list[tuple[Path, bool]] = []

    @fuzz(N_VEHICLES)
    @given(vehicle_texts())
    def load(data: bytes):
        i = sum(seen.values())
        path = tmp_path / f"v{i}.toml"
        path.write_bytes(data)
        try:
            prob = load_problem(path)
            seen["loaded"] += 1
            ok = True
            try:
                estimate(prob)       # what the CLI and the GUI ask before a solve
            except ProblemError as e:   # e.g. a rotating-Earth problem in the paper mode
                assert "\n" not in str(e), repr(str(e))
        except ProblemError as e:
            msg = str(e)
            assert msg and "\n" not in msg and "\r" not in msg, repr(msg)
            seen["refused"] += 1
            ok = False
        if i % CLI_EVERY == 0:
            cli_files.append((path, ok))

    load()
    assert sum(seen.values()) >= N_VEHICLES and seen["refused"] > seen["loaded"] > 0, seen
    bad = [p for p, ok in cli_files if not ok]
    good = [p for p, ok in cli_files if ok][:3]   # a few that load: solved on a small grid, or refused by the budget
    assert len(bad) >= 10, cli_files
    with saved_logging():
        for path in bad + good:
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["solve", "--vehicle", str(path), "--out", str(tmp_path / "out"), "--quiet",
                             "--no-resim", "--max-arcs", "2e7", "--dynamic.layers", "12", "--dynamic.n_controls",
                             "5", "--dynamic.max_labels", "40", "--dynamic.refine_arcs", "0"])
            text = err.getvalue()
            assert "Traceback" not in text + out.getvalue(), text
            if path in bad:
                assert code == 2, (path, code, text)
                lines = [ln for ln in text.splitlines() if ln.strip()]
                assert len(lines) == 1 and lines[0].startswith("error: "), text
            else:
                assert code in (0, 1, 2, 3, 4, 5), (path, code, text)


@contextlib.contextmanager
def saved_logging():
    """explorer.cli.main configures the solver's and the explorer's loggers: put them back after."""
    loggers = [logging.getLogger(n) for n in ("solver", "explorer")]
    state = [(lg.handlers[:], lg.level, lg.propagate) for lg in loggers]
    try:
        yield
    finally:
        for lg, (h, level, prop) in zip(loggers, state):
            lg.handlers[:], lg.level, lg.propagate = h, level, prop


# ------------------------------------------------------------------ the GUI: every schema input, through its callbacks

GUI_CHANGES = int(os.environ.get("FUZZ_GUI_CHANGES", 500))
CHANGES_PER_BURST = 10      # changes in quick succession, then the server must settle
PAUSE_P = 0.1               # the chance of a pause after a change (its solve finishes)
PUT_BACK_P = 0.8            # the chance an invalid value is put back at once
SOCKET_P = 0.3              # the chance a change comes over the websocket (viser's handler, its thread pool)
ANSWER_S = 10.0             # s: a change sent over the websocket is answered within this
GUI_SEED = int(os.environ.get("FUZZ_SEED", 20250101))
#: Small enough that an accepted request solves in seconds, large enough for the start-up problem in each mode
#: (the 3-D one's estimate is 1.3e8): the fuzz runs into the budget's refusals too.
FUZZ_BUDGET = dict(max_arcs=1.5e8, max_memory_gb=0.2)
SETTLE_S = 180.0            # s: a burst's last request, its polish, re-simulation, certification and program flight
START = ["--mode", "paper", "--grid.m", "120", "--grid.n", "20", "--grid.K", "20", "--dynamic.layers", "12",
         "--dynamic.n_controls", "5", "--dynamic.max_labels", "40", "--dynamic.gamma_bins", "32",
         "--dynamic.polish_knots", "3", "--dynamic.refine_arcs", "3"]
JUNK = ["/etc/passwd", "", "nope", "../../etc/shadow", "\x00", "a" * 300]
#: A burst's (mode, dynamics): the paper grid twice as often (its solves are the quick ones), the 3-D dynamic
#: network; the planar dynamic one is reached by changes (each of its results is also certified by collocation,
#: in the background: 326 s of a 392 s run that started a quarter of its bursts there).
BURST_STARTS = [("paper", "planar"), ("paper", "planar"), ("dynamic", "rotating")]


class Errors(logging.Handler):
    """Every record at ERROR or above, or with a traceback."""

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record):
        if record.levelno >= logging.ERROR or record.exc_info:
            self.records.append(record)


@pytest.fixture(scope="module")
def fuzz_app(tmp_path_factory):
    tables = tmp_path_factory.mktemp("tables")
    (tables / "ca.csv").write_text(DEFAULT_AXIAL.read_text())
    (tables / "broken.csv").write_text("Mach,C_A\n0.5,x\n")
    out = tmp_path_factory.mktemp("out")
    args = build_parser().parse_args(["explore", "--port", "0", "--out", str(out), *START])
    a = ExplorerApp(start_problem(args), port=0, out=out, budget=Budget(**FUZZ_BUDGET), data_dirs=[tables]).start()
    assert a.wait_idle(SETTLE_S)
    yield a
    a.stop()


def number_values(s: schema.Spec, lo: float, hi: float):
    """Values for a number input: uniform in its range, spread over it (large ones too), its ends and beyond."""
    edges = edge_numbers(s)
    spread = [lo + f * (hi - lo) for f in (0.0, 0.001, 0.01, 0.1, 0.5, 1.0)]

    def draw(rng):
        u = rng.random()
        if u < 0.5:
            return rng.randint(int(lo), int(hi)) if s.kind == "int" else rng.uniform(lo, hi)
        return rng.choice(spread) if u < 0.7 else rng.choice(edges)
    return draw


def text_values(rng) -> str:
    alphabet = "abcXYZ019 ._-/\\:'\"[]{}\n\x00\u00e9\u4e2d\U0001f680"
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 30)))


def choice_values(options):
    """A dropdown's options, and what a tampered client could send instead."""
    options = tuple(options)
    return lambda rng: rng.choice(options) if rng.random() < 0.7 else rng.choice(JUNK + [text_values(rng)])


def gui_inputs(app) -> list[tuple[str, object, object]]:
    """(name, handle, draw(rng) -> value) of every input the schema's fields generate (a field's value and its
    auto/off box), and the vehicle dropdown."""
    out = []
    for key, f in app.controls.fields.items():
        s = f.spec
        if f.none_box is not None:
            out.append((f"{key} ({s.optional})", f.none_box, lambda rng: rng.random() < 0.5))
        h = f.handle
        if s.kind in ("float", "int"):
            draw = number_values(s, h.min if h.min is not None else -1e7, h.max if h.max is not None else 1e7)
        elif s.kind == "bool":
            draw = lambda rng: rng.random() < 0.5   # noqa: E731
        elif s.kind == "str":
            draw = text_values
        else:
            draw = choice_values(h.options)
        out.append((key, h, draw))
    out.append(("vehicle file", app.controls.vehicle, choice_values(app.controls.vehicle.options)))
    return out


def as_sent(handle, v):
    """v as the handle's type, as viser casts what a client sends (None: viser itself refuses it)."""
    try:
        return type(handle.value)(v)
    except (TypeError, ValueError, OverflowError):
        return None


def answered(app) -> str | None:
    """How the last change was answered: "solving" (a request), or a one-line "invalid" or "refused"."""
    if app.answer is None:
        return None
    kind, what = app.answer
    if kind == "solving":
        return kind
    return kind if isinstance(what, str) and what and "\n" not in what else None


def sendable(v) -> bool:
    """Whether msgpack can carry v (an int beyond 64 bits it cannot: such a change is set on the server side)."""
    return not (isinstance(v, int) and not isinstance(v, bool) and not -2 ** 63 <= v < 2 ** 64)


def test_random_gui_changes_never_raise_hang_or_go_unanswered(fuzz_app, capfd):
    """GUI_CHANGES changes from a fixed seed, in bursts from the start-up values: most set on the handle (its
    callbacks run at once, on this thread), some sent over the websocket as a browser's drag is (viser's handler
    casts the value and runs the callbacks in its thread pool); a pause after some (the request's solve finishes).
    After each burst the server settles, and nothing was raised, logged as an error or printed as a traceback."""
    app = fuzz_app
    rng = random.Random(GUI_SEED)
    client = RawClient(app)
    inputs = gui_inputs(app)
    start = flat_values(app.start_problem)
    errors = Errors()
    loggers = [logging.getLogger(n) for n in ("", "explorer", "solver", "viser")]
    for lg in loggers:
        lg.addHandler(errors)
    counts = {"changes": 0, "sent": 0, "solving": 0, "invalid": 0, "refused": 0, "bursts": 0}
    recent: list[tuple[str, object, str]] = []   # the last changes, for a failure's message

    def state() -> str:
        """The last changes and the solved problem's values that differ from the start's, for a failure."""
        prob = app.last_requested
        diff = {k: v for k, v in flat_values(prob).items() if v != start.get(k)} if prob is not None else {}
        return f"last changes {recent[-5:]}; the problem solved differs from the start in {diff}"

    slowest = [0.0, ""]
    settled: dict[str, float] = {}   # s spent settling, by the last request's mode and dynamics
    invalid_fields: dict[str, int] = {}   # refusals by the field they name

    def check_settled():
        t0 = time.monotonic()
        assert app.wait_idle(SETTLE_S), f"the server did not settle within {SETTLE_S} s; {state()}"
        dt = time.monotonic() - t0
        prob = app.last_requested
        kind = "none" if prob is None else f"{prob.options.mode}/{prob.model.dynamics}"
        settled[kind] = settled.get(kind, 0.0) + dt
        if dt > slowest[0]:
            slowest[:] = dt, state()
        assert not errors.records, "\n".join([logging.Formatter().format(r) for r in errors.records] + [state()])
        status = app.panels.status.content
        assert not status.startswith("**error**"), f"{status}\n{state()}"
        captured = capfd.readouterr()
        assert "Traceback" not in captured.err + captured.out, (captured.err[-3000:], recent[-5:])

    try:
        while counts["changes"] < GUI_CHANGES:
            # Each burst starts from the start-up values (set without change events), so that most changes are
            # solved rather than all refused after an invalid one.
            mode = rng.choice(BURST_STARTS)   # from the paper grid, the planar or the 3-D dynamic network
            app.controls.set_values({**start, "options.mode": mode[0], "model.dynamics": mode[1]})
            app.controls.vehicle.value = next(iter(app.controls.vehicles))
            for _ in range(CHANGES_PER_BURST):
                name, h, draw = rng.choice(inputs)
                v = as_sent(h, draw(rng))
                if v is None or v == h.value:   # viser drops it, or nothing changes: no callback runs
                    continue
                before = h.value
                for value in (v, before):
                    app.answer = None
                    if sendable(value) and rng.random() < SOCKET_P:
                        client.set(h, value=value)   # as a browser sends it
                        assert wait_for(lambda: app.answer is not None, ANSWER_S), (name, value, "not answered")
                        counts["sent"] += 1
                    else:
                        h.value = value               # the same callbacks, run at once on this thread
                    counts["changes"] += 1
                    kind = answered(app)
                    recent.append((name, value, kind))
                    assert kind is not None, (name, value, app.answer, app.panels.status.content)
                    counts[kind] += 1
                    if kind == "invalid":
                        why = str(app.answer[1]).split(":")[0]
                        invalid_fields[why] = invalid_fields.get(why, 0) + 1
                    # An invalid value is mostly put back (as a user would), so that later changes are solved.
                    if kind != "invalid" or rng.random() < 1.0 - PUT_BACK_P:
                        break
                if rng.random() < PAUSE_P:       # a pause: this request's solve finishes
                    check_settled()
            check_settled()
            counts["bursts"] += 1
    finally:
        client.close()
        for lg in loggers:
            lg.removeHandler(errors)
    print(counts, "settling, s:", {k: round(v, 1) for k, v in settled.items()}, "most invalid:",
          sorted(invalid_fields.items(), key=lambda kv: -kv[1])[:8], f"slowest settle {slowest[0]:.1f} s: {slowest[1]}")
    assert counts["solving"] and counts["invalid"] and counts["refused"], counts
