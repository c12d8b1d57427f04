"""Energy-optimal AV planner of Section II-C: P1 (green announced) and P2 (red announced).

Pure numpy + CasADi; no SUMO. At a block boundary t_k the AV at (p0, v0) learns the decision
for its lane at block k + d_a and plans min 1/2 * int u^2 for the double integrator
p' = v, v' = u with 0 <= v <= v_max:

* P1 (green): p(t_cross) = L_C with t_k + T_delay + T_alert <= t_cross <= t_k + T_delay + T_RL
  (T_alert only when that block starts with amber for the lane); t_cross is free.
* P2 (red): p(t_stop) = L_C - delta_a, v(t_stop) = 0 at t_stop = t_k + T_delay.

Design
------
Discretisation. u is piecewise constant on ``n_intervals`` (N) equal intervals of the
horizon T (h = T / N), so v is piecewise linear and 0 <= v <= v_max holds for all t iff
it holds at the nodes. The decision variables are the node speeds v_1..v_N (P2: v_N = 0
is substituted): the energy 1/2 int u^2 = sum (v_{k+1} - v_k)^2 / (2 h) is a tridiagonal
quadratic, the speed limits are simple bounds and p(T) = L_C (trapezoid rule, exact for
piecewise-linear v) is one dense row. Scaled by h, the Hessian and the constraint row do
not depend on the instance: each QP is built once per (kind, N) with ``casadi.conic``
(daqp, a dual active-set solver: ~50-100 us per solve at N = 50) and re-solved with the
instance as numeric data (v0 in the gradient, (L_C - p0) / h in the row bound); per-call
data are written into preallocated DMs. daqp prints nothing; qpOASES (selectable) prints a
banner when built, which is swallowed. No warm start is passed: measured on this problem,
seeding daqp with the previous multipliers saves nothing (~50 us either way) and would make
a plan depend on the call history instead of on its inputs only. ``solver.stats()`` is
checked after every solve.

Feasibility is known exactly beforehand. The node speeds may be anything in [0, v_max],
so the reachable distance at horizon T is the interval
[h v0 / 2, h (v0 / 2 + v_max (N - 1/2))] for P1, and the same with N - 1 for P2. Hence
``T_min = D N / (v0/2 + v_max (N - 1/2))`` (fastest) and ``T_max = 2 D N / v0`` (longest
horizon over which the AV can still brake to a stop in the first interval) are closed-form,
and the solver is never asked an infeasible hard QP in the normal path.

t_cross (P1) needs no outer search. For the continuous problem the optimal energy J*(T)
is non-increasing on (0, D/v0] and non-decreasing on [D/v0, inf), where J*(D/v0) = 0
(cruise): take an admissible control for horizon T <= T' <= D/v0, extend it by u = 0 and
scale it by alpha in [0, 1] so that it reaches L_C at T'; its speeds are convex
combinations of v0 and the old speeds, so they stay in [0, v_max], and its energy is
alpha^2 <= 1 times the old one (for T' in [D/v0, T]: truncate at T', where p <= L_C, then
scale). J* is therefore quasi-convex with its minimum at D/v0, even with the speed bounds
active, and the minimiser over the admissible window is ``t_cross = clip(D / v0, window)``:
one QP per P1. The discretised J* follows this up to O(1/N^2); the tests check it against a
dense scan of T.

Penalty relaxation. The paper adds K_vmax max(0, v - v_max), K_vmin max(0, -v),
K1 max(0, T_lo - t_cross) and K2 max(0, t_cross - T_hi) to the cost (the paper prints the
K2 term with T_lo, t_k + T_delay + T_alert, which would penalise every crossing inside the
window; we read it as the window's end T_hi = t_k + T_delay + T_RL). With exact penalties
(an L1-type penalty whose weight exceeds the constraint's multiplier) the relaxed optimum
*is* the constrained one whenever the constrained problem is feasible, so feasible
instances are solved as hard QPs (the fast path). The relaxation is used where it changes
the answer, when the announced timing cannot be met:

* the speed penalties are slack variables in a second QP per kind (the "relaxed QP":
  v_k <= v_max + s_hi, v_k >= -s_lo, cost K_vmax s_hi + K_vmin s_lo, i.e. the largest
  violation over the horizon: the paper's max(0, .) does not say how it is aggregated in
  time; the peak keeps the QP at N + 2 variables and is an exact penalty as well);
* K1 / K2 price crossing before / after the window in the fallbacks below; a further
  weight ``k_tstop`` prices a P2 stop after t_stop (the paper keeps t_stop fixed).

Edge cases (never an exception; each has a :class:`PlanStatus`)
-----------------------------------------------------------------
* Line out of reach inside the window even at v_max (P1), or stop point out of reach by
  t_stop (P2), T_hi < T_min: ``LATE``. The relaxed objective J(T) + K (T - T_hi), K = K2
  (P1) or k_tstop (P2), is minimised by golden-section over the admissible horizons
  [T_min, T_min + T_RL] (J decreases and is convex there, so the sum is unimodal; the best
  point evaluated is kept), and compared with the relaxed QP at the window end, which
  breaks v_max instead. With the default weights the AV respects v_max and crosses (stops)
  as early as the energy/lateness trade-off allows (status ``RELAXED`` if the speeding
  plan wins). The plan crosses at most T_RL after T_min.
* P1, the AV cannot stay behind the line until the window opens (so close and fast that
  even a stop in the first interval overshoots, T_lo > T_max; about D < 0.3 v0 at the
  paper's 30 s, i.e. more than 1.7 v0 m/s^2 of braking): ``EARLY``. It keeps its speed and
  crosses now (relaxed cost K1 (T_lo - D / v0)) unless the relaxed QP at T_lo, which
  allows a slightly negative speed at K_vmin, is cheaper (then ``RELAXED``).
* P2, the AV is already closer to the line than delta_a (or too fast to stop at
  L_C - delta_a): it comes to rest by t_stop anywhere in [p0, L_C], at the point that
  costs least energy (the line itself unless it is slow), ``STOP_AT_LINE``. If it cannot
  stop before the line either, it keeps its speed and crosses, ``PROCEED`` (the paper's
  amber rule for HDVs close to the line; its red starts T_delay later).
* The AV is past the stop line, or the window (P1) / the stop time (P2) is over
  (possible only for a re-plan at ``t_now`` after t_k): ``PASSED``, the AV keeps its speed.
* The QP solver reports failure (checked on every solve): ``SOLVER_FAILED``, the plan is
  the closed-form unconstrained optimum for the same horizon.

After the horizon a plan holds ``v_after``: v_max for P1 (the paper: "for t >= t_cross we set
a constant maximum speed profile"), 0 for a P2 stop, the current speed for keep-speed plans.
"""

