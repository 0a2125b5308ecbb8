"""The `dynamic` arc model: every arc is integrated flight, labels are binned by (gamma, V) per layer.

The weights keep a meaning that survives an altitude-layered network (docs/MODEL.md, docs/MODES.md):
- a label is the parent's label plus eq 26's terms at the landing with fixed normalisers and the absolute
  arrival time, W_V |V_f - V| / V_f + W_gamma |gamma_f - gamma| / 90 deg + W_t t / t2; each bin keeps its
  smallest label;
- the goal among the top labels within the tolerances trades arrival time (W_t) against terminal speed
  (W_V) and flight-path-angle (W_gamma) accuracy, each normalised over the candidates as eq 27 does.
"""
from __future__ import annotations

import math

import numpy as np

from ...model.constants import MAX_ARC_STEPS
from ...model.params import P_HOLD_END, P_M_BURNOUT2, P_PHASES, P_T2, PH_T_END, PH_WIDTH
from ...model.physics import fast_atmosphere
from ...model.problem import Problem
from ...model.schema import spec
from ..layout import (C_DUPLICATE, C_EVALUATED, C_FEASIBLE, C_PRUNED_BIN, C_PRUNED_CLIMB, C_PRUNED_DV, C_PRUNED_QALPHA,
                      C_PRUNED_STALL, S_ALPHA, S_ALPHA_TRIM, S_BETA, S_CTRL, S_GAMMA, S_M, S_QALPHA, S_R, S_T, S_THETA,
                      S_V)
from ..sweep import Layer
from .base import ArcModel
from .batched import Evaluations
from .polish import (POLISH_RESTORE_EVALUATIONS, POLISH_TAIL_POINTS,
                     arc_basis, best_commands, finer_stage, hat_basis, PartialFlights, polish_info)
from .kernels_dynamic import (ARC_DESCENDS, ARC_DUPLICATE, ARC_LANDED, ARC_LIMIT, ARC_STALLS, ARC_TOO_LONG,
                              CTRL_CONTINUOUS, FA_ALPHA0, FA_QA_MAX, FA_STATE, FA_STATUS, FA_STEPS, FA_THETA, N_REC,
                              END_GAMMA, END_M, END_R, END_STATUS, END_T, END_V, N_END, REC_BETA, REC_GAMMA, REC_M,
                              REC_R, REC_T, REC_THETA, REC_V, dynamic_arcs, fly_arc, fly_to_speed, path_ends,
                              path_starts, speed_ends_from)
SPEED_RANGE_PER_V_F = 1.6   # speed bins cover 0 .. this times the orbital speed V_f
COARSEN_STEP = 1.5          # a crowded layer's bins widen by this factor at a time
# A grid coarser than this tells little about reachability (the verdict's second grid stops here).
COARSEST = dict(layers=30, gamma_bins=64, n_controls=7, max_labels=50)
TIE_BREAK_PER_S = 1e-9      # label units per second of arrival time
REFINE_REGULARISATION = 1e-2  # terminal refinement: weight of alpha changes (per control span) vs errors (per tolerance)
REFINE_MAX_EVALUATIONS = 40   # least-squares iterations at most (each differences every refined arc)
REFINE_GOOD_ENOUGH = 0.5      # stop refining once both terminal errors are within this fraction of their tolerance
# The refinement's forward-difference steps (measured: docs/MODES.md): 1e-4 rad on an arc's own alpha (planar: at
# 1e-6 the fits on family member 02 stalled and its polish then found nothing), 1e-6 on a hat weight, which moves
# a sixth of the whole 3-D ascent (at 1e-3 the residual curves within the step and the fits stalled).
REFINE_FD_STEP = 1e-4
REFINE_FD_STEP_3D = 1e-6
# An arc's cost in paper-mode arcs per RK4 step (solver.network.budget's unit), measured on one thread: a planar
# arc ~1 us a step with its binning (5-9 paper arcs of ~0.12 us), a 3-D arc 19-35 (modes/rotating.py).
STEP_WORK = 10.0

