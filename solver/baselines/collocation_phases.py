"""Multi-phase direct collocation (CasADi + IPOPT) of a launch-vehicle ascent in 3-D over the rotating Earth, from
plain inputs (a phase table): a reference optimum for vehicles with strap-ons, stages and coasts, such as the
Delta III benchmark (delta3_phases: Betts, Example 6.15).

Model: ECI position r and velocity v, mass m; inverse-square gravity; thrust T = vacuum_thrust - exit_area p(h)
along a free unit vector u; drag only, on the Earth-relative velocity v - omega z x r (the atmosphere turns with
the Earth), h = |r| - R_e (spherical Earth). The mass flow of a phase is constant; the inert mass `drop_at_start`
is jettisoned as a phase begins.

Transcription: the planar baseline's (solver.baselines.collocation): Legendre-Gauss-Radau collocation of degree 3
on uniform intervals, one set of intervals per phase, the phases linked by continuity of r, v and of m less the
dropped mass. The thrust direction is constant on an interval (so the re-flight flies exactly the control the
NLP saw) and is a 3-vector with |u|^2 = 1 as an equality: no singular or wrapping angles, and not |u| <= 1,
which would let the optimiser throttle a fixed-flow motor. Coasts have no control.

Terminal conditions are smooth functions of the angular momentum h = r x v and eccentricity vector
e = v x h / mu - r / |r|, the true anomaly free (see _terminal): with RAAN and argp given, h = h_t W (3) and
e . P = e_t, e . Q = 0 (2), P, Q, W the target's perifocal axes (e . W = 0 always, so it is not imposed).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .collocation import DEGREE, IPOPT_OPTIONS, _radau, run_opti

log = logging.getLogger(__name__)

R_SCALE_M, V_SCALE_M_S, M_SCALE_KG = 1e6, 1e3, 1e4   # state scales: r, v (ECI components), m
H_SCALE_M = 1e5              # scale of the altitude path constraint
VREL_EPS_M_S = 1e-3          # smooths |v_rel| so its derivatives exist on the pad (v_rel = 0 there)
R_BOX = 2.0                  # |r_i| <= R_BOX R_e: a loose box keeping stray iterates finite
V_BOX_M_S = 20000.0
# The crude guess is solved on a coarse mesh first, then the fine mesh from that optimum at a small initial barrier
# with the iterate kept at its bounds (a warm start: IPOPT's default push would move a free end resting at its
# latest time ~10 s inward). Measured on the Delta III (2.5 s mesh): 25 + 15 iterations, ~4 s; straight on the fine
# mesh, 55 iterations, 20 s; the maximum payload's fine solve 13 iterations, 32 at IPOPT's default start (379 with
# a tighter mass box).
COARSE_MESH_S = 20.0         # s, interval length of the default coarse mesh
# s, of the default fine mesh. The piecewise-constant thrust direction costs ~c h^2 of the optimum: on the Delta III
# 0.35, 0.09, 0.024 kg at 5, 2.5, 1.25 s (the Richardson limit of the three: 7529.71 kg).
FINE_MESH_S = 2.5
IPOPT_OPTIONS_PHASES = dict(IPOPT_OPTIONS, **{"ipopt.max_cpu_time": 600.0})
WARM_IPOPT_OPTIONS = {"ipopt.mu_init": 1e-5, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}
CLIMB_FRACTION = 0.45        # the guess climbs to the insertion altitude over this fraction of the flight
PROPELLANT_TOL_KG = 1e-6    # kg, propellant left at the latest ends counted as none
OBJECTIVES = ("max_final_mass", "max_payload")

# ---------------------------------------------------------------------------------------------
# Inputs


@dataclass(frozen=True)
class BurnPhase:
    """One phase: times in s from lift-off; thrust = vacuum_thrust - exit_area p(h) (N, m^2), mass_flow (kg/s)
    constant; drop_at_start (kg) the inert mass jettisoned as it begins. free_end: the phase's duration is a
    decision variable in [min_duration, t_end - t_start] (t_end the latest end); later phases keep their
    durations and start when it ends. Zero thrust and mass flow make a coast."""
    t_start: float
    t_end: float
    vacuum_thrust: float = 0.0
    exit_area: float = 0.0
    mass_flow: float = 0.0
    drop_at_start: float = 0.0
    free_end: bool = False
    min_duration: float = 0.0

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    @property
    def coast(self) -> bool:
        return self.vacuum_thrust == 0.0 and self.mass_flow == 0.0


def coast_phase(t_start: float, t_end: float, drop_at_start: float = 0.0, free_end: bool = False,
                min_duration: float = 0.0) -> BurnPhase:
    """A phase without thrust or mass flow."""
    return BurnPhase(t_start, t_end, drop_at_start=drop_at_start, free_end=free_end, min_duration=min_duration)


@dataclass(frozen=True)
class Earth:
    mu: float                    #: m^3/s^2
    radius: float                #: m, of the spherical Earth
    omega: float                 #: rad/s, rotation rate about the ECI z axis


def _exp(x):
    import casadi as ca
    return ca.exp(x) if isinstance(x, (ca.MX, ca.SX, ca.DM)) else np.exp(x)


@dataclass(frozen=True)
class Atmosphere:
    """rho = rho0 exp(-h / scale_height), p = p0 exp(-h / scale_height); or model(h) -> (rho kg/m^3, p Pa),
    which must accept a CasADi expression and a float (e.g. built of casadi functions, which take both)."""
    rho0: float = 1.225          #: kg/m^3
    scale_height: float = 7200.0  #: m
    p0: float = 101325.0         #: Pa
    model: Callable | None = None

    def __call__(self, h):
        if self.model is not None:
            return self.model(h)
        f = _exp(-h / self.scale_height)
        return self.rho0 * f, self.p0 * f


@dataclass(frozen=True)
class DragModel:
    cd: float                    #: drag coefficient (constant)
    area: float                  #: m^2, reference area


@dataclass(frozen=True)
class OrbitTarget:
    """The insertion orbit, true anomaly free: a (m), e, i (rad); raan, argp (rad) or None (free)."""
    a: float
    e: float
    i: float
    raan: float | None = None
    argp: float | None = None

    def __post_init__(self):
        if not (self.a > 0 and 0 <= self.e < 1):
            raise ValueError(f"OrbitTarget: need a > 0 and 0 <= e < 1 (got a = {self.a}, e = {self.e})")
        if self.argp is not None and self.e == 0:
            raise ValueError("OrbitTarget: a circular orbit has no argument of perigee")
        if self.argp is not None and self.raan is None and self.equatorial:
            raise ValueError("OrbitTarget: an equatorial orbit's argument of perigee needs a raan (the x axis "
                             "reference)")

    @property
    def equatorial(self) -> bool:
        return abs(math.sin(self.i)) < 1e-12


@dataclass(frozen=True)
class Launch:
    """At rest on the pad relative to the rotating Earth at t = 0: latitude (rad), the pad's longitude in ECI at
    t = 0 (rad; None: a decision variable, the launch time, when the target's RAAN is given), altitude (m)."""
    latitude: float
    longitude: float | None = 0.0
    altitude: float = 0.0


# ---------------------------------------------------------------------------------------------
# Orbits

def perifocal_axes(i: float, raan: float, argp: float = 0.0):
    """(P, Q, W): unit vectors to perigee, 90 deg ahead of it in the plane, and along h."""
    ci, si, cO, sO, cw, sw = (math.cos(i), math.sin(i), math.cos(raan), math.sin(raan), math.cos(argp),
                              math.sin(argp))
    N = np.array([cO, sO, 0.0])                 # ascending node
    M = np.array([-ci * sO, ci * cO, si])       # W x N
    W = np.array([si * sO, -si * cO, ci])
    return cw * N + sw * M, -sw * N + cw * M, W


def orbital_elements(r, v, mu: float) -> dict:
    """a (m), e, i, raan, argp, nu (true anomaly), gamma (flight-path angle) in rad, of an ECI state (SI)."""
    r, v = np.asarray(r, float), np.asarray(v, float)
    rn, vn = np.linalg.norm(r), np.linalg.norm(v)
    h = np.cross(r, v)
    hn = np.linalg.norm(h)
    ev = np.cross(v, h) / mu - r / rn
    e = np.linalg.norm(ev)
    n = np.cross([0.0, 0.0, 1.0], h)
    nn = np.linalg.norm(n)
    hh = h / hn
    i = math.acos(np.clip(h[2] / hn, -1.0, 1.0))
    raan = math.atan2(n[1], n[0]) % (2 * math.pi) if nn > 0 else math.nan
    if nn > 0 and e > 0:
        argp = math.atan2(np.dot(np.cross(n, ev), hh) / nn, np.dot(n, ev) / nn) % (2 * math.pi)
    else:
        argp = math.nan
    nu = math.atan2(np.dot(np.cross(ev, r), hh) / rn, np.dot(ev, r) / rn) % (2 * math.pi) if e > 0 else math.nan
    return dict(a=1.0 / (2.0 / rn - vn ** 2 / mu), e=float(e), i=i, raan=raan, argp=argp, nu=nu,
                gamma=math.asin(np.clip(np.dot(r, v) / (rn * vn), -1.0, 1.0)), radius=float(rn), speed=float(vn))


def _wrap(x: float) -> float:
    return (x + math.pi) % (2 * math.pi) - math.pi


def element_errors(el: dict, target: OrbitTarget) -> dict:
    """Reached minus target: da (m), de, di, draan, dargp (rad, wrapped; nan when free)."""
    out = dict(da=el["a"] - target.a, de=el["e"] - target.e, di=el["i"] - target.i)
    out["draan"] = _wrap(el["raan"] - target.raan) if target.raan is not None else math.nan
    out["dargp"] = _wrap(el["argp"] - target.argp) if target.argp is not None else math.nan
    return out


def _terminal(ca, rf, vf, target: OrbitTarget, mu: float, R_e: float, orient: bool):
    """Smooth terminal equalities (SI r, v; each scaled to O(1)) fixing the target's elements, the true anomaly
    free; orient=False drops RAAN and argp. Chosen to be independent at the target (LICQ):
    - plane and |h|: h = h_t W (RAAN given, or an equatorial orbit), else |h| = h_t and h_z = h_t cos i;
    - shape: circular: |r| = a and r . v = 0 (with |h| fixed: the circular speed; |e|^2 = 0 would have a zero
      gradient there); argp given: the in-plane components of e (e . P, e . Q with RAAN, e . n and e_z about the
      state's own node n = z x h without); else |e|^2 = e_t^2."""
    raan = target.raan if orient else None
    argp = target.argp if orient else None
    hs = math.sqrt(mu * R_e)
    h_t = math.sqrt(mu * target.a * (1.0 - target.e ** 2))
    h = ca.cross(rf, vf)
    ev = ca.cross(vf, h) / mu - rf / ca.norm_2(rf)
    g = []
    if raan is not None or target.equatorial:
        P, Q, W = perifocal_axes(target.i, raan if raan is not None else 0.0, argp if argp is not None else 0.0)
        g.append((h - h_t * ca.DM(W)) / hs)
    else:
        g += [(ca.norm_2(h) - h_t) / hs, (h[2] - h_t * math.cos(target.i)) / hs]
    if target.e == 0:
        g += [(ca.norm_2(rf) - target.a) / R_e, ca.dot(rf, vf) / hs]
    elif argp is not None and raan is not None:
        g += [ca.dot(ev, ca.DM(P)) - target.e, ca.dot(ev, ca.DM(Q))]
    elif argp is not None:
        n = ca.vertcat(-h[1], h[0], 0.0)
        n = n / ca.norm_2(n)
        g += [ca.dot(ev, n) - target.e * math.cos(argp), ev[2] - target.e * math.sin(target.i) * math.sin(argp)]
    else:
        g.append(ca.dot(ev, ev) - target.e ** 2)
    return ca.vertcat(*g)


def pad_state(launch: Launch, earth: Earth, longitude, ca=None):
    """(r, v) at lift-off, SI: at rest on the pad (v = omega z x r); longitude a float or a CasADi expression."""
    R = earth.radius + launch.altitude
    cl = math.cos(launch.latitude)
    if ca is None:
        r = R * np.array([cl * math.cos(longitude), cl * math.sin(longitude), math.sin(launch.latitude)])
        return r, earth.omega * np.array([-r[1], r[0], 0.0])
    r = R * ca.vertcat(cl * ca.cos(longitude), cl * ca.sin(longitude), math.sin(launch.latitude))
    return r, earth.omega * ca.vertcat(-r[1], r[0], 0.0)


def _guess_plane(launch: Launch, target: OrbitTarget, lon0: float):
    """(raan, pad longitude): the plane of inclination i through the pad, flown north-east (RAAN - longitude =
    asin(-tan(lat) / tan(i)), clipped); with the target's RAAN and a free pad longitude, the longitude that puts
    the pad in the target's plane."""
    if target.equatorial:
        return 0.0, lon0
    s = float(np.clip(-math.tan(launch.latitude) / math.tan(target.i), -1.0, 1.0))
    offset = math.asin(s)
    if target.raan is not None and launch.longitude is None:
        return target.raan, _wrap(target.raan - offset)
    return lon0 + offset, lon0


# ---------------------------------------------------------------------------------------------
# The model

def _rhs(ca, phase: BurnPhase, earth: Earth, atmosphere: Atmosphere, drag: DragModel, expand: bool):
    """CasADi Function (x scaled (7: r, v, m), u (3)) -> (dx/dt scaled, h m)."""
    xs, u = ca.MX.sym("x", 7), ca.MX.sym("u", 3)
    r, v, m = xs[:3] * R_SCALE_M, xs[3:6] * V_SCALE_M_S, xs[6] * M_SCALE_KG
    rn = ca.norm_2(r)
    hh = rn - earth.radius
    rho, p = atmosphere(hh)
    w = v - earth.omega * ca.vertcat(-r[1], r[0], 0.0)
    wn = ca.sqrt(ca.dot(w, w) + VREL_EPS_M_S ** 2)
    acc = -earth.mu * r / rn ** 3 - 0.5 * rho * drag.cd * drag.area * wn * w / m
    if not phase.coast:
        acc = acc + ca.fmax(phase.vacuum_thrust - phase.exit_area * p, 0.0) * u / m
    dx = ca.vertcat(v / R_SCALE_M, acc / V_SCALE_M_S, -phase.mass_flow / M_SCALE_KG)
    f = ca.Function("f", [xs, u], [dx, hh])
    return f.expand() if expand else f


def rhs_numpy(t, y, u, phase: BurnPhase, earth: Earth, atmosphere: Atmosphere, drag: DragModel) -> np.ndarray:
    """dy/dt of y = (r, v, m) SI with the thrust direction u: the same model as _rhs, written in numpy for the
    re-flight."""
    r, v, m = y[:3], y[3:6], y[6]
    rn = math.sqrt(r @ r)
    rho, p = atmosphere(rn - earth.radius)
    w = v - earth.omega * np.array([-r[1], r[0], 0.0])
    acc = -earth.mu * r / rn ** 3 - 0.5 * float(rho) * drag.cd * drag.area * math.sqrt(w @ w) * w / m
    if not phase.coast:
        acc += max(phase.vacuum_thrust - phase.exit_area * float(p), 0.0) * np.asarray(u) / m
    return np.concatenate([v, acc, [-phase.mass_flow]])


# ---------------------------------------------------------------------------------------------
# The NLP

def _propellant_bound_implied(inp: dict) -> bool:
    """Whether the phases' longest durations already keep propellant left >= 0. The final mass less the payload
    does not depend on the payload, so the bound is linear in the durations; when it is implied (a stage that
    burns out at its latest end), imposing it too would make two active constraints dependent at the optimum."""
    left = inp["liftoff_mass"] - inp["payload"] - inp["final_dry_mass"]
    left -= sum(ph.drop_at_start + ph.mass_flow * ph.duration for ph in inp["phases"])
    return left >= -PROPELLANT_TOL_KG


class _PhaseNLP:
    """Radau collocation over every phase, built once for a mesh (intervals per phase).

    X[k] holds the scaled states (r, v, m) of phase k at its n*DEGREE + 1 points (interval k's points are columns
    k*DEGREE .. (k+1)*DEGREE, its last the next one's start); U[k] the thrust direction per interval (3, n), None
    on a coast."""

    def __init__(self, inp: dict, mesh, objective: str, orient: bool, ipopt_options: dict, expand: bool):
        import casadi as ca
        phases, earth, target, launch = inp["phases"], inp["earth"], inp["target"], inp["launch"]
        self.inp, self.mesh, self.objective, self.orient = inp, tuple(int(n) for n in mesh), objective, orient
        self.tau, C, D = _radau()
        opti = ca.Opti()
        self.opti = opti
        self.dur = []                 # float, or an MX for a free end
        self.free = []
        for ph in phases:
            if ph.free_end:
                T = opti.variable()
                opti.subject_to(opti.bounded(ph.min_duration, T, ph.duration))
                opti.set_initial(T, ph.duration)
                self.free.append(T)
            else:
                T = ph.duration
            self.dur.append(T)
        self.lon_free = launch.longitude is None and target.raan is not None and orient
        if self.lon_free:
            self.lon = opti.variable()
        else:
            self.lon = launch.longitude if launch.longitude is not None else 0.0
        r0, v0 = pad_state(launch, earth, self.lon, ca if self.lon_free else None)
        self.payload = opti.variable() if objective == "max_payload" else inp["payload"]
        if objective == "max_payload":
            opti.subject_to(self.payload >= 0.0)
        m0 = inp["liftoff_mass"] - inp["payload"] + self.payload - phases[0].drop_at_start
        x0 = ca.vertcat(r0 / R_SCALE_M, v0 / V_SCALE_M_S, m0 / M_SCALE_KG)
        r_hi = R_BOX * earth.radius / R_SCALE_M
        lo = np.array([-r_hi] * 3 + [-V_BOX_M_S / V_SCALE_M_S] * 3 + [0.0])
        hi = np.array([r_hi] * 3 + [V_BOX_M_S / V_SCALE_M_S] * 3 + [2.0 * inp["liftoff_mass"] / M_SCALE_KG])
        self.X, self.U = [], []
        x_prev = None
        for k, (ph, n) in enumerate(zip(phases, self.mesh)):
            X = opti.variable(7, n * DEGREE + 1)
            U = None if ph.coast else opti.variable(3, n)
            self.X.append(X)
            self.U.append(U)
            opti.subject_to(opti.bounded(ca.repmat(ca.DM(lo), 1, X.shape[1]), X,
                                         ca.repmat(ca.DM(hi), 1, X.shape[1])))
            if U is not None:
                opti.subject_to(ca.sum1(U ** 2) == 1.0)
            if k == 0:
                opti.subject_to(X[:, 0] == x0)
            else:
                drop = ca.DM([0.0] * 6 + [ph.drop_at_start / M_SCALE_KG])
                opti.subject_to(X[:, 0] == x_prev - drop)
            hk = self.dur[k] / n
            f = _rhs(ca, ph, earth, inp["atmosphere"], inp["drag"], expand).map(n)
            Uk = U if U is not None else ca.DM.zeros(3, n)
            cols = [list(range(j, n * DEGREE + j, DEGREE)) for j in range(DEGREE + 1)]
            for j in range(1, DEGREE + 1):
                xp = sum(C[r_, j] * X[:, cols[r_]] for r_ in range(DEGREE + 1))
                dx, hh = f(X[:, cols[j]], Uk)
                opti.subject_to(xp == hk * dx)
                opti.subject_to(hh / H_SCALE_M >= 0.0)
            assert abs(D[-1] - 1.0) < 1e-12   # Radau: the last point is the interval's end (no extrapolation)
            x_prev = X[:, -1]
        xf = self.X[-1][:, -1]
        rf, vf, mf = xf[:3] * R_SCALE_M, xf[3:6] * V_SCALE_M_S, xf[6] * M_SCALE_KG
        self.mf = mf
        opti.subject_to(_terminal(ca, rf, vf, target, earth.mu, earth.radius, orient) == 0)
        if inp["final_dry_mass"] is not None and not _propellant_bound_implied(inp):   # propellant left >= 0
            opti.subject_to((mf - self.payload - inp["final_dry_mass"]) / M_SCALE_KG >= 0.0)
        opti.minimize(-(mf if objective == "max_final_mass" else self.payload) / M_SCALE_KG)
        opti.solver("ipopt", dict(ipopt_options))

    def value_of(self, sol, x):
        return float(sol.value(x)) if not isinstance(x, (int, float)) else float(x)

    def times(self, durations) -> list:
        """Every point's time per phase (s from lift-off), for the given phase durations."""
        out, t0 = [], self.inp["phases"][0].t_start
        for T, n in zip(durations, self.mesh):
            s = (np.arange(n)[:, None] + self.tau[None, :DEGREE]).ravel() / n
            out.append(t0 + T * np.append(s, 1.0))
            t0 += T
        return out

    def set_guess(self, g: dict):
        o = self.opti
        for T, val in zip(self.free, g["free"]):
            o.set_initial(T, val)
        if self.lon_free:
            o.set_initial(self.lon, g["lon"])
        if self.objective == "max_payload":
            o.set_initial(self.payload, g["payload"])
        for k in range(len(self.X)):
            o.set_initial(self.X[k], g["X"][k])
            if self.U[k] is not None:
                o.set_initial(self.U[k], g["U"][k])

    def solve(self) -> dict:
        ok, status, iterations, wall, sol = run_opti(self.opti)
        vals = dict(free=[self.value_of(sol, T) for T in self.free],
                    durations=[self.value_of(sol, T) for T in self.dur],
                    lon=self.value_of(sol, self.lon), payload=self.value_of(sol, self.payload),
                    X=[np.array(sol.value(X)).reshape(7, -1) for X in self.X],
                    U=[None if U is None else np.array(sol.value(U)).reshape(3, -1) for U in self.U],
                    mf=self.value_of(sol, self.mf))
        return dict(success=ok, status=status, iterations=iterations, wall_time_s=wall, values=vals)


# ---------------------------------------------------------------------------------------------
# Initial guesses

def _mass_profile(phases, liftoff_mass: float, t_bounds):
    """m(t) from the constant flows and drops; t_bounds the phase boundaries."""
    def m_of(t):
        t = np.asarray(t, float)
        out = np.empty_like(t)
        m = liftoff_mass
        for k, ph in enumerate(phases):
            m -= ph.drop_at_start
            a, b = t_bounds[k], t_bounds[k + 1]
            sel = (t >= a) & (t <= b) if k == len(phases) - 1 else (t >= a) & (t < b)
            out[sel] = m - ph.mass_flow * (t[sel] - a)
            m -= ph.mass_flow * (b - a)
        return out
    return m_of


def guess_profile(nlp: _PhaseNLP) -> dict:
    """A crude guess in the plane of inclination i through the pad: the altitude rises as sin^2 to the target's
    perigee altitude over CLIMB_FRACTION of the flight, the horizontal speed grows from the pad's to the perigee
    speed in proportion to the ideal velocity gained (thrust / mass integrated), the mass from the flows; u along
    the thrust acceleration this path needs (dv/dt + gravity + drag / m). Free ends at their latest."""
    inp = nlp.inp
    phases, earth, target, launch = inp["phases"], inp["earth"], inp["target"], inp["launch"]
    mu, R = earth.mu, earth.radius
    durs = [ph.duration for ph in phases]
    t_b = phases[0].t_start + np.concatenate([[0.0], np.cumsum(durs)])
    lon0 = launch.longitude if launch.longitude is not None else 0.0
    raan, lon = _guess_plane(launch, target, lon0)
    if not nlp.lon_free:
        lon = nlp.lon
    r0, v0 = pad_state(launch, earth, lon)
    _, M, W = perifocal_axes(target.i, raan, 0.0)
    Nn = np.cross(M, W)
    phi0 = math.atan2(r0 @ M, r0 @ Nn)
    rp = target.a * (1.0 - target.e)
    h_ins = max(rp - R, 50e3)
    v_ins = math.sqrt(mu * (2.0 / rp - 1.0 / target.a)) if rp - R > 50e3 else math.sqrt(mu / (R + h_ins))
    m_of = _mass_profile(phases, inp["liftoff_mass"], t_b)
    t = np.linspace(t_b[0], t_b[-1], 4001)
    thrust = np.zeros_like(t)
    for k, ph in enumerate(phases):
        thrust[(t >= t_b[k]) & (t <= t_b[k + 1])] = ph.vacuum_thrust
    dv_ideal = np.concatenate([[0.0], np.cumsum(0.5 * (thrust[1:] / m_of(t[1:]) + thrust[:-1] / m_of(t[:-1]))
                                                * np.diff(t))])
    frac = dv_ideal / dv_ideal[-1]
    v_h0 = float(np.linalg.norm(v0))
    s = np.clip((t - t[0]) / (CLIMB_FRACTION * (t[-1] - t[0])), 0.0, 1.0)
    hh = launch.altitude + (h_ins - launch.altitude) * np.sin(0.5 * math.pi * s) ** 2
    vr = np.gradient(hh, t)
    vh = v_h0 + (v_ins - v_h0) * frac
    phi = phi0 + np.concatenate([[0.0], np.cumsum(0.5 * (vh[1:] / (R + hh[1:]) + vh[:-1] / (R + hh[:-1]))
                                                  * np.diff(t))])
    er = np.outer(np.cos(phi), Nn) + np.outer(np.sin(phi), M)
    et = -np.outer(np.sin(phi), Nn) + np.outer(np.cos(phi), M)
    rr = (R + hh)[:, None] * er
    vv = vr[:, None] * er + vh[:, None] * et
    rho = _density_np(inp["atmosphere"], hh)
    w = vv - earth.omega * np.column_stack([-rr[:, 1], rr[:, 0], np.zeros_like(t)])
    wn = np.linalg.norm(w, axis=1)
    m = m_of(t)
    need = (np.gradient(vv, t, axis=0) + mu * rr / np.linalg.norm(rr, axis=1)[:, None] ** 3
            + (0.5 * np.asarray(rho) * inp["drag"].cd * inp["drag"].area * wn / m)[:, None] * w)
    need /= np.linalg.norm(need, axis=1)[:, None]
    X, U = [], []
    for k, (ph, tk) in enumerate(zip(phases, nlp.times(durs))):
        Xk = np.vstack([np.interp(tk, t, rr[:, i]) for i in range(3)] + [np.interp(tk, t, vv[:, i]) for i in range(3)]
                       + [m_of(np.clip(tk, t_b[k], t_b[k + 1] - 1e-9 if k < len(phases) - 1 else t_b[-1]))])
        if k == 0:
            Xk[:3, 0], Xk[3:6, 0] = r0, v0
        X.append(Xk / np.array([R_SCALE_M] * 3 + [V_SCALE_M_S] * 3 + [M_SCALE_KG])[:, None])
        if ph.coast:
            U.append(None)
        else:
            mid = 0.5 * (tk[:-1:DEGREE] + tk[DEGREE::DEGREE])
            Uk = np.vstack([np.interp(mid, t, need[:, i]) for i in range(3)])
            U.append(Uk / np.linalg.norm(Uk, axis=0))
    return dict(free=[ph.duration for ph in phases if ph.free_end], lon=lon, payload=inp["payload"], X=X, U=U)


def _density_np(atmosphere: Atmosphere, h) -> np.ndarray:
    """kg/m^3 at the altitudes h (array); a custom model is called point by point (it may take scalars only)."""
    if atmosphere.model is None:
        return atmosphere(np.asarray(h, float))[0]
    return np.array([float(atmosphere(float(x))[0]) for x in h])


def _lagrange(tau, x):
    """Weights (len(x), len(tau)) of the polynomial through the points tau at x."""
    w = np.ones((len(tau), len(x)))
    for a in range(len(tau)):
        for b in range(len(tau)):
            if a != b:
                w[a] *= (x - tau[b]) / (tau[a] - tau[b])
    return w


def regrid(coarse: _PhaseNLP, vals: dict, fine: _PhaseNLP) -> dict:
    """A solution of the coarse mesh as a guess on the fine one: each phase's states from the coarse intervals'
    collocation polynomials, the thrust direction of the coarse interval holding the fine one's midpoint."""
    X, U = [], []
    for k, (nc, nf) in enumerate(zip(coarse.mesh, fine.mesh)):
        Xc = vals["X"][k]
        s = (np.arange(nf)[:, None] + fine.tau[None, :DEGREE]).ravel() / nf
        s = np.append(s, 1.0)
        kc = np.minimum((s * nc).astype(int), nc - 1)
        loc = s * nc - kc
        Xf = np.empty((7, s.size))
        for j in range(nc):
            sel = kc == j
            if sel.any():
                Xf[:, sel] = Xc[:, j * DEGREE:(j + 1) * DEGREE + 1] @ _lagrange(coarse.tau, loc[sel])
        X.append(Xf)
        if vals["U"][k] is None:
            U.append(None)
        else:
            mid = np.minimum(((np.arange(nf) + 0.5) / nf * nc).astype(int), nc - 1)
            U.append(vals["U"][k][:, mid])
    return dict(free=vals["free"], lon=vals["lon"], payload=vals["payload"], X=X, U=U)


# ---------------------------------------------------------------------------------------------
# The public call

@dataclass
class PhaseResult:
    status: str                   #: IPOPT's return status of the last (finest) solve
    success: bool
    objective: str
    objective_value: float        #: kg: the final mass or the payload maximised
    final_mass: float             #: kg
    payload: float                #: kg (the decision variable for max_payload, else the input)
    propellant_left: float        #: kg, final mass - payload - final_dry_mass (nan without final_dry_mass)
    final_time: float             #: s from lift-off
    launch_longitude: float       #: rad, the pad's ECI longitude at t = 0
    mesh: tuple                   #: intervals per phase of the final solve
    phases: list                  #: per phase: t, r (N, 3), v, m at every point; knots (n + 1,), u (n, 3) or None
    elements: dict                #: orbital_elements of the final state
    element_errors: dict          #: element_errors against the target
    iterations: int               #: IPOPT iterations summed over the solves
    wall_time_s: float            #: s, building and solving every NLP
    solves: list                  #: per solve: mesh, orient, status, success, iterations, wall_time_s, build_time_s
    inputs: dict = field(repr=False, default_factory=dict)   #: the inputs, for reflight


def default_mesh(phases, interval_s: float) -> tuple:
    """Intervals per phase of about interval_s seconds each (at least 2)."""
    return tuple(max(2, int(math.ceil(ph.duration / interval_s))) for ph in phases)


def solve_phases(phases, liftoff_mass: float, *, earth: Earth, atmosphere: Atmosphere, drag: DragModel,
                 target: OrbitTarget, launch: Launch, payload: float = 0.0, final_dry_mass: float | None = None,
                 objective: str = "max_final_mass", mesh=None, coarse_mesh="auto", continuation: bool = False,
                 ipopt_options: dict | None = None, expand: bool | None = None,
                 verbose: bool = False) -> PhaseResult:
    """The optimal ascent through `phases` (BurnPhase list, consecutive) to `target`.

    liftoff_mass (kg) includes payload (kg); final_dry_mass (kg) is the inert mass left with the payload at cutoff
    (with it: propellant left >= 0). objective: "max_final_mass" (lift-off mass fixed) or "max_payload" (the
    payload a decision variable, lift-off mass = liftoff_mass - payload + it; needs final_dry_mass).
    mesh: intervals per phase (default ~FINE_MESH_S s each). A crude guess (guess_profile) is solved on
    coarse_mesh first ("auto": ~COARSE_MESH_S s intervals; None: straight on mesh), first without the RAAN / argp
    conditions when continuation is set (the Delta III converges without: 40 iterations in all, 73 with it); each
    later solve starts from the previous one.
    expand: evaluate the dynamics as SX (default unless the atmosphere is a custom model, which may hold
    interpolants that cannot expand)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES} (got {objective!r})")
    phases = list(phases)
    if not phases:
        raise ValueError("phases: at least one")
    for a, b in zip(phases, phases[1:]):
        if abs(b.t_start - a.t_end) > 1e-9:
            raise ValueError(f"phases must be consecutive: one ends at {a.t_end} s, the next starts at {b.t_start} s")
    if any(ph.duration <= 0 for ph in phases):
        raise ValueError("every phase needs t_end > t_start")
    if objective == "max_payload" and final_dry_mass is None:
        raise ValueError("max_payload needs final_dry_mass (the inert mass at cutoff)")
    inp = dict(phases=phases, liftoff_mass=float(liftoff_mass), earth=earth, atmosphere=atmosphere, drag=drag,
               target=target, launch=launch, payload=float(payload), final_dry_mass=final_dry_mass)
    mesh = default_mesh(phases, FINE_MESH_S) if mesh is None else tuple(mesh)
    if coarse_mesh == "auto":
        coarse_mesh = default_mesh(phases, COARSE_MESH_S)
    if len(mesh) != len(phases) or (coarse_mesh is not None and len(coarse_mesh) != len(phases)):
        raise ValueError("a mesh gives one interval count per phase")
    if expand is None:
        expand = atmosphere.model is None
    opts = dict(IPOPT_OPTIONS_PHASES, **(ipopt_options or {}))
    oriented = target.raan is not None or target.argp is not None
    steps = []   # (mesh, orient, warm)
    if coarse_mesh is not None:
        if continuation and oriented:
            steps.append((tuple(coarse_mesh), False))
        steps.append((tuple(coarse_mesh), True))
    steps.append((mesh, True))
    t_all = time.perf_counter()
    solves, prev, vals = [], None, None
    for k, (m_k, orient) in enumerate(steps):
        tb = time.perf_counter()
        warm = dict(WARM_IPOPT_OPTIONS) if prev is not None else {}
        nlp = _PhaseNLP(inp, m_k, objective, orient, dict(opts, **warm), expand)
        build = time.perf_counter() - tb
        if prev is None:
            guess = guess_profile(nlp)
        elif prev.mesh == nlp.mesh:
            guess = vals
        else:
            guess = regrid(prev, vals, nlp)
        nlp.set_guess(guess)
        out = nlp.solve()
        vals = out["values"]
        solves.append(dict(mesh=m_k, orient=orient, status=out["status"], success=out["success"],
                           iterations=out["iterations"], wall_time_s=out["wall_time_s"], build_time_s=build,
                           objective_kg=vals["mf"] if objective == "max_final_mass" else vals["payload"]))
        log.log(logging.INFO if verbose else logging.DEBUG, "phases %s%s: %s, %d iterations, %.1f s, %.3f kg",
                m_k, "" if orient else " (no RAAN / argp)", out["status"], out["iterations"], out["wall_time_s"],
                solves[-1]["objective_kg"])
        prev = nlp
    return _result(prev, vals, solves, time.perf_counter() - t_all, objective)


def _result(nlp: _PhaseNLP, vals: dict, solves: list, wall: float, objective: str) -> PhaseResult:
    inp = nlp.inp
    durs = vals["durations"]
    scale = np.array([R_SCALE_M] * 3 + [V_SCALE_M_S] * 3 + [M_SCALE_KG])[:, None]
    phases = []
    for k, t in enumerate(nlp.times(durs)):
        Y = vals["X"][k] * scale
        U = vals["U"][k]
        phases.append(dict(t=t, r=Y[:3].T.copy(), v=Y[3:6].T.copy(), m=Y[6].copy(), knots=t[::DEGREE].copy(),
                           u=None if U is None else (U / np.linalg.norm(U, axis=0)).T.copy()))
    last = phases[-1]
    el = orbital_elements(last["r"][-1], last["v"][-1], inp["earth"].mu)
    el["altitude"] = el["radius"] - inp["earth"].radius
    mf = float(last["m"][-1])
    dry = inp["final_dry_mass"]
    left = mf - vals["payload"] - dry if dry is not None else math.nan
    final = solves[-1]
    return PhaseResult(status=final["status"], success=final["success"], objective=objective,
                       objective_value=mf if objective == "max_final_mass" else vals["payload"], final_mass=mf,
                       payload=vals["payload"], propellant_left=left, final_time=float(last["t"][-1]),
                       launch_longitude=vals["lon"], mesh=nlp.mesh, phases=phases, elements=el,
                       element_errors=element_errors(el, inp["target"]),
                       iterations=sum(max(s["iterations"], 0) for s in solves), wall_time_s=wall, solves=solves,
                       inputs=inp)


# ---------------------------------------------------------------------------------------------
# The re-flight

def reflight(result: PhaseResult, rtol: float = 1e-12, atol: float = 1e-9) -> dict:
    """The optimum's thrust-direction history flown with solve_ivp (DOP853) from the pad through the phases (the
    drops applied, each interval integrated alone: the control is constant there), against the collocation: the
    final position (m), velocity (m/s) and mass (kg) differences, their largest values at the phase ends, and the
    re-flown final state's orbital elements; flight: state_columns of the re-flown state at every knot."""
    from scipy.integrate import solve_ivp
    inp = result.inputs
    earth = inp["earth"]
    r0, v0 = pad_state(inp["launch"], earth, result.launch_longitude)
    y = np.concatenate([r0, v0, [inp["liftoff_mass"] - inp["payload"] + result.payload]])
    worst = dict(r=0.0, v=0.0, m=0.0)
    nfev = 0
    ts, ys = [], []            # the re-flown state at every knot (a phase join twice: before and after its drop)
    for ph, pr in zip(inp["phases"], result.phases):
        y = y.copy()
        y[6] -= ph.drop_at_start
        kn = pr["knots"]
        ts.append(float(kn[0]))
        ys.append(y)
        for j in range(kn.size - 1):
            u = pr["u"][j] if pr["u"] is not None else np.zeros(3)
            sol = solve_ivp(rhs_numpy, (kn[j], kn[j + 1]), y, method="DOP853", rtol=rtol, atol=atol,
                            args=(u, ph, earth, inp["atmosphere"], inp["drag"]))
            if not sol.success:
                raise RuntimeError(f"re-flight failed at t = {kn[j]:.3f} s: {sol.message}")
            nfev += sol.nfev
            y = sol.y[:, -1]
            ts.append(float(kn[j + 1]))
            ys.append(y)
        worst["r"] = max(worst["r"], float(np.linalg.norm(y[:3] - pr["r"][-1])))
        worst["v"] = max(worst["v"], float(np.linalg.norm(y[3:6] - pr["v"][-1])))
        worst["m"] = max(worst["m"], abs(float(y[6] - pr["m"][-1])))
    last = result.phases[-1]
    el = orbital_elements(y[:3], y[3:6], earth.mu)
    Y = np.array(ys)
    return dict(dr_m=float(np.linalg.norm(y[:3] - last["r"][-1])), dv_m_s=float(np.linalg.norm(y[3:6] - last["v"][-1])),
                dm_kg=float(y[6] - last["m"][-1]), max_phase_end_dr_m=worst["r"], max_phase_end_dv_m_s=worst["v"],
                max_phase_end_dm_kg=worst["m"], r=y[:3], v=y[3:6], m=float(y[6]), elements=el,
                element_errors=element_errors(el, inp["target"]), nfev=nfev, flight=state_columns(inp, ts, Y[:, :3],
                                                                                                  Y[:, 3:6], Y[:, 6]))


