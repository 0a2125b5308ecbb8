"""A study's report: report.md with the trade curves, the dispersion histograms (P1, P50, P99), the share of
samples that reach orbit with a one-sided confidence bound, and the samples that did not.

Plots use matplotlib's Figure with the Agg canvas directly (no pyplot, no global backend switch).
"""
from __future__ import annotations

import io
import math
from collections import Counter
from pathlib import Path

import numpy as np

from ..model import schema
from ..model.problem import flat_values
from ..network.solution import atomic_write
from .spec import StudySpec

CONFIDENCE = 0.90
REACHED = "optimal"          # the status of a sample that reaches the target orbit within the tolerances
MARGIN = "propellant_left_kg"
#: (column, label, unit, format) of the dispersion tables and histograms.
METRICS = (
    (MARGIN, "margin (last-stage propellant left)", "kg", ".1f"),
    ("flight_time_s", "flight time", "s", ".2f"),
    ("max_q_alpha", "max |q alpha|", "Pa rad", ".0f"),
    ("max_q_pa", "max q", "Pa", ".0f"),
    ("dV_rel", "terminal speed error dV/V_f", "-", ".5f"),
    ("dgamma_deg", "terminal flight-path error", "deg", ".3f"),
    ("max_pitch_rate_deg_s", "max pitch rate", "deg/s", ".3f"),
)
HIST_METRICS = 4             # the first METRICS plotted as histograms
MAX_OVERLAY = 6              # trade points overlaid in one histogram; more are pooled
MAX_LISTED = 25              # samples listed that did not reach orbit
PERCENTILES = (1, 50, 99)
SAME = 1e-6                  # relative spread below which a histogram's samples count as one value


def lower_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson lower confidence bound of a success share from k successes in n trials.

    With no failure (k = n) it is the order-statistics bound (1 - confidence)^(1/n): 230 of 230 gives 0.990.
    """
    if n <= 0 or k <= 0:
        return 0.0
    if k == n:
        return (1.0 - confidence) ** (1.0 / n)
    from scipy.stats import beta
    return float(beta.ppf(1.0 - confidence, k, n - k + 1))


def reach_statement(k: int, n: int, confidence: float = CONFIDENCE) -> str:
    """'reaches orbit in >= 99.0 % of cases at 90 % confidence (230 of 230 samples)', the share rounded down."""
    if n == 0:
        return "no sample was solved"
    lo = math.floor(lower_bound(k, n, confidence) * 1000) / 10
    return (f"reaches orbit in >= {lo:.1f} % of cases at {confidence * 100:.0f} % confidence "
            f"({k} of {n} samples, {100 * k / n:.1f} %)")


def _fmt(v, f=".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, float):
        return format(v, f)
    return str(v)


def _shown(path: Path) -> str:
    """A path relative to the working folder when it lies inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _md(text: str) -> str:
    """Text for a markdown table cell."""
    return str(text).replace("|", "\\|")


def _key_label(key: str) -> str:
    unit = schema.spec(key).unit
    return key if unit == "-" else f"{key} ({unit})"


