"""The one interface every arc model (mode) meets. The sweep, the solve and every consumer use only this."""
from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

from ...model.params import pack
from ...model.problem import Problem
from ...model.schema import AERO_MODELS
from ..grid import layer_radii
from ..layout import S_BETA, S_R
from ..sweep import Layer


class ArcModel(abc.ABC):
    """An arc model: how labels start, how one layer follows from the one below, and how a path flies.

    Class attributes and classmethods describe the mode before a solve (for the CLI, GUI and recorder);
    an instance is built per solve and drives the sweep.
    """
    name: ClassVar[str]                 #: the options.mode value that selects it
    title: ClassVar[str]                #: one line for menus and help
    settings: ClassVar[str]             #: the Problem section holding its network settings ("grid", "dynamic")
    layers_field: ClassVar[str]         #: the field of `settings` that counts the altitude layers
    spacing_field: ClassVar[str] = "altitude_spacing"   #: the field of `settings` with their spacing law
    dynamics: ClassVar[tuple[str, ...]] = ("planar",)   #: the model.dynamics values its arcs can fly
    aero_models: ClassVar[tuple[str, ...]] = AERO_MODELS  #: the aero.model values it can fly
    flown: ClassVar[str]                #: "alpha": alpha held between points; "attitude": theta linear between them
    diagnosable: ClassVar[bool] = False  #: a missed goal is settled by solver.network.verdict (finer grid / unreachable)
    own_solve: ClassVar[bool] = False    #: the model runs the whole solve itself (the energy network)
    interactive: ClassVar[dict]         #: settings (Problem.replace sections) sized for interactive solves
    #: label state columns (solver.network.layout) kept in Solution.positions: where each label is
    position_columns: ClassVar[tuple[int, ...]] = (S_R, S_BETA)
    #: the dotted keys that size the network (a request over the budget is told to lower them)
    size_fields: ClassVar[tuple[str, ...]] = ()

    def __init__(self, problem: Problem):
        self.problem = problem
        self.P, self.tab = pack(problem)
        self.n_layers = self.layers(problem)
        self.radii = self.layer_radii(problem)

    # -------------------------------------------------------------- what consumers need before a solve
    @classmethod
    def layers(cls, problem: Problem) -> int:
        """Altitude layers of the network, launch to top."""
        return int(getattr(getattr(problem, cls.settings), cls.layers_field))

    @classmethod
    def layer_radii(cls, problem: Problem) -> np.ndarray:
        """r_j (m) of the network's layers."""
        s = getattr(problem, cls.settings)
        return layer_radii(problem, cls.layers(problem), getattr(s, cls.spacing_field))

    @classmethod
    def grid_nodes(cls, problem: Problem) -> np.ndarray | None:
        """Range angles (rad) of fixed nodes shared by every layer, or None when labels land anywhere."""
        return None

    @classmethod
    def range_extent(cls, problem: Problem) -> float | None:
        """rad, the range angle the grid spans from the launch point, or None when the flight sets it."""
        return None

    @classmethod
    @abc.abstractmethod
    def estimate_arcs(cls, problem: Problem) -> int:
        """Arcs the sweep evaluates, at most, known before it runs (no sweep: solver.network.budget)."""

    @classmethod
    def arc_work(cls, problem: Problem) -> float:
        """One arc's cost in paper-mode arcs, the budget's unit (solver.network.budget)."""
        return 1.0

    @classmethod
    @abc.abstractmethod
    def kept_labels(cls, problem: Problem) -> int:
        """Labels the solve keeps, at most (each holds a state row and its entries in the label field)."""

    @classmethod
    def refine_arcs(cls, problem: Problem) -> int:
        """Arcs one terminal refinement flies at most (0: the mode has none)."""
        return 0

    @classmethod
    def polish_arcs(cls, problem: Problem) -> int:
        """Arcs the margin polish flies at most (0: the mode has none)."""
        return 0

    @classmethod
    def layer_arcs(cls, problem: Problem) -> int:
        """Arcs of the widest layer whose candidate rows are held at once (0: none are)."""
        return 0

    @classmethod
    def describe(cls, problem: Problem) -> str:
        """One line: the mode and its network size."""
        return f"{cls.name} mode, {cls.layers(problem)} layers"

    # -------------------------------------------------------------- what solver.network.verdict needs
    @classmethod
    def rescaled(cls, problem: Problem, layers: float = 1.0, **factors: float) -> Problem:
        """The problem on this mode's grid scaled by factors (layers here; a mode may scale more)."""
        n = cls.layers(problem)
        return problem.replace(**{cls.settings: {cls.layers_field: max(3, int(round(n * layers)))}})

    @classmethod
    def evidence(cls, problem: Problem) -> Problem:
        """The problem as an evidence solve needs it: its envelope only, no re-simulation."""
        return problem.replace(options=dict(resimulate=False))

    @classmethod
    def refines(cls, problem: Problem) -> bool:
        """Whether a solve refines a goal that misses the tolerances (the `refine` method is on)."""
        return False

    @classmethod
    def polishes(cls, problem: Problem) -> bool:
        """Whether an optimal solve is margin-polished (the `polish` method is on)."""
        return False

    @classmethod
    def grid_text(cls, problem: Problem) -> str:
        """The grid's size, for messages."""
        return f"{cls.layers(problem)} layers"

    # -------------------------------------------------------------- the sweep
    @abc.abstractmethod
    def first_layer(self) -> Layer:
        """The launch layer's labels."""

    @abc.abstractmethod
    def step(self, j: int, prev: Layer, counters: np.ndarray) -> Layer:
        """Layer j from layer j-1; adds this layer's arc counts to counters (solver.network.layout.C_*)."""

    @abc.abstractmethod
    def goal_key(self, layer: Layer, mask: np.ndarray) -> np.ndarray:
        """The goal is the label with the smallest key among the mask's (the top layer's candidates)."""

    @abc.abstractmethod
    def waypoints(self, states: np.ndarray) -> dict:
        """The trajectory (t, V, gamma, m, r, beta, alpha, ...) along a backtracked path of label states."""

    def refine(self, states: np.ndarray):
        """A terminal refinement of a path that missed the tolerances: (states, info) or None (none here)."""
        return None

    def polish(self, states: np.ndarray, stop=None):
        """A margin polish of an optimal path: (waypoints, info) or None (none here). stop() True ends it early."""
        return None

    def reach(self, states: np.ndarray):
        """A whole-ascent correction of a path that missed the tolerances onto the orbit: (waypoints, info) or
        None (none here)."""
        return None
