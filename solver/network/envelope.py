"""The reachable envelope: for each flight-path angle, the speeds the network's labels reach at a layer.

It is what the network's global search knows that a local optimiser does not: the whole set of end states
the vehicle can fly to on this grid. The target lies inside it or it does not, and by how much.
"""
from __future__ import annotations

import math

import numpy as np

from .layout import S_GAMMA, S_R, S_V

ENVELOPE_BINS = 48   # flight-path-angle bins of the reported envelope


def envelope(state: np.ndarray, reached: np.ndarray, R0: float, v_f: float, gamma_f: float,
             tol_v: float | None, tol_g: float | None, bins: int = ENVELOPE_BINS) -> dict:
    """The (gamma, V) envelope of one layer's reached labels, and where the target lies against it.

    Returns a JSON-able dict: gamma_deg (bin centres), V_min, V_max, count per bin (empty bins dropped),
    the layer's altitude, the target, `inside` (labels within the flight-path tolerance of gamma_f reach
    speeds on both sides of the target's speed band, or inside it), `near_target` (the same, counting labels
    in the neighbouring envelope bins too), and the shortfall: the speed gap (m/s, + when every label near
    gamma_f is too slow, - when every one is too fast; from the labels within the tolerance when there are
    any) and the flight-path gap (deg) from the tolerance band to the nearest label.
    """
    st = state[reached]
    out = dict(altitude_m=math.nan, gamma_deg=[], V_min=[], V_max=[], count=[], target_V=float(v_f),
               target_gamma_deg=math.degrees(gamma_f), labels=int(st.shape[0]), inside=False, near_target=False,
               speed_gap_m_s=math.nan, gamma_gap_deg=math.nan)
    if st.shape[0] == 0:
        return out
    g, V = st[:, S_GAMMA], st[:, S_V]
    out["altitude_m"] = float(np.median(st[:, S_R]) - R0)
    lo, hi = float(g.min()), float(g.max())
    tg = tol_g if tol_g is not None else math.radians(0.5)
    tv = tol_v if tol_v is not None else 0.005
    width = max((hi - lo) / bins, 1e-9)
    k = np.minimum(((g - lo) / width).astype(np.int64), bins - 1)
    for b in range(bins):
        sel = k == b
        if sel.any():
            out["gamma_deg"].append(math.degrees(lo + (b + 0.5) * width))
            out["V_min"].append(float(V[sel].min()))
            out["V_max"].append(float(V[sel].max()))
            out["count"].append(int(sel.sum()))
    out["gamma_gap_deg"] = math.degrees(max(0.0, float(np.min(np.abs(g - gamma_f))) - tg))
    # Inside: labels within the flight-path tolerance of gamma_f reach speeds on both sides of the speed band.
    # Near: the same with the neighbouring envelope bins counted too (a finer grid may then fill the band).
    # The speeds and the gap quoted are those within the tolerance (none there: the gap is in gamma).
    near_sel, in_sel = np.abs(g - gamma_f) <= max(tg, 1.5 * width), np.abs(g - gamma_f) <= tg
    out["near_target"] = _brackets(V[near_sel], v_f, tv)[0]
    out["inside"], gap = _brackets(V[in_sel], v_f, tv)
    if in_sel.any():
        out["V_min_at_target"], out["V_max_at_target"] = float(V[in_sel].min()), float(V[in_sel].max())
        out["speed_gap_m_s"] = gap
    return out


def _brackets(V: np.ndarray, v_f: float, tv: float) -> tuple[bool, float]:
    """(the speeds reach both sides of the band v_f (1 -+ tv) or into it, the gap: + all too slow, - all too
    fast, 0 inside; nan without speeds)."""
    if V.size == 0:
        return False, math.nan
    gap_hi = v_f * (1 - tv) - float(V.max())    # every label too slow
    gap_lo = float(V.min()) - v_f * (1 + tv)    # every label too fast
    return bool(gap_hi <= 0 and gap_lo <= 0), float(gap_hi if gap_hi > 0 else (-gap_lo if gap_lo > 0 else 0.0))


def describe(env: dict) -> str:
    """One line: where the target lies against the envelope."""
    if env["labels"] == 0:
        return "no label reached the layer"
    if env["inside"]:
        return "the target lies inside the reachable envelope"
    if env.get("near_target") and not math.isfinite(env["speed_gap_m_s"]):
        return (f"the target lies at the edge of the reachable envelope: the nearest labels are "
                f"{env['gamma_gap_deg']:.2f} deg beyond the flight-path tolerance")
    if not math.isfinite(env["speed_gap_m_s"]):
        return (f"no label reaches the target flight-path angle {env['target_gamma_deg']:.2f} deg "
                f"(nearest {env['gamma_gap_deg']:.2f} deg beyond the tolerance)")
    gap = env["speed_gap_m_s"]
    side = "short of" if gap > 0 else "above"
    return (f"at the target flight-path angle the labels reach {env['V_min_at_target']:.0f}-{env['V_max_at_target']:.0f}"
            f" m/s, {abs(gap):.0f} m/s ({100 * abs(gap) / env['target_V']:.1f} %) {side} the target's tolerance band")