from __future__ import annotations

import bisect
import contextlib
import enum
import functools
import io
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from avsignal.config import PlannerConfig, QPSolver, _check_number, _fail

_QUIET_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {},
    "qpoases": {"printLevel": "none"},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True}},
}
_SLACK_REG = 1e-6  # [-] quadratic regularisation of the slacks: daqp needs a definite Hessian
_FEAS_MARGIN = 1e-6  # [-] relative margin kept inside the exact feasible horizon range


class PlanKind(enum.Enum):
    """Which of the paper's problems a plan solves."""

    P1 = "P1"  # green announced: cross the stop line inside the window
    P2 = "P2"  # red announced: stop delta_a before the stop line at t_stop


class PlanStatus(enum.Enum):
    """How a plan relates to the paper's constraints (see the module docstring)."""

    OK = "ok"  # every constraint of P1 / P2 holds (penalties inactive)
    STOP_AT_LINE = "stop_at_line"  # P2: closer than delta_a, stops at the stop line instead
    LATE = "late"  # the window cannot be met within v_max: crosses / stops after it
    EARLY = "early"  # P1: cannot stay behind the line until the window opens
    PROCEED = "proceed"  # P2: cannot stop before the line: keeps its speed and crosses
    RELAXED = "relaxed"  # the relaxed optimum breaks a speed bound (penalty active)
    PASSED = "passed"  # past the line, or window / stop time over: keeps its speed
    CROWDED = "crowded"  # planning = all: no plan keeps the gap to the predicted vehicle ahead
    WORLD = "world"  # planning = all: no plan keeps the gap and crosses when the world's
    # driver would; crosses with it, never ahead of where it would be
    SOLVER_FAILED = "solver_failed"  # QP failure: closed-form unconstrained plan instead


# --------------------------------------------------------------------------------------
# Closed-form reference
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ClosedForm:
    """Minimum-energy double integrator without speed bounds: u(t) = a0 + jerk * t.

    Times are relative to the start (0 <= t <= T).
    """

    p0: float  # [m]
    v0: float  # [m/s]
    horizon: float  # [s] T
    a0: float  # [m/s^2] u(0)
    jerk: float  # [m/s^3] du/dt
    cost: float  # [m^2/s^3] 1/2 int_0^T u^2 dt

    def accel_at(self, t: Any) -> Any:
        """u(t) [m/s^2]."""
        return self.a0 + self.jerk * np.asarray(t, dtype=float)

    def speed_at(self, t: Any) -> Any:
        """v(t) [m/s]."""
        t = np.asarray(t, dtype=float)
        return self.v0 + self.a0 * t + 0.5 * self.jerk * t**2

    def position_at(self, t: Any) -> Any:
        """p(t) [m]."""
        t = np.asarray(t, dtype=float)
        return self.p0 + self.v0 * t + 0.5 * self.a0 * t**2 + self.jerk * t**3 / 6.0


