"""Where the vehicles of one approach will be: the prediction an AV plans against.

Pure numpy (no SUMO, no planner). With ``avs.planning = "all"`` every AV plans its approach
against the predicted trajectory of the vehicle ahead of it (:mod:`avsignal.avs.follow`). That
trajectory is the vehicle's own plan when it is a planned AV (V2V); for any other vehicle
it is predicted here from the announced signal plan and a queue-discharge model:

Newell's simplified car following (Newell 2002): a follower repeats its leader's motion
``lag`` seconds later and ``spacing`` metres behind, and otherwise drives freely,

    x_n(t) = min( x_free_n(t),  x_{n-1}(t - lag) - spacing,  light_n(t) ).

It is the car-following reading of a triangular fundamental diagram; for an IDM driver the
equilibrium gap at speed v is about s0 + v T, so spacing = length + s0 (front to front at
rest) and lag ~ T (SUMO's ``tau``); the lag is calibrated on SUMO's own discharge of a
queue (LAG_PER_TAU, LAG_OFFSET below, checked by ``tests/test_predict_in_sumo.py``).
Free driving: a vehicle not queued (faster than ``queued_speed``) keeps its speed; a
queued one starts at ``accel`` up to v_max. The light: a vehicle that cannot stop
comfortably (at ``decel``) before the line when its light turns amber or red goes through;
any other stops at the line until the light turns green, and leaves it at
``accel`` (a phantom leader at the line). Past the committed horizon every light is red
(nothing is decided there).

The minimum of whole trajectories is exact for Newell's model when the free trajectory
does not re-accelerate after a hold; here a held vehicle re-accelerates as its leader's
shifted motion lets it (the queue's head from the phantom), so the chain stays
kinematically consistent. Times are absolute seconds on a uniform grid; positions are the
front bumper in metres from the control zone's entry (stop line at ``stop_line``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# Newell's lag for SUMO's IDM, lag = LAG_PER_TAU * tau + LAG_OFFSET [s]: fitted to the
# stop-line crossing times of a 12-vehicle queue released by a green light in SUMO (built-in
# net, s0 = 2 m, a = 2.6 m/s^2): the best lag was 4.3 s at tau = 5 s, 2.85 s at 3 s and
# 1.75 s at 1.5 s (RMS error of the first ten crossings 1.7, 1.0 and 0.5 s). The IDM leaves
# a queue faster than Newell's model at first and slower later (its start wave), so no lag
# fits every vehicle; tests/test_predict_in_sumo.py checks the fit.
LAG_PER_TAU = 0.8  # [-]
LAG_OFFSET = 0.5  # [s]
# The paper's driver rests sqrt(s0^2 - eps^2) = 1.2 m behind its leader and moves off when
# the leader is d_follow ahead, sqrt(2 (d_follow - 1.2) / a) = 1.71 s after the leader did;
# the best lag on the same queue was 1.55 s (RMS error 0.27 s), hence the factor.
PAPER_LAG_FACTOR = 0.9  # [-]


@dataclass(frozen=True)
class Discharge:
    """Newell's queue-discharge parameters for the vehicles that do not share a plan."""

    lag: float  # [s] a follower repeats its leader's motion this much later (IDM's T)
    spacing: float  # [m] front-to-front spacing at rest (length + s0)
    accel: float  # [m/s^2] a queued vehicle starts at this acceleration
    decel: float  # [m/s^2] comfortable braking: at amber / red a vehicle that needs more goes
    v_max: float  # [m/s] free-flow speed
    queued_speed: float = 1.0  # [m/s] slower than this a vehicle counts as queued
    stop_gap: float = 1.0  # [m] a vehicle held by the light stops this far before the line

    def __post_init__(self) -> None:
        for name in ("lag", "spacing", "accel", "decel", "v_max", "queued_speed", "stop_gap"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"Discharge.{name}={value!r}: must be a finite number > 0")

    @classmethod
    def from_driver(cls, driver, v_max: float) -> Discharge:
        """The IDM's values (spacing = length + s0, accel, decel), with the lag calibrated
        on SUMO's IDM: lag = LAG_PER_TAU * tau + LAG_OFFSET (module docstring)."""
        if driver.paper:
            # the paper's driver senses its leader within d_follow only: it rests at the
            # gap where s^2 + eps^2 = s0^2 and starts when its leader is d_follow ahead
            rest = math.sqrt(max(driver.min_gap**2 - driver.epsilon**2, 0.0))
            lag = PAPER_LAG_FACTOR * math.sqrt(2.0 * max(driver.d_follow - rest, 0.1)
                                               / driver.accel)
            return cls(lag=lag, spacing=driver.length + rest, accel=driver.accel,
                       decel=driver.decel, v_max=v_max)
        return cls(lag=LAG_PER_TAU * driver.tau + LAG_OFFSET,
                   spacing=driver.length + driver.min_gap, accel=driver.accel,
                   decel=driver.decel, v_max=v_max)


@dataclass(frozen=True)
class Light:
    """One approach's announced light: the intervals [start, end) [s] when it is red or
    amber (a vehicle must not enter), up to ``horizon`` [s], red after it."""

    red: tuple[tuple[float, float], ...]
    horizon: float  # [s] end of the committed plan: red from here on

    def blocked(self) -> list[tuple[float, float]]:
        """Every interval the line is closed, the one after the horizon included."""
        return [*self.red, (self.horizon, math.inf)]


def grid(t0: float, span: float, dt: float) -> np.ndarray:
    """Times t0, t0 + dt, ... covering ``span`` seconds."""
    n = max(1, int(math.ceil(span / dt - 1e-9)))
    return t0 + dt * np.arange(n + 1)


