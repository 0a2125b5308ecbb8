"""Independent baselines on the same model: a GA over the eq 9 alpha program and a direct-collocation optimum."""
from .common import TOL_GAMMA_RAD, TOL_V_REL, terminal_summary

__all__ = ["TOL_GAMMA_RAD", "TOL_V_REL", "terminal_summary", "run_ga", "solve_collocation"]


def __getattr__(name):   # lazy: pymoo and casadi load only when used
    if name == "run_ga":
        from .ga import run_ga
        return run_ga
    if name == "solve_collocation":
        from .collocation import solve_collocation
        return solve_collocation
    raise AttributeError(name)