def closed_form(p0: float, v0: float, pT: float, vT: float | None, T: float) -> ClosedForm:
    """The unconstrained minimum of 1/2 int_0^T u^2 with p(0)=p0, v(0)=v0, p(T)=pT.

    ``vT`` fixes v(T) (P2: 0); ``None`` leaves it free (P1), where the natural boundary
    condition u(T) = 0 gives u(t) = c (T - t), c = 3 (pT - p0 - v0 T) / T^3 and the cost
    3/2 (pT - p0 - v0 T)^2 / T^3. Acceleration is linear in time, position cubic.
    """
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"T={T!r}: must be a finite number > 0")
    dp = pT - p0 - v0 * T
    if vT is None:
        c = 3.0 * dp / T**3
        a0, jerk = c * T, -c
    else:
        dv = vT - v0
        a0 = (6.0 * dp - 2.0 * dv * T) / T**2
        jerk = (6.0 * dv * T - 12.0 * dp) / T**3
    cost = 0.5 * (a0**2 * T + a0 * jerk * T**2 + jerk**2 * T**3 / 3.0)
    return ClosedForm(float(p0), float(v0), float(T), float(a0), float(jerk), float(cost))


# --------------------------------------------------------------------------------------
# Plan
# --------------------------------------------------------------------------------------


def _frozen(a: np.ndarray | list[float]) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned trajectory with piecewise-constant acceleration on the grid ``times``.

    ``u[k]`` acts on [times[k], times[k+1]); ``p`` and ``v`` are the node values, so the
    trajectory is exact between nodes. Before ``t0`` the evaluators return the state at
    ``t0``; after the horizon the AV holds ``v_after`` (acceleration 0; for P1 that is the
    paper's jump to v_max after crossing, left to the vehicle to realise).
    """

    kind: PlanKind
    status: PlanStatus
    t0: float  # [s] time of the initial state
    times: np.ndarray  # [s] grid, absolute time, len N + 1
    p: np.ndarray  # [m] position from the CZ entry at the nodes
    v: np.ndarray  # [m/s] speed at the nodes
    u: np.ndarray  # [m/s^2] acceleration on each interval, len N
    t_cross: float | None  # [s] when the plan reaches the stop line (None: it does not)
    t_stop: float | None  # [s] P2: when the AV is at rest at its stop point
    cost: float  # [m^2/s^3] 1/2 int u^2 dt over the horizon
    penalty: float  # [m^2/s^3] active penalty terms of the relaxed objective (0 if OK)
    v_after: float  # [m/s] speed held after the horizon
    solve_time: float  # [s] wall time of the planner call
    message: str = ""  # what happened, for logs

    @property
    def t_end(self) -> float:
        """[s] end of the horizon."""
        return float(self.times[-1])

    def _locate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, len(self.u) - 1)
        return t, k, tc - self.times[k]

    def accel_at(self, t: Any) -> Any:
        """u(t) [m/s^2]; 0 outside [t0, t_end)."""
        t, k, _ = self._locate(t)
        out = np.where((t >= self.times[0]) & (t < self.times[-1]), self.u[k], 0.0)
        return float(out) if out.ndim == 0 else out

    @functools.cached_property
    def _grid(self) -> tuple[list[float], list[float], list[float]]:
        return self.times.tolist(), self.v.tolist(), self.u.tolist()

    def speed_now(self, t: float) -> float:
        """v(t) [m/s] for one time: :meth:`speed_at` without numpy (the loop calls it for
        every planned AV at every step)."""
        times, v, u = self._grid
        if t > times[-1]:
            return self.v_after
        if t <= times[0]:
            return max(0.0, v[0])
        k = min(bisect.bisect_right(times, t) - 1, len(u) - 1)
        return max(0.0, v[k] + u[k] * (t - times[k]))

    def speed_at(self, t: Any) -> Any:
        """v(t) [m/s], exact for the piecewise-constant acceleration, and never below 0:
        a RELAXED plan's nodes may dip below 0 by its K_vmin slack (at most mm/s, the price
        of stopping at the line), which is cut here, as the AV is commanded."""
        t, k, tau = self._locate(t)
        out = np.where(t > self.times[-1], self.v_after,
                       np.maximum(0.0, self.v[k] + self.u[k] * tau))
        return float(out) if out.ndim == 0 else out

    def position_at(self, t: Any) -> Any:
        """p(t) [m], exact for the piecewise-constant acceleration."""
        t, k, tau = self._locate(t)
        inside = self.p[k] + self.v[k] * tau + 0.5 * self.u[k] * tau**2
        after = self.p[-1] + self.v_after * (t - self.times[-1])
        out = np.where(t > self.times[-1], after, inside)
        return float(out) if out.ndim == 0 else out


# --------------------------------------------------------------------------------------
# QPs
# --------------------------------------------------------------------------------------


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence stdout, both casadi's (routed through Python) and C's: qpOASES prints a banner
    when built."""
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    try:
        fd = os.dup(1)
    except OSError:  # no stdout at all
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        with contextlib.redirect_stdout(io.StringIO()):  # casadi routes its output via Python
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


