"""The `paper` arc model: one label per geometric node, arcs from the K nodes in the field of view."""
from __future__ import annotations

import numpy as np

from ...model.params import P_R0, P_RHO_SCALE
from ...model.physics import atmosphere
from ...model.problem import Problem
from ..grid import range_angles
from ..layout import NC, S_ALPHA, S_ALPHA_TRIM, S_BETA, S_CTRL, S_GAMMA, S_M, S_R, S_T, S_V
from ..sweep import Layer
from .base import ArcModel
from .kernels_paper import COST_KINDS, paper_layer


class PaperModel(ArcModel):
    """Arc model for mode `paper` (docs/MODEL.md): geometric chords, trim lift, eq 26 cost."""

    name = "paper"
    title = "paper: the paper's geometric arcs on an m x n grid, as published"
    settings = "grid"
    layers_field = "n"
    flown = "alpha"   # re-simulation holds alpha exactly as the network used it
    interactive = {"grid": dict(m=600, n=60, K=60)}
    size_fields = ("grid.m", "grid.n", "grid.K")
    aero_models = ("tables",)   # the trim inverts C_L(alpha): a drag-only table has no lift to invert

    def __init__(self, problem: Problem):
        super().__init__(problem)
        self.beta = range_angles(problem)
        self.cosb = np.cos(self.beta)
        self.sinb = np.sin(self.beta)
        self.width = problem.grid.m
        self.cost_kind = COST_KINDS[problem.options.paper_cost]

    def first_layer(self) -> Layer:
        mi = self.problem.mission
        m = self.width
        lay = Layer.empty(m)
        lay.p[0] = 0.0
        s = lay.state[0]
        s[S_T], s[S_V], s[S_GAMMA] = mi.t0, mi.initial_speed, mi.gamma0
        s[S_M], s[S_R], s[S_BETA] = self.problem.vehicle.liftoff_mass, self.radii[0], self.beta[0]
        s[S_CTRL] = -1
        lay.state[:, S_R] = self.radii[0]
        lay.state[:, S_BETA] = self.beta
        return lay

    def step(self, j: int, prev: Layer, counters: np.ndarray) -> Layer:
        """Layer j (0-based) from layer j-1; adds this layer's arc counts to counters."""
        t = self.tab
        rho, p_amb, a_snd, _ = atmosphere(self.radii[j - 1] - self.P[P_R0], t.atm_h, t.atm_t, t.atm_logp,
                                          t.atm_logrho)
        rho *= self.P[P_RHO_SCALE]   # data.density_scale
        out = Layer.empty(self.width)
        out.state[:, S_R] = self.radii[j]
        out.state[:, S_BETA] = self.beta
        cnt = np.zeros((self.width, NC), np.int64)
        paper_layer(self.problem.grid.K, self.radii[j - 1], self.radii[j], self.beta, self.cosb, self.sinb,
                    rho, p_amb, a_snd, prev.p, prev.state, out.p, out.parent, out.state, cnt,
                    self.P, t.aero_alpha, t.aero_mach, t.aero_cl, t.aero_cd, self.cost_kind)
        counters += cnt.sum(axis=0)
        return out

    def goal_key(self, layer: Layer, mask: np.ndarray) -> np.ndarray:
        """The goal is the reachable top node with the smallest label."""
        return layer.p

    def waypoints(self, states: np.ndarray) -> dict:
        """The trajectory at the path's nodes. alpha[k] is the program alpha on the arc leaving node k."""
        return _waypoints_from_states(states)

    @classmethod
    def grid_nodes(cls, problem: Problem) -> np.ndarray:
        return range_angles(problem)

    @classmethod
    def range_extent(cls, problem: Problem) -> float:
        return problem.grid.beta_max

    @classmethod
    def estimate_arcs(cls, problem: Problem) -> int:
        """Node i of a layer is fed by min(i + 1, K) nodes of the layer below."""
        g = problem.grid
        K = min(g.K, g.m)
        return (g.n - 1) * (K * g.m - K * (K - 1) // 2)

    @classmethod
    def kept_labels(cls, problem: Problem) -> int:
        """One label per node: m x n."""
        return problem.grid.m * problem.grid.n

    @classmethod
    def describe(cls, problem: Problem) -> str:
        g = problem.grid
        return f"paper mode, m {g.m} x n {g.n}, K {g.K}"


def _waypoints_from_states(states: np.ndarray) -> dict:
    n = states.shape[0]
    alpha = np.empty(n)
    alpha_trim = np.empty(n)
    alpha[:-1] = states[1:, S_ALPHA]
    alpha[-1] = states[-1, S_ALPHA] if n > 1 else 0.0
    alpha_trim[:-1] = states[1:, S_ALPHA_TRIM]
    alpha_trim[-1] = states[-1, S_ALPHA_TRIM] if n > 1 else 0.0
    return dict(t=states[:, S_T].copy(), V=states[:, S_V].copy(), gamma=states[:, S_GAMMA].copy(),
                m=states[:, S_M].copy(), r=states[:, S_R].copy(), beta=states[:, S_BETA].copy(), alpha=alpha,
                alpha_trim=alpha_trim)

