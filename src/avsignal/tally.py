"""Per-vehicle measurements accumulated step by step, as arrays over the scheduled arrivals.

Pure (numpy, no SUMO): the loop hands in each step's :class:`~avsignal.frame.Frame`.
- u^2: sum over steps of a^2 T_S with a SUMO's realised acceleration, over the whole trip
  and over the control zone only (from insertion to the step that crosses the stop line:
  the domain of the paper's P1 / P2, and of its Table I).
- Braking: steps harder than the comfortable decel b, steps at emergencyDecel (what SUMO
  warns about) and their runs ("events").
- Box entry and exit times, and whether the light was red at entry.
- Plausibility per vtype: peak deceleration, vehicle-steps beyond emergencyDecel, the
  smallest bumper gap to a leader (a physical car cannot brake beyond ~10 m/s^2).
"""

from __future__ import annotations

import math

import numpy as np

from avsignal.frame import CZ, EZ, Frame

VTYPES = ("av", "hdv")


class Tally:
    """Arrays indexed like the loop's scheduled arrivals (``index``: vehicle -> row)."""

    def __init__(self, vehicles: list[str], vtypes: list[str], dt: float, decel: float,
                 emergency_decel: float) -> None:
        n = len(vehicles)
        self.index = {v: i for i, v in enumerate(vehicles)}
        self.vtype = np.array([VTYPES.index(t) for t in vtypes], dtype=np.int64)
        self.dt = dt
        self.decel = decel + 1e-6
        self.emergency = emergency_decel - 1e-3  # SUMO's severity-1 threshold
        self.beyond = emergency_decel + 1e-6
        self.u2 = np.zeros(n)
        self.u2_cz = np.zeros(n)
        self.hard_steps = np.zeros(n, dtype=np.int64)
        self.emergency_steps = np.zeros(n, dtype=np.int64)
        self.emergency_events = np.zeros(n, dtype=np.int64)
        self._last_emergency = np.full(n, -2, dtype=np.int64)
        self.box_enter = np.full(n, math.nan)
        self.box_exit = np.full(n, math.nan)
        self.entered_on_red = np.zeros(n, dtype=bool)
        self._zone = np.full(n, -1, dtype=np.int64)  # zone after the last step (-1: not yet)
        self.min_accel = np.zeros(n)  # [m/s^2] most negative realised acceleration
        self.beyond_steps = np.zeros(n, dtype=np.int64)  # steps braking beyond emergencyDecel
        self.min_gap = np.full(n, math.inf)  # [m] smallest bumper gap to the vehicle ahead
        self._ids: list[str] = []
        self._rows = np.empty(0, dtype=np.int64)

    def rows(self, ids: list[str]) -> np.ndarray:
        """The rows of ``ids`` (reused while the running set and its order are unchanged)."""
        if ids != self._ids:
            index = self.index
            self._ids, self._rows = ids, np.fromiter((index[v] for v in ids), np.int64, len(ids))
        return self._rows

    def step(self, step: int, now: float, frame: Frame, rows: np.ndarray,
             red: np.ndarray) -> np.ndarray:
        """Account the step labelled ``now`` [s] (integer ``step``); ``red[arm]``: the light
        is red for that arm. Returns the rows that left the box in this step."""
        if len(frame) == 0:
            return rows
        a = frame.accel
        a2dt = a * a * self.dt
        before = self._zone[rows]
        self.u2[rows] += a2dt
        in_cz = (before == CZ) | (before == -1)
        self.u2_cz[rows[in_cz]] += a2dt[in_cz]
        hard = a < -self.decel
        if hard.any():
            self.hard_steps[rows[hard]] += 1
            em = rows[a <= -self.emergency]
            self.emergency_steps[em] += 1
            self.emergency_events[em[self._last_emergency[em] != step - 1]] += 1
            self._last_emergency[em] = step
            self.beyond_steps[rows[a < -self.beyond]] += 1
        self.min_accel[rows] = np.minimum(self.min_accel[rows], a)
        self.min_gap[rows] = np.minimum(self.min_gap[rows], frame.gap)
        zone = frame.zone
        entered = (zone != CZ) & ((before == CZ) | (before == -1))
        if entered.any():
            r = rows[entered]
            self.box_enter[r] = now
            self.entered_on_red[r] = red[frame.arm[entered]]
        left = rows[(zone == EZ) & (before != EZ)]
        self.box_exit[left] = now
        self._zone[rows] = zone
        return left

    def summary(self) -> dict:
        """The plausibility counters, per vtype."""
        out = {}
        for k, t in enumerate(VTYPES):
            mine = self.vtype == k
            gap = float(self.min_gap[mine].min()) if mine.any() else math.inf
            out[t] = {"peak_decel": float(-self.min_accel[mine].min()) if mine.any() else 0.0,
                      "steps_beyond_emergency_decel": int(self.beyond_steps[mine].sum()),
                      "min_gap": gap if math.isfinite(gap) else None}
        return out

