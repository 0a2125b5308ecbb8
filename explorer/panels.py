"""The GUI outputs: solve status and progress, the summary table and verdict, the colour legend, the flight
plots and the reachable envelope."""
from __future__ import annotations

import math
import threading

import numpy as np

from solver import summary_rows
from solver.model.physics import flight_quantities
from solver.model.trajectory import pitch_rate
from solver.network import envelope as envelope_mod

from .scene import NOT_SWEPT, POINT_BUDGET, PROGRAM, UNREACHED, viridis_css

LEGEND_GRADIENT = viridis_css()
DEG_PER_RAD = 180 / math.pi

NET_STROKE, RESIM_STROKE, LIMIT_STROKE = "#ff5a1e", "#28b4dc", "#999999"
PROGRAM_STROKE = "rgb({},{},{})".format(*PROGRAM)
PLOT_PANEL_WIDTH_PX = 360     # the docked plot column: wide enough for axis labels and a legend line
ENV_STROKE, ENV_FILL, ENV2_STROKE, TARGET_STROKE = "#5ac85a", "rgba(90,200,90,0.25)", "#c8c85a", "#ffffff"
# (trajectory key, title, display scale): the paper's Figures 2-6, then the pitch attitude and its rate.
PLOTS = (("h", "altitude h (km) vs t (s)", 1e-3), ("V", "speed V (m/s) vs t (s)", 1.0),
         ("m", "mass m (kg) vs t (s)", 1.0), ("alpha", "angle of attack alpha (deg) vs t (s)", DEG_PER_RAD),
         ("q_alpha", "q alpha (Pa rad) vs t (s)", 1.0), ("theta", "pitch attitude theta (deg) vs t (s)", DEG_PER_RAD),
         ("theta_dot", "pitch rate d theta/dt (deg/s) vs t (s)", DEG_PER_RAD))


def _cell(text) -> str:
    """A markdown table cell: a bare | would end the cell."""
    return str(text).replace("|", "\\|")


def _rgb(c) -> str:
    return "rgb({},{},{})".format(*c)


