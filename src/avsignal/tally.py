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
        self.peak_decel = np.zeros(len(VTYPES))  # [m/s^2]
        self.beyond_emergency_steps = np.zeros(len(VTYPES), dtype=np.int64)
        self.min_gap = np.full(len(VTYPES), math.inf)  # [m]

    def rows(self, ids: list[str]) -> np.ndarray:
        index = self.index
        return np.fromiter((index[v] for v in ids), np.int64, len(ids))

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
        vt = self.vtype[rows]
        for k in range(len(VTYPES)):
            mine = vt == k
            if mine.any():
                self.peak_decel[k] = max(self.peak_decel[k], float(-a[mine].min()))
                self.beyond_emergency_steps[k] += int((a[mine] < -self.beyond).sum())
                self.min_gap[k] = min(self.min_gap[k], float(frame.gap[mine].min()))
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
        return {t: {"peak_decel": float(self.peak_decel[k]),
                    "steps_beyond_emergency_decel": int(self.beyond_emergency_steps[k]),
                    "min_gap": (float(self.min_gap[k]) if math.isfinite(self.min_gap[k])
                                else None)}
                for k, t in enumerate(VTYPES)}

