"""Scenario configuration: frozen, validated dataclasses, named scenarios and TOML loading.

Every physical field carries its unit. Values the paper leaves open (see
``../shared/paper/PAPER.md``) are marked "choice" with the reason in the field comment.

Validation (one layer for every value that reaches SUMO, numpy or the file system): each
number field declares its allowed range with :func:`bounded` (the reason is in the field
comment) and every ``__post_init__`` runs :func:`_validate` over all fields first: a number
must be a finite int or float (never a bool, never a string) inside its range, an integer
field takes integers only (3.0 is refused, not truncated), a list has its length and each
item its range, an enum one of its values, a name the safe characters of
:data:`NAME_PATTERN`. Cross-field rules follow in the class. A bad value raises
:class:`ConfigError` naming the field, the value (shortened) and what is allowed, in one
line. Run-level limits (a run's duration and the demand it builds up front) are in
:func:`run_blocks`.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import numbers
import re
import reprlib
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any


class ConfigError(ValueError):
    """A configuration value outside what is allowed; the message is one line."""


class _Short(reprlib.Repr):
    """repr for error messages: long lists, strings and deep nesting shortened, and no
    integer so large that printing it fails (Python refuses > 4300 digits)."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 8, 8, 6
        self.maxstring, self.maxother, self.maxlong = 60, 60, 40

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:
            return f"<an integer of {x.bit_length()} bits>"
        return super().repr_int(x, level)



_short = _Short().repr


def short(value: Any) -> str:
    """``repr(value)`` fit for a one-line error message."""
    try:
        return _short(value)
    except Exception:  # a broken __repr__ of a foreign object
        return f"<{type(value).__name__}>"


def _fail(where: str, value: Any, allowed: str) -> typing.NoReturn:
    raise ConfigError(f"{where}={short(value)}: must be {allowed}")


# The junction's arms (approaches, one lane each), defined here once: lane j of every
# per-lane tuple (queues, lane_factors, demand streams, the light's link j - 1) is arm j.
# protocol, network, demand, signal and the loop take theirs from here.
ARMS = (1, 2, 3, 4)
N_ARMS = len(ARMS)
# The pairs of opposite arms (arm j and j + N_ARMS / 2) that share a green, by the pair's
# number: {13: (1, 3), 24: (2, 4)}. Pair.lanes reads them; nothing else spells them out.
PAIR_ARMS: dict[int, tuple[int, int]] = {
    int(f"{j}{j + N_ARMS // 2}"): (j, j + N_ARMS // 2) for j in ARMS[:N_ARMS // 2]}


class Pair(enum.IntEnum):
    """A pair of opposite, non-conflicting arms that share a green (Section III-A.2)."""

    P13 = 13
    P24 = 24

    @property
    def lanes(self) -> tuple[int, int]:
        """The two arms (1..4) of the pair."""
        return PAIR_ARMS[self]

    @property
    def other(self) -> Pair:
        """The conflicting pair."""
        return Pair.P24 if self is Pair.P13 else Pair.P13

    @classmethod
    def parse(cls, value: Any, where: str) -> Pair:
        """A pair from the integer 13 or 24, else a ConfigError naming ``where`` (no floats,
        no strings: 13.7 is refused, not truncated)."""
        if isinstance(value, Pair):
            return value
        if (isinstance(value, numbers.Integral) and not isinstance(value, bool)
                and int(value) in (13, 24)):
            return cls(int(value))
        _fail(where, value, "13 or 24")


# --- number ranges -----------------------------------------------------------------------
@dataclass(frozen=True)
class Bounds:
    """The closed range [lo, hi] (or (lo, hi] with ``lo_open``) of a number, in ``unit``."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False

    def __contains__(self, x: Any) -> bool:
        return (self.lo < x if self.lo_open else self.lo <= x) and x <= self.hi

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"in {'(' if self.lo_open else '['}{_num(self.lo)}, {_num(self.hi)}]{unit}"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e7 else f"{x:g}"


def bounded(default: Any, lo: float, hi: float, unit: str = "", *, lo_open: bool = False,
            length: tuple[int, int] | None = None) -> Any:
    """A dataclass field whose number (or, for a tuple, each item) must lie in [lo, hi]
    (``lo_open``: (lo, hi]); ``length``: the (min, max) items of a tuple field."""
    return field(default=default, metadata={"bounds": Bounds(lo, hi, unit, lo_open),
                                            "length": length})


# the held-out seeds every comparison evaluates on (no training episode may run on them)
EVALUATION_SEEDS = (1001, 1002, 1003, 1004, 1005)
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
NAME_RULE = ("a name of 1-64 letters, digits, '.', '-' or '_' starting with a letter or "
             "digit (it becomes a folder name)")


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_integer(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _finite(value: Any) -> bool:
    """A finite number (a Python int is, however large: math.isfinite would overflow)."""
    return _is_integer(value) or (_is_number(value) and math.isfinite(value))


def _finite_float(where: str, value: Any, b: Bounds, what: str = "a finite number") -> float:
    if not _finite(value) or value not in b:
        _fail(where, value, f"{what} {b.text()}")
    return float(value)


def _bounded_int(where: str, value: Any, b: Bounds, what: str = "an integer") -> int:
    if not _is_integer(value) or value not in b:
        _fail(where, value, f"{what} {b.text()}")
    return int(value)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _checked(where: str, value: Any, hint: Any, meta: typing.Mapping[str, Any]) -> Any:
    """``value`` checked against the field's annotation and bounds, in its canonical type
    (int -> float for float fields, list -> tuple, strings -> enum members)."""
    b: Bounds | None = meta.get("bounds")
    if hint is bool:
        if not isinstance(value, bool):
            _fail(where, value, "true or false")
        return value
    if hint is float:
        assert b is not None, f"{where}: a float field needs bounded(...)"
        return _finite_float(where, value, b)
    if hint is int:
        assert b is not None, f"{where}: an int field needs bounded(...)"
        return _bounded_int(where, value, b)
    if hint is str:
        if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
            _fail(where, value, NAME_RULE)
        return value
    if hint is Pair:
        return Pair.parse(value, where)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return _enum(where, value, hint)
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        item = args[0]
        lo, hi = meta.get("length") or ((len(args),) * 2 if args[-1] is not Ellipsis
                                        else (0, 10**6))
        n = f"{lo}" if lo == hi else f"{lo} to {hi}"
        kind = ("finite numbers" if item is float else "integers" if item is int
                else "pairs (13 or 24)")
        rule = f"a list of {n} {kind}" + (f" {b.text()}" if b is not None else "")
        if not isinstance(value, (list, tuple)) or not lo <= len(value) <= hi:
            _fail(where, value, rule)
        out = []
        for i, x in enumerate(value):
            if item is float or item is int:
                assert b is not None, f"{where}: a tuple of numbers needs bounded(...)"
                if item is float and (not _finite(x) or x not in b):
                    _fail(where, value, rule)
                if item is int and (not _is_integer(x) or x not in b):
                    _fail(where, value, rule)
            out.append(_checked(f"{where}[{i}]", x, item, meta))
        return tuple(out)
    raise AssertionError(f"unhandled config type {hint!r} at {where}")


MAX_KEYED = 10_000  # entries of a keyed table (a lane per entry: more than any net's signals)


def _keyed(where: str, value: Any, b: Bounds) -> tuple[tuple[str, float], ...]:
    """A table of ids to numbers in ``b`` (TOML's table, or config.json's [id, number]
    pairs), as (id, number) pairs sorted by id: ids are SUMO's (any non-empty string)."""
    rule = (f"a table of ids (non-empty strings) to finite numbers {b.text()}, at most "
            f"{MAX_KEYED} entries")
    items = list(value.items()) if isinstance(value, dict) else value
    if not isinstance(items, (list, tuple)) or len(items) > MAX_KEYED or not all(
            isinstance(kv, (list, tuple)) and len(kv) == 2 for kv in items):
        _fail(where, value, rule)
    out: dict[str, float] = {}
    for key, x in items:
        if not isinstance(key, str) or not key:
            _fail(where, value, rule)
        if key in out:
            _fail(where, value, f"{rule}, each id once ({key!r} twice)")
        out[key] = _finite_float(f"{where}[{key!r}]", x, b)
    return tuple(sorted(out.items()))


def _validate(obj: Any, section: str) -> None:
    """Every field of the config dataclass ``obj`` checked and stored in its canonical type."""
    hints = _hints(obj.__class__)
    for f in dataclasses.fields(obj):
        where = f"{section}.{f.name}" if section else f.name
        hint = hints[f.name]
        value = getattr(obj, f.name)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            if not isinstance(value, hint):
                _fail(where, value, f"a {hint.__name__} (a table of its fields)")
            continue
        object.__setattr__(obj, f.name, _keyed(where, value, f.metadata["bounds"])
                           if f.metadata.get("keyed") else
                           _checked(where, value, hint, f.metadata))


def _check_number(name: str, value: Any, *, positive: bool = True) -> None:
    """A finite number > 0 (``positive``) or >= 0; for arguments outside the dataclasses."""
    if not _finite(value) or (value <= 0 if positive else value < 0):
        _fail(name, value, "a finite number > 0" if positive else "a finite number >= 0")


def whole_steps(where: str, duration: float, step: float, unit: str = "the step") -> int:
    """``duration`` as an integer number of ``step``; a ConfigError if it is not a multiple."""
    if not _finite(duration) or duration <= 0:
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s)")
    if duration > 1e15:  # a number of steps no run reaches (and an int too large for floats)
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s), at most 1e15 s")
    n = round(duration / step)
    if n < 1 or abs(n * step - duration) > 1e-9 * max(1.0, duration):
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s)")
    return n