def _png(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return atomic_write(path, buf.getvalue())


def _values(rows: list[dict], col: str) -> np.ndarray:
    return np.array([r[col] for r in rows if r.get(col) is not None], dtype=float)


def _percentiles(x: np.ndarray) -> list[float]:
    return [float(np.percentile(x, p)) for p in PERCENTILES] if x.size else [math.nan] * len(PERCENTILES)


def _cell(rows: list[dict]) -> str:
    """A trade point's margin: the value (one sample) or P50 [P1, P99] of the samples that reach orbit."""
    ok = [r for r in rows if r["status"] == REACHED]
    if len(rows) == 1:
        return _fmt(rows[0][MARGIN], ".1f") if ok else rows[0]["status"]
    x = _values(ok, MARGIN)
    if not x.size:
        return f"none reach orbit (0/{len(rows)})"
    p1, p50, p99 = _percentiles(x)
    return f"{p50:.1f} [{p1:.1f}, {p99:.1f}] ({len(ok)}/{len(rows)})"


def write_report(out_dir: str | Path, spec: StudySpec, table, wall_time_s: float | None = None,
                 workers: int | None = None, timing: str = "") -> dict:
    """report.md and its PNGs in out_dir from the results table (a pyarrow Table); returns the paths."""
    out = Path(out_dir)
    rows = table.to_pylist()
    points = spec.trade_points
    by_point: dict[int, list[dict]] = {t: [] for t in range(len(points))}
    for r in rows:
        by_point.setdefault(r["trade_index"], []).append(r)
    counts = Counter(r["status"] for r in rows)
    paths = {}
    md = [f"# Study: {spec.name}", ""]
    src = f"`{_shown(spec.path)}`" if spec.path is not None else "(built in Python)"
    md += [f"- spec: {src}; base vehicle: `{_shown(spec.vehicle)}`"
           + (f"; overrides: {', '.join(f'`{k}` = {v!r}' for k, v in spec.overrides.items())}" if spec.overrides
              else ""),
           f"- samples: {spec.n_samples} = {len(points)} trade point(s) x {spec.samples} Monte Carlo sample(s)"
           + (f", seed {spec.seed}" if spec.disperse else "") + f"; in the table: {len(rows)}",
           "- status: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))]
    if wall_time_s is not None:
        md.append(f"- this run: {wall_time_s:.1f} s wall" + (f" on {workers} worker thread(s)" if workers else "")
                  + (f", {timing}" if timing else ""))
    for v in spec.vary:
        md.append(f"- vary `{v.key}`: {', '.join(_fmt(x) for x in v.values)}")
    for d in spec.disperse:
        md.append(f"- disperse `{d.key}`: {d.describe()}")
    md.append("")

    solved = [r for r in rows if r["status"] != "invalid"]
    if spec.disperse:
        k = sum(r["status"] == REACHED for r in solved)
        md += ["## Reaching orbit", "",
               f"Over every solved sample, the vehicle {reach_statement(k, len(solved))}. A sample reaches orbit "
               f"when its status is `{REACHED}` (the target within the terminal tolerances). The bound is the "
               f"one-sided Clopper-Pearson (order-statistics) lower bound; samples whose drawn inputs fall outside "
               f"a field's range are `invalid` and not counted ({counts.get('invalid', 0)} here).", ""]
        if len(points) > 1:
            md += ["| trade point | reaches orbit | lower bound (90 %) |", "|---|---|---|"]
            for t, p in enumerate(points):
                s = [r for r in by_point[t] if r["status"] != "invalid"]
                kk = sum(r["status"] == REACHED for r in s)
                md.append(f"| {_point_text(p)} | {kk} / {len(s)} | {100 * lower_bound(kk, len(s)):.1f} % |")
            md.append("")

    if spec.vary:
        md += _trade_section(out, spec, points, by_point, paths)
    if spec.disperse:
        md += _dispersion_section(out, spec, points, by_point, paths)
    md += _failures_section(spec, rows)
    paths["report"] = atomic_write(out / "report.md", "\n".join(md) + "\n")
    return paths


def _point_text(p: dict) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in p.items()) or "base"


def _trade_section(out: Path, spec: StudySpec, points, by_point, paths) -> list[str]:
    md = ["## Trade", ""]
    keys = [v.key for v in spec.vary]
    what = "margin (kg)" if spec.samples == 1 else "margin P50 [P1, P99] (kg) (samples reaching orbit / all)"
    if len(keys) == 2:
        a, b = spec.vary
        md += [f"{what}; rows `{a.key}`, columns `{b.key}`:", "",
               f"| {a.key} \\ {b.key} | " + " | ".join(_fmt(x) for x in b.values) + " |",
               "|---|" + "---|" * len(b.values)]
        for i, x in enumerate(a.values):
            cells = [_cell(by_point[i * len(b.values) + j]) for j in range(len(b.values))]
            md.append(f"| {_fmt(x)} | " + " | ".join(cells) + " |")
        md.append("")
    else:
        md += [f"| {' | '.join(keys)} | {what} | flight time (s) | max \\|q alpha\\| (Pa rad) |",
               "|" + "---|" * (len(keys) + 3)]
        for t, p in enumerate(points):
            ok = [r for r in by_point[t] if r["status"] == REACHED]
            ft = _values(ok, "flight_time_s")
            qa = _values(ok, "max_q_alpha")
            md.append("| " + " | ".join(_fmt(p[k]) for k in keys) + f" | {_cell(by_point[t])} | "
                      f"{_fmt(float(np.median(ft)) if ft.size else None, '.2f')} | "
                      f"{_fmt(float(np.median(qa)) if qa.size else None, '.0f')} |")
        md.append("")
    paths["trade"] = _trade_plot(out / "trade.png", spec, points, by_point)
    md += [f"![margin against {keys[0]}](trade.png)", "",
           "Trade curves: the margin of the samples that reach orbit against the first varied key, one line per "
           "value of the other varied keys" + ("" if spec.samples == 1 else " (the median, with the P1-P99 band)")
           + "; an x on the axis marks a trade point where none reaches orbit.", ""]
    return md


def _trade_plot(path: Path, spec: StudySpec, points, by_point) -> Path:
    from matplotlib.figure import Figure
    from matplotlib.transforms import blended_transform_factory
    first, rest = spec.vary[0], spec.vary[1:]
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in first.values)
    xs_all = list(first.values) if numeric else list(range(len(first.values)))
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.subplots()
    marks = blended_transform_factory(ax.transData, ax.transAxes)
    groups: dict[tuple, list[int]] = {}
    for t, p in enumerate(points):
        groups.setdefault(tuple(p[v.key] for v in rest), []).append(t)
    for g, ts in groups.items():
        xs, ys, lo, hi, miss = [], [], [], [], []
        for t in ts:
            x = xs_all[first.values.index(points[t][first.key])]
            m = _values([r for r in by_point[t] if r["status"] == REACHED], MARGIN)
            if m.size:
                p1, p50, p99 = _percentiles(m)
                xs.append(x)
                ys.append(p50 if m.size > 1 else float(m[0]))
                lo.append(p1)
                hi.append(p99)
            else:
                miss.append(x)
        label = ", ".join(f"{v.key.split('.')[-1]} = {_fmt(x)}" for v, x in zip(rest, g)) or "margin"
        line, = ax.plot(xs, ys, "o-", label=label)
        if spec.samples > 1 and xs:
            ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.15, linewidth=0)
        if miss:
            ax.plot(miss, [0.02] * len(miss), "x", color=line.get_color(), transform=marks, clip_on=False)
    if not numeric:
        ax.set_xticks(xs_all, [str(x) for x in first.values])
    ax.set_xlabel(_key_label(first.key))
    ax.set_ylabel("margin: last-stage propellant left (kg)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title=(", ".join(v.key for v in rest) or None), title_fontsize=8)
    ax.set_title(f"{spec.name}: margin against {first.key}")
    fig.tight_layout()
    return _png(fig, path)


def _dispersion_section(out: Path, spec: StudySpec, points, by_point, paths) -> list[str]:
    md = ["## Dispersion", ""]
    shown = list(range(len(points)))
    for t in shown:
        ok = [r for r in by_point[t] if r["status"] == REACHED]
        title = _point_text(points[t]) if spec.vary else "the base problem"
        md += [f"{title}: {len(ok)} of {len(by_point[t])} samples reach orbit; over those:", "",
               "| quantity | P1 | P50 | P99 | mean | std |", "|---|---|---|---|---|---|"]
        for col, label, unit, f in METRICS:
            x = _values(ok, col)
            p = _percentiles(x)
            u = "" if unit == "-" else f" ({unit})"
            md.append(f"| {_md(label)}{u} | " + " | ".join(_fmt(v, f) for v in p)
                      + f" | {_fmt(float(x.mean()) if x.size else None, f)}"
                      + f" | {_fmt(float(x.std(ddof=1)) if x.size > 1 else None, f)} |")
        md.append("")
    paths["dispersion"] = _histograms(out / "dispersion.png", spec, points, by_point)
    md += ["![dispersion histograms](dispersion.png)", "",
           "Histograms of the samples that reach orbit, with P1 and P99 (dotted) and P50 (solid) marked"
           + (", one colour per trade point" if 1 < len(points) <= MAX_OVERLAY else "") + ".", ""]
    md += _sensitivity(out, spec, by_point, paths)
    return md


def _histograms(path: Path, spec: StudySpec, points, by_point) -> Path:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator
    fig = Figure(figsize=(10, 6.5))
    axes = fig.subplots(2, 2).ravel()
    overlay = 1 < len(points) <= MAX_OVERLAY
    groups = ([(_point_text(points[t]), by_point[t]) for t in range(len(points))] if overlay
              else [("all samples", [r for t in by_point for r in by_point[t]])])
    for ax, (col, label, unit, f) in zip(axes, METRICS[:HIST_METRICS]):
        allx = _values([r for _, g in groups for r in g if r["status"] == REACHED], col)
        ax.set_xlabel(label + ("" if unit == "-" else f" ({unit})"))
        ax.set_ylabel("samples")
        ax.grid(alpha=0.3)
        if not allx.size:
            continue
        if np.ptp(allx) <= SAME * max(1.0, float(np.abs(allx).max())):   # one value: no spread to draw
            ax.text(0.5, 0.5, f"every sample: {np.median(allx):{f}} (spread < 1 ppm)", transform=ax.transAxes, ha="center", va="center")
            ax.set_xticks([])
            continue
        bins = np.histogram_bin_edges(allx, bins="auto")
        if bins.size > 61:
            bins = 60
        for i, (name, g) in enumerate(groups):
            x = _values([r for r in g if r["status"] == REACHED], col)
            if not x.size:
                continue
            colour = f"C{i}" if overlay else "C0"
            ax.hist(x, bins=bins, histtype="step" if overlay else "stepfilled", alpha=1.0 if overlay else 0.6,
                    color=colour, label=name)
            for p, v, ls in zip(PERCENTILES, _percentiles(x), (":", "-", ":")):
                ax.axvline(v, color="k" if not overlay else colour, linestyle=ls, linewidth=1)
                if not overlay:
                    ax.text(v, 0.97, f" P{p}", transform=ax.get_xaxis_transform(), fontsize=7, va="top")
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
    if overlay:
        axes[0].legend(fontsize=7)
    fig.suptitle(f"{spec.name}: {sum(len(g) for _, g in groups)} samples")
    fig.tight_layout()
    return _png(fig, path)


def _sensitivity(out: Path, spec: StudySpec, by_point, paths) -> list[str]:
    """Margin against each dispersed input (pooled over trade points, as deviations from each point's median):
    the least-squares slope and the correlation, and a scatter plot."""
    from matplotlib.figure import Figure
    keys = [d.key for d in spec.disperse]
    data = {k: ([], []) for k in keys}
    for rows in by_point.values():
        ok = [r for r in rows if r["status"] == REACHED and r.get(MARGIN) is not None]
        if len(ok) < 3:
            continue
        m = np.array([r[MARGIN] for r in ok])
        for k in keys:
            x = np.array([r[k] for r in ok], dtype=float)
            data[k][0].extend((x - np.median(x)).tolist())
            data[k][1].extend((m - np.median(m)).tolist())
    if not any(len(v[0]) >= 3 for v in data.values()):
        return []
    md = ["Sensitivity of the margin to each dispersed input (samples reaching orbit; deviations from each trade "
          "point's median):", "", "| input | slope (kg per unit) | margin change for +1 sigma / half width (kg) | "
          "correlation |", "|---|---|---|---|"]
    n = len(keys)
    cols = min(n, 3)
    fig = Figure(figsize=(3.6 * cols, 3.2 * math.ceil(n / cols)))
    axes = np.atleast_1d(fig.subplots(math.ceil(n / cols), cols)).ravel()
    for ax, d in zip(axes, spec.disperse):
        x, y = (np.array(v) for v in data[d.key])
        unit = schema.spec(d.key).unit
        if x.size >= 3 and np.ptp(x) > 0:
            coef = np.polyfit(x, y, 1)
            slope = float(coef[0])
            r = float(np.corrcoef(x, y)[0, 1]) if np.ptp(y) > 0 else math.nan
            base = float(np.median([p.get(d.key, _base(spec, d.key)) for p in spec.trade_points]))
            step = d.spread * (base if d.relative else 1.0)
            md.append(f"| `{d.key}` ({unit}) | {slope:.4g} | {slope * step:+.2f} | {_fmt(r, '.2f')} |")
            ax.plot(x, y, ".", markersize=3, alpha=0.6)
            ax.plot(np.sort(x), np.polyval(coef, np.sort(x)), "k-", linewidth=1)
        ax.set_xlabel(f"{d.key} - median ({unit})", fontsize=8)
        ax.set_ylabel("margin - median (kg)", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    paths["sensitivity"] = _png(fig, out / "sensitivity.png")
    md += ["", "![margin against each dispersed input](sensitivity.png)", ""]
    return md


def _base(spec: StudySpec, key: str) -> float:
    return float(flat_values(spec.base)[key])


def _failures_section(spec: StudySpec, rows: list[dict]) -> list[str]:
    bad = [r for r in rows if r["status"] != REACHED]
    if not bad:
        return ["## Samples that did not reach orbit", "", "None.", ""]
    keys = spec.input_keys
    md = ["## Samples that did not reach orbit", "",
          f"{len(bad)} sample(s)" + (f"; the first {MAX_LISTED}:" if len(bad) > MAX_LISTED else ":"), "",
          "| sample | " + " | ".join(f"`{k}`" for k in keys) + " | status | message |",
          "|---|" + "---|" * (len(keys) + 2)]
    for r in bad[:MAX_LISTED]:
        msg = r.get("binding") if r["status"] == "unreachable" and r.get("binding") else r.get("message") or ""
        msg = _md(msg)
        md.append(f"| {r['sample_id']} | " + " | ".join(_fmt(r.get(k)) for k in keys) + f" | {r['status']} | {msg} |")
    md.append("")
    return md
