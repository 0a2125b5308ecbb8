"""Independent baselines on the same model: a GA over the eq 9 alpha program and a direct-collocation optimum.

They depend on solver.model only, not on the network method.
"""
from .common import terminal_summary, within_target

__all__ = ["terminal_summary", "within_target", "run_ga", "solve_collocation", "solve_phases"]


def __getattr__(name):   # lazy: pymoo and casadi load only when used
    if name == "run_ga":
        from .ga import run_ga
        return run_ga
    if name == "solve_collocation":
        from .collocation import solve_collocation
        return solve_collocation
    if name == "solve_phases":
        from .collocation_phases import solve_phases
        return solve_phases
    raise AttributeError(name)