# The margin polish's later stages (polish.finer_stage, trust-constr), each from the one before: (this many times the
# first stage's knots, spaced evenly in "arcs", denser over the pitch-over, or in "time"). Measured on random draws
# (bench/family.py --random): the first stage alone kept 92-98 % of the collocation optimum's margin, with these
# two 99.4-99.8 % (docs/MODES.md, "The margin polish").
POLISH_FINER_STAGES = ((2, "arcs"), (3, "time"))
# How every stage searches (polish.best_commands):
# - its last Gauss-Newton steps onto the end conditions stop once both errors are within a tenth of what is
#   acceptable (restore_enough): run to convergence they took 20-26 flights' Jacobians a stage on the default;
#   stopped early, 22 of 23 random draws kept their margin within 0.07 kg and one lost 0.9 kg;
# - trust-constr searches the weights unbounded (bounded=False; the commands are clipped to +-alpha_max anyway),
#   its equality-constrained SQP without the interior-point layer around it: on the 23 draws the reference solves
#   (bench/family.py --random), polish time -29 % at 45 iterations a stage, and with POLISH_FINER_ITERATIONS = 30
#   the lowest share of the collocation margin 97.1 -> 97.5 %, the median 99.40 -> 99.44 %.
POLISH_SEARCH = dict(restore_enough=0.1, bounded=False)
# trust-constr iterations of each finer stage, at most: unbounded, 25-45 kept the lowest draw at 97.1-97.5 % and 20
# dropped it to 82 % (the same draws); 30 leaves room above that edge.
POLISH_FINER_ITERATIONS = 30
# The polish's first stage runs from the path twice, each start followed by the finer stages, and the earlier end
# is kept: (method, iterations). SLSQP's first steps can run the commands into the +-alpha_max clip, where the
# finite differences see no gradient and it stalls; trust-constr's bounded steps stay clear of it, but on other
# problems stop short of SLSQP's optimum (measured on random draws, docs/MODES.md "The margin polish"). SLSQP
# gets 100 iterations: at 25 one draw of 23 kept 86.7 % of the collocation margin, at 60 98.1 %, at 100 99.6 %.
POLISH_FIRST_ITERATIONS = 100
POLISH_STARTS = (("SLSQP", POLISH_FIRST_ITERATIONS), ("trust-constr", POLISH_FINER_ITERATIONS))


def in_range(key: str, value, fallback):
    """value held to field key's range (SI = the field's unit here); fallback where scaling crossed an open end."""
    s = spec(key)
    if s.hi is not None:
        value = min(value, s.hi if s.kind == "float" else int(s.hi))
    if s.lo is not None and (value < s.lo or (s.lo_open and value <= s.lo)):
        return fallback if fallback is not None and fallback > s.lo else s.lo
    return value


def control_set(problem: Problem) -> np.ndarray:
    """Commanded angles of attack (rad), or offsets to the eq 9 program ("program_offset"), denser near 0:
    span * sign(u) u^2 for u evenly in [-1, 1]."""
    d = problem.dynamic
    u = np.linspace(-1.0, 1.0, d.n_controls) if d.n_controls > 1 else np.zeros(1)
    return problem.control_span * np.sign(u) * u * u


def gamma_bins(gamma: np.ndarray, nb: int) -> np.ndarray:
    """Flight-path-angle bins, fine near 0 and 90 deg: floor(B acos(1 - 2 gamma / 90 deg) / pi), clamped."""
    x = np.clip(gamma / (0.5 * np.pi), 0.0, 1.0)
    return np.clip((nb * np.arccos(1.0 - 2.0 * x) / np.pi).astype(np.int64), 0, nb - 1)


def control_order(controls: np.ndarray) -> np.ndarray:
    """Control indices outward from 0: non-negative ones ascending, -1, then negative ones descending."""
    idx = np.arange(controls.size)
    pos = idx[controls >= 0][np.argsort(controls[controls >= 0], kind="stable")]
    neg = idx[controls < 0][np.argsort(-controls[controls < 0], kind="stable")]
    return np.concatenate([pos, [-1], neg]).astype(np.int64)


