"""The mode-independent parts of a solve: the layer sweep loop, goal selection and backtracking.

An arc model (mode) supplies `first_layer()`, `step(j, prev, counters)`, `goal_key(layer, mask)` and
`waypoints(states)`; everything else here is shared by every mode.
"""
from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .layout import NC, NS, S_BETA, S_GAMMA, S_R, S_V


@dataclass
class Layer:
    """The labels of one layer: cost p, parent index into the layer below, and state rows."""
    p: np.ndarray
    parent: np.ndarray
    state: np.ndarray

    @staticmethod
    def empty(width: int) -> "Layer":
        return Layer(np.full(width, np.inf), np.full(width, -1, np.int64), np.zeros((width, NS)))

    @property
    def reached(self) -> np.ndarray:
        return np.isfinite(self.p)


def _arity(fn: Callable) -> int:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return 3
    if any(p.kind == p.VAR_POSITIONAL for p in params):
        return 4
    return sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params)


@dataclass
class SweepResult:
    layers: list
    counters: np.ndarray
    cancelled: bool


def run_sweep(model, n_layers: int, on_layer=None, cancel=None) -> SweepResult:
    """Propagate labels layer by layer. on_layer(j, p_j, reached_j[, state_j]) runs after each layer."""
    counters = np.zeros(NC, np.int64)
    layers = [model.first_layer()]
    pass_state = on_layer is not None and _arity(on_layer) >= 4
    if on_layer is not None:
        _emit(on_layer, 0, layers[0], pass_state)
    cancelled = False
    for j in range(1, n_layers):
        if cancel is not None and cancel.is_set():
            cancelled = True
            break
        lay = model.step(j, layers[-1], counters)
        layers.append(lay)
        if on_layer is not None:
            _emit(on_layer, j, lay, pass_state)
        if not lay.reached.any():
            break
    return SweepResult(layers, counters, cancelled)


def _emit(cb, j, lay: Layer, pass_state: bool) -> None:
    if pass_state:
        cb(j, lay.p, lay.reached, lay.state)
    else:
        cb(j, lay.p, lay.reached)


def terminal_errors(state: np.ndarray, v_f: float, gamma_f: float) -> tuple[np.ndarray, np.ndarray]:
    """(V - V_f)/V_f and gamma - gamma_f (rad) for state rows."""
    return (state[:, S_V] - v_f) / v_f, state[:, S_GAMMA] - gamma_f


def within_tolerance(ev, eg, tol_v: float | None, tol_g: float | None):
    """Whether relative speed errors ev and flight-path errors eg (rad) are within the tolerances (None: off)."""
    ok = np.ones(np.shape(ev), bool)
    if tol_v is not None:
        ok &= np.abs(ev) <= tol_v
    if tol_g is not None:
        ok &= np.abs(eg) <= tol_g
    return ok


def select_goal(model, layer: Layer, v_f: float, gamma_f: float, tol_v: float | None, tol_g: float | None):
    """(index, within_tolerance) of the goal label in the top layer, or (-1, False) if none is reached."""
    reached = layer.reached
    if not reached.any():
        return -1, False
    ev, eg = terminal_errors(layer.state, v_f, gamma_f)
    ok = reached & within_tolerance(ev, eg, tol_v, tol_g)
    if ok.any():
        key = np.where(ok, model.goal_key(layer, ok), np.inf)
        return int(np.argmin(key)), True
    # No label within the tolerances: report the closest one, measured in tolerance units. A tolerance near 0 puts
    # every error at inf units: the order is then the errors' own, and only reached labels are ranked.
    uv, ug = _in_tolerances(ev, eg, tol_v, tol_g)
    dist = np.maximum(np.abs(uv), np.abs(ug))
    if not np.isfinite(dist[reached]).any():
        dist = np.maximum(np.abs(ev), np.abs(eg))
    return int(np.flatnonzero(reached)[np.argmin(dist[reached])]), False


def _in_tolerances(ev, eg, tol_v, tol_g):
    """Terminal errors in tolerance units (0 where a tolerance is off)."""
    return ev / (tol_v if tol_v else math.inf), eg / (tol_g if tol_g else math.inf)


def closest_labels(layer: Layer, v_f: float, gamma_f: float, opt, k: int, reach: float = math.inf) -> list[int]:
    """The k reached labels of a layer closest to the target in tolerance units (the hypot of both errors),
    closest first, among those within `reach` gamma tolerances of gamma_f."""
    uv, ug = _in_tolerances(*terminal_errors(layer.state, v_f, gamma_f), opt.speed_tolerance, opt.gamma_tolerance)
    dist = np.where(layer.reached & (np.abs(ug) <= reach), np.hypot(uv, ug), np.inf)
    order = np.argsort(dist, kind="stable")[:k]
    return [int(i) for i in order if np.isfinite(dist[i])]


def best_in_highest_layer(model, layers: list) -> tuple[int, int]:
    """(layer, index) of the best label of the highest layer with any label."""
    for j in range(len(layers) - 1, -1, -1):
        lay = layers[j]
        if lay.reached.any():
            key = np.where(lay.reached, model.goal_key(lay, lay.reached), np.inf)
            return j, int(np.argmin(key))
    return 0, 0


def backtrack(layers: list, j_end: int, idx: int) -> tuple[np.ndarray, np.ndarray]:
    """(state rows, label indices) from the launch label up to (j_end, idx), following PARENT."""
    rows = np.empty((j_end + 1, NS))
    ids = np.empty(j_end + 1, np.int64)
    i = idx
    for j in range(j_end, -1, -1):
        rows[j] = layers[j].state[i]
        ids[j] = i
        if j > 0:
            i = int(layers[j].parent[i])
            if i < 0:
                raise RuntimeError(f"broken parent chain at layer {j}")
    return rows, ids


def stack_field(layers: list, n_layers: int, columns=(S_R, S_BETA)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Label field p[j, i], parents and positions (the state columns given: (r, beta) by default; a mode's
    ArcModel.position_columns) padded to (n_layers, widest layer)."""
    width = max(lay.p.shape[0] for lay in layers)
    p = np.full((n_layers, width), np.inf)
    par = np.full((n_layers, width), -1, np.int64)
    pos = np.full((n_layers, width, len(columns)), np.nan)
    for j, lay in enumerate(layers):
        w = lay.p.shape[0]
        p[j, :w] = lay.p
        par[j, :w] = lay.parent
        pos[j, :w] = lay.state[:, list(columns)]
    return p, par, pos
