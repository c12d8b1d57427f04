"""Per-vehicle measurements accumulated step by step, as arrays over the scheduled arrivals.

Pure (numpy, no SUMO): the loop hands in each step's :class:`~avsignal.world.frame.Frame`.
- u^2: sum over steps of a^2 T_S with a SUMO's realised acceleration, over the whole trip
  and over the control zone only (from insertion to the step that crosses the stop line:
  the domain of the paper's P1 / P2, and of its Table I).
- Braking: steps harder than the comfortable decel b, steps at emergencyDecel (what SUMO
  warns about) and their runs ("events").
- Box entry and exit times, and whether the light was red at entry.
- Stops: how often the speed fell below 0.1 m/s (SUMO's halting speed) from above, over
  the trip so far; every vehicle enters at its departSpeed, so its first halt counts.
- The leader at insertion: the row of the vehicle ahead on the same arm in the step a
  vehicle first appears (-1: none), to split the HDVs by who they followed in.
- Fuel and CO2 past the stop line, from which metrics.py takes the control zone's share of
  the emissions device's trip totals (SUMO 1.28 gives no way to read the device's running
  totals at the line): SUMO's emission rates of each step (the HBEFA model the device sums,
  read by the loop) times T_S, for the vehicles past the line, from the step after the one
  that crosses it. Reading there costs a quarter of reading in the CZ (1 h of 50av, fixed:
  0.55 M vehicle-steps past the line against 2.3 M in the CZ; ~0.5 s a simulated hour).
- Plausibility per vtype: peak deceleration, vehicle-steps beyond emergencyDecel, the
  smallest bumper gap to a leader (a physical car cannot brake beyond ~10 m/s^2). The peak
  and the smallest gap are kept per vtype, not per vehicle: a step's records are looked
  for only when its harshest braking or its smallest gap beats one.
"""

from __future__ import annotations

import math
from itertools import compress

import numpy as np

from avsignal.world.frame import BOX, CZ, EZ, Frame

