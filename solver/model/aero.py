"""The aerodynamics models' tables, in plain arrays: "tables" is problem.build_aero (C_A and C_N_alpha curves in
Mach), "drag_only" a constant drag coefficient and no lift.

Both are C_L, C_D(alpha, Mach) tables, so every kernel reads them alike (physics.aero_coeffs). The drag-only
grid spans every angle of attack and Mach number a flight can reach, so its look-ups never clamp; with C_L = 0
it cannot be inverted for a trim angle (the paper mode refuses it, solver.network.modes.paper).
"""
from __future__ import annotations

import math

import numpy as np

DRAG_ONLY_ALPHA_RAD = (-math.pi, math.pi)   # rad; every total angle of attack
DRAG_ONLY_MACH = (0.0, 100.0)               # -; beyond any ascent (the look-up clamps past it, to the same C_D)
DRAG_ONLY_POINTS = 5   # an axis; the look-ups are constant on any grid, the collocation's B-splines need >= 4


def drag_only_grid(drag_coefficient: float) -> dict[str, np.ndarray]:
    """alpha (rad), Mach, C_L = 0 and C_D = drag_coefficient on a uniform grid (bilinear look-ups: constant)."""
    shape = (DRAG_ONLY_POINTS, DRAG_ONLY_POINTS)
    return dict(alpha=np.linspace(*DRAG_ONLY_ALPHA_RAD, DRAG_ONLY_POINTS),
                mach=np.linspace(*DRAG_ONLY_MACH, DRAG_ONLY_POINTS), cl=np.zeros(shape),
                cd=np.full(shape, float(drag_coefficient)))
