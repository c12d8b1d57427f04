"""Scenario configuration: frozen, validated dataclasses, named scenarios and TOML loading.

Every physical field carries its unit. Values the paper leaves open (see
``../shared/paper/PAPER.md``) are marked "choice" with the reason in the field comment.
A bad value raises :class:`ConfigError` naming the field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration value outside what is allowed; the message is one line."""


class Pair(enum.IntEnum):
    """A pair of opposite, non-conflicting arms that share a green (Section III-A.2)."""

    P13 = 13
    P24 = 24

    @property
    def lanes(self) -> tuple[int, int]:
        """The two arms (1..4) of the pair."""
        return (1, 3) if self is Pair.P13 else (2, 4)

    @property
    def other(self) -> Pair:
        """The conflicting pair."""
        return Pair.P24 if self is Pair.P13 else Pair.P13

    @classmethod
    def parse(cls, value: Any, where: str) -> Pair:
        """A pair from 13 / 24 (int or string), else a ConfigError naming ``where``."""
        try:
            return cls(int(value))
        except (TypeError, ValueError):
            raise ConfigError(f"{where}={value!r}: must be 13 or 24") from None


def _fail(where: str, value: Any, allowed: str) -> typing.NoReturn:
    raise ConfigError(f"{where}={value!r}: must be {allowed}")


def _check_number(name: str, value: Any, *, positive: bool = True) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (value <= 0 if positive else value < 0):
        _fail(name, value, "a finite number > 0" if positive else "a finite number >= 0")


def _per_lane(where: str, value: Any) -> tuple[float, float, float, float]:
    """Four finite numbers >= 0, one per lane 1..4, as floats."""
    try:
        f = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        f = ()
    if len(f) != 4 or not all(math.isfinite(x) and x >= 0 for x in f):
        _fail(where, list(f) if f else value, "4 finite numbers >= 0, one per lane")
    return f


def whole_steps(where: str, duration: float, step: float, unit: str = "the step") -> int:
    """``duration`` as an integer number of ``step``; a ConfigError if it is not a multiple."""
    if not math.isfinite(duration) or duration <= 0:
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s)")
    n = round(duration / step)
    if n < 1 or abs(n * step - duration) > 1e-9 * max(1.0, duration):
        _fail(where, duration, f"a whole positive multiple of {unit} ({step} s)")
    return n