def _num(v, fmt: str) -> str:
    """v formatted, or "n/a" for None, NaN and anything that is not a number."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "n/a"
    return format(v, fmt) if math.isfinite(v) else "n/a"


def _times(v, k: float):
    """v * k for a number, else None (shown as n/a)."""
    return v * k if isinstance(v, (int, float)) else None


def attitude(tr: dict) -> tuple[np.ndarray, np.ndarray]:
    """(theta, theta_dot) in rad and rad/s; from gamma + alpha for a trajectory without the columns."""
    t = np.asarray(tr["t"], float)
    if "theta" in tr:
        theta = np.asarray(tr["theta"], float)
    else:
        theta = np.asarray(tr["gamma"], float) + np.asarray(tr["alpha"], float)
    rate = np.asarray(tr["theta_dot"], float) if "theta_dot" in tr else pitch_rate(t, theta)
    return theta, rate


def program_rows(result: dict | None) -> list[tuple[str, str]]:
    """Summary rows of an eq 9 program flight (solver.model.program.fly_program), or of its failure."""
    if result is None:
        return []
    if "error" in result:
        return [("eq 9 program", f"not flown: {result['error']}")]
    f = result["figures"]
    lim = f.get("pitch_rate_limit_deg_s", math.nan)
    lim_text = f"limit {_num(lim, '.1f')}" if isinstance(lim, (int, float)) and math.isfinite(lim) else "no limit"
    return [
        ("eq 9 program", result.get("message", result.get("status", ""))),
        ("eq 9 program: V error",
         f"{_num(f.get('dV_m_s'), '.1f')} m/s ({_num(_times(f.get('dV_rel'), 100), '.2f')} %)"),
        ("eq 9 program: gamma error", f"{_num(f.get('dgamma_deg'), '.2f')} deg"),
        ("eq 9 program: margin", f"{_num(f.get('propellant_left_kg'), '.1f')} kg last-stage propellant left"),
        ("eq 9 program: max pitch rate", f"{_num(f.get('max_pitch_rate_deg_s'), '.2f')} deg/s ({lim_text}); "
                                        f"step at staging {_num(f.get('staging_attitude_step_deg'), '.2f')} deg"),
    ]


def _envelope_of(verdict) -> dict | None:
    env = verdict.get("envelope") if isinstance(verdict, dict) else None
    return env if isinstance(env, dict) else None


def _second_envelope(verdict) -> dict | None:
    """The envelope at the second grid resolution, if the verdict has one (a dict, or one holding "envelope")."""
    sec = verdict.get("second_grid") if isinstance(verdict, dict) else None
    if isinstance(sec, dict) and "gamma_deg" not in sec:
        sec = sec.get("envelope")
    return sec if isinstance(sec, dict) and len(sec.get("gamma_deg") or ()) else None


def envelope_text(env: dict | None) -> str:
    """One line on where the target lies against the envelope (solver.network.envelope.describe)."""
    if env is None:
        return "no reachable envelope in this result"
    try:
        text = envelope_mod.describe(env)
    except (KeyError, TypeError, ValueError):   # an envelope from an older file: say what is there
        inside = env.get("inside")
        text = "the target lies inside the reachable envelope" if inside else \
            "the target's position against the envelope is not recorded" if inside is None else \
            "the target lies outside the reachable envelope"
    h, n = env.get("altitude_m"), env.get("labels")
    where = []
    if isinstance(h, (int, float)) and math.isfinite(h):
        where.append(f"layer at {h / 1e3:.1f} km")
    if isinstance(n, (int, float)):
        where.append(f"{int(n):,} labels")
    return text + (f" ({', '.join(where)})" if where else "")


def _factor(x) -> str:
    return f"x{x:g}" if isinstance(x, (int, float)) and not isinstance(x, bool) else str(x)


def _limit_text(item: dict) -> str:
    """One tried limit of a diagnosis, e.g. "q*alpha limit x3 (9000 Pa rad): reachable"."""
    name = item.get("label") or item.get("limit") or "limit"
    tried = item.get("tried")
    tried = ", ".join(_factor(x) for x in tried) if isinstance(tried, (list, tuple)) and tried else None
    if item.get("binding") and item.get("factor") is not None:
        value = f" ({item['value']})" if item.get("value") not in (None, "") else ""
        return f"{name} {_factor(item['factor'])}{value}: reachable"
    if item.get("binding") is False:
        return f"{name}: not binding" + (f" (tried {tried})" if tried else "")
    rest = ", ".join(f"{k} {v}" for k, v in item.items() if k not in ("label", "limit"))
    return f"{name}: {rest}" if rest else str(name)


def diagnosis_text(d) -> str:
    """verdict["diagnosis"] as one line, whatever its shape (text, a list of tried limits, or a dict)."""
    if d is None or (isinstance(d, (str, list, tuple, dict)) and not d):
        return ""
    if isinstance(d, str):
        return d
    if isinstance(d, dict):
        if "label" in d or "limit" in d:
            return _limit_text(d)
        return "; ".join(f"{k}: {diagnosis_text(v) if isinstance(v, (dict, list, tuple)) else v}" for k, v in d.items())
    if isinstance(d, (list, tuple)):
        return "; ".join(diagnosis_text(x) if isinstance(x, (dict, list, tuple)) else str(x) for x in d)
    return str(d)


def _floats(env: dict, key: str) -> np.ndarray:
    return np.asarray([v if isinstance(v, (int, float)) else math.nan for v in env.get(key) or ()], float)


def _range(values, pad: float = 0.06, min_span: float = 1.0) -> list[float]:
    """[lo, hi] around the finite values, padded; [0, 1] when there are none."""
    v = np.concatenate([np.ravel(np.asarray(x, float)) for x in values])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return [0.0, 1.0]
    lo, hi = float(v.min()), float(v.max())
    span = max(hi - lo, min_span)
    return [lo - pad * span, hi + pad * span]


def envelope_plot(env: dict | None, second: dict | None = None):
    """(data, series, scales) of the envelope plot: V_max and V_min (m/s, band-filled between) against gamma
    (deg), the target's speed as a line and the target (gamma_f, V_f) as a point; the second grid's edges
    dashed. A curve has NaN where it has no point, so both scales are given explicitly: uPlot's own
    auto-range breaks on a NaN first value."""
    series = [{"label": "gamma (deg)"},
              {"label": "V max", "stroke": ENV_STROKE, "width": 2},
              {"label": "V min", "stroke": ENV_STROKE, "width": 2},
              {"label": "V_f", "stroke": LIMIT_STROKE, "width": 1, "dash": (4, 4), "points": {"show": False}},
              {"label": "target", "stroke": TARGET_STROKE, "width": 0,
               "points": {"show": True, "size": 11, "stroke": TARGET_STROKE, "fill": "#ffd400", "width": 2}}]
    if env is None:
        zero = np.zeros(2)
        return (np.array([0.0, 1.0]), zero, zero, zero, zero), tuple(series), \
            {"x": {"time": False, "range": [0.0, 1.0]}, "y": {"range": [0.0, 1.0]}}
    g, vmin, vmax = _floats(env, "gamma_deg"), _floats(env, "V_min"), _floats(env, "V_max")
    n = min(g.size, vmin.size, vmax.size)
    g, vmin, vmax = g[:n], vmin[:n], vmax[:n]
    tg = float(env.get("target_gamma_deg", math.nan))
    tv = float(env.get("target_V", math.nan))
    xs = [g] + ([np.array([tg])] if math.isfinite(tg) else [])
    g2 = v2lo = v2hi = None
    if second is not None:
        g2, v2lo, v2hi = _floats(second, "gamma_deg"), _floats(second, "V_min"), _floats(second, "V_max")
        m = min(g2.size, v2lo.size, v2hi.size)
        g2, v2lo, v2hi = g2[:m], v2lo[:m], v2hi[:m]
        xs.append(g2)
    x = np.unique(np.concatenate(xs))
    x = x[np.isfinite(x)]
    if x.size == 0:
        x = np.array([0.0])

    def on_x(gx, v):   # a curve on the shared x axis, NaN (a gap, spanned) where it has no point
        out = np.full(x.size, math.nan)
        if gx is not None and gx.size:
            out[np.searchsorted(x, gx)] = v
        return out
    tgt = np.full(x.size, math.nan)
    if math.isfinite(tg):
        tgt[np.searchsorted(x, tg)] = tv
    data = [x, on_x(g, vmax), on_x(g, vmin), np.full(x.size, tv), tgt]
    series[1]["spanGaps"] = series[2]["spanGaps"] = True
    if second is not None:
        data += [on_x(g2, v2hi), on_x(g2, v2lo)]
        series += [{"label": "V max (2nd grid)", "stroke": ENV2_STROKE, "width": 1.5, "dash": (5, 3), "spanGaps": True},
                   {"label": "V min (2nd grid)", "stroke": ENV2_STROKE, "width": 1.5, "dash": (5, 3), "spanGaps": True}]
    scales = {"x": {"time": False, "range": _range([x])}, "y": {"range": _range(data[1:], min_span=10.0)}}
    return tuple(data), tuple(series), scales


class Panels:
    """The output widgets. Thread-safe: the solve worker, the program worker and GUI callbacks call it."""

    def __init__(self, gui):
        self.gui = gui
        self._lock = threading.RLock()
        self._sol = None             #: the solution the summary and plots show
        self._stale = False
        self._overlay = False
        self._program = None         #: the last eq 9 program flight (fly_program's dict, or {"error": ...})
        self._program_visible = True

    # ------------------------------------------------------------------ building
    def build_status(self) -> None:
        self.status = self.gui.add_markdown("starting...")
        self.progress = self.gui.add_progress_bar(0.0, animated=False)
        self.warning = self.gui.add_markdown("", visible=False)

    def build_summary(self) -> None:
        self.verdict = self.gui.add_markdown("")
        self.summary = self.gui.add_markdown("no result yet")

    def build_paths(self) -> None:
        self.paths = self.gui.add_markdown("", visible=False)

    def build_legend(self) -> None:
        self.legend = self.gui.add_html("")
        self.field_note = self.gui.add_markdown("")

    def build_plots(self) -> None:
        panel = self.gui.add_panel()
        self.plot_panel = panel
        self.plots = {}
        with panel.add_tab("Flight vs time"):
            for key, title, _ in PLOTS:
                self.plots[key] = self.gui.add_uplot(
                    (np.zeros(2), np.zeros(2)), ({"label": "t (s)"}, {"label": "network", "stroke": NET_STROKE}),
                    title=title, scales={"x": {"time": False}}, axes=({}, {"size": 60}), aspect=2.0)
        panel.dock_left()
        env_panel = self.gui.add_panel()
        self.envelope_panel = env_panel
        with env_panel.add_tab("Reachable envelope (top layer)"):
            data, series, scales = envelope_plot(None)
            self.envelope = self.gui.add_uplot(
                data, series, title="V (m/s) vs flight-path angle gamma (deg)",
                bands=({"series": (1, 2), "fill": ENV_FILL},), scales=scales, axes=({}, {"size": 60}), aspect=1.4)
            self.envelope_note = self.gui.add_markdown("no result yet")
        env_panel.dock_below(panel)
        panel.set_width(PLOT_PANEL_WIDTH_PX)

    # ------------------------------------------------------------------ updates
    def set_status(self, text: str) -> None:
        self.status.content = text

    def set_progress(self, frac: float, running: bool) -> None:
        self.progress.value = float(min(max(100.0 * frac, 0.0), 100.0))
        self.progress.animated = running

    def set_warning(self, text: str | None) -> None:
        self.warning.content = text or ""
        self.warning.visible = bool(text)

    def set_summary(self, sol, stale: bool = False) -> None:
        with self._lock:
            self._sol, self._stale = sol, stale
            self._render_summary()

    def set_program(self, result: dict | None) -> None:
        """Show an eq 9 program flight: its summary rows and its curves in the plots."""
        with self._lock:
            self._program = result
            self._render_summary()
            if self._sol is not None:
                self._render_plots()

    def set_program_visible(self, on: bool) -> None:
        """Show or hide the eq 9 program's curves in the plots (its summary rows stay)."""
        with self._lock:
            self._program_visible = bool(on)
            if self._sol is not None:
                self._render_plots()

    def _render_summary(self) -> None:
        sol = self._sol
        prog = program_rows(self._program)
        if sol is None:
            if prog:
                self.summary.content = "| quantity | value |\n|---|---|\n" + "\n".join(
                    f"| {_cell(k)} | {_cell(v)} |" for k, v in prog)
            return
        rows = summary_rows(sol)
        head = "*(last good result; the newest one is not shown)*\n\n" if self._stale else ""
        table = "\n".join(f"| {_cell(k)} | {_cell(v)} |" for k, v in rows)
        resim = sol.resim.get("status", "")
        extra = "".join(f"\n| {_cell(k)} | {_cell(v)} |" for k, v in prog)
        self.summary.content = (f"{head}| quantity | value |\n|---|---|\n{table}\n"
                                f"| re-sim status | {_cell(resim)} |{extra}\n\n{sol.message}")

    def set_verdict(self, sol, req_id: int | None = None) -> None:
        """The newest result's verdict: the reachable envelope against the target (text and plot), the
        diagnosis when there is one. Shown for every result, good or not."""
        verdict = getattr(sol, "verdict", None) or {}
        env = _envelope_of(verdict)
        second = _second_envelope(verdict)
        head = envelope_text(env)
        summary = getattr(sol, "summary", None) or {}
        if sol.status == "optimal" and summary.get("source") == "collocation":
            head = f"the collocation seeded by the network's path flies the answer; the top layer's labels alone: {head}"
        elif sol.status == "optimal" and (summary.get("refined") or summary.get("reached")):
            # The envelope is the top layer's labels: none met the tolerances, the refined path did.
            how = "the terminal refinement" if summary.get("refined") else "the whole-ascent correction"
            head = f"{how} met the tolerances; the top layer's labels alone: {head}"
        lines = [f"**verdict** ({sol.status}{f', solve #{req_id}' if req_id is not None else ''}): {head}"]
        cert = summary.get("certificate") or {}
        if cert.get("status"):
            runs = ", ".join(f"{r.get('seed')}: {r.get('status')}" for r in cert.get("runs", []) if isinstance(r, dict))
            lines.append(f"**certification** (collocation): {cert['status']}" + (f" ({runs})" if runs else "")
                         + (f"; {cert['reason']}" if cert.get("reason") else ""))
        if isinstance(verdict.get("binding"), str) and verdict["binding"]:
            lines.append(f"**binding limits**: {verdict['binding']}")
        diag = diagnosis_text(verdict.get("diagnosis"))
        if diag:
            lines.append(f"**diagnosis** (limits loosened one at a time): {diag}")
        if second is not None:
            sec = verdict.get("second_grid")
            grid = sec.get("grid") if isinstance(sec, dict) else None
            status = sec.get("status") if isinstance(sec, dict) else None
            head = ", ".join(str(x) for x in (grid, status) if x)
            lines.append(f"**second grid**{f' ({head})' if head else ''}: {envelope_text(second)}")
        text = "\n\n".join(lines)
        self.verdict.content = text
        self.envelope_note.content = (f"{lines[0]}\n\nShaded: the speeds the top layer's labels reach at each "
                                      "flight-path angle; the yellow point is the target (gamma_f, V_f)"
                                      + ("; dashed: the second grid's envelope" if second is not None else "")
                                      + ". The diagnosis is in *Summary*.")
        data, series, scales = envelope_plot(env, second)
        self.envelope.series = series
        self.envelope.scales = scales
        self.envelope.data = data

    def set_legend(self, lo: float, hi: float, fixed_nodes: bool) -> None:
        fmt = (lambda v: "n/a") if not math.isfinite(lo) else (lambda v: f"{v:.4g}")
        extra = (f"<span style='color:{_rgb(NOT_SWEPT)}'>&#9679;</span> layer not swept yet &nbsp; "
                 f"<span style='color:{_rgb(UNREACHED)}'>&#9679;</span> unreached") if fixed_nodes else \
            "only reached labels exist in this mode"
        self.legend.content = (
            "<div style='font-size:0.8em;line-height:1.4'>"
            "<div>label p: cost to reach the node (eq 14, -)</div>"
            f"<div style='height:10px;border-radius:2px;background:{LEGEND_GRADIENT}'></div>"
            f"<div style='display:flex;justify-content:space-between'><span>min {fmt(lo)}</span>"
            f"<span>max {fmt(hi)}</span></div><div>{extra}</div></div>")

    def set_field_note(self, field) -> None:
        if field is None:
            self.field_note.content = ""
            return
        shown, total = field.shown, field.total
        if field.fixed:
            text = f"{shown:,} of {total:,} grid nodes shown"
            if field.stride > 1:
                text += f" (every {field.stride}th range node: decimated above {POINT_BUDGET:,} points)"
        else:
            text = f"{shown:,} of {total:,} reached labels shown"
            if field.stride > 1:
                text += f" (decimated above {POINT_BUDGET:,} points)"
        self.field_note.content = text

    def set_plots(self, sol, overlay: bool) -> None:
        with self._lock:
            self._sol, self._overlay = sol, overlay
            self._render_plots()

    def _render_plots(self) -> None:
        sol, overlay = self._sol, self._overlay
        tr = sol.trajectory
        t = np.asarray(tr["t"], float)
        cols = {k: np.asarray(tr[k], float) for k, _, _ in PLOTS if k in tr}
        cols["theta"], cols["theta_dot"] = attitude(tr)
        fl = sol.resim.get("flight") if overlay else None
        fq = None
        if fl is not None and len(fl.get("t", ())) >= 2:
            fq = flight_quantities(sol.problem, fl["t"], fl["h"], fl["V"], fl["gamma"], fl["m"], fl["alpha"])
            th = np.asarray(fl["gamma"], float) + np.asarray(fl["alpha"], float)
            fq["theta"], fq["theta_dot"] = th, pitch_rate(fl["t"], th)
        else:
            fl = None
        prog = self._program.get("trajectory") if isinstance(self._program, dict) and self._program_visible else None
        if prog is not None and len(prog.get("t", ())) < 2:
            prog = None
        rate_lim = sol.problem.constraints.pitch_rate_max
        for key, title, scale in PLOTS:
            data = [t, cols[key] * scale]
            series = [{"label": "t (s)"}, {"label": "network", "stroke": NET_STROKE, "width": 2}]
            if fl is not None:
                src = fq[key] if key in ("q_alpha", "theta", "theta_dot") else fl[key]
                # Sampled at the network's times so both share one x axis; NaN (a gap) past the re-flight.
                y = np.interp(t, fl["t"], np.asarray(src, float) * scale, left=np.nan, right=np.nan)
                data.append(y)
                series.append({"label": "re-sim", "stroke": RESIM_STROKE, "width": 1.5, "dash": (6, 4)})
            if prog is not None:
                p_theta, p_rate = attitude(prog)
                src = p_theta if key == "theta" else p_rate if key == "theta_dot" else prog[key]
                data.append(np.interp(t, prog["t"], np.asarray(src, float) * scale, left=np.nan, right=np.nan))
                series.append({"label": "eq 9 program", "stroke": PROGRAM_STROKE, "width": 1.5, "dash": (2, 2)})
            if key == "q_alpha":
                data.append(np.full_like(t, sol.problem.constraints.q_alpha_max))
                series.append({"label": "limit", "stroke": LIMIT_STROKE, "width": 1, "dash": (2, 3)})
            if key == "theta_dot" and rate_lim is not None:
                for sign in (1, -1):
                    data.append(np.full_like(t, sign * rate_lim * scale))
                    series.append({"label": "limit" if sign > 0 else "-limit", "stroke": LIMIT_STROKE, "width": 1,
                                   "dash": (2, 3)})
            h = self.plots[key]
            h.series = tuple(series)
            # Explicit ranges, as the envelope plot has: the page's uPlot keeps the range of the placeholder data
            # it was built with (0-1 s, 0-0.1) when only the data changes.
            h.scales = {"x": {"time": False, "range": _range([t], pad=0.0)}, "y": {"range": _range(data[1:])}}
            h.data = tuple(data)

    def set_paths(self, lines: list[str]) -> None:
        self.paths.content = "  \n".join(lines)
        self.paths.visible = bool(lines)