@dataclass
class _Sol:
    v: np.ndarray  # node speeds v_0..v_N
    energy: float  # 1/2 int u^2
    s_hi: float  # peak excess over v_max (relaxed QP), else 0
    s_lo: float  # peak negative speed (relaxed QP), else 0


class _QP:
    """One conic problem for (kind, N, relaxed), built once and re-solved with data."""

    def __init__(self, kind: PlanKind, n: int, v_max: float, relaxed: bool,
                 solver: QPSolver | str):
        self.kind, self.n, self.v_max, self.relaxed = kind, n, v_max, relaxed
        m = n if kind is PlanKind.P1 else n - 1  # node speeds v_1..v_m are free
        diag = np.full(m, 2.0)
        if kind is PlanKind.P1:
            diag[-1] = 1.0  # v_N appears in one difference only
        hess = np.diag(diag) - np.eye(m, k=1) - np.eye(m, k=-1)
        row = np.ones(m)
        if kind is PlanKind.P1:
            row[-1] = 0.5  # trapezoid weight of v_N
        if relaxed:
            hess = np.block([[hess, np.zeros((m, 2))],
                             [np.zeros((2, m)), _SLACK_REG * np.eye(2)]])
            one, zero = np.ones((m, 1)), np.zeros((m, 1))
            amat = np.vstack([np.hstack([np.eye(m), -one, zero]),  # v_k - s_hi <= v_max
                              np.hstack([np.eye(m), zero, one]),  # v_k + s_lo >= 0
                              np.r_[row, 0.0, 0.0][None, :]])
            inf = np.full(m, np.inf)
            self._lbx = ca.DM(np.r_[-inf, 0.0, 0.0])
            self._ubx = ca.DM(np.r_[inf, np.inf, np.inf])
            self._lba_v = np.r_[-inf, np.zeros(m)]
            self._uba_v = np.r_[np.full(m, v_max), inf]
        else:
            amat = row[None, :]
            self._lbx = ca.DM(np.zeros(m))
            self._ubx = ca.DM(np.full(m, v_max))
        self.m = m
        self._h = ca.DM(hess)
        self._a = ca.DM(amat)
        solver = QPSolver(solver).value
        opts = dict(_QUIET_OPTIONS[solver], error_on_fail=False)
        quiet = _quiet_stdout() if solver == "qpoases" else contextlib.nullcontext()
        with quiet:
            self._solver = ca.conic(f"av_{kind.value}_{'soft' if relaxed else 'hard'}",
                                    solver, {"h": self._h.sparsity(), "a": self._a.sparsity()},
                                    opts)
        # Per-call data live in DMs updated in place (cheaper than converting arrays).
        self._g = ca.DM.zeros(self._h.size1(), 1)
        if relaxed:
            self._lba = ca.DM(np.r_[self._lba_v, 0.0])
            self._uba = ca.DM(np.r_[self._uba_v, 0.0])

    def solve(self, v0: float, dist: float, horizon: float, k_vmax: float = 0.0,
              k_vmin: float = 0.0, dist_lo: float | None = None,
              reward: float = 0.0) -> _Sol | None:
        """Node speeds reaching ``dist`` metres (at least ``dist_lo`` if given) in
        ``horizon`` s, or None when the solver does not report success. ``reward`` [m/s^2]
        (P1) subtracts reward * v_N from the objective (the regain term, Planner)."""
        h = horizon / self.n
        rhs = dist / h - 0.5 * v0
        rhs_lo = rhs if dist_lo is None else dist_lo / h - 0.5 * v0
        g = self._g
        g[0] = -v0
        if self.kind is PlanKind.P1:
            g[self.m - 1] = -h * reward  # the objective is scaled by h
        if self.relaxed:
            g[self.m], g[self.m + 1] = h * k_vmax, h * k_vmin  # the objective is scaled by h
            lba, uba = self._lba, self._uba
            lba[2 * self.m], uba[2 * self.m] = rhs_lo, rhs
        else:
            lba, uba = ca.DM(rhs_lo), ca.DM(rhs)
        try:
            out = self._solver(h=self._h, a=self._a, g=g, lba=lba, uba=uba, lbx=self._lbx,
                               ubx=self._ubx)
        except RuntimeError:  # casadi's own input checks; reported as a failed solve
            return None
        if not self._solver.stats()["success"]:
            return None
        x = out["x"].nonzeros()
        tail = (0.0,) if self.kind is PlanKind.P2 else ()
        v = np.array([v0, *x[:self.m], *tail])
        if not np.all(np.isfinite(v)):
            return None
        energy = float(np.sum(np.diff(v) ** 2) / (2.0 * h))
        if self.relaxed:
            return _Sol(v, energy, max(0.0, x[self.m]), max(0.0, x[self.m + 1]))
        return _Sol(v, energy, 0.0, 0.0)


