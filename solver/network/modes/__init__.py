"""The registry of arc models. Adding a mode is one module (an ArcModel) and one line here."""
from __future__ import annotations

import math
from typing import Callable

from ...model.problem import Problem
from ...model.schema import ProblemError, Spec
from .base import ArcModel
from .dynamic import DynamicModel
from .paper import PaperModel

MODES: dict[str, type[ArcModel]] = {m.name: m for m in (DynamicModel, PaperModel)}


def _rotating() -> type[ArcModel]:
    from .rotating import RotatingModel
    return RotatingModel


#: A mode's arc model for other model.dynamics than the registered class flies ("planar"): options.mode stays
#: the mode's name, mode_of picks the variant. A mode without one refuses such a problem (solve.make_model).
#: Each is a loader, called when first asked for: the rotating-Earth kernels and flight (like the energy network,
#: mode_of) load only for a problem that flies them, not with every `import solver`.
VARIANTS: dict[tuple[str, str], Callable[[], type[ArcModel]]] = {("dynamic", "rotating"): _rotating}


def mode_class(name: str) -> type[ArcModel]:
    """The arc model registered as `name`; an unknown name is a ProblemError."""
    try:
        return MODES[name]
    except (KeyError, TypeError):
        raise ProblemError("options.mode", "one of " + ", ".join(repr(m) for m in MODES), name) from None


def variant(cls: type[ArcModel], dynamics: str) -> type[ArcModel]:
    """The arc model of mode class cls for model.dynamics (cls itself when it has no variant for it)."""
    load = VARIANTS.get((cls.name, dynamics))
    return cls if load is None else load()


def mode_of(problem: Problem) -> type[ArcModel]:
    """The arc model a problem selects: its mode's, for its model.dynamics; for an insertion anywhere on the orbit
    (final.insertion = "free") the energy-layered network (solver.network.energy.EnergyModel). A mode without arcs
    for those dynamics (a rotating-Earth problem in the paper mode) or that aero model (drag only in the paper
    mode), or a target no mode flies to, is a ProblemError, found before anything is built or estimated."""
    if problem.mission.free_insertion:   # energy.flies, asked before the energy network is imported
        from .. import energy
        energy.check(problem)
        return energy.EnergyModel
    check_network_target(problem)
    cls = variant(mode_class(problem.options.mode), problem.model.dynamics)
    if problem.model.dynamics not in cls.dynamics:
        raise ProblemError("model.dynamics", " or ".join(map(repr, cls.dynamics)), problem.model.dynamics,
                           f"model.dynamics: the {cls.name} mode flies {' or '.join(map(repr, cls.dynamics))} "
                           f"arcs only so far, got {problem.model.dynamics!r}")
    if problem.model.aero not in cls.aero_models:
        allowed = " or ".join(map(repr, cls.aero_models))
        raise ProblemError("aero.model", allowed, problem.model.aero,
                           f"aero.model: the {cls.name} mode flies {allowed} aerodynamics only, got "
                           f"{problem.model.aero!r}")
    return cls


def check_network_target(problem: Problem) -> None:
    """ProblemError for a target the altitude-layered network does not fly to: it meets the insertion altitude,
    speed and flight-path angle (and, over the rotating Earth, the inclination), not the orbit's orientation in its
    plane or in space (a free insertion is the energy-layered network's: mode_of)."""
    mi = problem.mission
    if mi.insertion != "altitude":
        raise ProblemError("final.insertion", "'altitude' for the altitude-layered network, whose top layer is "
                           "final.altitude (the energy-layered network takes 'free')", mi.insertion)
    for key, value in (("final.raan", mi.raan), ("final.argument_of_perigee", mi.argument_of_perigee)):
        if value is not None:
            raise ProblemError(key, "off for the network, which targets the insertion altitude, speed, flight-path "
                               "angle and inclination (with final.insertion = 'free' the energy-layered network "
                               "takes it)", math.degrees(value))


def choices(spec: Spec) -> tuple:
    """A schema field's allowed values, with a registry's names filled in."""
    return tuple(MODES) if spec.registry == "modes" else spec.choices


__all__ = ["ArcModel", "MODES", "VARIANTS", "check_network_target", "choices", "mode_class", "mode_of", "variant"]