def _integer(where: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        _fail(where, value, f"an integer >= {minimum}")


@dataclass(frozen=True)
class Geometry:
    """The intersection of Section II-A: one lane per arm, straight through only."""

    control_zone: float = 400.0  # [m] L_C: CZ length, lane entry to stop line
    box: float = 30.0  # [m] L_M: side of the square merging zone (the junction box)
    exit_zone: float = 400.0  # [m] L_E: EZ length after the box
    v_max: float = 13.0  # [m/s] speed limit, also the free-flow speed v_free

    def __post_init__(self) -> None:
        for name in ("control_zone", "box", "exit_zone", "v_max"):
            _check_number(f"geometry.{name}", getattr(self, name))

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
    accel: float = 2.6  # [m/s^2] u_max, IDM maximum acceleration (choice, see above)
    decel: float = 4.5  # [m/s^2] IDM comfortable deceleration b = u_min (choice, see above)
    emergency_decel: float = 9.0  # [m/s^2] SUMO's physical braking limit (its default)
    min_gap: float = 2.0  # [m] s0, IDM jam distance
    tau: float = 5.0  # [s] T, IDM safety time gap
    delta: float = 4.0  # [-] IDM acceleration exponent
    length: float = 5.0  # [m] vehicle length (SUMO's passenger default)
    # --- the paper model only (driver.model = "paper") ---
    d_follow: float = 5.0  # [m] sensing range: leader and red light felt only this close
    epsilon: float = 1.6  # [m] eps of the regularised gap term s*^2 / (s^2 + eps^2)
    delta_v: DeltaV = DeltaV.PAPER  # paper | treiber: sign of Delta v in s*
    # --- both worlds ---
    integration: Integration = Integration.EULER  # euler | ballistic (SUMO's step method)
    insertion: Insertion = Insertion.WORLD  # world | full | overlap

    def __post_init__(self) -> None:
        for name, cls in (("model", DriverModel), ("delta_v", DeltaV),
                          ("integration", Integration), ("insertion", Insertion)):
            if not isinstance(getattr(self, name), cls):
                object.__setattr__(self, name, _enum(f"driver.{name}", getattr(self, name), cls))
        for name in ("accel", "decel", "emergency_decel", "tau", "delta", "length"):
            _check_number(f"driver.{name}", getattr(self, name))
        for name in ("min_gap", "d_follow", "epsilon"):
            _check_number(f"driver.{name}", getattr(self, name), positive=False)
        if self.emergency_decel < self.decel:
            _fail("driver.emergency_decel", self.emergency_decel, f">= driver.decel ({self.decel})")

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


@dataclass(frozen=True)
class Demand:
    """Seeded Poisson arrivals, one independent stream per lane (Section IV)."""

    rate: float = 450.0  # [veh/h] lambda, Poisson arrival rate per lane
    av_share: float = 0.5  # [-] probability that an arrival is an AV
    entry_speed_min: float = 9.0  # [m/s] entry speed is uniform in [min, max]
    entry_speed_max: float = 11.0  # [m/s]
    n_max: int = 100  # [veh] N_max: arrivals are held while this many are inside
    # [-] lane j's rate is rate * lane_factors[j - 1] (the paper's: 1 on every lane)
    lane_factors: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate >= 0):
            _fail("demand.rate", self.rate, "a finite number >= 0 [veh/h]")
        object.__setattr__(self, "lane_factors",
                           _per_lane("demand.lane_factors", self.lane_factors))
        if not (0.0 <= self.av_share <= 1.0):
            _fail("demand.av_share", self.av_share, "in [0, 1]")
        if not (0.0 <= self.entry_speed_min <= self.entry_speed_max):
            _fail("demand.entry_speed_min", self.entry_speed_min,
                  f"in [0, demand.entry_speed_max = {self.entry_speed_max}]")
        if not math.isfinite(self.entry_speed_max):
            _fail("demand.entry_speed_max", self.entry_speed_max, "finite")
        _integer("demand.n_max", self.n_max, 1)


@dataclass(frozen=True)
class Timing:
    """Simulation step, traffic-light blocks, amber and the action delay (Sections II-A, III)."""

    step: float = 0.1  # [s] T_S, SUMO step length (choice: SUMO's usual 0.1 s for IDM)
    block: float = 15.0  # [s] T_RL, traffic-light block length
    amber: float = 3.0  # [s] T_alert, amber at the start of a block that changes pair
    delay_blocks: int = 2  # [blocks] d_a: the decision at block k applies at block k + d_a
    # The d_a decisions pending at k = 0, for blocks 0..d_a-1; empty: alternate from 13.
    initial_pending: tuple[Pair, ...] = ()

    def __post_init__(self) -> None:
        _check_number("timing.step", self.step)
        if abs(self.step * 1000 - round(self.step * 1000)) > 1e-9:
            _fail("timing.step", self.step, "a whole number of milliseconds (SUMO's resolution)")
        _check_number("timing.block", self.block)
        _integer("timing.delay_blocks", self.delay_blocks, 0)
        block_steps = whole_steps("timing.block", self.block, self.step)
        if not (math.isfinite(self.amber) and self.amber >= 0):
            _fail("timing.amber", self.amber, "a finite number >= 0")
        if self.amber > 0:
            amber_steps = whole_steps("timing.amber", self.amber, self.step)
            if amber_steps >= block_steps:
                _fail("timing.amber", self.amber, f"shorter than timing.block ({self.block} s)")
        pending = tuple(
            Pair.parse(p, f"timing.initial_pending[{i}]")
            for i, p in enumerate(self.initial_pending)
        )
        object.__setattr__(self, "initial_pending", pending)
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


@dataclass(frozen=True)
class Reward:
    """Reward g = ||W X_k||_1 - ||W X_{k+1}||_1 (Eq. 12), W diagonal."""

    weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)  # [-] per lane 1..4

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", _per_lane("reward.weights", self.weights))


@dataclass(frozen=True)
class FixedTime:
    """The fixed-time controller: the pair alternates every ``period_blocks`` blocks."""

    period_blocks: int = 1  # [blocks] m: blocks each pair stays green

    def __post_init__(self) -> None:
        _integer("fixed.period_blocks", self.period_blocks, 1)


