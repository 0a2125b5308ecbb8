"""The vehicle as a sequence of burn phases: the one staging model every integrator reads.

A vehicle file describes stages in series, strap-on booster groups and an optional fairing; `compile_phases`
turns them into phases, contiguous time intervals from lift-off to the last stage's burnout. Over a phase the
same motors burn at constant mass flow, so its thrust is T_vac,sum - A_e,sum p(h) (floored at 0) and its mass
flow mdot_sum. A phase ends at an event: a motor ignites or burns out, or the fairing goes. The inert masses
that leave there (burnt-out booster groups, a stage that separates, the fairing) are the phase's `drop`.
A coast between stages is a phase with no thrust.

The last stage's inert mass stays with the upper mass: the mass at the final burnout is what reaches orbit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from .schema import ProblemError

LIFTOFF = "liftoff"          #: a booster group's `ignition` at lift-off (else: another group's name)
MIN_BURN_S = 0.1             #: s, the shortest burn a stage or booster group may have
EVENT_MERGE_S = 1e-9         #: s, events closer than this are one event (a group igniting at another's burnout)


@dataclass(frozen=True)
class Phase:
    """One interval of constant burning. Times in s from lift-off."""
    t_start: float
    t_end: float
    vacuum_thrust: float     #: N, the burning motors' sum
    exit_area: float         #: m^2, their nozzle exit areas' sum (thrust T = T_vac - A_e p)
    mass_flow: float         #: kg/s, their sum
    drop: float              #: kg, inert mass jettisoned at t_end
    stage: int               #: the stage in series burning (1-based), 0 in a coast
    boosters: tuple[str, ...] = ()   #: the booster groups burning
    jettisoned: tuple[str, ...] = ()  #: what leaves at t_end, by name

    @property
    def coast(self) -> bool:
        return self.mass_flow == 0.0 and self.vacuum_thrust == 0.0

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start


@dataclass(frozen=True)
class Motor:
    """What compile_phases needs of a stage or a booster group (totals over the group's motors)."""
    name: str
    key: str                 #: the vehicle-file table it came from ("stage.2", "booster.1"), for messages
    vacuum_thrust: float     #: N
    exit_area: float         #: m^2
    mass_flow: float         #: kg/s
    burn_time: float         #: s
    inert_mass: float        #: kg, dropped at burnout (a stage: at separation)


def compile_phases(stages: Sequence[Motor], coasts: Sequence[float], boosters: Sequence[Motor],
                   ignitions: Sequence[str], fairing_mass: float = 0.0, fairing_time: float | None = None
                   ) -> tuple[Phase, ...]:
    """The phases of stages in series (stage k ignites coasts[k] s after stage k-1 burns out), booster groups
    (each at lift-off or at a named group's burnout, jettisoned at its burnout) and a fairing jettisoned at
    fairing_time (s from lift-off). Raises ProblemError naming the field for a vehicle that cannot be staged."""
    for m in (*stages, *boosters):
        if not m.burn_time >= MIN_BURN_S:
            raise ProblemError(f"{m.key}.propellant_mass", f"a burn time propellant / mass flow of at least "
                               f"{MIN_BURN_S:g} s ({m.burn_time:.3g} s)", m.burn_time)
    # Stages in series. The sums accumulate in order, so t_end of stage 2 is (b1 + b2) exactly as it always was.
    stage_on, stage_off, t = [], [], 0.0
    for k, (s, c) in enumerate(zip(stages, coasts)):
        if k == 0 and c != 0.0:
            raise ProblemError("stage.1.coast_before", "0 s (stage 1 ignites at lift-off)", c)
        t = t + c if c else t
        stage_on.append(t)
        t = t + s.burn_time
        stage_off.append(t)
    names = [b.name for b in boosters]
    booster_on: list[float] = []
    for j, (b, ign) in enumerate(zip(boosters, ignitions)):
        if b.name in names[:j]:
            raise ProblemError(f"{b.key}.name", "a name no other booster group has", b.name)
        if ign == LIFTOFF:
            booster_on.append(0.0)
        elif ign in names[:j]:
            i = names.index(ign)
            booster_on.append(booster_on[i] + boosters[i].burn_time)
        else:
            raise ProblemError(f"{b.key}.ignition", f"{LIFTOFF!r} or the name of a booster group listed before "
                               "it", ign)
        off = booster_on[j] + b.burn_time
        if off > stage_off[0] + EVENT_MERGE_S:
            raise ProblemError(f"{b.key}.propellant_mass", f"a group that burns out by stage 1's separation at "
                               f"{stage_off[0]:.2f} s (it burns from {booster_on[j]:.2f} to {off:.2f} s)", b.name)
    t_final = stage_off[-1]
    if fairing_mass > 0.0:
        if fairing_time is None or not 0.0 < fairing_time < t_final:
            raise ProblemError("vehicle.fairing_jettison_time", f"a time in (0, {t_final:.2f}) s, before the last "
                               "burnout", fairing_time)
    # Events: every ignition and burnout, and the fairing. Near-equal times are one event.
    events = sorted({*stage_on[1:], *stage_off, *booster_on,
                     *(on + b.burn_time for on, b in zip(booster_on, boosters)),
                     *([fairing_time] if fairing_mass > 0.0 else [])} - {0.0})
    merged: list[float] = []
    for e in events:
        if merged and e - merged[-1] <= EVENT_MERGE_S:
            continue
        merged.append(e)
    snap = lambda x: min(merged, key=lambda e: abs(e - x))
    phases, t0 = [], 0.0
    for te in merged:
        mid = 0.5 * (t0 + te)
        tv = ae = md = 0.0
        stage, burning = 0, []
        for k, s in enumerate(stages):
            if stage_on[k] < mid < stage_off[k]:
                tv, ae, md, stage = tv + s.vacuum_thrust, ae + s.exit_area, md + s.mass_flow, k + 1
        for b, on in zip(boosters, booster_on):
            if on < mid < on + b.burn_time:
                tv, ae, md = tv + b.vacuum_thrust, ae + b.exit_area, md + b.mass_flow
                burning.append(b.name)
        drop, gone = 0.0, []
        for b, on in zip(boosters, booster_on):
            if snap(on + b.burn_time) == te:
                drop += b.inert_mass
                gone.append(b.name)
        for k, s in enumerate(stages[:-1]):      # the last stage stays with the upper mass
            if snap(stage_off[k]) == te:
                drop += s.inert_mass
                gone.append(s.name)
        if fairing_mass > 0.0 and snap(fairing_time) == te:
            drop += fairing_mass
            gone.append("fairing")
        phases.append(Phase(t0, te, tv, ae, md, drop, stage, tuple(burning), tuple(gone)))
        t0 = te
    return tuple(phases)


def describe(phases: Sequence[Phase]) -> str:
    """One line of a vehicle's phases for summaries: what burns until when (s from lift-off) and what leaves there,
    e.g. "stage 1 + six solids to 75.2 s (six solids off), stage 1 + three solids to 150.4 s (...), ..."."""
    parts = []
    for ph in phases:
        what = "coast" if ph.coast else " + ".join([f"stage {ph.stage}"] * bool(ph.stage) + list(ph.boosters))
        off = f" ({', '.join(ph.jettisoned)} off)" if ph.jettisoned else ""
        parts.append(f"{what} to {ph.t_end:.1f} s{off}")
    return ", ".join(parts)
