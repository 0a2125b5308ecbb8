"""The configuration reference as a markdown table, rendered from the schema and the default vehicle file.

One row a key: its dotted vehicle-file key (also its command-line flag), unit, range, the default problem's
value (assets/vehicles/default.toml, with the Problem's built-in defaults for the keys it leaves out) and
what it means. A stage field is one row, `stage.N.<field>`, with the defaults of stage 1 and stage 2; a booster
group's field is one row, `booster.N.<field>` (the default vehicle has no boosters).
The README's configuration reference is this table (scripts/config_reference.py writes it there, and
tests/test_docs.py checks it has not drifted), so the reference cannot disagree with the code.
"""
from __future__ import annotations

from typing import Any

from . import schema
from .problem import Problem, default_problem

_RANGE_PREFIXES = ("a finite number in ", "an integer in ")


def _cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _range(s: schema.Spec) -> str:
    """Spec.range_text() without the words and the unit the other columns give."""
    if s.registry:
        return f"a registered {s.registry[:-1] if s.registry.endswith('s') else s.registry} name"
    if s.kind == "path":
        return "a file path; empty: the packaged file"
    text = s.range_text()
    integer = text.startswith("an integer in ")
    for prefix in _RANGE_PREFIXES:
        if text.startswith(prefix):
            text = text[len(prefix):]
    if s.unit != "-":
        text = text.replace(f" {s.unit}", "", 1)
    if s.kind == "choice":
        text = text.replace("one of ", "").replace("'", "")
    return ("integer " if integer else "") + text


def _value(s: schema.Spec, si: Any) -> str:
    """A default in the user's unit, as the vehicle file writes it."""
    v = s.from_si(si)
    if v is None:
        return s.optional or "none"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.10g}"
    if s.kind == "path" and v == "":
        return "(packaged)"
    return str(v)


def _default(s: schema.Spec, problem: Problem) -> str:
    if s.section == schema.STAGE:
        return " / ".join(_value(s, getattr(st, s.attr)) for st in problem.vehicle.stages)
    if s.section == schema.BOOSTER:   # the default vehicle has none: the field's own default, if any
        import dataclasses
        from .problem import Booster
        f = next(f for f in dataclasses.fields(Booster) if f.name == s.attr)
        return "(required)" if f.default is dataclasses.MISSING else _value(s, f.default)
    return _value(s, getattr(getattr(problem, s.section), s.attr))


def _meaning(s: schema.Spec) -> str:
    label = s.label or s.attr
    return f"{label}: {s.help}" if s.help else label


def config_reference_markdown(problem: Problem | None = None) -> str:
    """The table: key | unit | range | default | meaning, one row a key of `schema.SPECS` (stage fields once,
    as stage.N.<field>, with "stage 1 / stage 2" defaults). `problem` gives the defaults (the default problem
    when None)."""
    prob = default_problem() if problem is None else problem
    rows = ["| key | unit | range | default | meaning |", "|---|---|---|---|---|"]
    for s in schema.SPECS:
        unit = "" if s.unit == "-" else s.unit
        rows.append(f"| `{s.key}` | {_cell(unit)} | {_cell(_range(s))} | {_cell(_default(s, prob))} "
                    f"| {_cell(_meaning(s))} |")
    return "\n".join(rows) + "\n"
