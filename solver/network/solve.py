"""The public solve call: Problem -> sweep -> goal -> backtrack -> trajectory, re-simulation -> Solution."""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..model.problem import Problem
from ..model.simulate import resimulate
from ..model.trajectory import build_trajectory, terminal_figures
from .envelope import envelope
from .layout import COUNTER_NAMES, S_M
from .modes import ArcModel, mode_of
from .solution import Solution
from .verdict import settle
from .sweep import (backtrack, best_in_highest_layer, closest_labels, run_sweep, select_goal, stack_field,
                    terminal_errors, within_tolerance)


REFINE_STARTS = 8   # top labels, closest to the target first, whose paths the terminal refinement may start from
REACH_STARTS = 3    # top labels, closest first, whose paths the whole-ascent correction (ArcModel.reach) may start from
POLISH_RESTARTS = 3  # other top labels, closest first, the margin polish starts from when the goal's path gives nothing
SEED_PATHS = 2      # other top labels' paths a non-optimal Solution carries (Solution.seeds)
REFINE_REACH = 10.0  # gamma tolerances: other top labels farther off in gamma are not refined (a speed error the
                     # last burning arcs fix easily: near burnout the vehicle gains some 100 m/s a second)


def make_model(problem: Problem) -> ArcModel:
    """The arc model of the problem's mode and model.dynamics (an unknown mode, or dynamics the mode's arcs
    cannot fly, e.g. a rotating-Earth problem in the paper mode, is a ProblemError: mode_of)."""
    return mode_of(problem)(problem)


def resimulate_solution(sol: Solution) -> Solution:
    """A copy of sol with its re-simulation done (for callers that solved with options.resimulate off)."""
    cls = mode_of(sol.problem)
    if hasattr(cls, "resimulate"):   # a 3-DOF trajectory: re-flown on the launch plane the solve flew
        model = _on_flown_plane(cls(sol.problem), sol)
        return dataclasses.replace(sol, resim=model.resimulate(sol.trajectory))
    return dataclasses.replace(sol, resim=resimulate(sol.problem, sol.trajectory, cls.flown))


def polish_solution(sol: Solution, stop=None) -> Solution:
    """A copy of sol with the margin polish done, for a solve(..., polish=False) that left it pending (the
    explorer shows the network's path first); sol itself when none is pending. A re-simulation already done is
    redone on the polished flight. stop() True ends the polish at its next iteration (its best end so far is
    kept: the result is then not the inline polish's)."""
    pending = sol.pending_polish
    if pending is None:
        return sol
    t0 = time.perf_counter()
    model = make_model(sol.problem)
    if pending.get("azimuth") is not None:   # the launch plane the solve flew, exactly
        model.set_azimuth(pending["azimuth"])
    polished = model.polish(pending["states"], stop=stop)
    summary = dict(sol.summary, polish={} if polished is None else polished[1], polished=polished is not None)
    if polished is None:
        return dataclasses.replace(sol, summary=summary, pending_polish=None)
    traj, figures = _flown(model, sol.problem, polished[0])
    summary.update(figures, polish_time_s=time.perf_counter() - t0)
    summary["total_time_s"] = sol.summary.get("total_time_s", 0.0) + summary["polish_time_s"]
    out = dataclasses.replace(sol, trajectory=traj, summary=summary, message=sol.message + _polish_text(polished[1]),
                              pending_polish=None)
    if sol.resim.get("status") in ("off", None) or str(sol.resim.get("status", "")).startswith("pending"):
        return out
    return resimulate_solution(out)


def _on_flown_plane(model: ArcModel, sol: Solution) -> ArcModel:
    """model flying the launch plane sol flew (a rotating solve's azimuth after its trim, the energy network's
    plane after its polish)."""
    if model.own_solve:   # the energy network's plane
        if sol.summary.get("plane_normal") is not None:
            model.set_plane(sol.summary["plane_normal"])
        return model
    az = sol.summary.get("launch_azimuth_deg")
    if hasattr(model, "set_azimuth") and az is not None and math.isfinite(az):
        model.set_azimuth(math.radians(az))
    return model


def _flown(model: ArcModel, problem: Problem, wp: dict) -> tuple[dict, dict]:
    """(trajectory, its summary figures) of a path's waypoints."""
    traj = model.trajectory(wp) if hasattr(model, "trajectory") else build_trajectory(problem, wp)
    summary = terminal_figures(problem, traj, model.P)
    if hasattr(model, "figures"):
        summary.update(model.figures(traj))
    return traj, summary