def terminal_fit(ends, x0: np.ndarray, bounds, span: float, mission, tolerances, step: float = REFINE_FD_STEP):
    """The terminal refinement's bounded least squares (scipy): unknowns x from x0 within bounds; ends(X) gives
    the path_ends rows (kernels_dynamic.END_*) of the refined flights of the unknowns' rows X (B, k), nan when
    an arc does not land. The residual is the end's speed and flight-path errors in tolerance units plus
    REFINE_REGULARISATION (x - x0) / span; its Jacobian flies the k forward differences (of `step`) in one batch.
    Returns (scipy result, path flights)."""
    tol_v, tol_g = tolerances
    lower, upper = bounds

    def residuals(X):
        E = ends(X)
        err = np.column_stack([(E[:, END_V] - mission.v_f) / mission.v_f / tol_v, (E[:, END_GAMMA] - mission.gamma_f) / tol_g])
        err[~np.all(np.isfinite(err), axis=1)] = 1e3   # a flight that did not land
        return np.hstack([err, REFINE_REGULARISATION * (X - x0[None, :]) / span])

    ev = Evaluations(residuals, step, lower, upper)

    def good_enough(intermediate_result):
        # The fit only has to meet the tolerances; past half of them each iteration gains little (the
        # landing's step count makes the residual piecewise smooth) and costs a path flight per arc.
        if np.max(np.abs(intermediate_result.fun[:2])) <= REFINE_GOOD_ENOUGH:
            raise StopIteration

    from scipy.optimize import least_squares
    fit = least_squares(ev.value, x0, jac=ev.jacobian, bounds=bounds, xtol=1e-6, ftol=1e-6,
                        max_nfev=REFINE_MAX_EVALUATIONS, callback=good_enough)
    return fit, ev.flights


