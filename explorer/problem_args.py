"""Command-line flags <-> a Problem: one flag per schema field (its dotted TOML key, in its unit), a few short forms.

explorer.cli reads argv with these; the explorer and the compare report build their Problem from the parsed flags.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from solver import MODES, Budget, Cost, Problem, build_problem, load_problem, mode_class
from solver.model import schema
from solver.model.schema import Spec
from solver.network.budget import DEFAULT_MAX_ARCS, DEFAULT_MAX_MEMORY_GB, GB
from solver.network.modes import choices, variant

SET = "set:"          # argparse dest prefix of a schema field's flag


def _parser_for(spec: Spec):
    """argparse `type` for a schema field: its kind, and its optional word (auto/off)."""
    def parse(text: str):
        t = text.strip()
        if spec.optional and t.lower() == spec.optional:
            return t.lower()          # Spec.check reads the word as None
        if spec.kind == "bool":
            if t.lower() in ("true", "1", "yes", "on"):
                return True
            if t.lower() in ("false", "0", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")
        if spec.kind in ("float", "int"):
            try:
                return int(t) if spec.kind == "int" and t.lstrip("+-").isdigit() else float(t)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected {spec.range_text()}, got {text!r}") from None
        return text
    parse.__name__ = spec.kind    # argparse names the type in its error
    return parse


def _metavar(s: Spec) -> str:
    if s.kind == "int":
        return "N"
    if s.kind == "float":
        return "X" if s.unit == "-" else s.unit.upper().replace(" ", "_")
    return s.kind.upper()


def add_problem_args(ap: argparse.ArgumentParser) -> None:
    """Flags that override the vehicle file: one per schema field, named by its dotted TOML key and in its
    unit (degrees for angles), plus a few short forms."""
    g = ap.add_argument_group("problem (overrides the vehicle file)")
    g.add_argument("--vehicle", type=Path, default=None,
                   help="vehicle/mission TOML (default: the packaged vehicles/default.toml)")
    g.add_argument("--mode", dest=SET + "options.mode", choices=tuple(MODES), default=None,
                   help="arc model, as --options.mode")
    g.add_argument("--layers", type=int, default=None,
                   help="altitude layers of the active mode's network (paper: --grid.n, dynamic: --dynamic.layers)")
    g.add_argument("--weights", type=float, nargs=3, metavar=("W_t", "W_V", "W_gamma"), default=None,
                   help="cost weights, >= 0; scaled to sum to 1")
    g.add_argument("--no-resim", action="store_true", help="skip the solve_ivp re-simulation (--options.resimulate false)")
    for table in schema.TABLES:
        tg = ap.add_argument_group(f"[{table}] in the vehicle file")
        for s in schema.all_specs():
            if s.key.split(".")[0] != table:
                continue
            opts = choices(s)
            unit = "" if s.unit == "-" else f" [{s.unit}]"
            text = f"{s.label}{unit}: {s.range_text() if not opts else 'one of ' + ', '.join(opts)}"
            tg.add_argument(s.flag(), dest=SET + s.key, type=_parser_for(s), choices=opts or None, default=None,
                            metavar=_metavar(s),
                            # argparse formats help with %: a schema text's own "%" is literal
                            help=(text + (f". {s.help}" if s.help else "")).replace("%", "%%"))


def flag_values(args: argparse.Namespace) -> dict:
    """{dotted key: value} of the schema flags given on the command line (short forms included)."""
    out = {k[len(SET):]: v for k, v in vars(args).items() if k.startswith(SET) and v is not None}
    if getattr(args, "weights", None) is not None:
        out.update(zip(("weights.W_t", "weights.W_V", "weights.W_gamma"), args.weights))
    if getattr(args, "no_resim", False):
        out["options.resimulate"] = False
    return out


def problem_from_args(args: argparse.Namespace, defaults: bool = False) -> Problem:
    """The vehicle file's problem with the flags applied. defaults=True first applies the active mode's
    interactive network settings (ArcModel.interactive of every mode, so switching mode in the GUI stays
    interactive too); a flag still wins over them."""
    base = load_problem(args.vehicle)
    values = flag_values(args)
    mode = mode_class(values.get("options.mode", base.options.mode))
    if defaults:
        for m in MODES.values():   # a rotating problem's dynamic network: the 3-D preset (RotatingModel)
            base = base.replace(**variant(m, values.get("model.dynamics", base.model.dynamics)).interactive)
    if getattr(args, "layers", None) is not None:
        values.setdefault(f"{mode.settings}.{mode.layers_field}", args.layers)
    if "grid.m" in values and "grid.K" not in values and base.grid.K > values["grid.m"]:
        values["grid.K"] = values["grid.m"]   # a smaller grid keeps a field of view that fits
    return build_problem(values, base=base, relative_to=Path.cwd())


# ---------------------------------------------------------------------------------------------
# The work budget (solver.network.budget): flags, and the one-line refusal the CLI and the GUI print

def _positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = -1.0
    if not x > 0 or x == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return x


def add_budget_args(ap: argparse.ArgumentParser, confirm: bool) -> None:
    """--max-arcs and --max-memory; confirm: also --yes, which solves a request over them anyway."""
    g = ap.add_argument_group("work budget (each request's cost is estimated before it starts)")
    g.add_argument("--max-arcs", type=_positive_float, default=DEFAULT_MAX_ARCS, metavar="N",
                   help=f"the most work a request may cost, in paper-mode arcs (a dynamic arc counts as the paper arcs "
                        f"its RK4 steps cost; its refinement, polish and a verdict's re-solves count; default "
                        f"{DEFAULT_MAX_ARCS:g}: a minute or two on one core)")
    g.add_argument("--max-memory", type=_positive_float, default=DEFAULT_MAX_MEMORY_GB, metavar="GB",
                   help=f"the most memory the labels of a request may take (default {DEFAULT_MAX_MEMORY_GB:g} GB)")
    if confirm:
        g.add_argument("--yes", action="store_true", help="solve a request over the budget anyway")


def budget_from_args(args: argparse.Namespace) -> Budget:
    return Budget(max_arcs=getattr(args, "max_arcs", DEFAULT_MAX_ARCS),
                  max_memory_gb=getattr(args, "max_memory", DEFAULT_MAX_MEMORY_GB))


def sci(x: float) -> str:
    """6.4e10, 2e9: a count in the messages' short form."""
    mant, exp = f"{x:.1e}".split("e")
    return f"{mant.rstrip('0').rstrip('.')}e{int(exp)}"


def cost_text(cost: Cost) -> str:
    """'about 2.3e8 arcs', or for the dynamic mode 'about 8.2e5 arcs, the work of 4.4e8 paper-mode arcs ...'."""
    if cost.work == cost.arcs:
        return f"about {sci(cost.arcs)} arcs"
    extra = "refinement, polish and verdict solves" if cost.mode.diagnosable else "refinement and polish"
    return f"about {sci(cost.arcs)} arcs, the work of {sci(cost.work)} paper-mode arcs with the {extra}"


def refusal(cost: Cost, budget: Budget) -> str | None:
    """Why a request is over the budget, in one line naming the estimate, the budget, its flag and the fields
    to lower; None when it fits."""
    over = budget.over(cost)
    if over is None:
        return None
    if over == "work":
        return f"{cost_text(cost)} (budget {sci(budget.max_arcs)}, --max-arcs); lower {cost.fields}"
    return (f"about {sci(cost.labels)} labels to keep, {cost.memory / GB:.2g} GB (budget {budget.max_memory_gb:g} GB, "
            f"--max-memory); lower {cost.fields}")
