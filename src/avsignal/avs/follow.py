"""P1 / P2 behind a predicted vehicle: the planning of ``avs.planning = "all"``.

Pure numpy + CasADi (no SUMO). The paper lets only a leading AV plan; in a queue almost none
leads. Here every AV plans from the announced plan *and* the predicted trajectory of the
vehicle ahead of it (:mod:`avsignal.avs.predict`: that vehicle's own plan when it is a planned
AV, else a queue-discharge prediction). The paper's problems gain one constraint per node
of the grid (the same N intervals, node speeds as variables, :mod:`avsignal.avs.planner`):

    p(t_j) <= R(t_j - g) - s_st,    j = 1 .. N,

with R the predicted rear bumper of the vehicle ahead, g the time gap and s_st the gap at
rest (``avs.follow_time_gap``, ``avs.follow_standstill``): Newell's car following as a
bound, the AV no further than where the vehicle ahead was g seconds before. Following at a
common speed v it keeps s_st + g v; behind a vehicle at rest, s_st, so it can come to rest
(a bound s_st + g v(t_j) on the AV's own speed could not be met by any stop in finite
time). p(t_j) is a sum of node speeds (trapezoids), so each row is linear and the problem
stays a QP, built once per kind with ``casadi.conic`` and re-solved with the bounds as data.
One slack s >= 0, the largest violation in metres, relaxes all rows at K_FOLLOW per metre:
an exact penalty, zero whenever some plan keeps the gap; a plan with s > 0 is ``CROWDED``
and SUMO's safe speed (in the paper's world, the paper's IDM) protects the AV.

Choices (the paper has no vehicle ahead; each measured on 50 % AVs at tau = 1.5 s, fixed
time, against the alternatives named):

* The AV plans against the whole announced light (every green of the committed blocks, with
  the planner's margins), not only block k + d_a: an AV re-planning at every block start
  must see the green it is in. It crosses in the first green it can use behind the vehicle
  ahead (P1), but never in a later green than the world's driver would in its place
  (``t_flow``, its own Newell prediction, driving off at ``accel``): crawling towards a
  later green held the vehicles behind it (all-vehicle waiting 2-5x).
* P1's horizon is clip(min(D / v0, t_flow), window), no earlier than the vehicle ahead
  leaves room at the line (``Ahead.clear_time``), the earliest that keeps the gap (by
  bisection) if that one does not; the AV crosses at no less than 0.8 of the world's
  driver's speed there (the paper's free end, u(t_cross) = 0, crosses slowly from a queue
  and cost green time).
* No green can be used (P2, or a queue that does not clear in time): stop
  ``stop_offset`` before the line (``avs.follow_stop_offset`` = 1 m, where the world's
  drivers stop; the paper's delta_a = 12 m left the head of every queue empty), or behind
  where the vehicle ahead comes to rest, at rest when the line closes (the paper's t_stop)
  or, if the gap needs it, at the earliest later time that keeps it (arriving later, at
  rest when the announced plan ends, made queues longer and doubled the waiting; the
  slower approach also burnt more fuel than a stop).
* The world's driver would cross in the green open now but no plan keeps the gap there
  (status ``WORLD``): the AV drives as the world's driver does until it plans again
  (:class:`avsignal.avs.queue_fleet.QueueFleet` stops it gently before a closure). With the
  line closed it plans the stop instead: handed to SUMO's IDM near a closed line it braked
  at up to 9 m/s^2.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from avsignal.avs.planner import _QUIET_OPTIONS, Plan, PlanKind, Planner, PlanStatus, _quiet_stdout
from avsignal.avs.predict import Light

K_FOLLOW = 1e3  # [m^2/s^3 per m] price of the slack: far above any energy a metre buys
_SLACK_REG = 1e-6  # [-] daqp needs a definite Hessian
_BISECT_TOL = 0.25  # [s] the latest crossing that keeps the gap, to within this
_CROWDED_TOL = 0.05  # [m] slack above which a plan counts as CROWDED
_BRAKE = 2.0  # [m/s^2] braking of an AV already at its stop point (comfortable: < decel)


@dataclass(frozen=True)
class Ahead:
    """The vehicle ahead, predicted: its rear bumper [m] at ``times`` [s] (absolute), and
    its speed now [m/s] (its past, before the grid, at that speed). Beyond the grid it is
    taken to stand at its last position (conservative)."""

    times: np.ndarray
    rear: np.ndarray
    speed: float = 0.0

    def at(self, t) -> np.ndarray:
        """[m] its rear bumper at ``t``."""
        t = np.asarray(t, dtype=float)
        return np.where(t < self.times[0], self.rear[0] + self.speed * (t - self.times[0]),
                        np.interp(t, self.times, self.rear))

    def bound(self, t, gap: float, standstill: float) -> np.ndarray:
        """[m] the furthest a follower may be at ``t``: Newell's bound (module docstring)."""
        return self.at(np.asarray(t, dtype=float) - gap) - standstill

    def clear_time(self, line: float, gap: float, standstill: float) -> float:
        """[s] the first time a follower may be at ``line`` (inf if not on the grid)."""
        ok = self.bound(self.times + gap, gap, standstill) >= line
        k = int(np.argmax(ok))
        return float(self.times[k] + gap) if ok[k] else math.inf