class QPSolver(enum.Enum):
    """CasADi conic plugins the planner can use."""

    DAQP = "daqp"
    QPOASES = "qpoases"
    OSQP = "osqp"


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
    fallbacks respect v_max, and K_vmin = 1e4 likewise keeps v >= 0.
    """

    stop_offset: float = 12.0  # [m] delta_a: P2 stops this far before the stop line
    n_intervals: int = 50  # [-] N: piecewise-constant acceleration intervals per horizon
    k_vmax: float = 1e4  # [m/s^2] K_vmax: cost per m/s of the peak excess over v_max
    k_vmin: float = 1e4  # [m/s^2] K_vmin: cost per m/s of the peak negative speed
    k1_tcross: float = 2.0  # [m^2/s^4] K1: cost per s of crossing before the window
    k2_tcross: float = 10.0  # [m^2/s^4] K2: cost per s of crossing after the window (P1)
    k_tstop: float = 1.0  # [m^2/s^4] cost per s of stopping after t_stop (P2; not in paper)
    min_horizon: float = 0.5  # [s] shortest horizon planned; a shorter one is PASSED
    time_tol: float = 0.01  # [s] golden-section tolerance on the fallback terminal time
    violation_tol: float = 1e-6  # [m/s] slack above which a relaxed plan counts as RELAXED
    solver: QPSolver = QPSolver.DAQP  # casadi conic plugin: daqp (fastest), qpoases, osqp

    def __post_init__(self) -> None:
        _check_number("planner.stop_offset", self.stop_offset, positive=False)
        n = self.n_intervals
        if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 1000:
            _fail("planner.n_intervals", n, "an integer in [2, 1000]")
        for name in ("k_vmax", "k_vmin", "k1_tcross", "k2_tcross", "k_tstop", "min_horizon",
                     "time_tol", "violation_tol"):
            _check_number(f"planner.{name}", getattr(self, name))
        if not isinstance(self.solver, QPSolver):
            object.__setattr__(self, "solver", _enum("planner.solver", self.solver, QPSolver))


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


@dataclass(frozen=True)
class AVs:
    """The AVs' reaction to the broadcast (Section II-C)."""

    mode: AVMode = AVMode.PLANNER  # planner | idm | glosa
    d_follow: float = 5.0  # [m] an AV this close to its leader drops its plan for IDM
    # [s] a green plan crosses at least this long after its green starts: a margin for
    # SUMO's Euler steps, since a planned AV's speed is commanded past SUMO's red check
    green_margin: float = 0.5
    # [s] a green plan crosses at least this long before its block ends, so that with the
    # next block's amber a slow crossing (an AV that waited at the line) clears the box
    # before the conflicting green
    end_margin: float = 3.0
    # [s] a green plan this long over with the AV still short of the line expires (SUMO's
    # safe speed held it behind a slower vehicle); the AV then follows IDM
    late_tolerance: float = 1.0
    # [m/s^2] past the line an AV regains v_max at this constant rate, then SUMO's IDM
    # drives it; 0: SUMO's IDM at once. The paper jumps to v_max at no cost in u^2; in
    # SUMO regaining costs ~1/2 a dv. Measured (50av, fixed, 1 h): at 0.5 or 1.0 m/s^2
    # lone AVs spend less, but followers close in, fall back and brake hard (2-18 AV
    # emergency-braking events an hour); with the IDM none.
    regain_accel: float = 0.0
    # P1 also prices regaining v_max after the line, linearly at regain_accel (off: the
    # paper's free-end P1; measured on a lone AV, pricing it made plans dip to cross fast)
    price_regain: bool = False
    # past the stop line: world | jump (paper world only) | idm. The jump is outside the
    # control-zone integral of u^2 (the paper's) but inside the trip's
    after_line: AfterLine = AfterLine.WORLD
    # [m] mode glosa: the GLOSA device's range to the light (the CZ: the plan is heard there)
    glosa_range: float = 400.0
    # [m/s] mode glosa: the lowest speed GLOSA coasts at towards a red light (SUMO's default)
    glosa_min_speed: float = 5.0

    def __post_init__(self) -> None:
        if not isinstance(self.mode, AVMode):
            object.__setattr__(self, "mode", _enum("avs.mode", self.mode, AVMode))
        if not isinstance(self.after_line, AfterLine):
            object.__setattr__(self, "after_line",
                               _enum("avs.after_line", self.after_line, AfterLine))
        for name in ("d_follow", "green_margin", "end_margin", "late_tolerance"):
            _check_number(f"avs.{name}", getattr(self, name), positive=False)
        _check_number("avs.regain_accel", self.regain_accel, positive=False)
        _check_number("avs.glosa_range", self.glosa_range)
        _check_number("avs.glosa_min_speed", self.glosa_min_speed, positive=False)
        if not isinstance(self.price_regain, bool):
            _fail("avs.price_regain", self.price_regain, "true or false")


