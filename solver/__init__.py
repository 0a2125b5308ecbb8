"""Launch-vehicle ascent trajectories on a layered network (Zardashti and Rahimi 2020), with a flyable mode.

The public API: load a Problem, solve it, read the Solution.
"""
from .problem import (AlphaProgram, Constraints, DynamicSettings, Grid, Mission, Options, Problem, ProblemError,
                      Vehicle, Weights, default_problem, load_problem)
from .solution import Solution, summary_rows
from .solve import resimulate_solution, solve

__all__ = ["AlphaProgram", "Constraints", "DynamicSettings", "Grid", "Mission", "Options", "Problem", "ProblemError",
           "Solution", "Vehicle", "Weights", "default_problem", "load_problem", "resimulate_solution", "solve", "summary_rows"]