VTYPES = ("av", "hdv")
HALT = 0.1  # [m/s] SUMO's halting speed: below it a vehicle stands (halting_j, stops)
# [m/s] a halt counts as a new stop only once the vehicle has driven faster than this since
# the last one: SUMO's IDM creeps the last metre to a red line in pulses of ~0.13 m/s, each
# of which SUMO's own waitingCount counts as a halt (11-14 "stops" at one red light)
RESTART = 1.0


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
        self.beyond_steps = np.zeros(n, dtype=np.int64)  # steps braking beyond emergencyDecel
        self.stops = np.zeros(n, dtype=np.int64)  # halts: below HALT, after RESTART
        self._armed = np.ones(n, dtype=bool)  # the next halt counts (see RESTART)
        self.leader = np.full(n, -1, dtype=np.int64)  # row ahead on the arm at insertion
        # [mg] SUMO's fuel and CO2 past the stop line, and [mg/s] their last rates
        self.fuel_past = np.zeros(n)
        self.co2_past = np.zeros(n)
        self._rates = np.zeros((2, n))
        # the rows past the line in the last step, and the frame's ids with the mask that
        # picks their vehicles (see past_line; the list is made when first asked for)
        self._past: list = [np.empty(0, dtype=np.int64), [], None, []]
        # per vtype (of the vehicles scheduled): the most negative realised acceleration
        # [m/s^2] (0 at most) and the smallest bumper gap to the vehicle ahead [m]
        self.min_accel = [0.0] * len(VTYPES)
        self.min_gap = [math.inf] * len(VTYPES)
        self._vtypes = sorted({int(k) for k in self.vtype})
        # the mildest record of the vtypes scheduled, of each: only a step whose harshest
        # braking (smallest gap) is below it can set a record
        self._bars = [0.0, math.inf]
        self._ids: list[str] = []
        self._rows = np.empty(0, dtype=np.int64)
        # the rows and zones of the last step, and while they stay the same objects (nobody
        # changed zones) the rows still in the CZ, and those past the line
        self._last: tuple = (None, None)
        self._in_cz: tuple | None = None

    def rows(self, ids: list[str]) -> np.ndarray:
        """The rows of ``ids`` (reused while the running set and its order are unchanged)."""
        if ids is not self._ids and ids != self._ids:
            index = self.index
            self._ids, self._rows = ids, np.fromiter((index[v] for v in ids), np.int64, len(ids))
        return self._rows

    def step(self, step: int, now: float, frame: Frame, rows: np.ndarray,
             red: np.ndarray) -> np.ndarray:
        """Account the step labelled ``now`` [s] (integer ``step``); ``red[arm]``: the light
        is red for that arm. Returns the rows that left the box in this step.

        Given the very ``rows`` and ``frame.zone`` objects of the last step (the same
        vehicles on the same lanes, see :class:`~avsignal.world.frame.Frames`), nobody has changed
        zones since: no zone is read back and no entry or exit is looked for."""
        if len(frame) == 0:
            self._past = [rows, [], None, []]
            return rows
        a = frame.accel
        a2dt = a * a * self.dt
        lowest = np.minimum.reduce(a)
        zone = frame.zone
        same = rows is self._last[0] and zone is self._last[1]
        if same:
            if self._in_cz is None:
                in_cz = zone == CZ
                past = ~in_cz
                self._in_cz = (in_cz, rows[in_cz], [rows[past], frame.ids, past, None])
            in_cz, cz_rows, self._past = self._in_cz
        else:
            before = self._zone[rows]
            new = before == -1
            in_cz = (before == CZ) | new
            cz_rows = rows[in_cz]
            past = (before == BOX) | (before == EZ)
            self._past = [rows[past], frame.ids, past, None]
            if new.any():
                self._leaders(frame, rows, new)
        speed = frame.speed
        halted = speed < HALT
        armed = self._armed[rows]
        stopped = halted & armed
        self._armed[rows] = (armed & ~halted) | (speed > RESTART)
        if stopped.any():
            self.stops[rows[stopped]] += 1
        self.u2[rows] += a2dt
        self.u2_cz[cz_rows] += a2dt[in_cz]
        if lowest < -self.decel:
            hard = a < -self.decel
            self.hard_steps[rows[hard]] += 1
            em = rows[a <= -self.emergency]
            self.emergency_steps[em] += 1
            self.emergency_events[em[self._last_emergency[em] != step - 1]] += 1
            self._last_emergency[em] = step
            self.beyond_steps[rows[a < -self.beyond]] += 1
        if lowest < self._bars[0]:
            self._bars[0] = self._records(self.min_accel, rows, a)
        gap = frame.gap
        if np.minimum.reduce(gap) < self._bars[1]:
            self._bars[1] = self._records(self.min_gap, rows, gap)
        if same:
            return rows[:0]
        entered = (zone != CZ) & in_cz
        if entered.any():
            r = rows[entered]
            self.box_enter[r] = now
            self.entered_on_red[r] = red[frame.arm[entered]]
        left = rows[(zone == EZ) & (before != EZ)]
        self.box_exit[left] = now
        self._zone[rows] = zone
        self._last, self._in_cz = (rows, zone), None
        return left

    def _leaders(self, frame: Frame, rows: np.ndarray, new: np.ndarray) -> None:
        """Record the leader of each ``new`` vehicle: the next row of the frame (ordered arm
        by arm, from the back to the front) when it is on the same arm."""
        k = np.flatnonzero(new)
        ahead = np.minimum(k + 1, len(rows) - 1)
        led = (ahead > k) & (frame.arm[ahead] == frame.arm[k])
        self.leader[rows[k]] = np.where(led, rows[ahead], -1)

    @property
    def past_line(self) -> list[str]:
        """The vehicles whose emissions of the last step fall past the stop line: past it
        before the step (the step that crosses the line counts in the CZ, as for u2_cz)."""
        past = self._past
        if past[3] is None:
            past[3] = list(compress(past[1], past[2]))
        return past[3]

    def add_emissions(self, fuel: np.ndarray, co2: np.ndarray) -> None:
        """Add the last step's fuel and CO2 rates [mg/s] of :attr:`past_line` (in that
        order), times the step, to their totals past the line."""
        rows = self._past[0]
        self.fuel_past[rows] += fuel * self.dt
        self.co2_past[rows] += co2 * self.dt
        self._rates[0, rows] = fuel
        self._rates[1, rows] = co2

    def emissions_past_line(self, arrived: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[mg] fuel and CO2 past the line per row, ``arrived[row]``: the vehicle left the
        network. SUMO's device adds the step in which a vehicle leaves, whose rates nobody
        can read any more (it is gone): it gets its last step's (cruising at the net's end,
        they differ by < 0.1 mg)."""
        last = np.where(arrived, self._rates * self.dt, 0.0)
        return self.fuel_past + last[0], self.co2_past + last[1]

    def _records(self, record: list[float], rows: np.ndarray, values: np.ndarray) -> float:
        """``record[vtype]`` lowered to the smallest of ``values`` of that vtype's rows;
        returns the mildest record of the vtypes scheduled."""
        vtype = self.vtype[rows]
        for k in self._vtypes:
            mine = values[vtype == k]
            if len(mine):
                record[k] = min(record[k], float(np.minimum.reduce(mine)))
        return max(record[k] for k in self._vtypes)

    def summary(self) -> dict:
        """The plausibility counters, per vtype."""
        out = {}
        for k, t in enumerate(VTYPES):
            mine = self.vtype == k
            gap = self.min_gap[k] if mine.any() else math.inf
            out[t] = {"peak_decel": float(-self.min_accel[k]) if mine.any() else 0.0,
                      "steps_beyond_emergency_decel": int(self.beyond_steps[mine].sum()),
                      "min_gap": gap if math.isfinite(gap) else None}
        return out