def _seed_paths(model: ArcModel, layers: list, j: int, idx: int) -> tuple:
    """The trajectories of layer j's SEED_PATHS labels closest to the target after label idx (a non-optimal
    answer's other candidates, for the certification's collocation)."""
    if not model.diagnosable:
        return ()
    mi, opt = model.problem.mission, model.problem.options
    near = [k for k in closest_labels(layers[j], mi.v_f, mi.gamma_f, opt, SEED_PATHS + 1) if k != idx][:SEED_PATHS]
    return tuple(_flown(model, model.problem, model.waypoints(backtrack(layers, j, k)[0]))[0] for k in near)


def _polish_text(info: dict) -> str:
    return (f"; the margin polish (the whole ascent's alpha corrected smoothly, ending at V_f on h_f) gained "
            f"{info['gain_kg']:.1f} kg")


def _ordinal(n: int) -> str:
    return f"{n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


def _refine(model, states, mi, opt):
    """The model's terminal refinement, kept only if it meets the tolerances."""
    out = model.refine(states)
    if out is None:
        return None
    ev, eg = terminal_errors(out[0][-1:], mi.v_f, mi.gamma_f)
    return out if within_tolerance(ev, eg, opt.speed_tolerance, opt.gamma_tolerance)[0] else None


def solve(problem: Problem, on_layer=None, cancel=None, *, verdict: bool = True, polish: bool = True) -> Solution:
    """Solve the layered network of `problem` and re-simulate the result.

    on_layer(j, p_j, reached_j) is called after each layer j = 0..n-1 (a 4-argument callback also gets the
    layer's state rows, whose columns are in solver.layout). cancel is a threading.Event checked between
    layers. Never raises for an unreachable goal: the status says what happened. With verdict (a mode
    that supports it), a goal that misses the tolerances is settled (solver.network.verdict): a finer grid's
    solution, or status `unreachable` with the evidence in Solution.verdict. polish False leaves an optimal
    path's margin polish pending (summary polish {"status": "pending"}): polish_solution does it later.
    A free insertion is the energy-layered network's (solver.network.energy.solve; verdict and polish do not
    apply: its polish is what puts the path on the orbit).
    """
    t0 = time.perf_counter()
    model = make_model(problem)
    if model.own_solve:
        return model.solve(on_layer, cancel)
    n = model.n_layers
    sw = run_sweep(model, n, on_layer, cancel)
    t_sweep = time.perf_counter() - t0
    mi, opt = problem.mission, problem.options
    layers = sw.layers
    cnt = {name: int(v) for name, v in zip(COUNTER_NAMES, sw.counters)}
    pruned = ", ".join(f"{k[7:]} {v:,}" for k, v in cnt.items() if k.startswith("pruned") and v)
    if sw.cancelled:
        j, idx = best_in_highest_layer(model, layers)
        status, msg = "cancelled", f"cancelled after layer {len(layers) - 1} of {n - 1}"
    elif len(layers) < n or not layers[-1].reached.any():
        j, idx = best_in_highest_layer(model, layers)
        status = "infeasible"
        h_top = problem.target_altitude
        msg = (f"no label reached layer {len(layers) - 1} of {n - 1} (top at {h_top / 1e3:.1f} km); highest reached: "
               f"layer {j}; arcs pruned: {pruned or 'none'}")
    else:
        j = n - 1
        idx, within = select_goal(model, layers[-1], mi.v_f, mi.gamma_f, opt.speed_tolerance, opt.gamma_tolerance)
        has_tol = opt.speed_tolerance is not None or opt.gamma_tolerance is not None
        if within or not has_tol:
            status, msg = "optimal", "goal reached" + (" within the terminal tolerances" if has_tol else "")
        else:
            status = "tolerance_not_met"
            msg = "no top-layer label is within the terminal tolerances; the closest one is reported"
    states, ids = backtrack(layers, j, idx)
    refined = reached = None
    if status == "tolerance_not_met":
        # The closest label's path may be saturated where it would have to change: try the next ones too.
        # The goal label always; other labels far off in gamma are not: the last arcs cannot turn that far.
        near = closest_labels(layers[j], mi.v_f, mi.gamma_f, opt, REFINE_STARTS, REFINE_REACH)
        goal = idx
        starts = [goal] + [k for k in near if k != goal]
        for k in starts[:REFINE_STARTS]:
            cand = backtrack(layers, j, k) if k != goal else (states, ids)
            refined = _refine(model, cand[0], mi, opt)
            if refined is not None:
                idx, ids = k, cand[1]
                break
        if refined is not None:
            states, info = refined
            info["start"] = "goal" if idx == goal else near.index(idx) + 1   # or its rank among the closest
            status = "optimal"
            which = "its" if idx == goal else f"the {_ordinal(near.index(idx) + 1)} closest top label's"
            msg = (f"the network's closest top label missed the terminal tolerances; refining the commanded alpha "
                   f"of {which} last {info['arcs']} arcs (largest change {info['max_change_deg']:.2f} deg) met them")
        else:
            # The last arcs cannot turn far enough: a correction of the whole ascent's alpha, from the closest labels.
            for k in starts[:REACH_STARTS]:
                cand = backtrack(layers, j, k) if k != goal else (states, ids)
                reached = model.reach(cand[0])
                if reached is not None:
                    idx, ids = k, cand[1]
                    break
            if reached is not None:
                status = "optimal"
                which = "its" if idx == goal else f"the {_ordinal(near.index(idx) + 1)} closest top label's"
                msg = (f"the network's closest top label missed the terminal tolerances; a smooth correction of the "
                       f"whole ascent's alpha from {which} path (largest change {reached[1]['max_change_deg']:.2f} deg) "
                       f"reached the orbit")
    if status == "optimal" and hasattr(model, "trim"):   # rotating Earth: the launch azimuth trimmed to the inclination
        states, trim = model.trim(states)
        if trim.get("azimuth_trim_deg"):
            msg += (f"; launch azimuth trimmed by {trim['azimuth_trim_deg']:+.3f} deg (inclination error "
                    f"{trim['initial_error_deg']:+.3f} -> {trim['final_error_deg']:+.4f} deg)")
    # A reached path is the polish's flight already (the same search, from a path off the tolerances).
    pending = status == "optimal" and not polish and model.polishes(problem) and reached is None
    polished = reached if reached is not None else model.polish(states) if status == "optimal" and polish else None
    restart = polish and polished is None and reached is None and not hasattr(model, "trim")   # planar: no azimuth
    if restart and status == "optimal" and j == n - 1:
        # The polish found no earlier end near this path: it starts again from the next closest top labels' paths,
        # and the best flight that beats the path's own margin is kept.
        m_path = states[-1, S_M]
        for k in [k for k in closest_labels(layers[j], mi.v_f, mi.gamma_f, opt, POLISH_RESTARTS + 1) if k != idx]:
            again = model.polish(backtrack(layers, j, k)[0])
            if again is not None and again[0]["m"][-1] > m_path and (polished is None or
                                                                      again[0]["m"][-1] > polished[0]["m"][-1]):
                polished, idx, ids = again, k, backtrack(layers, j, k)[1]
        if polished is not None:
            msg += f"; the margin polish started from the top label {idx}'s path (the goal's gave nothing)"
    if polished is not None and reached is None:
        msg += _polish_text(polished[1])
    traj, summary = _flown(model, problem, polished[0] if polished is not None else model.waypoints(states))
    if status == "tolerance_not_met":
        msg += f" (V off by {100 * summary['dV_rel']:.2f} %, gamma off by {summary['dgamma_deg']:.2f} deg)"
    seeds = _seed_paths(model, layers, j, idx) if status in ("tolerance_not_met", "infeasible") else ()
    if not opt.resimulate:
        resim = {"status": "off"}
    else:
        resim = model.resimulate(traj) if hasattr(model, "resimulate") else resimulate(problem, traj, model.flown)
    top = layers[j]
    env = envelope(top.state, top.reached, mi.R0, mi.v_f, mi.gamma_f, opt.speed_tolerance, opt.gamma_tolerance)
    env.update(layer=j, top_layer=j == n - 1)
    env["inside"] = env["inside"] and j == n - 1
    env["near_target"] = env["near_target"] and j == n - 1
    evidence = dict(envelope=env)
    labels, parent, pos = stack_field(layers, n, model.position_columns)
    t_total = time.perf_counter() - t0
    summary.update(mode=opt.mode, solve_time_s=t_sweep, total_time_s=t_total, arcs_evaluated=cnt["evaluated"],
                   arcs_feasible=cnt["feasible"], arcs_per_s=cnt["evaluated"] / t_sweep if t_sweep > 0 else math.nan,
                   labels_reached=int(np.isfinite(labels).sum()), layers_done=len(layers), goal_layer=j,
                   goal_label=idx, counters=cnt, goal_cost=float(layers[j].p[idx]),
                   refined=refined is not None, refinement=refined[1] if refined is not None else {},
                   reached=reached is not None,
                   polished=polished is not None,
                   polish=polished[1] if polished is not None else ({"status": "pending"} if pending else {}))
    sol = Solution(problem=problem, status=status, message=msg, trajectory=traj, summary=summary, resim=resim,
                   labels=labels, parent=parent, positions=pos, path=ids, verdict=evidence,
                   pending_polish=dict(states=states, azimuth=getattr(model, "azimuth", None)) if pending else None,
                   seeds=seeds)
    if verdict and model.diagnosable and status in ("tolerance_not_met", "infeasible"):
        sol = settle(problem, sol, lambda p: solve(p, verdict=False, polish=polish), type(model))
        sol.summary.update(total_time_s=time.perf_counter() - t0, verdict_time_s=time.perf_counter() - t0 - t_total)
    return sol
