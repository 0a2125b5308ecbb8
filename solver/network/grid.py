"""The Earth-centred layered grid (section 3.1, eq 29): layer radii and range angles."""
from __future__ import annotations

import numpy as np

from ..model.problem import Problem


def spacing(count: int, law: str) -> np.ndarray:
    """Fractions 0..1 for count points: ((i-1)/(count-1))^2 (eq 29) or linear."""
    s = np.linspace(0.0, 1.0, count)
    return s * s if law == "quadratic" else s


def layer_radii(problem: Problem, n: int, law: str) -> np.ndarray:
    """r_j (m) for layers j = 0..n-1: the launch altitude to the top layer's, spaced by `law`."""
    h0, hf = problem.mission.h0, problem.target_altitude
    return problem.mission.R0 + h0 + (hf - h0) * spacing(n, law)


def range_angles(problem: Problem) -> np.ndarray:
    """beta_i (rad) for the paper grid's nodes i = 0..m-1, from the launch point's range angle."""
    g = problem.grid
    return problem.mission.beta0 + g.beta_max * spacing(g.m, g.beta_spacing)
