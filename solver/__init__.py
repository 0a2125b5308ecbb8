"""Launch-vehicle ascent trajectories on a layered network (Zardashti and Rahimi 2020), with a flyable mode.

The public API: load a Problem, solve it, read the Solution. Layers, each importing only those below it:
solver.model (problem, schema, physics, simulate) <- solver.network (grid, sweep, modes, solve) and
solver.baselines (GA, collocation) <- solver.certify (the network's answer checked by collocation) <- this
package's API (solve: certified by default) <- explorer.
"""
from ._version import __version__
from .model.problem import (AlphaProgram, Constraints, DataFiles, DynamicSettings, Grid, Mission, ModelOptions,
                            Options, Problem, ProblemError, Vehicle, Weights, build_problem, default_problem, flat_values, load_problem)
from .network.budget import Budget, Cost, estimate, estimate_arcs
from .network.modes import MODES, mode_class, mode_of
from .network.solution import Solution, summary_rows
from .network.solve import polish_solution, resimulate_solution
from .certify import certify_solution, solve

__all__ = ["__version__", "AlphaProgram", "Budget", "Constraints", "Cost", "DataFiles", "DynamicSettings", "Grid", "MODES",
           "Mission", "ModelOptions", "Options", "certify_solution",
           "Problem", "ProblemError", "Solution", "Vehicle", "Weights", "build_problem", "default_problem", "estimate",
           "estimate_arcs", "flat_values", "load_problem", "mode_class", "mode_of", "polish_solution", "resimulate_solution",
           "solve", "summary_rows"]