class DynamicModel(ArcModel):
    """Arc model for mode `dynamic`."""

    name = "dynamic"
    title = "dynamic: every arc is integrated flight (flyable, ours)"
    settings = "dynamic"
    layers_field = "layers"
    diagnosable = True
    flown = "attitude"   # the pitch attitude is linear in time between trajectory points
    # The explorer shows a solve before its margin polish (solve(..., polish=False)) and polishes it next
    # (polish_solution), so the polish's 0.1-0.3 s do not delay the first result.
    interactive = {"dynamic": dict(layers=50, gamma_bins=96, n_controls=11, dt_max=0.75, dt_max_high=4.0,
                                   polish_knots=8)}
    size_fields = ("dynamic.layers", "dynamic.n_controls", "dynamic.max_labels")
    step_work: float = STEP_WORK        #: paper-mode arcs one RK4 step of an arc costs

    @classmethod
    def layer_labels(cls, problem: Problem):
        """Labels of layers 0, 1, ... at most: one at the launch, then n_controls times more up to max_labels."""
        d = problem.dynamic
        labels = 1
        for _ in range(d.layers):
            yield labels
            labels = min(d.max_labels, labels * d.n_controls)

    @classmethod
    def estimate_arcs(cls, problem: Problem) -> int:
        """Every label of a layer flies every control to the next one."""
        return sum(problem.dynamic.n_controls * n for n in list(cls.layer_labels(problem))[:-1])

    @classmethod
    def kept_labels(cls, problem: Problem) -> int:
        return sum(cls.layer_labels(problem))

    @classmethod
    def layer_arcs(cls, problem: Problem) -> int:
        """A layer's arcs are flown together (DynamicModel.step's cand rows)."""
        return problem.dynamic.n_controls * max(list(cls.layer_labels(problem))[:-1] or [0])

    @classmethod
    def arc_work(cls, problem: Problem) -> float:
        """step_work x the RK4 steps of an arc, about: the powered flight t2 spread over the layers at the
        smaller step (plus the landing's step; at most MAX_ARC_STEPS)."""
        d = problem.dynamic
        steps = problem.vehicle.t2 / max(d.layers - 1, 1) / min(d.dt_max, d.dt_max_high)
        return cls.step_work * (1.0 + min(steps, float(MAX_ARC_STEPS)))

    @classmethod
    def refine_arcs(cls, problem: Problem) -> int:
        """Arcs one terminal refinement flies at most: each of its fits flies the refined arcs' finite differences
        and itself, every path to the top layer."""
        d = problem.dynamic
        n = min(d.refine_arcs, d.layers - 1)
        return REFINE_MAX_EVALUATIONS * (n + 1) * (d.layers - 1) if n > 0 else 0

    @classmethod
    def polish_stages(cls, knots: int) -> list[tuple[int, int]]:
        """(iterations, knots) of the margin polish's stages, at most (the first's restoring steps included)."""
        return [stage for _, iterations in POLISH_STARTS
                for stage in ((iterations + POLISH_RESTORE_EVALUATIONS, knots),
                              *((POLISH_FINER_ITERATIONS, factor * knots) for factor, _ in POLISH_FINER_STAGES))]

    @classmethod
    def polish_arcs(cls, problem: Problem) -> int:
        """Arcs the margin polish flies at most: an iteration flies a path a knot (its finite differences) and its
        own, every path all the layers' arcs."""
        d = problem.dynamic
        if d.polish_knots <= 0:
            return 0
        return sum(it * (k + 1) for it, k in cls.polish_stages(d.polish_knots)) * (d.layers - 1)

    @classmethod
    def describe(cls, problem: Problem) -> str:
        d = problem.dynamic
        return f"dynamic mode, {d.layers} layers, {d.gamma_bins} gamma bins, {d.n_controls} controls"

    @classmethod
    def rescaled(cls, problem: Problem, layers: float = 1.0, bins: float = 1.0, speed: float = 1.0,
                 controls: float = 1.0, labels: float = 1.0) -> Problem:
        """The problem on a grid scaled from its own: layers, gamma bins, speed bin width, controls (kept odd,
        so alpha = 0 stays one) and label cap; a coarser grid stops at COARSEST (or the grid's own size)."""
        d = problem.dynamic
        floor = lambda n, least, f: max(min(n, least), int(round(n * f)))
        scaled = dict(
            layers=floor(d.layers, COARSEST["layers"], layers), gamma_bins=floor(d.gamma_bins, COARSEST["gamma_bins"], bins),
            n_controls=floor(d.n_controls, COARSEST["n_controls"], controls) | 1, speed_bin=problem.speed_bin * speed,
            max_labels=floor(d.max_labels, COARSEST["max_labels"], labels))
        # A grid at the top of a field's range is scaled to its end: the rescaled problem must be one too.
        return problem.replace(dynamic={k: in_range(f"dynamic.{k}", v, getattr(d, k)) for k, v in scaled.items()})

    @classmethod
    def evidence(cls, problem: Problem) -> Problem:
        """No re-simulation, terminal refinement or margin polish: the envelope is what the evidence needs."""
        return super().evidence(problem).replace(dynamic=dict(refine_arcs=0, polish_knots=0))

    @classmethod
    def refines(cls, problem: Problem) -> bool:
        return problem.dynamic.refine_arcs > 0

    @classmethod
    def polishes(cls, problem: Problem) -> bool:
        return problem.dynamic.polish_knots > 0

    @classmethod
    def grid_text(cls, problem: Problem) -> str:
        d = problem.dynamic
        return (f"{d.layers} layers, {d.gamma_bins} gamma bins, {problem.speed_bin:.1f} m/s speed bins, "
                f"{d.max_labels} labels a layer")

    def __init__(self, problem: Problem):
        super().__init__(problem)
        d = problem.dynamic
        self.controls = control_set(problem)
        self.order = control_order(self.controls)
        self.on_program = problem.dynamic.control_set == "program_offset"
        t = self.tab
        self.arc_tables = (fast_atmosphere(t), t.aero_alpha, t.aero_mach, t.aero_cl, t.aero_cd)
        self.n_gamma = d.gamma_bins
        self.speed_bin = problem.speed_bin
        # Speeds above the range share the last bin; no label of a sensible ascent gets there.
        self.speed_range = SPEED_RANGE_PER_V_F * problem.mission.v_f

    def first_layer(self) -> Layer:
        mi = self.problem.mission
        lay = Layer.empty(1)
        lay.p[0] = 0.0
        s = lay.state[0]
        s[S_T], s[S_V], s[S_GAMMA] = mi.t0, mi.initial_speed, mi.gamma0
        s[S_M], s[S_R], s[S_BETA] = self.problem.vehicle.liftoff_mass, self.radii[0], mi.beta0
        s[S_THETA] = mi.gamma0   # alpha = 0 at lift-off
        s[S_CTRL] = -1
        return lay

    #: arc statuses counted as "pruned: cannot climb on" (a variant adds its own)
    climb_statuses = (ARC_DESCENDS, ARC_TOO_LONG)

    def fly_layer(self, j: int, prev: Layer, cand: np.ndarray, status: np.ndarray) -> None:
        """Fly every (label, control) arc of layer j-1 to layer j: cand rows and status per arc (a kernel)."""
        dynamic_arcs(prev.state, prev.p.shape[0], self.controls, self.order, self.on_program, self.radii[j], cand,
                     status, self.P, *self.arc_tables)

    def step(self, j: int, prev: Layer, counters: np.ndarray) -> Layer:
        nprev = prev.p.shape[0]
        nc = self.controls.shape[0]
        na = nprev * nc
        cand = np.empty((na, prev.state.shape[1]))
        status = np.empty(na, np.int64)
        self.fly_layer(j, prev, cand, status)
        landed = status == ARC_LANDED
        ok = landed.copy()
        ok[landed] = self.can_reach_orbit_speed(cand[landed])
        key = self.arc_key(prev.p, cand, ok, nc)
        best = self.bin_winners(cand, ok, key)
        dup = int(np.sum(status == ARC_DUPLICATE))
        counters[C_EVALUATED] += na - dup
        counters[C_DUPLICATE] += dup
        counters[C_FEASIBLE] += int(landed.sum())
        counters[C_PRUNED_CLIMB] += int(np.isin(status, self.climb_statuses).sum())
        counters[C_PRUNED_STALL] += int(np.sum(status == ARC_STALLS))
        counters[C_PRUNED_QALPHA] += int(np.sum(status == ARC_LIMIT))
        counters[C_PRUNED_DV] += int(landed.sum() - ok.sum())
        counters[C_PRUNED_BIN] += int(ok.sum()) - best.size
        return Layer(p=key[best].copy(), parent=(best // nc).astype(np.int64), state=cand[best])

    def can_reach_orbit_speed(self, cand: np.ndarray) -> np.ndarray:
        """False where even the ideal rocket equation (vacuum Isp, no losses) cannot reach V_f (1 - tol_V).

        Climbing arcs only lose speed to gravity, drag and steering, so this bound never prunes a label
        that could still make orbit.
        """
        mi = self.problem.mission
        t, m, V = cand[:, S_T], cand[:, S_M], cand[:, S_V]
        dv = np.zeros_like(V)
        t_start = mi.t0
        phases = self.problem.vehicle.phases
        for k, ph in enumerate(phases):
            t_end = self.P[P_PHASES + PH_WIDTH * k + PH_T_END]
            if ph.mass_flow > 0.0:
                c = ph.vacuum_thrust / ph.mass_flow   # m/s, the phase's vacuum exhaust speed
                if k == len(phases) - 1:   # the last burn: all the mass down to the burnout mass
                    m_bo = self.P[P_M_BURNOUT2]
                    dv += c * np.log(np.maximum(m, m_bo) / m_bo)
                    break
                left = np.clip(ph.mass_flow * (t_end - np.maximum(t, t_start)), 0.0, None)
                dv += c * np.log(m / np.maximum(m - left, 1e-9))
                m = np.where(t < t_end, m - left - ph.drop, m)
            t_start = t_end
        tol = self.problem.options.speed_tolerance or 0.0
        return ~(V + dv < mi.v_f * (1.0 - tol))

    def bin_winners(self, cand: np.ndarray, ok: np.ndarray, key: np.ndarray) -> np.ndarray:
        """Arc indices of the smallest key in each (gamma, V[, alpha]) bin, ties to the lower index, by bin.

        A layer keeps at most max_labels labels: past that the bins widen (by COARSEN_STEP in gamma and V at
        a time) until the winners fit, so a roomy problem keeps its coverage of the (gamma, V) plane at a
        bounded cost rather than only the labels of one corner of it.
        """
        arcs = np.flatnonzero(ok)
        widen = 1.0
        while arcs.size:
            arcs = self._winners(cand, arcs, key, widen)
            if arcs.size <= self.problem.dynamic.max_labels:
                break
            # The winners of wider bins are found among the narrower bins' winners (a bin's winner is the
            # smallest key in it, and the narrower bins nearly nest in the wider ones).
            widen *= COARSEN_STEP
        return arcs

    def _winners(self, cand: np.ndarray, arcs: np.ndarray, key: np.ndarray, widen: float) -> np.ndarray:
        d = self.problem.dynamic
        g, V = cand[arcs, S_GAMMA], cand[arcs, S_V]
        n_g = max(1, int(self.n_gamma / widen))
        width = self.speed_bin * widen
        n_v = int(math.ceil(self.speed_range / width))
        parts = [gamma_bins(g, n_g), np.minimum((V / width).astype(np.int64), n_v - 1)]
        if d.alpha_bins > 1:
            span = self.problem.constraints.alpha_max
            a = np.clip((cand[arcs, S_THETA] - g + span) / (2 * span), 0.0, 1.0)
            parts.append(np.minimum((a * d.alpha_bins).astype(np.int64), d.alpha_bins - 1))
        # Sorted by the (gamma, V[, alpha]) bin indices themselves: fine bins would overflow one combined index.
        order = np.lexsort((arcs, key[arcs], *parts[::-1]))
        first = np.ones(order.size, bool)
        first[1:] = np.any([b[order][1:] != b[order][:-1] for b in parts], axis=0)
        won = arcs[order[first]]
        if n_g == 1 and n_v == 1 and won.size > d.max_labels:   # one bin left: keep the smallest keys
            won = np.sort(won[np.argsort(key[won], kind="stable")[:d.max_labels]])
        return won

    def arc_key(self, p_prev: np.ndarray, cand: np.ndarray, ok: np.ndarray, nc: int) -> np.ndarray:
        """Label after each arc (see the module docstring); inf where the arc did not land."""
        w, mi = self.problem.weights, self.problem.mission
        inc = np.full(cand.shape[0], np.inf)
        c = cand[ok]
        inc[ok] = (w.W_V * np.abs(mi.v_f - c[:, S_V]) / mi.v_f
                   + w.W_gamma * np.abs(mi.gamma_f - c[:, S_GAMMA]) / (0.5 * np.pi)
                   + w.W_t * c[:, S_T] / self.P[P_T2] + TIE_BREAK_PER_S * c[:, S_T])
        return np.repeat(p_prev, nc) + inc

    def goal_key(self, layer: Layer, mask: np.ndarray) -> np.ndarray:
        """W_t (t - t_min)/(t_max - t_min) + W_V |dV|/max|dV| + W_gamma |dgamma|/max|dgamma| over the mask."""
        w, mi = self.problem.weights, self.problem.mission
        st = layer.state
        t = st[:, S_T]
        dv = np.abs(st[:, S_V] - mi.v_f)
        dg = np.abs(st[:, S_GAMMA] - mi.gamma_f)

        def norm(x, shift):
            xs = x[mask]
            lo = xs.min() if shift else 0.0
            span = xs.max() - lo
            return (x - lo) / span if span > 0 else np.zeros_like(x)
        return w.W_t * norm(t, True) + w.W_V * norm(dv, False) + w.W_gamma * norm(dg, False)

    def refine(self, states: np.ndarray):
        """Terminal refinement: adjust the commanded alpha of the path's last arcs before stage-2 burnout,
        continuously within +-alpha_max, so that the top-layer landing meets V_f and gamma_f. Every arc still lands on its
        layer. Returns (states, info) or None when it is off or no arc sequence lands.
        """
        d, mi = self.problem.dynamic, self.problem.mission
        n = states.shape[0]
        # The refined arcs are the last ones that still burn: after stage-2 burnout alpha barely steers (a
        # coast to the target's altitude), so those arcs keep their commands and are flown after them.
        burning = np.flatnonzero(states[:-1, S_T] < self.P[P_T2])
        last = int(burning[-1]) + 1 if burning.size else n - 1   # the last arc that starts before burnout
        N = min(d.refine_arcs, last)
        if N <= 0:
            return None
        j0 = last - N
        x0 = states[j0 + 1:last + 1, S_ALPHA].copy()
        coast = states[last + 1:, S_ALPHA].copy()
        tol_v, tol_g = self.problem.tolerances
        span = self.problem.constraints.alpha_max   # the refined alpha may take any allowed value
        # A control of the set may lie outside +-alpha_max (a program offset, or a span set wider): the fit
        # starts from the nearest allowed value.
        x0 = np.clip(x0, -span, span)
        rec = np.zeros((0, N_REC))
        start = np.ascontiguousarray(states[j0, [S_T, S_V, S_GAMMA, S_M, S_R, S_BETA, S_THETA]])
        radii = np.ascontiguousarray(self.radii[j0 + 1:])

        def ends(X):
            out = np.empty((X.shape[0], N_END))
            path_ends(start, np.hstack([X, np.broadcast_to(coast, (X.shape[0], coast.size))]), radii, 0.0, self.P,
                      *self.arc_tables, out)
            return out

        def fly(x):
            rows = []
            s = states[j0]
            for i, a in enumerate(np.concatenate([x, coast])):
                res = fly_arc(s[S_T], s[S_V], s[S_GAMMA], s[S_M], s[S_R], s[S_BETA], s[S_THETA], a,
                              self.radii[j0 + 1 + i], self.P, *self.arc_tables, rec)
                if res[FA_STATUS] != ARC_LANDED:
                    return None
                s = np.zeros_like(states[0])
                s[:6] = res[FA_STATE]
                s[S_THETA] = res[FA_THETA]
                s[S_ALPHA], s[S_ALPHA_TRIM], s[S_QALPHA] = a, res[FA_ALPHA0], res[FA_QA_MAX]
                s[S_CTRL] = CTRL_CONTINUOUS
                rows.append(s)
            return np.array(rows)

        fit, evals = terminal_fit(ends, x0, (-span, span), span, mi, (tol_v, tol_g))
        fit_x = fit.x
        rows = fly(fit_x)
        if rows is None:
            return None
        out = states.copy()
        out[j0 + 1:] = rows
        info = dict(arcs=int(N), max_change_deg=float(np.degrees(np.max(np.abs(fit_x - x0)))),
                    evaluations=int(fit.nfev), path_flights=int(evals))
        return out, info

    def reach(self, states: np.ndarray):
        """The margin polish's search from a path that missed the tolerances (DynamicModel.polish, reach=True)."""
        return DynamicModel.polish(self, states, reach=True) if self.polishes(self.problem) else None

    def polish(self, states: np.ndarray, stop=None, reach: bool = False):
        """Margin polish of an optimal path (solver.network.modes.polish): the largest last-stage propellant margin,
        ending exactly on the orbit.

        The top layer is met tangentially (gamma_f = 0 at h_f), where the arrival time is ill-conditioned in the
        commands. So the polished flight ends instead at the speed event V = V_f: the arcs land on layers
        1..n-2 as before and the last command is flown in time until V = V_f (kernels_dynamic.fly_to_speed).
        reach: the path misses the tolerances (a top label next to the target): any flight that ends on the
        orbit before stage-2 burnout is acceptable, not only one that gains on the path.
        Returns (waypoints, info) or None (off, nothing gained, or no acceptable end found).
        """
        mi = self.problem.mission
        n = states.shape[0]
        basis = hat_basis(states[:-1, S_T], self.P[P_HOLD_END], self.problem.dynamic.polish_knots)
        if basis is None:
            return None
        start = np.ascontiguousarray(states[0, [S_T, S_V, S_GAMMA, S_M, S_R, S_BETA, S_THETA]])
        radii = np.ascontiguousarray(self.radii[1:])
        no_rec = np.zeros((0, N_REC))

        def every_end(C):
            out = np.empty((C.shape[0], N_END))
            path_ends(start, C, radii, mi.v_f, self.P, *self.arc_tables, out)
            return out

        def starts(c0):
            at, end = np.empty((c0.size, start.size)), np.empty(N_END)
            return path_starts(start, c0, radii, mi.v_f, self.P, *self.arc_tables, at, end), at, end

        def flown_from(at, first, C):
            out = np.empty((C.shape[0], N_END))
            speed_ends_from(at, first, C, radii, mi.v_f, self.P, *self.arc_tables, out)
            return out

        # The finite differences fly on from where a knot's change begins (the same flights, fewer arcs).
        partial = PartialFlights(every_end, starts, flown_from)
        ends, ends_from = partial.ends, partial.ends_from
        base = states[1:, S_ALPHA].copy()
        t_ref = self.P[P_T2] if reach else states[-1, S_T]
        span, tol_g = self.problem.constraints.alpha_max, self.problem.tolerances[1]
        chains, flights = [], 0
        for method, iterations in POLISH_STARTS:
            found = best_commands(base, basis, span, ends, self.radii[-1], mi.gamma_f, tol_g, t_ref, iterations,
                                  ends_from, stop, method=method, **POLISH_SEARCH)
            if found is None:
                continue
            for factor, spacing in POLISH_FINER_STAGES:
                fine = (arc_basis if spacing == "arcs" else hat_basis)(states[:-1, S_T], self.P[P_HOLD_END],
                                                                       factor * basis.shape[1])
                found = finer_stage(found, fine, span, ends, self.radii[-1], mi.gamma_f, tol_g,
                                    POLISH_FINER_ITERATIONS, ends_from, stop, **POLISH_SEARCH)[:3]
            flights += found[2]
            chains.append((float(ends(found[0][None])[0, END_T]), found))
        if not chains:
            return None
        cmd, fit, _ = min(chains, key=lambda c: c[0])[1]
        rec = np.zeros((POLISH_TAIL_POINTS, N_REC))
        status, end, n_tail = fly_to_speed(start, cmd, radii, mi.v_f, self.P, *self.arc_tables, rec)
        gain = end[3] - states[-1, S_M]
        if status != ARC_LANDED or (gain <= 0.0 and not reach) or not 0 < n_tail <= rec.shape[0]:
            return None
        # The layers' part replayed as any path (its label rows flown again), then the last segment.
        rows = [states[0]]
        s = states[0]
        for j in range(1, n - 1):
            res = fly_arc(s[S_T], s[S_V], s[S_GAMMA], s[S_M], s[S_R], s[S_BETA], s[S_THETA], cmd[j - 1], self.radii[j],
                          self.P, *self.arc_tables, no_rec)
            s = np.zeros_like(states[0])
            s[:6], s[S_THETA], s[S_ALPHA], s[S_CTRL] = res[FA_STATE], res[FA_THETA], cmd[j - 1], CTRL_CONTINUOUS
            rows.append(s)
        wp = self.waypoints(np.array(rows), tail=(rec[:n_tail], cmd[-1]))
        return wp, polish_info(fit, flights, basis.shape[1], gain, end[4] - self.radii[-1], end[2] - mi.gamma_f, cmd - base)

    def waypoints(self, states: np.ndarray, tail=None) -> dict:
        """Replay the path's arcs step by step (the same integrator), so the trajectory is the flight itself.

        The attitude theta is linear in time between consecutive points; alpha there is theta - gamma. tail:
        (REC rows, command) of a last segment flown on from the last state (the margin polish's).
        """
        first = np.zeros((1, N_REC))
        first[0, REC_T:REC_BETA + 1] = states[0, [S_T, S_V, S_GAMMA, S_M, S_R, S_BETA]]
        first[0, REC_THETA] = states[0, S_THETA]
        rows = [first]
        cmd = []
        rec = np.zeros((MAX_ARC_STEPS, N_REC))
        for k in range(1, states.shape[0]):
            s, e = states[k - 1], states[k]
            ac = e[S_ALPHA]   # the commanded alpha of the arc (a control of the set, or a refined one)
            res = fly_arc(s[S_T], s[S_V], s[S_GAMMA], s[S_M], s[S_R], s[S_BETA], s[S_THETA], ac, self.radii[k],
                          self.P, *self.arc_tables, rec)
            n = int(res[FA_STEPS])
            if res[FA_STATUS] != ARC_LANDED or n == 0 or not np.allclose(rec[n - 1, REC_T:REC_BETA + 1], e[:6], rtol=0,
                                                                           atol=1e-6):
                raise RuntimeError(f"replay of arc {k} did not land where the sweep did")
            rows.append(rec[:n].copy())
            cmd.append(np.full(n, ac))
        if tail is not None and tail[0].shape[0]:
            rows.append(tail[0])
            cmd.append(np.full(tail[0].shape[0], tail[1]))
        R = np.concatenate(rows)
        # alpha_cmd[k] is the command over the step from point k to k + 1.
        ac_all = np.concatenate([np.concatenate(cmd) if cmd else np.zeros(0), [cmd[-1][-1] if cmd else 0.0]])
        theta, gamma = R[:, REC_THETA], R[:, REC_GAMMA]
        return dict(t=R[:, REC_T], V=R[:, REC_V], gamma=gamma, m=R[:, REC_M], r=R[:, REC_R], beta=R[:, REC_BETA],
                    alpha=theta - gamma, alpha_cmd=ac_all, alpha_trim=theta - gamma, theta=theta)