def _enum(where: str, value: Any, cls: type[enum.Enum]) -> Any:
    if isinstance(value, cls):
        return value
    try:
        if isinstance(value, str):
            return cls(value)
    except ValueError:
        pass
    _fail(where, value, f"one of {', '.join(str(m.value) for m in cls)}")


@dataclass(frozen=True)
class Geometry:
    """The intersection of Section II-A: one lane per arm, straight through only."""

    # [m] L_C: CZ length, lane entry to stop line. [20, 2000]: at least a few queued cars
    # (7 m each) beside the planner's stop offset; at most 2 km, twice the ~1 km range of
    # V2I radio (the broadcast is heard in the CZ) and > 2.5 min of driving at 13 m/s
    control_zone: float = bounded(400.0, 20.0, 2000.0, "m")
    # [m] L_M: side of the square merging zone (the junction box). [6.4, 100]: the two
    # crossing lanes of a pair (3.2 m each) must fit; 100 m is twice a large urban junction
    box: float = bounded(30.0, 6.4, 100.0, "m")
    # [m] L_E: EZ length after the box. [10, 2000]: room to leave the box at v_max; as L_C
    exit_zone: float = bounded(400.0, 10.0, 2000.0, "m")
    # [m/s] speed limit, also the free-flow speed v_free. [1, 50]: 50 m/s = 180 km/h, above
    # any road's limit; below 1 m/s nothing crosses the zone within a block
    v_max: float = bounded(13.0, 1.0, 50.0, "m/s")

    def __post_init__(self) -> None:
        _validate(self, "geometry")

    @property
    def free_flow_to_box_exit(self) -> float:
        """[s] (L_C + L_M) / v_free: entry to box exit at free flow (Eq. 2)."""
        return (self.control_zone + self.box) / self.v_max


class DriverModel(enum.Enum):
    """Who drives the humans (and the AVs whenever they follow IDM)."""

    SUMO = "sumo"  # SUMO's own IDM: sees its leader far ahead, keeps the time gap tau
    # The paper's Section II-B IDM, commanded by the loop every step (avsignal.paper_driver):
    # leader and red light sensed only within d_follow, the eps-regularised gap term
    PAPER = "paper"


class DeltaV(enum.Enum):
    """The sign of the speed difference in the IDM's desired gap s* (paper model)."""

    # the paper's Eq. 3 as printed: Delta v = v_leader - v_i, entering s* with a plus sign,
    # so closing in on a slower leader shrinks s* (less braking)
    PAPER = "paper"
    TREIBER = "treiber"  # Treiber's IDM: Delta v = v_i - v_leader (closing in brakes harder)


class Integration(enum.Enum):
    """SUMO's position update (``--step-method.ballistic``)."""

    EULER = "euler"  # semi-implicit Euler: the vehicle moves by its new speed (SUMO's default)
    BALLISTIC = "ballistic"  # the mean of the old and new speed


class Insertion(enum.Enum):
    """SUMO's insertion checks for the arrivals (the vehicles' ``insertionChecks``)."""

    WORLD = "world"  # the driver model's own: sumo -> full, paper -> overlap
    FULL = "full"  # SUMO's: insert only where the vType's IDM gap (tau = 5 s) is safe
    OVERLAP = "overlap"  # the paper's: insert at p = 0 with the sampled speed unless it overlaps


@dataclass(frozen=True)
class Driver:
    """Human driver (Section II-B). AVs share it whenever they follow IDM.

    ``model`` picks the world: SUMO's IDM (default) or the paper's own IDM, which senses
    its leader and the red light only within ``d_follow`` and is commanded by the loop.
    accel and decel are not given by the paper (choice): SUMO's passenger-car defaults,
    a = 2.6 m/s^2 and b = 4.5 m/s^2. Measured (hdv, fixed time, seed 1, 1800 s): with
    Treiber's city values a = 1.0, b = 1.5 the IDM at tau = 5 s braked at emergencyDecel
    229 times at amber onsets and the junction passed 469 vehicles; with SUMO's defaults
    0 times and 692 vehicles (b alone, 1.5 -> 3.0, changed neither).
    """

    model: DriverModel = DriverModel.SUMO  # sumo | paper
    # [m/s^2] u_max, IDM maximum acceleration (choice, see above). [0.1, 10]: cars manage
    # 1-4 m/s^2, the quickest about 10 (1 g)
    accel: float = bounded(2.6, 0.1, 10.0, "m/s^2")
    # [m/s^2] IDM comfortable deceleration b = u_min (choice, see above). [0.1, 10]: as accel
    decel: float = bounded(4.5, 0.1, 10.0, "m/s^2")
    # [m/s^2] SUMO's physical braking limit (its default 9). [0.1, 15]: tyre friction
    # gives ~1 g on dry asphalt; 15 leaves room for what-if studies
    emergency_decel: float = bounded(9.0, 0.1, 15.0, "m/s^2")
    # [m] s0, IDM jam distance. [0, 20]: standing cars keep 1-5 m
    min_gap: float = bounded(2.0, 0.0, 20.0, "m")
    # [s] T, IDM safety time gap. [0.1, 10]: drivers keep 0.5-2 s, the paper 5 s; at 10 s a
    # lane passes at most ~360 veh/h (the 1e300 s passed nothing, without a word)
    tau: float = bounded(5.0, 0.1, 10.0, "s")
    # [-] IDM acceleration exponent (4 in Treiber's IDM). [0.5, 20]: the usual 1-10 with room
    delta: float = bounded(4.0, 0.5, 20.0)
    # [m] vehicle length (SUMO's passenger default). [1, 25]: a bicycle to an articulated bus
    length: float = bounded(5.0, 1.0, 25.0, "m")
    # --- the paper model only (driver.model = "paper") ---
    # [m] sensing range: leader and red light felt only this close. [0, 200]: the paper's
    # 5 m up to an attentive driver's view of the road ahead
    d_follow: float = bounded(5.0, 0.0, 200.0, "m")
    # [m] eps of the regularised gap term s*^2 / (s^2 + eps^2). [0, 10]: the paper's 1.6 m,
    # the scale of s0; 0 is the plain IDM term
    epsilon: float = bounded(1.6, 0.0, 10.0, "m")
    delta_v: DeltaV = DeltaV.PAPER  # paper | treiber: sign of Delta v in s*
    # not in the paper: a vehicle (AVs on a plan included) does not enter the box while a
    # vehicle of the crossing pair is still inside it (felt like a red line, within
    # d_follow). The paper's point vehicles clear the box within the amber; SUMO's, let go
    # by the amber rule from a standstill, need ~5 s. false: the paper's rule alone
    box_yield: bool = True
    # --- both worlds ---
    integration: Integration = Integration.EULER  # euler | ballistic (SUMO's step method)
    insertion: Insertion = Insertion.WORLD  # world | full | overlap

    def __post_init__(self) -> None:
        _validate(self, "driver")
        if self.emergency_decel < self.decel:
            _fail("driver.emergency_decel", self.emergency_decel, f">= driver.decel ({self.decel})")
        if self.paper and self.epsilon == 0 and self.min_gap == 0:
            _fail("driver.epsilon", self.epsilon, "> 0 when driver.min_gap = 0 with driver.model"
                  " = paper (the gap term is 0 / 0 at a standstill)")

    @property
    def paper(self) -> bool:
        """The paper's world: the loop commands every vehicle (speed mode 0)."""
        return self.model is DriverModel.PAPER

    @property
    def insertion_checks(self) -> str:
        """SUMO's ``insertionChecks`` value for every vehicle."""
        overlap = (self.insertion is Insertion.OVERLAP
                   or (self.insertion is Insertion.WORLD and self.paper))
        return "collision" if overlap else "all"