# --------------------------------------------------------------------------------------
# Planner
# --------------------------------------------------------------------------------------


def _golden(f: Callable[[float], tuple[float, Any]], a: float, b: float,
            tol: float) -> tuple[float, float, Any]:
    """Golden-section minimum of a unimodal f on [a, b]; returns (x, f(x), payload) of the
    best point evaluated (a included). Infinite values are allowed."""
    inv = (math.sqrt(5.0) - 1.0) / 2.0
    fa, pa = f(a)
    best = (a, fa, pa)
    c, d = b - inv * (b - a), a + inv * (b - a)
    fc, pc = f(c)
    fd, pd = f(d)
    for x, fx, px in ((c, fc, pc), (d, fd, pd)):
        if fx < best[1]:
            best = (x, fx, px)
    while b - a > tol:
        if fc <= fd:
            b, d, fd, pd = d, c, fc, pc
            c = b - inv * (b - a)
            fc, pc = f(c)
            x, fx, px = c, fc, pc
        else:
            a, c, fc, pc = c, d, fd, pd
            d = a + inv * (b - a)
            fd, pd = f(d)
            x, fx, px = d, fd, pd
        if fx < best[1]:
            best = (x, fx, px)
    return best


class Planner:
    """The AV planner for one scenario; build once, then call :meth:`green` / :meth:`red`.

    Positions are metres from the CZ entry (stop line at ``L_C``), times in seconds.
    Builds its four QPs (P1 / P2, hard / relaxed) at construction. Never raises for
    finite inputs; non-finite inputs raise ValueError (a caller bug).
    """

    def __init__(self, config: PlannerConfig, L_C: float, v_max: float, T_RL: float,
                 T_delay: float, T_alert: float, *, green_margin: float = 0.0,
                 end_margin: float = 0.0, regain_accel: float = 0.0):
        """``green_margin`` [s] delays the window's start and ``end_margin`` [s] advances
        its end (SUMO adaptations, see
        :class:`avsignal.config.AVs`); ``regain_accel`` [m/s^2] > 0 adds to P1's cost the
        energy of regaining v_max after the line at that constant acceleration,
        regain_accel / 2 * (v_max - v(t_cross)); 0 is the paper's P1."""
        _check_number("planner.L_C", L_C)
        _check_number("planner.v_max", v_max)
        _check_number("planner.T_RL", T_RL)
        _check_number("planner.T_delay", T_delay, positive=False)
        _check_number("planner.T_alert", T_alert, positive=False)
        if T_alert >= T_RL:
            _fail("planner.T_alert", T_alert, f"< T_RL ({T_RL} s)")
        if config.stop_offset >= L_C:
            _fail("planner.stop_offset", config.stop_offset, f"< L_C ({L_C} m)")
        _check_number("planner.green_margin", green_margin, positive=False)
        _check_number("planner.regain_accel", regain_accel, positive=False)
        self.config = config
        _check_number("planner.end_margin", end_margin, positive=False)
        self.green_margin, self.reward = float(green_margin), 0.5 * float(regain_accel)
        self.end_margin = float(end_margin)
        self.L_C, self.v_max = float(L_C), float(v_max)
        self.T_RL, self.T_delay, self.T_alert = float(T_RL), float(T_delay), float(T_alert)
        n = config.n_intervals
        self._qp = {(kind, relaxed): _QP(kind, n, self.v_max, relaxed, config.solver)
                    for kind in PlanKind for relaxed in (False, True)}

    @classmethod
    def from_scenario(cls, scenario: Any, config: PlannerConfig | None = None) -> Planner:
        """A planner with an :class:`avsignal.config.Scenario`'s geometry and timing."""
        geo, tim, avs = scenario.geometry, scenario.timing, scenario.avs
        return cls(config or scenario.planner, geo.control_zone, geo.v_max, tim.block,
                   tim.delay_blocks * tim.block, tim.amber, green_margin=avs.green_margin,
                   end_margin=avs.end_margin,
                   regain_accel=avs.regain_accel if avs.price_regain else 0.0)

    # ---- public API ----------------------------------------------------------------

    def green(self, t_k: float, p0: float, v0: float, amber: bool, *,
              t_now: float | None = None) -> Plan:
        """P1: green announced at ``t_k`` for block k + d_a.

        (p0, v0) is the state at ``t_now`` (default ``t_k``); ``amber`` says whether that
        block starts with amber for the lane (then T_alert delays the window's start).
        """
        start = time.perf_counter()
        t0, p0, v0 = self._inputs(t_k, p0, v0, t_now)
        plan = self._green(t_k, t0, p0, v0, bool(amber))
        return replace(plan, solve_time=time.perf_counter() - start)

    def red(self, t_k: float, p0: float, v0: float, *, t_now: float | None = None) -> Plan:
        """P2: red announced at ``t_k`` for block k + d_a: stop at L_C - delta_a at
        t_stop = t_k + T_delay. (p0, v0) is the state at ``t_now`` (default ``t_k``)."""
        start = time.perf_counter()
        t0, p0, v0 = self._inputs(t_k, p0, v0, t_now)
        plan = self._red(t_k, t0, p0, v0)
        return replace(plan, solve_time=time.perf_counter() - start)

    def solve_fixed(self, kind: PlanKind, p0: float, v0: float, horizon: float, *,
                    t0: float = 0.0, target: float | None = None) -> Plan:
        """One QP at a fixed horizon (no window logic): P1 reaches ``target`` (default
        L_C) with free speed, P2 stops at ``target`` (default L_C - delta_a). Hard QP if
        feasible, else the relaxed QP (status RELAXED). For tests and analysis."""
        start = time.perf_counter()
        t0, p0, v0 = self._inputs(t0, p0, v0, None)
        if not (math.isfinite(horizon) and horizon > 0):
            raise ValueError(f"horizon={horizon!r}: must be a finite number > 0")
        if target is None:
            target = self.L_C if kind is PlanKind.P1 else self.L_C - self.config.stop_offset
        dist = float(target) - p0
        lo, hi = self._feasible(kind, dist, v0)
        sol = None
        if lo <= horizon <= hi:
            sol = self._qp[kind, False].solve(v0, dist, horizon)
        status = PlanStatus.OK
        if sol is None:
            sol = self._relaxed(kind, v0, dist, horizon)
            if sol is None:
                status = PlanStatus.SOLVER_FAILED
            elif max(sol.s_hi, sol.s_lo) > self.config.violation_tol:
                status = PlanStatus.RELAXED
        penalty = 0.0 if sol is None else self._speed_penalty(sol)
        plan = self._from_sol(kind, status, t0, p0, v0, dist, horizon, sol, "fixed horizon",
                              penalty=penalty)
        return replace(plan, solve_time=time.perf_counter() - start)

    # ---- internals -----------------------------------------------------------------

    def _inputs(self, t_k: float, p0: float, v0: float,
                t_now: float | None) -> tuple[float, float, float]:
        t0 = t_k if t_now is None else t_now
        vals = (float(t_k), float(t0), float(p0), float(v0))
        if not all(math.isfinite(x) for x in vals):
            raise ValueError(f"planner inputs must be finite: t_k={t_k!r}, t_now={t_now!r}, "
                             f"p0={p0!r}, v0={v0!r}")
        return vals[1], vals[2], max(0.0, vals[3])  # SUMO never reports a negative speed

    def _feasible(self, kind: PlanKind, dist: float, v0: float) -> tuple[float, float]:
        """[T_min, T_max]: horizons for which the hard QP is feasible (module docstring)."""
        n = self.config.n_intervals
        top = self.v_max * (n - 0.5 if kind is PlanKind.P1 else n - 1.0)
        if dist <= 0.0:
            return (0.0, math.inf) if v0 == 0.0 and dist == 0.0 else (math.inf, -math.inf)
        t_min = dist * n / (0.5 * v0 + top) * (1.0 + _FEAS_MARGIN)
        t_max = 2.0 * dist * n / v0 * (1.0 - _FEAS_MARGIN) if v0 > 0 else math.inf
        return t_min, t_max

    def _relaxed(self, kind: PlanKind, v0: float, dist: float, horizon: float,
                 dist_lo: float | None = None) -> _Sol | None:
        c = self.config
        return self._qp[kind, True].solve(v0, dist, horizon, c.k_vmax, c.k_vmin, dist_lo)

    def _speed_penalty(self, sol: _Sol) -> float:
        return self.config.k_vmax * sol.s_hi + self.config.k_vmin * sol.s_lo

    def _green(self, t_k: float, t0: float, p0: float, v0: float, amber: bool) -> Plan:
        c, kind = self.config, PlanKind.P1
        dist = self.L_C - p0
        if dist <= 0.0:
            return self._keep(kind, PlanStatus.PASSED, t0, p0, v0, "already past the stop line")
        lo, hi = self.window(t_k, t0, amber)
        if hi < c.min_horizon:
            return self._keep(kind, PlanStatus.PASSED, t0, p0, v0, "crossing window is over")
        lo = max(lo, c.min_horizon)
        t_min, t_max = self._feasible(kind, dist, v0)
        a, b = max(lo, t_min), min(hi, t_max)
        if a <= b:
            if self.reward == 0.0:
                horizon = min(max(dist / v0 if v0 > 0 else math.inf, a), b)
                note = "t_cross = clip(D/v0)"
            else:
                horizon, note = self._regain_horizon(dist, v0, a, b), "t_cross by regain"
            return self._solve_hard(kind, t0, p0, v0, dist, horizon, note)
        if hi < t_min:
            return self._late(kind, t0, p0, v0, dist, hi, t_min, c.k2_tcross)
        return self._early(t0, p0, v0, dist, lo)

    def window(self, t_k: float, t0: float, amber: bool) -> tuple[float, float]:
        """P1's crossing window [lo, hi] as horizons from ``t0`` [s], with the margins."""
        lo = t_k + self.T_delay + (self.T_alert if amber else 0.0) - t0
        hi = t_k + self.T_delay + self.T_RL - t0
        lo = lo + self.green_margin
        hi = max(hi - self.end_margin, min(lo, hi))  # margins never empty the window
        return min(lo, hi), hi

    def _regain_horizon(self, dist: float, v0: float, a: float, b: float) -> float:
        """The horizon in [a, b] minimising the unconstrained P1 cost with the regain term.

        For 1/2 int u^2 - r v(T) with p(T) = D, u is linear and u(T) = r (transversality):
        u(t) = c0 + c1 t, c1 = -3 (D - v0 T - r T^2 / 2) / T^3, c0 = r - c1 T. The cost
        (plus the constant r v_max) is scanned on a grid of the window and refined by
        golden section around the best point; the QP then enforces 0 <= v <= v_max at
        the horizon chosen (the choice itself ignores the bounds: a documented heuristic).
        """
        r, vmax = self.reward, self.v_max

        def cost(T):
            T = np.asarray(T, dtype=float)
            c1 = -3.0 * (dist - v0 * T - 0.5 * r * T**2) / T**3
            c0 = r - c1 * T
            vT = v0 + c0 * T + 0.5 * c1 * T**2
            energy = 0.5 * (c0**2 * T + c0 * c1 * T**2 + c1**2 * T**3 / 3.0)
            return energy + r * np.maximum(vmax - vT, 0.0) + 1e3 * np.maximum(vT - vmax, 0.0)

        if b - a < 1e-9:
            return a
        grid = np.linspace(a, b, 33)
        i = int(np.argmin(cost(grid)))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        x, _, _ = _golden(lambda T: (float(cost(T)), None), lo, hi, self.config.time_tol)
        return min(max(x, a), b)

    def _red(self, t_k: float, t0: float, p0: float, v0: float) -> Plan:
        c, kind = self.config, PlanKind.P2
        to_line = self.L_C - p0
        if to_line <= 0.0:
            return self._keep(kind, PlanStatus.PASSED, t0, p0, v0, "already past the stop line")
        horizon = t_k + self.T_delay - t0
        if horizon < c.min_horizon:
            return self._keep(kind, PlanStatus.PASSED, t0, p0, v0, "stop time is over")
        dist = to_line - c.stop_offset
        t_min, t_max = self._feasible(kind, dist, v0)
        if dist >= 0.0 and horizon <= t_max:
            if horizon < t_min:
                return self._late(kind, t0, p0, v0, dist, horizon, t_min, c.k_tstop)
            return self._solve_hard(kind, t0, p0, v0, dist, horizon, "stop at L_C - delta_a")
        # Closer than delta_a, or too fast to stop there: stop anywhere before the line.
        _, t_max = self._feasible(kind, to_line, v0)
        if horizon > t_max:
            plan = self._keep(kind, PlanStatus.PROCEED, t0, p0, v0,
                              "cannot stop before the line: keeps its speed")
            return replace(plan, t_cross=t0 + to_line / v0)
        plan = self._solve_hard(kind, t0, p0, v0, to_line, horizon,
                                "stops in [p0, L_C], where it costs least", dist_lo=0.0)
        return plan if plan.status is not PlanStatus.OK else replace(
            plan, status=PlanStatus.STOP_AT_LINE)

    def _solve_hard(self, kind: PlanKind, t0: float, p0: float, v0: float, dist: float,
                    horizon: float, note: str, dist_lo: float | None = None) -> Plan:
        sol = self._qp[kind, False].solve(v0, dist, horizon, dist_lo=dist_lo,
                                          reward=self.reward)
        status = PlanStatus.OK
        if sol is None:  # should not happen: feasibility was checked; try the relaxed QP
            sol = self._relaxed(kind, v0, dist, horizon, dist_lo)
            status = PlanStatus.RELAXED
            note = "hard QP failed, relaxed QP used"
            if sol is not None and max(sol.s_hi, sol.s_lo) <= self.config.violation_tol:
                status = PlanStatus.OK
        if sol is None:
            return self._from_sol(kind, PlanStatus.SOLVER_FAILED, t0, p0, v0, dist, horizon,
                                  None, "QP solver failed: closed-form plan")
        return self._from_sol(kind, status, t0, p0, v0, dist, horizon, sol, note,
                              penalty=self._speed_penalty(sol))

    def _late(self, kind: PlanKind, t0: float, p0: float, v0: float, dist: float,
              t_end: float, t_min: float, k_late: float) -> Plan:
        """Window end ``t_end`` < T_min: minimise J(T) + k_late (T - t_end), see the module
        docstring."""
        c, qp = self.config, self._qp[kind, False]

        def f(horizon: float) -> tuple[float, _Sol | None]:
            sol = qp.solve(v0, dist, horizon)
            if sol is None:
                return math.inf, None
            return sol.energy + k_late * (horizon - t_end), sol

        horizon, value, sol = _golden(f, t_min, t_min + self.T_RL, c.time_tol)
        relaxed = self._relaxed(kind, v0, dist, t_end)
        if relaxed is not None:
            value_r = relaxed.energy + self._speed_penalty(relaxed)
            if value_r < value:
                ok = max(relaxed.s_hi, relaxed.s_lo) <= c.violation_tol
                status = PlanStatus.OK if ok else PlanStatus.RELAXED
                return self._from_sol(kind, status, t0, p0, v0, dist, t_end, relaxed,
                                      "relaxed QP at the window end beats a late crossing",
                                      penalty=value_r - relaxed.energy)
        if sol is None:
            return self._solve_hard(kind, t0, p0, v0, dist, t_min, "late (search failed)")
        return self._from_sol(kind, PlanStatus.LATE, t0, p0, v0, dist, horizon, sol,
                              f"out of reach within v_max: {horizon - t_end:.2f} s late",
                              penalty=k_late * (horizon - t_end))

    def _early(self, t0: float, p0: float, v0: float, dist: float, t_lo: float) -> Plan:
        """P1, T_lo > T_max: the AV cannot stay behind the line until the window opens."""
        c, kind = self.config, PlanKind.P1
        t_now = dist / v0  # v0 > 0 here: T_max is finite
        keep = self._keep(kind, PlanStatus.EARLY, t0, p0, v0,
                          "cannot stop before the line: crosses now at its speed",
                          horizon=t_now)
        excess = max(0.0, v0 - self.v_max)
        candidates = [(c.k1_tcross * (t_lo - t_now) + c.k_vmax * excess,
                       replace(keep, t_cross=t0 + t_now, v_after=self.v_max,
                               penalty=c.k1_tcross * (t_lo - t_now) + c.k_vmax * excess))]
        relaxed = self._relaxed(kind, v0, dist, t_lo)
        if relaxed is not None:
            pen = self._speed_penalty(relaxed)
            ok = max(relaxed.s_hi, relaxed.s_lo) <= c.violation_tol
            candidates.append((relaxed.energy + pen, self._from_sol(
                kind, PlanStatus.OK if ok else PlanStatus.RELAXED, t0, p0, v0, dist, t_lo,
                relaxed, "relaxed QP at the window start", penalty=pen)))
        return min(candidates, key=lambda vp: vp[0])[1]

    def _keep(self, kind: PlanKind, status: PlanStatus, t0: float, p0: float, v0: float,
              message: str, horizon: float | None = None) -> Plan:
        """Constant speed on one interval; ``v_after`` = v0."""
        if horizon is None:
            horizon = self.T_RL
        horizon = max(horizon, 1e-9)
        times = np.array([t0, t0 + horizon])
        return Plan(kind, status, t0, _frozen(times), _frozen([p0, p0 + v0 * horizon]),
                    _frozen([v0, v0]), _frozen([0.0]), None, None, 0.0, 0.0, v0, 0.0, message)

    def from_speeds(self, kind: PlanKind, status: PlanStatus, t0: float, p0: float,
                    horizon: float, v: np.ndarray, energy: float, message: str,
                    penalty: float = 0.0) -> Plan:
        """A plan from node speeds v_0..v_N on N equal intervals of ``horizon`` (another
        problem's solution, :mod:`avsignal.avs.follow`)."""
        sol = _Sol(np.asarray(v, dtype=float), float(energy), 0.0, 0.0)
        return self._from_sol(kind, status, t0, p0, float(v[0]), math.nan, horizon, sol,
                              message, penalty)

    def _from_sol(self, kind: PlanKind, status: PlanStatus, t0: float, p0: float, v0: float,
                  dist: float, horizon: float, sol: _Sol | None, message: str,
                  penalty: float = 0.0) -> Plan:
        n = self.config.n_intervals
        h = horizon / n
        times = t0 + h * np.arange(n + 1)
        if sol is None:  # closed-form fallback, sampled at the nodes
            ref = closed_form(p0, v0, p0 + dist, None if kind is PlanKind.P1 else 0.0, horizon)
            v = np.asarray(ref.speed_at(times - t0))
        else:
            v = sol.v
        u = np.diff(v) / h
        p = p0 + np.concatenate([[0.0], np.cumsum(0.5 * h * (v[:-1] + v[1:]))])
        cost = float(np.sum(u**2) * h / 2.0)
        t_end = float(times[-1])
        if kind is PlanKind.P1:
            t_cross, t_stop, v_after = t_end, None, self.v_max
        else:
            t_cross, t_stop, v_after = None, t_end, 0.0
        return Plan(kind, status, t0, _frozen(times), _frozen(p), _frozen(v), _frozen(u),
                    t_cross, t_stop, cost, float(penalty), v_after, 0.0, message)