def _enum(where: str, value: Any, cls: type[enum.Enum]) -> Any:
    try:
        return cls(value)
    except ValueError:
        _fail(where, value, f"one of {', '.join(str(m.value) for m in cls)}")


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

    alpha: float = 0.1  # [-] learning rate
    gamma: float = 0.9  # [-] discount per block
    epsilon_start: float = 1.0  # [-] exploration rate at block 0
    epsilon_end: float = 0.05  # [-] exploration floor
    epsilon_decay: float = 1000.0  # [blocks] time constant of the exponential decay
    count_edges: tuple[int, ...] = (0, 3, 8, 15, 25, 40)  # [veh] lower bin edges of X_k

    def __post_init__(self) -> None:
        for name in ("alpha", "gamma"):
            v = getattr(self, name)
            if not (0.0 < v <= 1.0) if name == "alpha" else not (0.0 <= v < 1.0):
                _fail(f"qlearning.{name}", v, "in (0, 1]" if name == "alpha" else "in [0, 1)")
        for name in ("epsilon_start", "epsilon_end"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                _fail(f"qlearning.{name}", getattr(self, name), "in [0, 1]")
        _check_number("qlearning.epsilon_decay", self.epsilon_decay)
        e = self.count_edges
        if not e or e[0] != 0 or any(b <= a for a, b in zip(e, e[1:])):
            _fail("qlearning.count_edges", list(e), "increasing integers starting at 0")

    def epsilon(self, block: int) -> float:
        """Exploration rate at training block ``block``."""
        return self.epsilon_end + (self.epsilon_start - self.epsilon_end) * math.exp(
            -block / self.epsilon_decay)


@dataclass(frozen=True)
class Training:
    """The training run: episodes that each start from an empty intersection, or the
    paper's one infinite-horizon run (``episode_blocks`` = 0).

    Default: episodes of one simulated hour, the evaluation horizon. Measured on 50av
    (40 h, seed 1): the infinite run took 36.7 min and its policy waited 203.5 +- 44.1 s on
    the held-out seeds; 1 h episodes took 6.3 min and gave 159.7 +- 4.1 s (fixed: 154.2).
    Oversaturated, SUMO's insertion backlog grows by ~340 vehicles an hour, so one endless
    run drifts into states no evaluation hour reaches, and slows SUMO ~10x.
    """

    blocks: int = 9600  # [blocks] budget: 9600 x 15 s = 40 simulated hours
    episode_blocks: int = 240  # [blocks] episode length (1 h); 0: one run for the whole budget
    checkpoint_every: int = 240  # [blocks] checkpoint interval (240 = 1 simulated hour)

    def __post_init__(self) -> None:
        _integer("training.blocks", self.blocks, 1)
        _integer("training.episode_blocks", self.episode_blocks, 0)
        _integer("training.checkpoint_every", self.checkpoint_every, 1)


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs besides the controller choice, the seed and the duration."""

    name: str = "50av"
    geometry: Geometry = field(default_factory=Geometry)
    driver: Driver = field(default_factory=Driver)
    demand: Demand = field(default_factory=Demand)
    timing: Timing = field(default_factory=Timing)
    reward: Reward = field(default_factory=Reward)
    fixed: FixedTime = field(default_factory=FixedTime)
    avs: AVs = field(default_factory=AVs)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    qlearning: QLearning = field(default_factory=QLearning)
    training: Training = field(default_factory=Training)

    def __post_init__(self) -> None:
        if not self.name or not all(c.isalnum() or c in "-_." for c in self.name):
            _fail("name", self.name, "a non-empty name of letters, digits, '-', '_' or '.'")
        if self.avs.after_line is AfterLine.JUMP and not self.driver.paper:
            _fail("avs.after_line", "jump", "world or idm unless driver.model = paper (SUMO's "
                  "own checks cap a commanded speed's rise)")
        if self.driver.paper and self.avs.mode is AVMode.GLOSA:
            _fail("avs.mode", "glosa", "planner or idm with driver.model = paper (the loop "
                  "commands every speed there; SUMO's GLOSA device would be overridden)")
        if self.demand.entry_speed_max > self.geometry.v_max:
            _fail("demand.entry_speed_max", self.demand.entry_speed_max,
                  f"<= geometry.v_max ({self.geometry.v_max} m/s)")

    @property
    def jump_after_line(self) -> bool:
        """AVs take v_max in one step past the stop line (the paper's reading)."""
        a = self.avs.after_line
        return a is AfterLine.JUMP or (a is AfterLine.WORLD and self.driver.paper)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data (pairs as 13 / 24)."""
        return _plain(dataclasses.asdict(self))


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, enum.IntEnum):
        return int(obj)
    if isinstance(obj, enum.Enum):
        return obj.value
    return obj


SCENARIOS: dict[str, Scenario] = {
    "50av": Scenario(name="50av", demand=Demand(av_share=0.5)),
    "hdv": Scenario(name="hdv", demand=Demand(av_share=0.0)),
    # the paper's own world: its Section II-B driver commanded by the loop
    "paper-50av": Scenario(name="paper-50av", demand=Demand(av_share=0.5),
                           driver=Driver(model=DriverModel.PAPER)),
    "paper-hdv": Scenario(name="paper-hdv", demand=Demand(av_share=0.0),
                          driver=Driver(model=DriverModel.PAPER)),
}


def scenario(name: str) -> Scenario:
    """A named scenario carrying the paper's parameters."""
    try:
        return SCENARIOS[name]
    except KeyError:
        _fail("scenario", name, f"one of {', '.join(SCENARIOS)}")


def _coerce(where: str, value: Any, hint: Any) -> Any:
    """``value`` checked against the annotation ``hint`` (TOML / JSON types only)."""
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            _fail(where, value, "true or false")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(where, value, "a number")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(where, value, "an integer")
        return value
    if hint is str:
        if not isinstance(value, str):
            _fail(where, value, "a string")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            _fail(where, value, "a list")
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{where}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(value) != len(args):
            _fail(where, value, f"a list of {len(args)} values")
        return tuple(_coerce(f"{where}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args)))
    if hint is Pair:
        return Pair.parse(value, where)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return _enum(where, value, hint)
    if origin in (typing.Union, types.UnionType):
        raise AssertionError(f"no unions in config fields ({where})")
    raise AssertionError(f"unhandled config type {hint!r} at {where}")


def _build(cls: type, data: dict[str, Any], where: str, base: Any) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        prefix = f"{where}." if where else ""
        _fail(f"{prefix}{unknown[0]}", data[unknown[0]], f"a known key; known: {', '.join(names)}")
    changes = {}
    for name, value in data.items():
        sub = f"{where}.{name}" if where else name
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                _fail(sub, value, "a table")
            changes[name] = _build(hint, value, sub, getattr(base, name))
        else:
            changes[name] = _coerce(sub, value, hint)
    return dataclasses.replace(base, **changes)


def scenario_from_dict(data: dict[str, Any], base: Scenario | None = None) -> Scenario:
    """A scenario from plain data (TOML tables or ``config.json``), validated.

    A top-level ``base`` key names the scenario to start from (default ``50av``).
    """
    data = dict(data)
    if base is None:
        base_name = data.pop("base", "50av")
        if not isinstance(base_name, str):
            _fail("base", base_name, f"one of {', '.join(SCENARIOS)}")
        base = scenario(base_name)
    return _build(Scenario, data, "", base)


def load_toml(path: str | Path) -> Scenario:
    """A scenario from a TOML file whose tables mirror the dataclasses above.

    Unless the file sets ``name``, the scenario is named after the file (``tau1.5.toml``
    -> ``tau1.5``), so that a modified scenario is never reported as the base one.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        _fail("--config", str(path), f"valid TOML ({exc})")
    except OSError as exc:
        _fail("--config", str(path), f"a readable TOML file ({exc.strerror})")
    data.setdefault("name", path.stem)
    return scenario_from_dict(data)