# [veh/h] the highest Poisson rate of one lane, demand.rate x its lane factor: one arrival
# a second, twice a lane's saturation flow (~1800 veh/h); beyond it nearly every arrival
# would only wait in SUMO's insertion queue
MAX_LANE_RATE = 3600.0


# [knots] the most knots of a demand profile: one a minute over 16 hours
MAX_PROFILE_KNOTS = 1000


@dataclass(frozen=True)
class Demand:
    """Seeded Poisson arrivals, one independent stream per lane (Section IV).

    Lane j's rate [veh/h] at time t is ``rate x lane_factors[j - 1] x p_j(t)``, where p_j
    is piecewise linear through the knots (``profile_times[k]``, ``profile_factors[4k + j -
    1]``) and holds its last value after the last knot. The default, one knot at t = 0 with
    every factor 1, is the paper's constant rate, drawn exactly as before profiles existed.
    A varying lane is sampled as a non-homogeneous Poisson process (avsignal.demand).
    """

    # [veh/h] lambda, Poisson arrival rate per lane. [0, MAX_LANE_RATE = 3600]
    rate: float = bounded(450.0, 0.0, MAX_LANE_RATE, "veh/h")
    # [-] probability that an arrival is an AV
    av_share: float = bounded(0.5, 0.0, 1.0)
    # [m/s] entry speed is uniform in [min, max]; both <= geometry.v_max (<= 50)
    entry_speed_min: float = bounded(9.0, 0.0, 50.0, "m/s")
    entry_speed_max: float = bounded(11.0, 0.0, 50.0, "m/s")
    # [veh] N_max: arrivals are held while this many are inside. [1, 10000]: SUMO's
    # --max-num-vehicles is a C int; the default net holds ~470 jammed vehicles (4 x 830 m /
    # 7 m) and the largest geometry allowed ~2400, so a larger cap never binds
    n_max: int = bounded(100, 1, 10_000, "veh")
    # [-] lane j's rate is rate * lane_factors[j - 1] (the paper's: 1 on every lane).
    # [0, 10] each, and rate x factor <= MAX_LANE_RATE
    lane_factors: tuple[float, float, float, float] = bounded((1.0, 1.0, 1.0, 1.0), 0.0, 10.0)
    # --- demand that moves: a piecewise-linear profile of the lanes' rates over time ---
    # [s] the knots' times: 0 first, then increasing; after the last knot the rates hold.
    # [0, 604800] (a run's 7 days), 1 to MAX_PROFILE_KNOTS = 1000 knots. Default: one knot,
    # constant rates
    profile_times: tuple[float, ...] = bounded((0.0,), 0.0, 7 * 86_400.0, "s",
                                               length=(1, MAX_PROFILE_KNOTS))
    # [-] 4 per knot, row-major (knot k's lanes 1..4 are items 4k..4k+3): lane j's rate at
    # profile_times[k] is rate x lane_factors[j - 1] x profile_factors[4k + j - 1], linear
    # in between. [0, 10] each (as lane_factors), and no lane above MAX_LANE_RATE
    profile_factors: tuple[float, ...] = bounded((1.0,) * N_ARMS, 0.0, 10.0,
                                                 length=(N_ARMS, N_ARMS * MAX_PROFILE_KNOTS))

    def __post_init__(self) -> None:
        _validate(self, "demand")
        if self.entry_speed_min > self.entry_speed_max:
            _fail("demand.entry_speed_min", self.entry_speed_min,
                  f"in [0, demand.entry_speed_max = {self.entry_speed_max}]")
        times, factors = self.profile_times, self.profile_factors
        if times[0] != 0 or any(b <= a for a, b in zip(times, times[1:])):
            _fail("demand.profile_times", list(times), "increasing times [s] starting at 0")
        n = N_ARMS
        if len(factors) != n * len(times):
            _fail("demand.profile_factors", list(factors), f"{n} factors (lanes 1-{n}) per "
                  f"knot of demand.profile_times: {n * len(times)} numbers for its "
                  f"{len(times)} knots")
        top = max(self.lane_factors[j] * max(factors[j::n]) for j in range(n))
        if self.rate * top > MAX_LANE_RATE:
            _fail("demand.rate", self.rate, f"at most {_num(MAX_LANE_RATE)} veh/h per lane "
                  f"after demand.lane_factors x demand.profile_factors (here up to {_num(top)} "
                  "x the rate)")

    @property
    def varies(self) -> bool:
        """Some lane's rate changes over time (its profile factors are not all equal)."""
        return any(len(set(self.profile_factors[j::N_ARMS])) > 1 for j in range(N_ARMS))

    def lane_rates(self, lane: int) -> tuple[float, ...]:
        """[veh/h] lane ``lane``'s (1..4) rate at each knot of ``profile_times``."""
        base = self.rate * self.lane_factors[lane - 1]
        return tuple(base * f for f in self.profile_factors[lane - 1::N_ARMS])

    @property
    def total_rate(self) -> float:
        """[veh/h] the arrival rate summed over the four lanes, at its peak over time (the
        profile's largest knot: so rate x duration bounds a run's expected arrivals)."""
        f, lf = self.profile_factors, self.lane_factors
        return max(self.rate * sum(lf[j] * f[N_ARMS * k + j] for j in range(N_ARMS))
                   for k in range(len(self.profile_times)))


