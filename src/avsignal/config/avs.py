"""The ``[avs]`` section: how the AVs react to the broadcast (planner, IDM or GLOSA), who
plans, the V2I link."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from avsignal.config.base import _fail, _num, _validate, bounded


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
    # Default: the lag of SUMO's IDM discharge at tau = 5 s (avsignal.avs.predict: 0.8 tau +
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


def v2i_latency_steps(latency: float, step: float, block_steps: int) -> int:
    """``avs.v2i_latency`` [s] in whole steps of ``step`` [s], on any net: the channel
    delays a broadcast by whole steps and by at most one block (``block_steps``), so that
    broadcasts arrive in the order sent; else a ConfigError naming the field."""
    n = round(latency / step)
    block = _num(round(step * block_steps, 9))
    if abs(n * step - latency) > 1e-9 * max(1.0, latency):
        _fail("avs.v2i_latency", latency, f"in [0, {block}] s and a whole number of "
              f"timing.step ({_num(step)} s)")
    if n > block_steps:
        _fail("avs.v2i_latency", latency, f"in [0, {block}] s: at most one block "
              "(timing.block)")
    return n
