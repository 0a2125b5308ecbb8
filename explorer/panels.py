"""The GUI outputs: solve status and progress, the summary table, the colour legend and the flight plots."""
from __future__ import annotations

import math

import numpy as np

from solver import summary_rows
from solver.model.physics import flight_quantities

from .scene import NOT_SWEPT, POINT_BUDGET, UNREACHED, viridis_css

LEGEND_GRADIENT = viridis_css()

NET_STROKE, RESIM_STROKE, LIMIT_STROKE = "#ff5a1e", "#28b4dc", "#999999"
# (trajectory key, title, display scale) for the paper's Figures 2-6.
PLOTS = (("h", "altitude h (km) vs t (s)", 1e-3), ("V", "speed V (m/s) vs t (s)", 1.0),
         ("m", "mass m (kg) vs t (s)", 1.0), ("alpha", "angle of attack alpha (deg) vs t (s)", 180 / math.pi),
         ("q_alpha", "q alpha (Pa rad) vs t (s)", 1.0))


def _cell(text) -> str:
    """A markdown table cell: a bare | would end the cell."""
    return str(text).replace("|", "\\|")


def _rgb(c) -> str:
    return "rgb({},{},{})".format(*c)


class Panels:
    def __init__(self, gui):
        self.gui = gui

    # ------------------------------------------------------------------ building
    def build_status(self) -> None:
        self.status = self.gui.add_markdown("starting...")
        self.progress = self.gui.add_progress_bar(0.0, animated=False)
        self.warning = self.gui.add_markdown("", visible=False)

    def build_summary(self) -> None:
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
        rows = summary_rows(sol)
        head = "*(last good result; the newest one is not shown)*\n\n" if stale else ""
        table = "\n".join(f"| {_cell(k)} | {_cell(v)} |" for k, v in rows)
        resim = sol.resim.get("status", "")
        self.summary.content = (f"{head}| quantity | value |\n|---|---|\n{table}\n"
                                f"| re-sim status | {_cell(resim)} |\n\n{sol.message}")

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
        tr = sol.trajectory
        t = np.asarray(tr["t"], float)
        fl = sol.resim.get("flight") if overlay else None
        fq = None
        if fl is not None and len(fl.get("t", ())) >= 2:
            fq = flight_quantities(sol.problem, fl["t"], fl["h"], fl["V"], fl["gamma"], fl["m"], fl["alpha"])
        else:
            fl = None
        for key, title, scale in PLOTS:
            data = [t, np.asarray(tr[key], float) * scale]
            series = [{"label": "t (s)"}, {"label": "network", "stroke": NET_STROKE, "width": 2}]
            if fl is not None:
                src = fq["q_alpha"] if key == "q_alpha" else fl[key]
                # Sampled at the network's times so both share one x axis; NaN (a gap) past the re-flight.
                y = np.interp(t, fl["t"], np.asarray(src, float) * scale, left=np.nan, right=np.nan)
                data.append(y)
                series.append({"label": "re-sim", "stroke": RESIM_STROKE, "width": 1.5, "dash": (6, 4)})
            if key == "q_alpha":
                data.append(np.full_like(t, sol.problem.constraints.q_alpha_max))
                series.append({"label": "limit", "stroke": LIMIT_STROKE, "width": 1, "dash": (2, 3)})
            h = self.plots[key]
            h.series = tuple(series)
            h.data = tuple(data)

    def set_paths(self, lines: list[str]) -> None:
        self.paths.content = "  \n".join(lines)
        self.paths.visible = bool(lines)