@dataclass(frozen=True)
class Timing:
    """Simulation step, traffic-light blocks, amber and the action delay (Sections II-A, III)."""

    # [s] T_S, SUMO step length (choice: SUMO's usual 0.1 s for IDM). [0.001, 1]: SUMO's
    # resolution is 1 ms; beyond 1 s the IDM integrates poorly (the paper world collides
    # at 0.5 s: vehicles step over the 5 m sensing range)
    step: float = bounded(0.1, 0.001, 1.0, "s")
    # [s] T_RL, traffic-light block length. [1, 300]: a block holds its amber and some green;
    # two 300 s blocks make a 10 min cycle, beyond any signal's (30-180 s)
    block: float = bounded(15.0, 1.0, 300.0, "s")
    # [s] T_alert, amber at the start of a block that changes pair. [0, 10]: amber runs 3-6 s
    amber: float = bounded(3.0, 0.0, 10.0, "s")
    # [blocks] d_a: the decision at block k applies at block k + d_a. [0, 10]: the paper's
    # 2; every pending decision doubles the information state's count (2^10 = 1024x)
    delay_blocks: int = bounded(2, 0, 10, "blocks")
    # The d_a decisions pending at k = 0, for blocks 0..d_a-1; empty: alternate from 13.
    initial_pending: tuple[Pair, ...] = field(default=(), metadata={"length": (0, 10)})

    def __post_init__(self) -> None:
        _validate(self, "timing")
        if abs(self.step * 1000 - round(self.step * 1000)) > 1e-9:
            _fail("timing.step", self.step, "a whole number of milliseconds (SUMO's resolution)")
        block_steps = whole_steps("timing.block", self.block, self.step)
        if self.amber > 0:
            amber_steps = whole_steps("timing.amber", self.amber, self.step)
            if amber_steps >= block_steps:
                _fail("timing.amber", self.amber, f"shorter than timing.block ({self.block} s)")
        pending = self.initial_pending
        if pending and len(pending) != self.delay_blocks:
            _fail("timing.initial_pending", [int(p) for p in pending],
                  f"empty or exactly timing.delay_blocks = {self.delay_blocks} pairs")

    @property
    def block_steps(self) -> int:
        """Steps per block, n = T_RL / T_S."""
        return round(self.block / self.step)

    @property
    def amber_steps(self) -> int:
        """Steps of amber, m = T_alert / T_S."""
        return round(self.amber / self.step)

    def pending_at_start(self) -> tuple[Pair, ...]:
        """The decisions for blocks 0..d_a-1 already taken at k = 0."""
        if self.initial_pending:
            return self.initial_pending
        return tuple(Pair.P13 if i % 2 == 0 else Pair.P24 for i in range(self.delay_blocks))


class RewardKind(enum.Enum):
    """The reward of block k, g_k, computed by the loop at its start t_k and its end
    t_{k+1} (``avsignal.reward.block_reward``, on every net: per signal over its incoming
    lanes j). W_j weighs lane j: ``reward.weights`` on the built-in net, ``reward.
    lane_weights`` on a user's net."""

    # the paper's Eq. 12 [veh]: ||W X_k||_1 - ||W X_{k+1}||_1, X the CZ counts
    PAPER = "paper"
    # sumo-rl's diff-waiting-time [s] (unscaled; sumo-rl divides by 100): sum_j W_j
    # (A_j(t_k) - A_j(t_{k+1})), A_j(t) the total time the vehicles in lane j's CZ at t
    # have spent at speed <= 0.1 m/s since their insertion (SUMO's accumulated waiting
    # time, its memory set to the run's duration)
    WAITING = "waiting"
    # minus the intersection's pressure at the block end [veh] (PressLight's, sumo-rl's
    # with the sign of its in-minus-out): -|sum_j W_j (X_j - E_j)| at t_{k+1}, E_j the
    # vehicles on the exit zone lane j's movement feeds (out{j}: straight through; on a
    # user's net the lanes lane j's links lead to, each shared among the lanes feeding it)
    PRESSURE = "pressure"
    # minus the halting vehicles at the block end [veh] (sumo-rl's queue): -||W H_{k+1}||_1,
    # H_j the CZ vehicles of lane j slower than 0.1 m/s
    QUEUE = "queue"
    # minus the vehicles in the control zones and in SUMO's insertion queues at the block
    # end [veh]: -||W (X_{k+1} + B_{k+1})||_1, B_j the arrivals due on lane j not yet
    # inserted (on a user's net: due on lane j's edge, shared among its lanes). Summed
    # over an episode it is minus the vehicle-time from the scheduled arrival to the CZ's
    # end over T_RL (Little's law): the total delay plus a constant, the starved lane's
    # included (the paper's difference telescopes to the last count; X alone saturates
    # at the CZ's jam capacity while the lane's backlog grows)
    COUNT = "count"


@dataclass(frozen=True)
class Reward:
    """The block reward: ``kind`` (:class:`RewardKind`), default the paper's
    g = ||W X_k||_1 - ||W X_{k+1}||_1 (Eq. 12), W diagonal."""

    # [-] per lane 1..4. [0, 100] each: relative lane priorities (the scale only scales the
    # reward), bounded so that |g| <= 4 x 100 x N_max keeps Q-values far from overflow
    weights: tuple[float, float, float, float] = bounded((1.0, 1.0, 1.0, 1.0), 0.0, 100.0)
    kind: RewardKind = RewardKind.PAPER  # paper | waiting | pressure | queue | count
    # [-] a user's net: W_j by incoming lane id (a table, ``[reward.lane_weights]``), 1 for
    # a lane not named; [0, 100] each, as ``weights``. Read only on a user's net, where
    # every id must be a signal's incoming lane (avsignal.netloop.NetSetup checks)
    lane_weights: tuple[tuple[str, float], ...] = field(
        default=(), metadata={"keyed": True, "bounds": Bounds(0.0, 100.0)})

    def __post_init__(self) -> None:
        _validate(self, "reward")


MAX_PATTERN_BLOCKS = 200  # [blocks] the longest cyclic pattern: 50 min, fixed's longest cycle


@dataclass(frozen=True)
class FixedTime:
    """The fixed-time controllers: ``fixed`` alternates the pair every ``period_blocks``
    blocks; ``cyclic`` repeats ``pattern``, block k green for pattern[k mod its length]."""

    # [blocks] m: blocks each pair stays green. [1, 100]: 100 x 15 s = 25 min of green
    period_blocks: int = bounded(1, 1, 100, "blocks")
    # [pairs] --controller cyclic: the pairs of one cycle, block after block, each 13 or 24.
    # 2-200 blocks (a cycle of at most 50 min, as fixed's longest) with both pairs in it (a
    # pattern that never switches starves a pair). Default (13, 24): strict alternation,
    # fixed with m = 1 (so configs from before the field read back unchanged)
    pattern: tuple[int, ...] = bounded((13, 24), 13, 24, "(13 or 24)",
                                       length=(2, MAX_PATTERN_BLOCKS))

    def __post_init__(self) -> None:
        p = self.pattern
        if (not isinstance(p, (list, tuple)) or not 2 <= len(p) <= MAX_PATTERN_BLOCKS
                or not all(_is_integer(x) and x in (13, 24) for x in p)
                or len({int(x) for x in p}) < 2):
            _fail("fixed.pattern", p, f"a list of 2 to {MAX_PATTERN_BLOCKS} pairs, each 13 "
                  "or 24, with both pairs in it (a pattern that never switches starves a pair)")
        _validate(self, "fixed")


class QPSolver(enum.Enum):
    """CasADi conic plugins the planner can use."""

    DAQP = "daqp"
    QPOASES = "qpoases"
    OSQP = "osqp"