def free(times: np.ndarray, x0: float, v0: float, d: Discharge,
         eager: bool = False) -> np.ndarray:
    """Free driving from (x0, v0) at times[0]: a vehicle not queued keeps its speed (the
    prediction of a vehicle ahead: an underestimate is the safe side); a queued one, or any
    one if ``eager`` (what the world's driver would do, the AV's own counterfactual),
    accelerates at ``accel`` up to v_max."""
    t = times - times[0]
    if v0 >= d.queued_speed and not eager:
        return x0 + v0 * t
    t_acc = (d.v_max - v0) / d.accel
    ta = np.minimum(t, t_acc)
    return x0 + v0 * ta + 0.5 * d.accel * ta**2 + d.v_max * (t - ta)


def shifted(times: np.ndarray, leader: np.ndarray, v_leader: float, lag: float) -> np.ndarray:
    """The leader's position ``lag`` earlier; before the grid its current speed is assumed."""
    t = times - lag
    out = np.interp(t, times, leader)
    before = t < times[0]
    out[before] = leader[0] + v_leader * (t[before] - times[0])
    return out


def released(times: np.ndarray, start: float, line: float, d: Discharge) -> np.ndarray:
    """The phantom leader at the line: at rest until ``start``, then off at ``accel``."""
    t = np.maximum(times - start, 0.0)
    t_acc = d.v_max / d.accel
    ta = np.minimum(t, t_acc)
    return line + 0.5 * d.accel * ta**2 + d.v_max * (t - ta)


def apply_light(times: np.ndarray, x: np.ndarray, v0: float, light: Light, line: float,
                d: Discharge) -> np.ndarray:
    """``x`` (a trajectory that ignores the light) held at the line while it is closed, for
    a vehicle that can stop before it when it closes; released at ``accel`` after."""
    x = x.copy()
    for start, end in light.blocked():
        if start > times[-1]:
            break
        if start <= times[0]:  # closed now: stops if it still can
            pos, speed = x[0], v0
        else:
            pos = float(np.interp(start, times, x))
            k = min(int(np.searchsorted(times, start)), len(times) - 1)
            speed = max(0.0, (x[k] - x[k - 1]) / (times[k] - times[k - 1])) if k else v0
        if pos >= line or line - pos < speed * speed / (2.0 * d.decel):
            continue  # past the line, or too close to stop: goes through
        held = line - d.stop_gap
        bound = np.where(times >= start, held, np.inf)
        if math.isfinite(end):
            bound = np.where(times >= end, released(times, end, held, d), bound)
        x = np.minimum(x, bound)
    return x


def follower(times: np.ndarray, x0: float, v0: float, leader: np.ndarray | None,
             v_leader: float, light: Light | None, line: float, d: Discharge,
             eager: bool = False) -> np.ndarray:
    """One vehicle's predicted front bumper behind ``leader`` (its predicted front bumper on
    the same grid; None: no vehicle ahead). ``light`` None: past the line (not held).
    ``eager``: see :func:`free`."""
    x = free(times, x0, v0, d, eager)
    if leader is not None:
        x = np.minimum(x, shifted(times, leader, v_leader, d.lag) - d.spacing)
    if light is not None and x0 < line:
        x = apply_light(times, x, v0, light, line, d)
    # never backwards (a leader predicted behind its own start would pull it back)
    return np.maximum.accumulate(np.maximum(x, x0))


def approach(times: np.ndarray, x: Sequence[float], v: Sequence[float],
             known: Sequence[np.ndarray | None], light: Light, line: float,
             d: Discharge) -> np.ndarray:
    """Every vehicle of one approach, ordered from the front (nearest the exit) to the back:
    ``known[i]`` is vehicle i's trajectory when it shares one (a planned AV), else None and
    it is predicted behind vehicle i - 1. Returns an array [vehicle, time]."""
    out = np.empty((len(x), len(times)))
    for i in range(len(x)):
        if known[i] is not None:
            out[i] = known[i]
            continue
        lead = out[i - 1] if i else None
        v_lead = float(v[i - 1]) if i else 0.0
        out[i] = follower(times, float(x[i]), float(v[i]), lead, v_lead,
                          light if x[i] < line else None, line, d)
    return out


def crossing_time(times: np.ndarray, x: np.ndarray, line: float) -> float:
    """When the trajectory ``x`` first reaches ``line`` (inf if not on the grid)."""
    k = int(np.searchsorted(x, line))  # x is non-decreasing
    if k >= len(x):
        return math.inf
    if k == 0:
        return float(times[0])
    return float(np.interp(line, x[k - 1:k + 1], times[k - 1:k + 1]))


def speed_at(times: np.ndarray, x: np.ndarray, t: float) -> float:
    """[m/s] the trajectory's speed at ``t`` (0 off the grid)."""
    if not (times[0] <= t < times[-1]):
        return 0.0
    k = int(np.searchsorted(times, t, side="right")) - 1
    return float((x[k + 1] - x[k]) / (times[k + 1] - times[k]))


def lights(start: float, phases: Sequence[tuple[int, str]], dt: float,
           arms: Sequence[int]) -> dict[int, Light]:
    """Each arm's :class:`Light` from a committed program: ``phases`` are (steps, state)
    from ``start`` [s], SUMO's state characters per arm (1-based), any but 'G'/'g' closed;
    the program's end is the horizon."""
    out: dict[int, list[tuple[float, float]]] = {j: [] for j in arms}
    t = start
    for steps, state in phases:
        end = t + steps * dt
        for j in arms:
            if state[j - 1] not in "Gg":
                red = out[j]
                if red and abs(red[-1][1] - t) < 1e-9:
                    red[-1] = (red[-1][0], end)  # one closed interval across phases
                else:
                    red.append((t, end))
        t = end
    return {j: Light(tuple(out[j]), horizon=t) for j in arms}
