"""Seeded Poisson demand (Section IV) and the SUMO route file that carries it.

One independent Poisson stream per lane at ``demand.rate`` x ``demand.lane_factors[j - 1]``
veh/h, or, where ``demand``'s profile makes that rate vary in time, a non-homogeneous one;
each arrival is an AV with probability ``demand.av_share`` and enters at a speed uniform in
[``entry_speed_min``, ``entry_speed_max``]. The route file written here is the source of
truth for a run: SUMO inserts exactly these vehicles, at these steps, types and speeds.

Random draw order (fixed, so a seed always gives the same demand)::

    lanes = rng.spawn(4)                        # lane j uses lanes[j - 1]
    times, types, speeds = lanes[j - 1].spawn(3)
    gaps  : times.standard_exponential(...) * 3600 / rate   (drawn in chunks, in order)
    type k: types.random() < av_share                       (k-th draw for the k-th arrival)
    speed : speeds.uniform(min, max)                        (k-th draw for the k-th arrival)

Each quantity has its own stream, so changing ``av_share`` or the speed range does not move
a single arrival time (scenarios ``50av`` and ``hdv`` with one seed share every arrival
time and speed), and a longer ``duration`` only appends arrivals.

Demand that moves (``demand.profile_times`` / ``profile_factors``): a lane whose rate
lambda(t) varies is sampled by inverting its integrated rate, Lambda(t) = int_0^t lambda
[veh]: the k-th arrival is at Lambda^-1(E_1 + ... + E_k), the E_i the same standard
exponentials of the lane's ``times`` stream (a unit-rate Poisson process mapped onto the
profile; Lambda is piecewise quadratic, inverted in closed form per segment). Inversion
rather than thinning (Lewis-Shedler) because it draws exactly one number per arrival and
none to be rejected: the k-th arrival of a lane depends on its first k draws only, so a
longer ``duration`` still only appends, a constant profile is the constant-rate process
with the very same draws, and a segment at rate 0 (Lambda flat) gets no arrival at all. A
lane whose rate is constant (every profile factor of it equal: the default) is drawn by
:func:`arrival_times` as before profiles existed, so such demand is unchanged to the bit.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import cast
from xml.sax.saxutils import quoteattr

import numpy as np

from avsignal.config import ARMS, AVs, Demand, Driver, Geometry, Timing
from avsignal.files import atomic_write

LANES = ARMS  # one lane per arm: lane j is arm j
AV = "av"
HDV = "hdv"
COLORS = {AV: "0,110,255", HDV: "255,200,0"}  # blue AVs, yellow HDVs (sumo-gui)
# SUMO's emission model for both vTypes (HBEFA 4.2, petrol passenger car, Euro 4): named
# here rather than left to SUMO's default, which has changed between SUMO versions
EMISSION_CLASS = "HBEFA4/PC_petrol_Euro-4"
SPEED_DECIMALS = 3  # [m/s] entry speeds are rounded to 1 mm/s so the file carries them exactly
DEPART_DECIMALS = 3  # [s] depart times: exact for any step that is a multiple of 1 ms
_ID_DIGITS = 4  # arrival index width: ids sort as strings up to 9999 arrivals per lane


@dataclass(frozen=True)
class Arrival:
    """One scheduled arrival at the entry (position 0) of lane ``in{lane}_0``.

    ``vehicle`` is ``"{lane}.{index:04d}"``: ``"1.0007"`` is the 8th arrival on lane 1
    (index from 0). The index grows past 4 digits beyond 9999 arrivals on one lane.
    """

    vehicle: str
    lane: int  # 1..4
    time: float  # [s] scheduled arrival, step * timing.step
    step: int  # the simulation step it is due at (continuous time rounded up to the grid)
    vtype: str  # "av" or "hdv"
    speed: float  # [m/s] entry speed (departSpeed)


def vehicle_id(lane: int, index: int) -> str:
    """The id of the ``index``-th (from 0) arrival on ``lane``."""
    return f"{lane}.{index:0{_ID_DIGITS}d}"


def streams(
    rng: np.random.Generator,
) -> dict[int, tuple[np.random.Generator, ...]]:
    """Per lane, the (times, types, speeds) child generators, spawned in the documented order.

    Spawning advances ``rng``'s seed sequence: a second call gives new, independent streams.
    """
    lanes = rng.spawn(len(LANES))
    return {j: tuple(child.spawn(3)) for j, child in zip(LANES, lanes, strict=True)}


def arrival_times(rate: float, duration: float, rng: np.random.Generator) -> np.ndarray:
    """[s] Continuous Poisson arrival times in [0, ``duration``) at ``rate`` veh/h.

    Gaps are exponential with mean 3600 / rate, drawn in chunks; the chunking does not change
    the sequence, so a longer ``duration`` only appends times.
    """
    if rate <= 0 or duration <= 0:
        return np.empty(0)
    scale = 3600.0 / rate
    mean = duration / scale
    chunk = int(mean + 5.0 * math.sqrt(mean)) + 16
    parts: list[np.ndarray] = []
    last = 0.0
    while last < duration:
        t = last + np.cumsum(rng.standard_exponential(chunk) * scale)
        parts.append(t)
        last = float(t[-1])
    times = np.concatenate(parts)
    return times[times < duration]


def _profile(times: Iterable[float], rates: Iterable[float]) -> tuple[np.ndarray, ...]:
    """Knot times [s], rates [veh/s] and Lambda at the knots [veh] of a piecewise-linear rate."""
    t = np.asarray(tuple(times), dtype=float)
    r = np.asarray(tuple(rates), dtype=float) / 3600.0
    if t.ndim != 1 or t.shape != r.shape or not len(t) or t[0] != 0 or np.any(np.diff(t) <= 0):
        raise ValueError("a rate profile needs increasing knot times from 0, one rate each")
    if not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ValueError("a rate profile needs finite rates >= 0")
    return t, r, np.concatenate(([0.0], np.cumsum(0.5 * (r[:-1] + r[1:]) * np.diff(t))))


def integrated_rate(times: Iterable[float], rates: Iterable[float], t: float | np.ndarray
                    ) -> np.ndarray:
    """[veh] Lambda(t), the expected arrivals in [0, t) at a rate [veh/h] piecewise linear
    through the knots (``times`` [s] from 0, increasing) and ``rates[-1]`` after the last."""
    kt, r, big = _profile(times, rates)
    t = np.maximum(np.asarray(t, dtype=float), 0.0)
    i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 1)
    u = t - kt[i]
    slope = np.zeros_like(u)
    inner = i < len(kt) - 1
    slope[inner] = (r[i[inner] + 1] - r[i[inner]]) / (kt[i[inner] + 1] - kt[i[inner]])
    return big[i] + r[i] * u + 0.5 * slope * u * u


def invert_integrated_rate(times: Iterable[float], rates: Iterable[float], s: np.ndarray
                           ) -> np.ndarray:
    """[s] Lambda^-1(s) for expected counts ``s`` >= 0 [veh] (see :func:`integrated_rate`):
    the first t with Lambda(t) = s; ``inf`` past what the profile ever reaches (a last
    rate of 0)."""
    kt, r, big = _profile(times, rates)
    s = np.maximum(np.asarray(s, dtype=float), 0.0)
    # the segment with big_i < s <= big_i+1 (s = 0: the first), so for s > 0 never a flat
    # (zero-rate) one
    i = np.maximum(np.searchsorted(big, s, side="left") - 1, 0)
    d = s - big[i]
    out = np.empty_like(d)
    last = i == len(kt) - 1  # beyond the last knot the rate holds at r[-1]
    if r[-1] > 0:
        out[last] = kt[-1] + d[last] / r[-1]
    else:
        out[last] = np.where(d[last] > 0, np.inf, kt[-1])
    j, dj = i[~last], d[~last]
    h, b = kt[j + 1] - kt[j], r[j]
    a = 0.5 * (r[j + 1] - b) / h  # Lambda(kt_j + u) = big_j + b u + a u^2 on the segment
    # the root of a u^2 + b u - d = 0 in [0, h], in the form that is stable for any sign of a
    den = b + np.sqrt(np.maximum(b * b + 4.0 * a * dj, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(den > 0, 2.0 * dj / den, 0.0)
    out[~last] = kt[j] + np.clip(u, 0.0, h)
    return out


def profile_arrival_times(times: Iterable[float], rates: Iterable[float], duration: float,
                          rng: np.random.Generator) -> np.ndarray:
    """[s] Continuous arrival times in [0, ``duration``) of a non-homogeneous Poisson process
    whose rate [veh/h] is piecewise linear through the knots (``times`` [s], ``rates``),
    holding the last rate after the last knot: Lambda^-1 of the running sums of standard
    exponentials (see the module docstring). The sums are taken over all draws at once, so
    neither the chunks nor ``duration`` move an arrival: a longer run only appends."""
    if duration <= 0:
        return np.empty(0)
    times, rates = tuple(times), tuple(rates)
    total = float(integrated_rate(times, rates, duration))
    if total <= 0:
        return np.empty(0)
    chunk = int(total + 5.0 * math.sqrt(total)) + 16
    parts: list[np.ndarray] = []
    reached = 0.0
    while reached < total:
        parts.append(rng.standard_exponential(chunk))
        reached += float(parts[-1].sum())
    t = invert_integrated_rate(times, rates, np.cumsum(np.concatenate(parts)))
    return t[t < duration]


def lane_arrival_times(demand: Demand, lane: int, duration: float, rng: np.random.Generator
                       ) -> np.ndarray:
    """[s] Lane ``lane``'s continuous arrival times in [0, ``duration``): :func:`arrival_times`
    where its rate is constant (the default profile: the demand as before profiles, to the
    bit), else
    :func:`profile_arrival_times` over its profile."""
    rates = demand.lane_rates(lane)
    if len(set(rates)) == 1:
        return arrival_times(rates[0], duration, rng)
    return profile_arrival_times(demand.profile_times, rates, duration, rng)


def to_steps(times: np.ndarray, step: float) -> np.ndarray:
    """The step index each continuous time is due at: rounded up to the step grid."""
    # The tolerance keeps a time that is a grid point (up to float error) on that point.
    return np.maximum(np.ceil(np.asarray(times) / step - 1e-9), 0).astype(np.int64)


def generate(
    demand: Demand, timing: Timing, duration: float, rng: np.random.Generator
) -> tuple[Arrival, ...]:
    """The arrivals due at steps before ``duration`` [s], sorted by (step, lane, vehicle).

    ``rng`` should be fresh (e.g. ``numpy.random.default_rng(seed)``); see :func:`streams`.
    An arrival is kept when its rounded time ``step * timing.step`` is < ``duration``.
    Continuous times come from :func:`lane_arrival_times` (constant or profiled rate) and are
    rounded up to the step grid by :func:`to_steps`, both kinds alike.
    """
    dt = timing.step
    n_steps = math.ceil(duration / dt - 1e-9)  # steps 0..n_steps-1 start before duration
    out: list[Arrival] = []
    for lane, (t_rng, type_rng, speed_rng) in streams(rng).items():
        steps = to_steps(lane_arrival_times(demand, lane, n_steps * dt, t_rng), dt)
        steps = steps[steps < n_steps]
        n = len(steps)
        is_av = type_rng.random(n) < demand.av_share
        speeds = np.round(
            speed_rng.uniform(demand.entry_speed_min, demand.entry_speed_max, n), SPEED_DECIMALS
        )
        for k in range(n):
            s = int(steps[k])
            out.append(
                Arrival(
                    vehicle=vehicle_id(lane, k),
                    lane=lane,
                    time=round(s * dt, 9),
                    step=s,
                    vtype=AV if is_av[k] else HDV,
                    speed=float(speeds[k]),
                )
            )
    out.sort(key=lambda a: (a.step, a.lane, a.vehicle))
    return tuple(out)


def _num(x: float) -> str:
    """An exact, deterministic rendering of a float for XML."""
    return repr(float(x))


def _attrs(**kw: str) -> str:
    return " ".join(f"{k}={quoteattr(v)}" for k, v in kw.items())


def glosa_params(avs: AVs) -> dict[str, str]:
    """The AV vType's params that give every AV SUMO's GLOSA device (avs.mode glosa)."""
    return {"has.glosa.device": "true", "device.glosa.range": _num(avs.glosa_range),
            "device.glosa.min-speed": _num(avs.glosa_min_speed)}


def route_xml(arrivals: Iterable[Arrival], driver: Driver, geometry: Geometry,
              av_params: Mapping[str, str] | None = None) -> str:
    """The route file text (see :func:`write_routes`)."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">',
    ]
    for vtype in (HDV, AV):
        a = _attrs(
            id=vtype, carFollowModel="IDM", accel=_num(driver.accel), decel=_num(driver.decel),
            emergencyDecel=_num(driver.emergency_decel), minGap=_num(driver.min_gap),
            tau=_num(driver.tau), delta=_num(driver.delta), length=_num(driver.length),
            maxSpeed=_num(geometry.v_max), speedFactor="1", speedDev="0", color=COLORS[vtype],
            emissionClass=EMISSION_CLASS,
        )
        params = av_params if vtype == AV and av_params else {}
        if not params:
            lines.append(f"    <vType {a}/>")
            continue
        lines.append(f"    <vType {a}>")
        for key, value in params.items():
            lines.append(f"        <param {_attrs(key=key, value=value)}/>")
        lines.append("    </vType>")
    for j in LANES:
        lines.append(f"    <route {_attrs(id=f'r{j}', edges=f'in{j} out{j}')}/>")
    for arr in arrivals:
        a = _attrs(
            id=arr.vehicle, type=arr.vtype, route=f"r{arr.lane}",
            depart=f"{arr.time:.{DEPART_DECIMALS}f}",
            departSpeed=f"{arr.speed:.{SPEED_DECIMALS}f}", departLane="0", departPos="0",
        )
        lines.append(f"    <vehicle {a}/>")
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def write_routes(
    path: str | os.PathLike[str], arrivals: Iterable[Arrival], driver: Driver, geometry: Geometry,
    av_params: Mapping[str, str] | None = None,
) -> None:
    """Write the SUMO route file for ``arrivals`` atomically; same inputs, same bytes.

    Two IDM vTypes ``hdv`` and ``av`` (parameters from ``driver``, no random speed factor),
    routes ``r{j}`` = ``in{j} out{j}`` and one vehicle per arrival, in the given order.
    ``av_params``: SUMO ``<param>`` entries of the AV vType (devices such as GLOSA).
    """
    arrivals = tuple(arrivals)
    if any(a.lane not in LANES or a.vtype not in COLORS for a in arrivals):
        raise ValueError("arrivals need lane in 1..4 and vtype 'av' or 'hdv'")
    if any(b.time < a.time for a, b in zip(arrivals, arrivals[1:], strict=False)):
        raise ValueError("arrivals must be sorted by time (SUMO loads vehicles in depart order)")
    if any(abs(a.time - round(a.time, DEPART_DECIMALS)) > 1e-9 for a in arrivals):
        raise ValueError(f"depart times must be multiples of 1e-{DEPART_DECIMALS} s")
    atomic_write(path, route_xml(arrivals, driver, geometry, av_params))


def read_routes(path: str | os.PathLike[str], timing: Timing | None = None) -> tuple[Arrival, ...]:
    """The arrivals of a route file written by :func:`write_routes`, in file order.

    ``timing`` gives the step length to recover ``step`` (default: ``Timing()``).
    """
    dt = (timing or Timing()).step
    out = []
    for v in ET.parse(path).getroot().iter("vehicle"):
        route = v.get("route", "")
        if not (route.startswith("r") and route[1:].isdigit() and int(route[1:]) in LANES):
            raise ValueError(f"{path}: vehicle {v.get('id')!r} has route {route!r}, not r1..r4")
        # write_routes writes each attribute read here; cast, not checked: a file missing
        # one fails in float() or holds a None, as it always did
        time = float(cast(str, v.get("depart")))
        out.append(
            Arrival(
                vehicle=cast(str, v.get("id")), lane=int(route[1:]), time=time,
                step=round(time / dt), vtype=cast(str, v.get("type")),
                speed=float(cast(str, v.get("departSpeed"))),
            )
        )
    return tuple(out)