def state_columns(inp: dict, t, r, v, m) -> dict:
    """Trajectory columns of ECI states (SI) as the rotating network reports them: t, h, V and gamma inertial, m,
    q (on v - omega z x r), the ground track lat, lon (ECEF: the ECI frame turned back by omega t; the pad's
    longitude at t = 0 is its ECI one) and the ECI state x .. vz."""
    from ..model import rotating
    earth = inp["earth"]
    t, r, v = np.asarray(t, float), np.asarray(r, float), np.asarray(v, float)
    h = np.linalg.norm(r, axis=1) - earth.radius
    w = v - earth.omega * np.cross(rotating.Z_AXIS, r)
    lat, lon = rotating.lat_lon(rotating.eci_to_ecef(r, t, earth.omega))
    return dict(t=t, h=h, V=np.linalg.norm(v, axis=1), gamma=rotating.elevation_of(v, r), m=np.asarray(m, float),
                q=0.5 * _density_np(inp["atmosphere"], h) * np.sum(w * w, axis=1), lat=lat, lon=lon,
                x=r[:, 0], y=r[:, 1], z=r[:, 2], vx=v[:, 0], vy=v[:, 1], vz=v[:, 2])


def trajectory(result: PhaseResult) -> dict:
    """The optimum's collocation points through every phase as state_columns, plus theta (rad): the thrust
    direction's elevation above the local horizontal, held over each interval (nan on a coast). A phase join
    appears twice, before and after its drop."""
    from ..model import rotating
    t, r, v, m, theta = ([] for _ in range(5))
    for pr in result.phases:
        n = pr["knots"].size - 1
        t.append(pr["t"]), r.append(pr["r"]), v.append(pr["v"]), m.append(pr["m"])
        if pr["u"] is None:
            theta.append(np.full(pr["t"].size, math.nan))
        else:   # point i of a phase lies in interval i // DEGREE (its last point closes the last interval)
            theta.append(rotating.elevation_of(pr["u"][np.minimum(np.arange(pr["t"].size) // DEGREE, n - 1)], pr["r"]))
    cols = state_columns(result.inputs, np.concatenate(t), np.concatenate(r), np.concatenate(v), np.concatenate(m))
    cols["theta"] = np.concatenate(theta)
    return cols


# ---------------------------------------------------------------------------------------------
# The Delta III benchmark
# Source: Betts, Practical Methods for Optimal Control Using Nonlinear Programming, 2nd ed. (SIAM 2010),
# Example 6.15 (Delta III launch vehicle ascent).

DELTA3_MU_M3_S2 = 3.986012e14
DELTA3_R_E_M = 6378145.0
DELTA3_OMEGA_RAD_S = 7.29211585e-5
G0_M_S2 = 9.80665                       # for the specific impulses only
DELTA3_RHO0_KG_M3 = 1.225
DELTA3_SCALE_HEIGHT_M = 7200.0
DELTA3_CD = 0.5
DELTA3_AREA_M2 = 4.0 * math.pi
DELTA3_LATITUDE_DEG = 28.5
# (total mass kg, propellant kg, thrust N, burn time s)
DELTA3_SOLID = (19290.0, 17010.0, 628500.0, 75.2)     # each of the nine strap-ons
DELTA3_CORE = (104380.0, 95550.0, 1083100.0, 261.0)
DELTA3_SECOND = (19300.0, 16820.0, 110094.0, 700.0)
DELTA3_PAYLOAD_KG = 4164.0
DELTA3_SOLIDS_FIRST, DELTA3_SOLIDS_SECOND = 6, 3
DELTA3_TARGET = dict(a_m=24361.14e3, e=0.7308, i_deg=28.5, raan_deg=269.8, argp_deg=130.5)
DELTA3_FINAL_MASS_KG = 7529.712         # Betts' optimum (ASSET: 7529.749)


def isp_s(motor) -> float:
    """s: thrust x burn time / (propellant x g0)."""
    total, prop, thrust, burn = motor
    return thrust * burn / (prop * G0_M_S2)


def mass_flow_kg_s(motor) -> float:
    """kg/s: thrust / (g0 Isp) = propellant / burn time."""
    return motor[2] / (G0_M_S2 * isp_s(motor))


def burn_phases(vehicle) -> list[BurnPhase]:
    """solve_phases' phases of a project Vehicle (solver.model.problem): its compiled phase table, each phase's
    drop moved to the start of the next, the last burn's cutoff free."""
    table = vehicle.phases
    return [BurnPhase(ph.t_start, ph.t_end, ph.vacuum_thrust, ph.exit_area, ph.mass_flow,
                      drop_at_start=table[k - 1].drop if k else 0.0, free_end=k == len(table) - 1)
            for k, ph in enumerate(table)]


def delta3_vehicle():
    """The Delta III as a project Vehicle: the core and the second stage in series, the six solids lit at lift-off
    and the three lit at their burnout (all nine carried from lift-off), S = 4 pi m^2 (d = 4 m)."""
    from ..model.problem import Booster, Stage, Vehicle
    sol, core, sec = DELTA3_SOLID, DELTA3_CORE, DELTA3_SECOND
    stage = lambda name, m: Stage(name, m[1], m[0] - m[1], m[2], isp_s(m), 0.0)
    solids = lambda name, n, ignition: Booster(name, n, sol[1], sol[0] - sol[1], sol[2], isp_s(sol), 0.0, ignition)
    return Vehicle("delta-iii", 4.0, DELTA3_PAYLOAD_KG, (stage("core", core), stage("second", sec)),
                   (solids("six solids", DELTA3_SOLIDS_FIRST, "liftoff"),
                    solids("three solids", DELTA3_SOLIDS_SECOND, "six solids")))


def delta3_phases() -> dict:
    """The Delta III benchmark's inputs to solve_phases (maximum final mass, the payload and the second stage's
    inert mass given), from delta3_vehicle: [0, 75.2] s the core and six solids (the other three carried unlit);
    at 75.2 s the six's inert masses dropped; [75.2, 150.4] s the core and three solids; their inert masses
    dropped; [150.4, 261] s the core; its inert mass dropped; [261, 961] s the second stage, cutoff free."""
    sec = DELTA3_SECOND
    vehicle = delta3_vehicle()
    phases = burn_phases(vehicle)
    liftoff = vehicle.liftoff_mass
    tg = DELTA3_TARGET
    return dict(phases=phases, liftoff_mass=liftoff, payload=DELTA3_PAYLOAD_KG, final_dry_mass=sec[0] - sec[1],
                earth=Earth(DELTA3_MU_M3_S2, DELTA3_R_E_M, DELTA3_OMEGA_RAD_S),
                atmosphere=Atmosphere(DELTA3_RHO0_KG_M3, DELTA3_SCALE_HEIGHT_M),
                drag=DragModel(DELTA3_CD, DELTA3_AREA_M2),
                target=OrbitTarget(tg["a_m"], tg["e"], math.radians(tg["i_deg"]), math.radians(tg["raan_deg"]),
                                   math.radians(tg["argp_deg"])),
                launch=Launch(math.radians(DELTA3_LATITUDE_DEG), 0.0))


# ---------------------------------------------------------------------------------------------
# A Problem's inputs

def _us1976_hook(problem):
    """(rho, p)(h) of the problem's U.S. 1976 atmosphere as the planar collocation smooths it (casadi_tables), for
    CasADi expressions and floats alike; rho scaled by data.density_scale."""
    from .collocation import casadi_tables
    tabs, _ = casadi_tables(problem)
    f_lrho, f_lp = tabs["log_rho"], tabs["log_p"]
    scale = problem.data.density_scale

    def model(h):
        import casadi as ca
        if isinstance(h, (ca.MX, ca.SX)):
            return ca.exp(f_lrho(h)) * scale, ca.exp(f_lp(h))
        h = np.asarray(h, float)
        rho = np.exp(np.array(f_lrho(h.ravel())).reshape(h.shape)) * scale
        return rho, np.exp(np.array(f_lp(h.ravel())).reshape(h.shape))
    return model


def problem_inputs(problem) -> dict:
    """solve_phases' inputs of a Problem: the vehicle's phase table, the Earth's constants, the target orbit
    (a, e, i, RAAN and argument of perigee when given; the insertion anywhere on it), the pad at
    initial.launch_longitude on the inertial x axis's meridian at lift-off (t = initial.time), and a drag-only
    aerodynamic model. ProblemError for a problem it cannot take, naming the field."""
    from ..model.problem import ProblemError
    mi, v = problem.mission, problem.vehicle
    if problem.model.dynamics != "rotating":
        raise ProblemError("model.dynamics", "'rotating' for the multi-phase collocation (3-D over the rotating "
                           "Earth)", problem.model.dynamics)
    if mi.t0 != 0.0 or mi.h0 < 0.0:
        raise ProblemError("initial.time", "0 s for the multi-phase collocation (its phases start at lift-off)",
                           mi.t0)
    cl, cd = np.asarray(problem.aero.cl), np.asarray(problem.aero.cd)
    if np.any(cl != 0.0) or np.ptp(cd) != 0.0:
        raise ProblemError("aero.model", "'drag_only' for the multi-phase collocation (it has no lift)", "tables")
    atm = getattr(problem, "atmosphere_model", None)
    if atm is not None and getattr(atm, "model", "us1976") == "exponential":
        atmosphere = Atmosphere(atm.density0 * problem.data.density_scale, atm.scale_height)
    else:
        atmosphere = Atmosphere(model=_us1976_hook(problem))
    if mi.elliptic:
        a, e = mi.orbit_a, mi.orbit_e
    else:
        a, e = mi.R0 + mi.h_f, 0.0
    from ..model.rotating import target_inclination
    target = OrbitTarget(a, e, target_inclination(mi), mi.raan, mi.argument_of_perigee if e > 0 else None)
    return dict(phases=burn_phases(v), liftoff_mass=v.liftoff_mass, payload=v.upper_mass,
                final_dry_mass=v.stages[-1].inert_mass,
                earth=Earth(mi.mu, mi.R0, mi.omega_e), atmosphere=atmosphere,
                drag=DragModel(float(cd.flat[0]), v.reference_area), target=target,
                launch=Launch(mi.latitude, mi.longitude, mi.h0))


def solve_problem(problem, **options) -> PhaseResult:
    """solve_phases on problem_inputs(problem), with the problem's objective (options.objective: min_time and
    max_final_mass are the same here, the cutoff being free) unless `objective` is given."""
    objective = options.pop("objective", None) or problem.options.objective
    return solve_phases(**problem_inputs(problem), objective="max_payload" if objective == "max_payload"
                        else "max_final_mass", **options)