class _FollowQP:
    """min 1/2 sum (v_j+1 - v_j)^2 + K s over node speeds and the slack s, with the target
    row (P1: p_N = D; P2: v_N = 0, p_N = D) and one follow row per node. Scaled by h (as in
    :mod:`avsignal.avs.planner`) with the slack in units of h metres, every coefficient is
    constant: the instance (v0, D, the bounds) is data."""

    def __init__(self, kind: PlanKind, n: int, v_max: float, solver: str):
        self.kind, self.n, self.v_max = kind, n, v_max
        m = n if kind is PlanKind.P1 else n - 1  # free node speeds v_1..v_m
        self.m = m
        diag = np.full(m, 2.0)
        if kind is PlanKind.P1:
            diag[-1] = 1.0
        hess = np.zeros((m + 1, m + 1))
        hess[:m, :m] = np.diag(diag) - np.eye(m, k=1) - np.eye(m, k=-1)
        hess[m, m] = _SLACK_REG
        # rows: the target, then follow rows k = 1..n; columns v_1..v_m, s / h
        amat = np.zeros((n + 1, m + 1))
        amat[0, :m] = 1.0
        if kind is PlanKind.P1:
            amat[0, m - 1] = 0.5
        for k in range(1, n + 1):  # (p_k - p0) / h - v0 / 2 = sum_{j<k} v_j + v_k / 2
            amat[k, :min(k - 1, m)] = 1.0
            if k <= m:
                amat[k, k - 1] = 0.5
        amat[1:, m] = -1.0
        self._h, self._a = ca.DM(hess), ca.DM(amat)
        opts = dict(_QUIET_OPTIONS[solver], error_on_fail=False)
        quiet = _quiet_stdout() if solver == "qpoases" else contextlib.nullcontext()
        with quiet:
            self._solver = ca.conic(f"follow_{kind.value}", solver,
                                    {"h": self._h.sparsity(), "a": self._a.sparsity()}, opts)
        self._lbx = ca.DM(np.r_[np.zeros(m), 0.0])
        self._ubx = ca.DM(np.r_[np.full(m, v_max), np.inf])
        self._g = ca.DM.zeros(m + 1, 1)
        self._lba = ca.DM(np.r_[0.0, np.full(n, -np.inf)])
        self._uba = ca.DM.zeros(n + 1, 1)

    def solve(self, v0: float, dist: float, horizon: float, room: np.ndarray,
              v_end: float = 0.0) -> tuple[np.ndarray, float] | None:
        """Node speeds v_0..v_N and the slack [m]; ``room[k-1]`` [m] bounds p_k - p0
        (k = 1..N); P1 crosses at ``v_end`` [m/s] or faster. None when the solver does not
        report success."""
        n, m = self.n, self.m
        if self.kind is PlanKind.P1:
            self._lbx[m - 1] = min(v_end, self.v_max)
        h = horizon / n
        g, lba, uba = self._g, self._lba, self._uba
        g[0] = -v0
        g[m] = h * h * K_FOLLOW  # K s in the objective scaled by h, with s = h * x[m]
        rhs = dist / h - 0.5 * v0
        lba[0] = uba[0] = rhs
        uba[1:] = ca.DM(room / h - 0.5 * v0)
        try:
            out = self._solver(h=self._h, a=self._a, g=g, lba=lba, uba=uba, lbx=self._lbx,
                               ubx=self._ubx)
        except RuntimeError:
            return None
        if not self._solver.stats()["success"]:
            return None
        x = out["x"].nonzeros()
        tail = (0.0,) if self.kind is PlanKind.P2 else ()
        v = np.array([v0, *x[:m], *tail])
        if not np.all(np.isfinite(v)):
            return None
        return v, max(0.0, h * x[m])


def _earliest(solve: Callable[[float], Plan], lo: float, hi: float) -> Plan:
    """The plan of the shortest horizon in [lo, hi] that keeps the gap (to _BISECT_TOL, by
    bisection: a longer horizon only gives the vehicle ahead more time), else hi's."""
    plan = solve(lo)
    if plan.status is not PlanStatus.CROWDED or hi <= lo:
        return plan
    best = solve(hi)
    if best.status is PlanStatus.CROWDED:
        return best
    while hi - lo > _BISECT_TOL:
        mid = 0.5 * (lo + hi)
        trial = solve(mid)
        if trial.status is PlanStatus.CROWDED:
            lo = mid
        else:
            hi, best = mid, trial
    return best


