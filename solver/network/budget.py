"""What a solve will cost, known before it starts (no sweep), and the budget a server holds each request to.

The unit of work is the paper mode's arc (a chord's trim, drag and cost, ~0.12 us on one thread). A dynamic
arc is an integrated flight of several RK4 steps: ArcModel.arc_work says how many paper arcs it is worth. The
estimate counts the sweep, the terminal refinement and the margin polish, and, for a mode whose missed goal is
settled by solver.network.verdict, its solves on a finer grid and a coarser one for each relaxed limit: it bounds
the whole request.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..model.problem import Problem
from .modes import ArcModel, mode_of
from .solve import REFINE_STARTS
from .verdict import COARSE, FINE, RELAXATIONS

#: The default budget, paper-mode arcs of work a request may cost. Every documented grid fits: the paper's own
#: 4000 x 200, K 300 grid (2.3e8 arcs), the default dynamic problem (4.4e8 with its refinement, polish and verdict)
#: and the 3-D example file's grid (7.6e8). Measured on one core: the paper sweep at 10 M arcs/s with the machine
#: twice oversubscribed (about twice that idle), so an accepted paper request takes 50-100 s at most; the dynamic
#: estimate is a loose bound (its requests ran at 33-35 M estimated arcs/s there), so theirs take 30 s at most.
DEFAULT_MAX_ARCS = 1e9
DEFAULT_MAX_MEMORY_GB = 1.0
GB = 1e9
#: Bytes a kept label costs: its state row, cost and parent in the sweep, and its entries in the Solution's
#: field (measured: the 4000 x 200 paper grid's 800k labels took 208 MB of RSS over the imports).
BYTES_PER_LABEL = 300
#: Bytes a dynamic arc's candidate row and status take while its layer is flown.
BYTES_PER_ARC = 130
#: A verdict solves a finer and a coarser grid at most, then, for each limit relaxed on the coarser grid (its
#: envelope only: ArcModel.evidence), its largest factor and at most each smaller one: a solve a factor.
RELAXED_SOLVES = sum(len(factors) for _, _, factors in RELAXATIONS)


@dataclass(frozen=True)
class Cost:
    """A request's cost, at most: the sweep's arcs, the work in paper-mode arcs, the memory at its peak."""
    mode: type[ArcModel]
    arcs: int              #: arcs the network's sweep evaluates
    work: float            #: paper-mode arcs of work: the sweep, refinement, polish and a verdict's re-solves
    labels: int            #: labels held at once (a verdict's finer grid beside the grid solved)
    memory: float          #: bytes held at the peak, about

    @property
    def fields(self) -> str:
        """The fields to lower, as text."""
        f = self.mode.size_fields
        return ", ".join(f[:-1]) + f" or {f[-1]}" if len(f) > 1 else "".join(f)


def _work(cls: type[ArcModel], problem: Problem) -> float:
    """One solve's work: its sweep, a terminal refinement from each of the labels it may start from, the polish."""
    arcs = cls.estimate_arcs(problem) + REFINE_STARTS * cls.refine_arcs(problem) + cls.polish_arcs(problem)
    return arcs * cls.arc_work(problem)


def estimate_arcs(problem: Problem) -> int:
    """Arcs the network's sweep of `problem` evaluates, at most (cheap: no sweep)."""
    return mode_of(problem).estimate_arcs(problem)


def estimate(problem: Problem) -> Cost:
    """The request's cost, at most (cheap: no sweep): its solve and, for a mode that settles a missed goal, the
    verdict's re-solves. A ProblemError for a mode or model.dynamics the registry cannot solve."""
    cls = mode_of(problem)
    work, labels, widest = _work(cls, problem), cls.kept_labels(problem), cls.layer_arcs(problem)
    if cls.diagnosable:
        fine, coarse = cls.rescaled(problem, **FINE), cls.rescaled(problem, **COARSE)
        work += _work(cls, fine) + _work(cls, coarse) + RELAXED_SOLVES * _work(cls, cls.evidence(coarse))
        labels += cls.kept_labels(fine)     # solved while the first solve's labels are kept
        widest = max(widest, cls.layer_arcs(fine))
    memory = labels * BYTES_PER_LABEL + widest * BYTES_PER_ARC
    return Cost(cls, cls.estimate_arcs(problem), work, labels, float(memory))


@dataclass(frozen=True)
class Budget:
    """The most one request may cost; over() says which part of it a request's Cost exceeds."""
    max_arcs: float = DEFAULT_MAX_ARCS              #: paper-mode arcs of work
    max_memory_gb: float = DEFAULT_MAX_MEMORY_GB    #: GB at the peak

    def over(self, cost: Cost) -> str | None:
        """'work' or 'memory' when cost is over that part of the budget, else None."""
        if cost.work > self.max_arcs:
            return "work"
        if cost.memory > self.max_memory_gb * GB:
            return "memory"
        return None