_K = 1e8  # the largest penalty weight: 1e4 x the defaults, still 1e8 from float overflow


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings; the scenario's geometry and timing are given to :class:`Planner`.

    Penalty weights (the paper's K; not given there, choice). Feasible instances are solved
    with the constraints hard, which is what any exact penalty returns, so the weights only
    shape the fallbacks; they are also large enough that a relaxed feasible instance would
    not trade a violation for energy. Over 3000 random feasible P1 instances of the paper's
    scenario the energy's sensitivity to the crossing time was at most 0.41 m^2/s^4 at the
    window start (dJ*/dT; 0 once the AV stops and waits) and 0.16 at the window end
    (-dJ*/dT), so K1 = 2 and K2 = 10 are never worth trading. Lateness is priced higher:
    it runs into the next block, possibly red for the lane, and K2 = 10 keeps a late plan's
    acceleration near 2-4 m/s^2 (K2 = 100 gave ~12 m/s^2 to cross 1.3 s earlier). K1 only
    matters when the AV cannot stop before the line anyway. A P2 stop after t_stop is
    harmless (the AV still stops), hence k_tstop = 1. Speeding by s [m/s] over a horizon T
    buys about s T / v_max seconds; at K_vmax = 1e4 that is ~300x dearer than K2, so the
    fallbacks respect v_max, and K_vmin = 1e4 likewise keeps v >= 0. Every weight is in
    (0, 1e8]: positive (an exact penalty needs one) and small enough for the QP's scaling.
    """

    # [m] delta_a: P2 stops this far before the stop line. [0, 100], and < geometry.control_zone
    stop_offset: float = bounded(12.0, 0.0, 100.0, "m")
    # [-] N: piecewise-constant acceleration intervals per horizon. [2, 1000]: a QP of N
    # variables is solved per plan (~50-100 us at 50)
    n_intervals: int = bounded(50, 2, 1000)
    k_vmax: float = bounded(1e4, 0.0, _K, "m/s^2", lo_open=True)  # K_vmax: per m/s over v_max
    k_vmin: float = bounded(1e4, 0.0, _K, "m/s^2", lo_open=True)  # K_vmin: per m/s below 0
    # [m^2/s^4] K1: cost per s of crossing before the window
    k1_tcross: float = bounded(2.0, 0.0, _K, "m^2/s^4", lo_open=True)
    # [m^2/s^4] K2: cost per s of crossing after the window (P1)
    k2_tcross: float = bounded(10.0, 0.0, _K, "m^2/s^4", lo_open=True)
    # [m^2/s^4] cost per s of stopping after t_stop (P2; not in paper)
    k_tstop: float = bounded(1.0, 0.0, _K, "m^2/s^4", lo_open=True)
    # [s] shortest horizon planned; a shorter one is PASSED. (0, 60]: below a block
    min_horizon: float = bounded(0.5, 0.0, 60.0, "s", lo_open=True)
    # [s] golden-section tolerance on the fallback terminal time. [1e-6, 10]: the search
    # takes log(T_RL / tol) / 0.48 QP solves
    time_tol: float = bounded(0.01, 1e-6, 10.0, "s")
    # [m/s] slack above which a relaxed plan counts as RELAXED. [1e-12, 1]: above the QP
    # solver's precision, below a speed that matters
    violation_tol: float = bounded(1e-6, 1e-12, 1.0, "m/s")
    solver: QPSolver = QPSolver.DAQP  # casadi conic plugin: daqp (fastest), qpoases, osqp

    def __post_init__(self) -> None:
        _validate(self, "planner")


class AVMode(enum.Enum):
    """How AVs drive."""

    PLANNER = "planner"  # hear the broadcast and follow the paper's P1 / P2 plans
    IDM = "idm"  # no announcement: drive like HDVs (SUMO's IDM)
    # SUMO's own GLOSA device instead of the planner: it reads the installed program (the
    # committed plan, with real switch times) and adapts the AV's speed factor
    GLOSA = "glosa"


class AfterLine(enum.Enum):
    """How an AV regains v_max once past the stop line."""

    WORLD = "world"  # the paper world: jump; SUMO's world: its IDM (or avs.regain_accel)
    JUMP = "jump"  # v = v_max in one step (the paper: "a constant maximum speed profile")
    IDM = "idm"  # the world's IDM takes it back to v_max


class Planning(enum.Enum):
    """Which AVs plan their approach from the broadcast."""

    # the paper: an AV plans only while it leads (no vehicle within d_follow ahead) and
    # drops its plan for IDM when it closes within d_follow of a vehicle
    LEADERS = "leaders"
    # every AV in a control zone plans, against a prediction of the vehicle ahead of it (a
    # safe-following constraint in P1 / P2), and re-plans at every block start
    ALL = "all"


@dataclass(frozen=True)
class AVs:
    """The AVs' reaction to the broadcast (Section II-C)."""

    mode: AVMode = AVMode.PLANNER  # planner | idm | glosa
    planning: Planning = Planning.LEADERS  # leaders (the paper) | all
    # planning = all: the plan keeps the AV's front bumper no further than
    # follow_standstill behind where the rear bumper of the vehicle ahead was (predicted)
    # follow_time_gap earlier (Newell's car following; s_st + g v at a common speed v).
    # Default: the lag of SUMO's IDM discharge at tau = 5 s (avsignal.predict: 0.8 tau +
    # 0.5 s), so a plan can drive as the world's drivers do; SUMO's safe speed (the AV's own
    # IDM, time gap tau) overrides a plan that follows closer than the IDM would. [0, 30]
    follow_time_gap: float = bounded(4.5, 0.0, 30.0, "s")
    # [m] the bumper gap kept to the vehicle ahead at rest. [0, 50]: as driver.s0
    follow_standstill: float = bounded(2.0, 0.0, 50.0, "m")
    # [m] planning = all: an AV that can use no green stops this far before the line, as
    # the world's drivers do (the paper's delta_a, planner.stop_offset = 12 m, left the
    # first 12 m of every queue empty: tau 1.5 s, 50 % AVs, 5 seeds, waiting 39.3 against
    # 32.6 s at 1 m). [0, 100]: as planner.stop_offset
    follow_stop_offset: float = bounded(1.0, 0.0, 100.0, "m")
    # [m] planning = all: an AV re-plans as soon as the vehicle ahead is this far from its
    # predicted position (besides every block start). [0.1, 400]
    replan_band: float = bounded(10.0, 0.1, 400.0, "m")
    # [m] an AV this close to its leader drops its plan for IDM. [0, 200]: as driver.d_follow
    d_follow: float = bounded(5.0, 0.0, 200.0, "m")
    # [s] a green plan crosses at least this long after its green starts: a margin for
    # SUMO's Euler steps, since a planned AV's speed is commanded past SUMO's red check.
    # [0, 60] (the planner never lets the margins empty a window)
    green_margin: float = bounded(0.5, 0.0, 60.0, "s")
    # [s] a green plan crosses at least this long before its block ends, so that with the
    # next block's amber a slow crossing (an AV that waited at the line) clears the box
    # before the conflicting green. [0, 60]
    end_margin: float = bounded(3.0, 0.0, 60.0, "s")
    # [s] a green plan this long over with the AV still short of the line expires (SUMO's
    # safe speed held it behind a slower vehicle); the AV then follows IDM. [0, 600]
    late_tolerance: float = bounded(1.0, 0.0, 600.0, "s")
    # [m/s^2] past the line an AV regains v_max at this constant rate, then SUMO's IDM
    # drives it; 0: SUMO's IDM at once. The paper jumps to v_max at no cost in u^2; in
    # SUMO regaining costs ~1/2 a dv. Measured (50av, fixed, 1 h): at 0.5 or 1.0 m/s^2
    # lone AVs spend less, but followers close in, fall back and brake hard (2-18 AV
    # emergency-braking events an hour); with the IDM none. [0, 10]: as driver.accel
    regain_accel: float = bounded(0.0, 0.0, 10.0, "m/s^2")
    # P1 also prices regaining v_max after the line, linearly at regain_accel (off: the
    # paper's free-end P1; measured on a lone AV, pricing it made plans dip to cross fast)
    price_regain: bool = False
    # past the stop line: world | jump (paper world only) | idm. The jump is outside the
    # control-zone integral of u^2 (the paper's) but inside the trip's
    after_line: AfterLine = AfterLine.WORLD
    # [m] mode glosa: the GLOSA device's range to the light (the CZ: the plan is heard
    # there). [1, 2000]: as geometry.control_zone
    glosa_range: float = bounded(400.0, 1.0, 2000.0, "m")
    # [m/s] mode glosa: the lowest speed GLOSA coasts at towards a red light (SUMO's
    # default). [0, 50]: as geometry.v_max
    glosa_min_speed: float = bounded(5.0, 0.0, 50.0, "m/s")
    # [-] V2I loss: each broadcast reaches each AV independently with probability 1 -
    # v2i_loss (seeded); an AV that misses one keeps its plan, or drives as IDM. [0, 1]
    v2i_loss: float = bounded(0.0, 0.0, 1.0)
    # [s] V2I latency: a broadcast reaches the AVs this long after t_k. [0, 300]: as
    # timing.block; a whole number of timing.step, at most one block (Scenario)
    v2i_latency: float = bounded(0.0, 0.0, 300.0, "s")

    def __post_init__(self) -> None:
        _validate(self, "avs")


@dataclass(frozen=True)
class QLearning:
    """Tabular Watkins Q-learning over the discretised information state (Section III).

    Choices (the paper gives none): alpha = 0.1, a constant step for a non-stationary
    world (the demand is random, the other lanes' queues drift); gamma = 0.9, a horizon of
    about 10 blocks (150 s: several cycles, well past the d_a = 2 blocks before an action
    acts); epsilon decays exponentially from 1 to 0.05 with a time constant of 1000 blocks
    (about 4 simulated hours), so most of a 40 h budget is spent near-greedy. The CZ count
    of each lane is binned by ``count_edges`` (lower edges, the first 0): fine where one
    vehicle more changes the choice, coarse near the CZ's jam capacity (~57 vehicles).
    """

    alpha: float = bounded(0.1, 0.0, 1.0, lo_open=True)  # [-] learning rate, (0, 1]
    # [-] discount per block. [0, 0.999]: 0.999 is a horizon of 1000 blocks (~4 h); 1 makes
    # the undiscounted sum of a non-terminating task diverge
    gamma: float = bounded(0.9, 0.0, 0.999)
    epsilon_start: float = bounded(1.0, 0.0, 1.0)  # [-] exploration rate at block 0
    epsilon_end: float = bounded(0.05, 0.0, 1.0)  # [-] exploration floor
    # [blocks] time constant of the exponential decay. [1, 1e7]: beyond 1e7 blocks (~4.8
    # simulated years) nothing decays within any budget allowed
    epsilon_decay: float = bounded(1000.0, 1.0, 1e7, "blocks")
    # [veh] lower bin edges of X_k: increasing from 0, each <= 10000 (demand.n_max's
    # bound), at most 16 bins: the table holds up to bins^4 x 2^d_a states (16^4 = 65536)
    count_edges: tuple[int, ...] = bounded((0, 3, 8, 15, 25, 40), 0, 10_000, "veh",
                                           length=(1, 16))

    def __post_init__(self) -> None:
        _validate(self, "qlearning")
        e = self.count_edges
        if e[0] != 0 or any(b <= a for a, b in zip(e, e[1:])):
            _fail("qlearning.count_edges", list(e), "increasing integers starting at 0")

    def epsilon(self, block: int) -> float:
        """Exploration rate at training block ``block``."""
        return self.epsilon_end + (self.epsilon_start - self.epsilon_end) * math.exp(
            -block / self.epsilon_decay)


# [blocks] the largest training budget: 200,000 x 15 s = 833 simulated hours (~21x the
# paper's 40 h, ~2 h of wall time); a policy then holds at most one row per block
MAX_TRAINING_BLOCKS = 200_000


class Agent(enum.Enum):
    """Who learns: the paper's tabular agent, or a stable-baselines3 network."""

    QLEARNING = "qlearning"  # the paper's delayed-action Q-learning (Section III)
    DQN = "dqn"  # stable-baselines3's DQN (the extra '.[sb3]')
    PPO = "ppo"  # stable-baselines3's PPO (the extra '.[sb3]')


class ObservationKind(enum.Enum):
    """An agent's observation vector (:mod:`avsignal.observations`). N = demand.n_max,
    D = the episode's duration [s]."""

    # MultiDiscrete: X_1..X_4 in 0..N [veh], a_{k-d_a}..a_{k-1} in 0..1 (the paper's I_k)
    PAPER = "paper"
    # the same as a float32 Box: [0, N] each count, [0, 1] each decision
    PAPER_BOX = "paper-box"
    # float32 Box: X_1..X_4, H_1..H_4 (halting) and B_1..B_4 (due, not yet inserted) in
    # [0, N] [veh], the time since the last switch in [0, D] [s], a_{k-d_a}..a_{k-1} in
    # [0, 1]
    EXTENDED = "extended"


@dataclass(frozen=True)
class Deep:
    """The stable-baselines3 agents (``training.agent`` = dqn | ppo).

    Choices (measured against in the README's "Deep agents"): the extended observation,
    two hidden layers of 64 (SB3's default MLP), gamma = 0.95 per 15 s block (a horizon
    of ~20 blocks, 5 min, beyond the d_a blocks before an action acts); DQN explores
    linearly from 1 to 0.05 over its first 2400 blocks (10 simulated hours); PPO collects
    one episode (240 blocks) per update. One torch thread: runs reproduce exactly.
    """

    # paper | paper-box | extended; a deep agent sees a Box kind scaled into [0, 1]
    observation: ObservationKind = ObservationKind.EXTENDED
    # [-] discount per block. [0, 0.999], as qlearning.gamma
    gamma: float = bounded(0.95, 0.0, 0.999)
    # [-] Adam's step size. (0, 1]
    learning_rate: float = bounded(3e-4, 0.0, 1.0, lo_open=True)
    # [units] the hidden layers' widths, 1-4 layers of 1-1024
    net_arch: tuple[int, ...] = bounded((64, 64), 1, 1024, length=(1, 4))
    # [blocks] minibatch size of every gradient step (60: PPO's 240-block rollout splits
    # into 4 whole minibatches). [1, 100000]
    batch_size: int = bounded(60, 1, 100_000, "blocks")
    # [-] the reward's multiplier before the network sees it: rewards of order one train
    # best (the paper's is a few vehicles a block, waiting-time drops hundreds of s)
    reward_scale: float = bounded(0.1, 0.0, 1e3, lo_open=True)
    # [blocks] DQN: the replay buffer's capacity. [1, MAX_TRAINING_BLOCKS]
    dqn_buffer: int = bounded(50_000, 1, 200_000, "blocks")
    # [blocks] DQN: transitions gathered before the first gradient step
    dqn_learning_starts: int = bounded(480, 0, 200_000, "blocks")
    # [blocks] DQN: the exploration rate falls linearly from 1 to dqn_epsilon_end over
    # this many blocks (then stays)
    dqn_exploration_blocks: int = bounded(2400, 1, 200_000, "blocks")
    dqn_epsilon_end: float = bounded(0.05, 0.0, 1.0)  # [-] DQN's exploration floor
    # [blocks] DQN: how often the target network copies the online one
    dqn_target_update: int = bounded(480, 1, 200_000, "blocks")
    # [blocks] PPO: blocks gathered per update; checkpoints fall between updates, so
    # training.checkpoint_every must be a multiple of it. [2, 100000]
    ppo_n_steps: int = bounded(240, 2, 100_000, "blocks")
    ppo_n_epochs: int = bounded(10, 1, 1000)  # [-] PPO: passes over each rollout
    ppo_ent_coef: float = bounded(0.01, 0.0, 1.0)  # [-] PPO: the entropy bonus's weight
    threads: int = bounded(1, 1, 256)  # [-] torch's CPU threads (1: bit-for-bit repeatable)

    def __post_init__(self) -> None:
        _validate(self, "deep")


@dataclass(frozen=True)
class Training:
    """The training run: episodes that each start from an empty intersection, or the
    paper's one infinite-horizon run (``episode_blocks`` = 0).

    Default: episodes of one simulated hour, the evaluation horizon. Measured on 50av
    (40 h, seed 1): the infinite run took 36.7 min and its policy waited 203.5 +- 44.1 s on
    the held-out seeds; 1 h episodes took 6.3 min and gave 159.7 +- 4.1 s (fixed: 154.2).
    Oversaturated, SUMO's insertion backlog grows by ~340 vehicles an hour, so one endless
    run drifts into states no evaluation hour reaches, and slows SUMO ~10x. Each run (an
    episode, or the whole budget when ``episode_blocks`` = 0) must also satisfy
    :func:`run_blocks`.
    """

    # [blocks] budget: 9600 x 15 s = 40 simulated hours. [1, MAX_TRAINING_BLOCKS]
    blocks: int = bounded(9600, 1, MAX_TRAINING_BLOCKS, "blocks")
    # [blocks] episode length (1 h); 0: one run for the whole budget. [0, MAX_TRAINING_BLOCKS]
    episode_blocks: int = bounded(240, 0, MAX_TRAINING_BLOCKS, "blocks")
    # [blocks] checkpoint interval (240 = 1 simulated hour). [1, MAX_TRAINING_BLOCKS]
    checkpoint_every: int = bounded(240, 1, MAX_TRAINING_BLOCKS, "blocks")
    agent: Agent = Agent.QLEARNING  # qlearning (the paper) | dqn | ppo (see Deep)

    def __post_init__(self) -> None:
        _validate(self, "training")


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs besides the controller choice, the seed and the duration."""

    name: str = "50av"  # NAME_PATTERN: it names the run folders (runs/<name>/seed<N>)
    geometry: Geometry = field(default_factory=Geometry)
    driver: Driver = field(default_factory=Driver)
    demand: Demand = field(default_factory=Demand)
    timing: Timing = field(default_factory=Timing)
    reward: Reward = field(default_factory=Reward)
    fixed: FixedTime = field(default_factory=FixedTime)
    avs: AVs = field(default_factory=AVs)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    qlearning: QLearning = field(default_factory=QLearning)
    deep: Deep = field(default_factory=Deep)
    training: Training = field(default_factory=Training)

    def __post_init__(self) -> None:
        _validate(self, "")
        if self.avs.after_line is AfterLine.JUMP and not self.driver.paper:
            _fail("avs.after_line", "jump", "world or idm unless driver.model = paper (SUMO's "
                  "own checks cap a commanded speed's rise)")
        if self.driver.paper and self.avs.mode is AVMode.GLOSA:
            _fail("avs.mode", "glosa", "planner or idm with driver.model = paper (the loop "
                  "commands every speed there; SUMO's GLOSA device would be overridden)")
        avs, t = self.avs, self.timing
        if avs.mode is AVMode.GLOSA and (avs.v2i_loss > 0 or avs.v2i_latency > 0):
            _fail("avs.v2i_loss" if avs.v2i_loss > 0 else "avs.v2i_latency",
                  avs.v2i_loss if avs.v2i_loss > 0 else avs.v2i_latency,
                  "0 with avs.mode = glosa (SUMO's device reads the installed plan itself)")
        latency_steps = round(avs.v2i_latency / t.step)
        if abs(latency_steps * t.step - avs.v2i_latency) > 1e-9 * max(1.0, avs.v2i_latency):
            _fail("avs.v2i_latency", avs.v2i_latency, f"in [0, {_num(t.block)}] s and a "
                  f"whole number of timing.step ({_num(t.step)} s)")
        if latency_steps > t.block_steps:
            _fail("avs.v2i_latency", avs.v2i_latency, f"in [0, {_num(t.block)}] s: at most "
                  "one block (timing.block)")
        if self.demand.entry_speed_max > self.geometry.v_max:
            _fail("demand.entry_speed_max", self.demand.entry_speed_max,
                  f"<= geometry.v_max ({self.geometry.v_max} m/s)")
        t = self.training
        if t.agent is not Agent.QLEARNING and not t.episode_blocks:
            _fail("training.episode_blocks", 0, f"at least 1 with training.agent = "
                  f"{t.agent.value} (a deep agent resumes at an episode's start)")
        if t.agent is not Agent.QLEARNING and t.checkpoint_every % t.episode_blocks:
            _fail("training.checkpoint_every", t.checkpoint_every,
                  f"a multiple of training.episode_blocks ({t.episode_blocks}) with "
                  f"training.agent = {t.agent.value} (a deep agent resumes at an episode's "
                  "start)")
        if t.agent is Agent.PPO and t.blocks % self.deep.ppo_n_steps:
            _fail("training.blocks", t.blocks, f"a multiple of deep.ppo_n_steps "
                  f"({self.deep.ppo_n_steps} blocks) with training.agent = ppo (PPO "
                  "collects whole rollouts)")
        if t.agent is Agent.PPO and t.checkpoint_every % self.deep.ppo_n_steps:
            _fail("training.checkpoint_every", t.checkpoint_every,
                  f"a multiple of deep.ppo_n_steps ({self.deep.ppo_n_steps} blocks) with "
                  "training.agent = ppo (checkpoints fall between PPO's updates)")
        if self.planner.stop_offset >= self.geometry.control_zone:
            _fail("planner.stop_offset", self.planner.stop_offset,
                  f"< geometry.control_zone ({self.geometry.control_zone} m)")

    @property
    def jump_after_line(self) -> bool:
        """AVs take v_max in one step past the stop line (the paper's reading)."""
        a = self.avs.after_line
        return a is AfterLine.JUMP or (a is AfterLine.WORLD and self.driver.paper)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data (pairs as 13 / 24)."""
        return plain(dataclasses.asdict(self))


def plain(obj: Any) -> Any:
    """``obj`` (dicts, lists, tuples, enums, paths) as JSON-ready data."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, enum.IntEnum):
        return int(obj)
    if isinstance(obj, enum.Enum):
        return obj.value
    return obj


# --- run-level limits --------------------------------------------------------------------
# [s] the longest run: 7 days of simulated time, 4x the paper's 40 h training run (longer
# is a sign of hours given as seconds)
MAX_DURATION = 7 * 86_400.0
# [veh] the most arrivals a run may expect (rate x lane factors x duration): the demand,
# the route file and the vehicle records are built up front, ~1 kB each in Python
# (measured: 576,454 arrivals took 517 MB), so at most about 0.5 GB
MAX_ARRIVALS = 500_000


def check_seed(seed: Any, where: str = "--seed") -> int:
    """A run seed: an integer in [0, 2^32 - 1], what numpy and the vector envs of
    gymnasium and SB3 draw. numpy's SeedSequence gets it whole; SUMO's --seed, a C int,
    gets its 32-bit two's complement (:func:`avsignal.sumo.sumo_seed`)."""
    if not _is_integer(seed) or not 0 <= seed < 2**32:
        _fail(where, seed, "an integer in [0, 2^32 - 1]")
    return int(seed)


def run_blocks(scenario: Scenario, duration: Any, where: str = "--duration") -> int:
    """The number of blocks of a run of ``duration`` [s]: a whole positive number of
    blocks, at most MAX_DURATION, and no more than MAX_ARRIVALS expected arrivals."""
    t = scenario.timing
    n = whole_steps(where, duration, t.block, "timing.block")
    if duration > MAX_DURATION:
        _fail(where, duration, f"at most {_num(MAX_DURATION)} s (7 days of simulated time)")
    rate = scenario.demand.total_rate
    if rate * duration / 3600.0 > MAX_ARRIVALS:
        _fail(where, duration, f"at most {math.floor(MAX_ARRIVALS * 3600.0 / rate):d} s at "
              f"{_num(rate)} veh/h in all (demand.rate x demand.lane_factors): more than "
              f"{MAX_ARRIVALS} arrivals are not built up front")
    return n


SCENARIOS: dict[str, Scenario] = {
    "50av": Scenario(name="50av", demand=Demand(av_share=0.5)),
    "hdv": Scenario(name="hdv", demand=Demand(av_share=0.0)),
    # the paper's own world: its Section II-B driver commanded by the loop
    "paper-50av": Scenario(name="paper-50av", demand=Demand(av_share=0.5),
                           driver=Driver(model=DriverModel.PAPER)),
    "paper-hdv": Scenario(name="paper-hdv", demand=Demand(av_share=0.0),
                          driver=Driver(model=DriverModel.PAPER)),
}
# Beyond the paper, 50 % AVs, in both worlds (paper-*: the paper's driver). A lane of the
# paper's world discharges ~1800 veh/h of green, ~720 veh/h under alternation (12 s of
# green in every 30 s cycle), so each profile below keeps every lane under 720 veh/h at
# every instant: fixed time stays undersaturated there, and a controller's gain comes from
# where it puts the green. (SUMO's world at tau = 5 s passes ~350 veh/h a lane under
# alternation: its busy lanes are oversaturated in all three, as by the paper's 450.)
_DEMANDS = {
    # lanes 1 and 3 at 450 veh/h, 2 and 4 at 135 (experiments/paper/50av-asym.toml)
    "asym": Demand(av_share=0.5, lane_factors=(1.0, 0.3, 1.0, 0.3)),
    # a tidal hour: lanes 1 and 3 rise linearly from 150 to 600 veh/h while 2 and 4 fall
    # from 600 to 150 (then hold). The busier pair's share moves from 80 % to 20 %; the
    # busiest lane stays at 600 < 720 veh/h, and the two pairs' critical flows sum to 750
    # veh/h at every instant (Y = 750 / 1800 = 0.42, the paper's 900 gives 0.5)
    "tidal": Demand(av_share=0.5, rate=600.0, profile_times=(0.0, 3600.0),
                    profile_factors=(0.25, 1.0, 0.25, 1.0, 1.0, 0.25, 1.0, 0.25)),
    # a peak hour: every lane from 225 veh/h at 0 to 675 at 30 min and back to 225 at 60 min
    # (then holds): the paper's 450 veh/h on average over the hour, 94 % of alternation's
    # 720 veh/h at the peak (Y = 0.75), so queues grow around the peak and drain after it
    "peak": Demand(av_share=0.5, profile_times=(0.0, 1800.0, 3600.0),
                   profile_factors=(0.5,) * 4 + (1.5,) * 4 + (0.5,) * 4),
}
for _name, _demand in _DEMANDS.items():
    SCENARIOS[_name] = Scenario(name=_name, demand=_demand)
    SCENARIOS[f"paper-{_name}"] = Scenario(name=f"paper-{_name}", demand=_demand,
                                           driver=Driver(model=DriverModel.PAPER))
del _name, _demand


def scenario(name: str, where: str = "scenario") -> Scenario:
    """A named scenario carrying the paper's parameters."""
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        _fail(where, name, f"one of {', '.join(SCENARIOS)}")


def _build(cls: type, data: dict[str, Any], where: str, base: Any) -> Any:
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    bad = [k for k in data if not isinstance(k, str) or k not in names]
    if bad:
        prefix = f"{where}." if where else ""
        _fail(f"{prefix}{bad[0]}", data[bad[0]], f"a known key; known: {', '.join(names)}")
    changes = {}
    for name, value in data.items():
        sub = f"{where}.{name}" if where else name
        hint = hints[name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                _fail(sub, value, "a table")
            changes[name] = _build(hint, value, sub, getattr(base, name))
        else:
            changes[name] = value  # checked by the dataclass's own __post_init__
    return dataclasses.replace(base, **changes)


def scenario_from_dict(data: Any, base: Scenario | None = None) -> Scenario:
    """A scenario from plain data (TOML tables or ``config.json``), validated.

    A top-level ``base`` key names the scenario to start from (default ``50av``).
    """
    if not isinstance(data, dict):
        _fail("scenario", data, "a table of the configuration's sections")
    data = dict(data)
    if base is None:
        base = scenario(data.pop("base", "50av"), where="base")
    return _build(Scenario, data, "", base)


def stored_scenario(data: Any, where: str) -> Scenario:
    """The scenario a policy or checkpoint file stored (its ``scenario`` table, today's
    defaults for fields it predates); a ConfigError naming the file and the field."""
    try:
        return scenario_from_dict(data, base=Scenario())
    except ConfigError as exc:
        raise ConfigError(f"{where}: scenario.{exc}") from None


MAX_TOML_BYTES = 1 << 20  # [bytes] a scenario file is a few hundred bytes; 1 MiB is plenty


def read_toml(path: Path, where: str) -> dict[str, Any]:
    """The tables of a TOML file of at most MAX_TOML_BYTES; a one-line ConfigError naming
    ``where`` and the file otherwise."""
    from avsignal.files import read_limited

    raw = read_limited(path, where, MAX_TOML_BYTES, "a readable TOML file")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        why = str(exc).splitlines()[0].split("; use sys.")[0][:160]
        _fail(where, str(path), f"valid TOML ({why})")


@dataclass(frozen=True)
class NetFiles:
    """A user's own net and its routes: a --config TOML's ``[net]`` table (``file`` and
    ``routes``, paths relative to the TOML's folder, as ``--net`` and ``--routes``; and
    ``av_types``, the vTypes whose vehicles are AVs, as ``--av-type``)."""

    net: Path
    routes: Path
    av_types: tuple[str, ...] = ()


def load_config(path: str | Path) -> tuple[Scenario, NetFiles | None]:
    """A --config TOML: its scenario (:func:`load_toml`) and its ``[net]`` table, if any."""
    path = Path(path)
    data = read_toml(path, "--config")
    table = data.pop("net", None)
    if table is None:
        return load_toml(path), None
    av_types = table.pop("av_types", []) if isinstance(table, dict) else []
    if not isinstance(table, dict) or set(table) != {"file", "routes"} or not all(
            isinstance(v, str) and v for v in table.values()):
        _fail("net", table, "a table of file = \"NET.net.xml\" and routes = "
              "\"ROUTES.rou.xml\" (paths relative to the TOML file), and optionally "
              "av_types = [\"VTYPE\", ...]")
    if not isinstance(av_types, list) or not all(isinstance(v, str) and v for v in av_types):
        _fail("net.av_types", av_types, "a list of vType ids of the routes (strings)")
    files = NetFiles(path.parent / table["file"], path.parent / table["routes"],
                     tuple(av_types))
    if "name" not in data and not NAME_PATTERN.fullmatch(path.stem):
        _fail("name", path.stem, f"{NAME_RULE}; it is the file's name unless the file sets "
              "name = \"...\"")
    data.setdefault("name", path.stem)
    return scenario_from_dict(data), files


def load_toml(path: str | Path) -> Scenario:
    """A scenario from a TOML file whose tables mirror the dataclasses above.

    Unless the file sets ``name``, the scenario is named after the file (``tau1.5.toml``
    -> ``tau1.5``), so that a modified scenario is never reported as the base one.
    """
    path = Path(path)
    data = read_toml(path, "--config")
    if "name" not in data and not NAME_PATTERN.fullmatch(path.stem):
        _fail("name", path.stem, f"{NAME_RULE}; it is the file's name unless the file sets "
              "name = \"...\"")
    data.setdefault("name", path.stem)
    return scenario_from_dict(data)