class FollowPlanner:
    """P1 / P2 behind a predicted vehicle (module docstring), on a :class:`Planner`'s
    geometry, timing, margins and grid. ``ahead`` None: no vehicle ahead."""

    def __init__(self, planner: Planner, time_gap: float, standstill: float,
                 stop_offset: float | None = None):
        self.planner, self.gap, self.standstill = planner, float(time_gap), float(standstill)
        # [m] where a stop before the line ends (the paper's delta_a unless given)
        self.stop_offset = (planner.config.stop_offset if stop_offset is None
                            else float(stop_offset))
        c = planner.config
        self._qp = {kind: _FollowQP(kind, c.n_intervals, planner.v_max, c.solver.value)
                    for kind in PlanKind}

    def plan(self, t0: float, p0: float, v0: float, light: Light, ahead: Ahead | None,
             t_flow: float, v_flow: float = 0.0) -> Plan:
        """The AV at (p0, v0) at ``t0`` [s]: cross in the first green of the announced
        ``light`` it can use behind ``ahead`` (P1), else stop before the line (P2).
        ``t_flow`` [s] (absolute) and ``v_flow`` [m/s]: when and how fast the world's
        driver would cross in its place."""
        start = time.perf_counter()
        t0, p0, v0 = float(t0), float(p0), max(0.0, float(v0))
        pl = self.planner
        dist = pl.L_C - p0
        if dist <= 0.0:
            plan = pl.green(t0, p0, v0, False, t_now=t0)  # PASSED: keeps its speed
        else:
            plan = crowded = None
            windows = self._windows(t0, light)
            # the world's driver crosses in the green that is open now (or its amber): then
            # the AV does; with the line closed now it plans a stop instead (handed to SUMO's
            # IDM near a closed line, it brakes at up to 9 m/s^2)
            open_now = not any(a <= t0 < b for a, b in light.blocked())
            first = (open_now and bool(windows)
                     and t_flow - t0 <= windows[0][1] + pl.end_margin + pl.T_alert)
            for n, (lo, hi) in enumerate(windows):
                if n and lo > t_flow - t0:  # never a later green than the world's driver's
                    break
                plan = self._cross(t0, p0, v0, dist, lo, hi, ahead, float(t_flow),
                                   float(v_flow))
                if plan is not None and plan.status is not PlanStatus.CROWDED:
                    break
                crowded, plan = crowded or plan, None
            if plan is None and first:
                # the world's driver would cross in this green, but no plan keeps the gap:
                # the AV drives as the world's driver does (its IDM) rather than stopping
                # the vehicles behind (measured: a plan bounded by the world's trajectory
                # instead doubled the all-vehicle waiting); the fleet takes it back before a
                # light it would have to stop for
                plan = replace(crowded or pl.green(t0, p0, v0, False, t_now=t0),
                               status=PlanStatus.WORLD,
                               message="no plan keeps the gap: drives as the world's driver")
            elif plan is None:
                plan = self._halt(t0, p0, v0, light, ahead)
        return replace(plan, solve_time=time.perf_counter() - start)

    # ---- internals -----------------------------------------------------------------
    def _windows(self, t0: float, light: Light) -> list[tuple[float, float]]:
        """The greens after ``t0`` as horizons [lo, hi] from t0, with the planner's
        margins (a green already open starts now)."""
        pl, out, cur = self.planner, [], t0
        for start, end in sorted(light.blocked()):
            if end <= cur:
                continue
            if start > cur:
                lo = (cur - t0) + (pl.green_margin if cur > t0 else 0.0)
                hi = start - t0 - pl.end_margin
                if hi >= max(lo, pl.config.min_horizon):
                    out.append((max(lo, pl.config.min_horizon), hi))
            cur = max(cur, end)
            if not math.isfinite(cur):
                break
        return out

    def _cross(self, t0: float, p0: float, v0: float, dist: float, lo: float, hi: float,
               ahead: Ahead | None, t_flow: float, v_flow: float) -> Plan | None:
        """P1 in the window [lo, hi] (horizons), behind ``ahead`` (CROWDED if no plan there
        keeps the gap); None if no horizon in the window is admissible."""
        t_min, t_max = self.planner._feasible(PlanKind.P1, dist, v0)
        if ahead is not None:
            lo = max(lo, ahead.clear_time(self.planner.L_C, self.gap, self.standstill) - t0)
        a, b = max(lo, t_min), min(hi, t_max)
        if a > b:
            return None
        cruise = dist / v0 if v0 > 0 else math.inf
        horizon = min(max(min(cruise, t_flow - t0), a), b)
        # not slower at the line than the world's driver: a slow crossing holds up the
        # vehicles behind (the paper's P1 leaves the speed free: u(t_cross) = 0)
        v_end = 0.8 * min(v_flow, v0 + 2.0 * dist / b) if b > 0 else 0.0
        return _earliest(lambda T: self._solve(PlanKind.P1, t0, p0, v0, dist, T, ahead,
                                               "cross", v_end), horizon, b)

    def _halt(self, t0: float, p0: float, v0: float, light: Light,
              ahead: Ahead | None) -> Plan:
        """No green can be used: stop ``stop_offset`` before the line, or behind where the
        vehicle ahead comes to rest. At rest when the line closes (the paper's t_stop) if
        it is open now, else when it opens again (or the plan's horizon ends); later if
        the gap needs it (the earliest stop that keeps it, within the prediction)."""
        pl = self.planner
        line_stop = pl.L_C - self.stop_offset
        closed = [(a, b) for a, b in sorted(light.blocked()) if b > t0]
        start, end = closed[0]
        t_stop = start if start > t0 else (end if math.isfinite(end) else light.horizon)
        horizon = max(t_stop - t0, pl.config.min_horizon)
        if ahead is None:
            return self._stop(t0, p0, v0, line_stop, horizon, None, "stop")

        # behind where the vehicle ahead comes to rest (the end of its prediction), at the
        # earliest time the gap allows: it moves up with the queue, never waits short of it
        # (measured: at rest when the announced plan ends, the slowest approach, the queue
        # grew longer and the all-vehicle waiting doubled)
        stop = min(line_stop, float(ahead.bound(ahead.times[-1] + self.gap, self.gap,
                                                self.standstill)))
        # not before the bound reaches the stop point (then the stop itself is feasible)
        reach = ahead.bound(ahead.times + self.gap, self.gap, self.standstill) >= stop - 0.5
        if reach.any():
            horizon = max(horizon, float(ahead.times[int(np.argmax(reach))] + self.gap) - t0)
        latest = max(horizon, ahead.times[-1] - t0)
        return _earliest(lambda T: self._stop(t0, p0, v0, stop, T, ahead,
                                              "stop behind the vehicle ahead"),
                         horizon, latest)

    def _stop(self, t0: float, p0: float, v0: float, stop: float, horizon: float,
              ahead: Ahead | None, note: str) -> Plan:
        """P2 to ``stop`` [m] at t0 + horizon, keeping the gap: later if it cannot get
        there by then within v_max (as soon as it can), sooner at a constant deceleration
        if it is too close or too fast to stretch the stop over the horizon; already at or
        past the point: braking at _BRAKE (CROWDED; the world's safe speed protects)."""
        dist = stop - p0
        if dist <= 0.0:
            if v0 <= 0.0:
                return self._solve(PlanKind.P2, t0, p0, 0.0, 0.0, horizon, None, note)
            brake = v0 / _BRAKE
            return self._solve(PlanKind.P2, t0, p0, v0, 0.5 * v0 * brake, brake, ahead, note)
        t_min, t_max = self.planner._feasible(PlanKind.P2, dist, v0)
        if horizon > t_max:
            horizon = 2.0 * dist / v0  # constant deceleration v0^2 / (2 dist) to the point
        horizon = max(horizon, t_min)
        return self._solve(PlanKind.P2, t0, p0, v0, dist, horizon, ahead, note)

    def _solve(self, kind: PlanKind, t0: float, p0: float, v0: float, dist: float,
               horizon: float, ahead: Ahead | None, note: str, v_end: float = 0.0, *,
               gap: float | None = None, standstill: float | None = None) -> Plan:
        pl, n = self.planner, self.planner.config.n_intervals
        times = t0 + horizon / n * np.arange(1, n + 1)
        if ahead is None:
            room = np.full(n, 1e9)
        else:
            room = ahead.bound(times, self.gap if gap is None else gap,
                               self.standstill if standstill is None else standstill) - p0
        sol = self._qp[kind].solve(v0, dist, horizon, room, v_end)
        if sol is None:  # the paper's QP at the same horizon, without the gap rows
            return replace(pl.solve_fixed(kind, p0, v0, horizon, t0=t0, target=p0 + dist),
                           status=PlanStatus.SOLVER_FAILED,
                           message=f"{note}: follow QP failed, solved without the gap")
        v, slack = sol
        status = PlanStatus.CROWDED if slack > _CROWDED_TOL else PlanStatus.OK
        energy = float(np.sum(np.diff(v) ** 2) / (2.0 * horizon / n))
        return pl.from_speeds(kind, status, t0, p0, horizon, v, energy,
                              f"{note}: slack {slack:.2f} m", penalty=K_FOLLOW * slack)
