"""AVs on a user's net: each hears its signal's announced plan and plans its approach.

Per signal one fleet of the paper's leaders (:class:`avsignal.avs.fleet.Fleet`, pure; P1 /
P2 by :class:`avsignal.avs.planner.Planner`). A vehicle of a vType the user marks as AV is
in the fleet of the signal ahead of it while it is on one of that signal's incoming lanes
within the control zone. Its "lane" for the fleet is the link index its route takes at
that signal, so an announcement's green lanes are the links green in the announced phase:
any approach lane, turning or straight. Its position is L_C minus its distance to that
stop line (SUMO's getNextTLS): an incoming lane shorter than L_C is entered part-way.

Choices where the paper has one approach per arm (README, "Bring your own net"):

- **The committed horizon, not block k + d_a alone.** The paper's AV hears block k + d_a
  and times its crossing into it: on its 400 m zone the approach takes about d_a blocks.
  A user's lanes are often shorter (200 m at 50 km/h is 14 s), and timing the crossing
  into block k + d_a there means crawling through greens. So at each announcement an AV
  plans P1 for the first run of consecutive green blocks of its link among the committed
  blocks k .. k + d_a whose end (less ``avs.end_margin``) it can still reach at v_max; if
  none, P2 (stop at the line at the horizon's end) when it would reach the line within
  the horizon (same margin), on a committed red; else no plan (SUMO drives it until an
  announcement covers its crossing).
  With d_a = 0 the horizon is the current block.
- A link green in the block before a run keeps its green (the window opens with the
  run); one that turns green waits for the transition, T_alert = the signal's longest
  transition between two greens.
- v_max of a signal's planners is the lowest speed limit of its incoming lanes.
- SUMO's checks stay on (its default speed mode): a plan is a target that SUMO caps at a
  safe speed behind a leader and at a red light; the fleet's red guard reads the committed
  light (red in a transition and beyond the horizon) and hands an AV back to SUMO while it
  can still stop. In the paper's world (``driver.model = "paper"``, every vehicle commanded
  in speed mode 0: :mod:`avsignal.kernel.netpaper`) the paper's IDM caps the plan instead.
- Lossy, late V2I (:mod:`avsignal.avs.v2i`, driven by :class:`avsignal.kernel.netloop.NetAVDriver`):
  a signal's broadcast is drawn for the AVs on its approaches within the CZ at its
  arrival (on the built-in net, with its one signal, every AV on the network); they plan
  from the arrival (:meth:`NetAVs.hear`), the red guard reads the commit at once
  (:meth:`NetAVs.commit`); a miss is :class:`avsignal.avs.fleet.Fleet`'s.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from avsignal.avs.fleet import AVReading, Fleet, v2i_summary
from avsignal.avs.planner import Plan, Planner
from avsignal.avs.v2i import Channel
from avsignal.config import (
    AfterLine,
    AVMode,
    AVs,
    ConfigError,
    PlannerConfig,
    Planning,
    v2i_latency_steps,
)
from avsignal.signals.netspec import GREEN_CHARS, SignalSpec


def check_net_avs(avs: AVs, step: float, block_steps: int) -> None:
    """A ConfigError unless the AVs' settings are ones a user's net runs: the paper's
    leaders planning (or no planning, mode idm), SUMO's world past the line, a V2I
    latency of whole steps ``step`` [s] and at most one block (``block_steps``)."""
    # field -> (its value here, the value a user's net runs, why)
    rules = {
        "mode": (avs.mode, (AVMode.PLANNER, AVMode.IDM), "planner or idm"),
        "planning": (avs.planning, (Planning.LEADERS,), "leaders"),
        "after_line": (avs.after_line, (AfterLine.WORLD,), "world"),
    }
    for field, (value, allowed, text) in rules.items():
        if value not in allowed:
            shown = value.value if isinstance(value, enum.Enum) else value
            raise ConfigError(f"avs.{field}={shown!r}: must be {text} on a user's net "
                              "(README, Bring your own net: limits)")
    v2i_latency_steps(avs.v2i_latency, step, block_steps)  # as on the built-in net


@dataclass(frozen=True)
class Approach:
    """One AV ahead of a signal, as the loop reads it from SUMO after a step."""

    vehicle: str
    link: int  # the signal's link index its route takes
    dist: float  # [m] to that link's stop line
    speed: float  # [m/s]
    gap: float  # [m] bumper gap to its leader (inf: none)


def green_links(spec: SignalSpec, green: int) -> frozenset[int]:
    """The link indices green ('G' or 'g') in green phase ``green`` of ``spec``."""
    state = spec.greens[green].state
    return frozenset(i for i, c in enumerate(state) if c in GREEN_CHARS)


def longest_transition(spec: SignalSpec, yellow: float) -> float:
    """[s] the longest run of phases between two greens of ``spec`` (its own
    transitions; a synthesized yellow of ``yellow`` seconds where it has none)."""
    n = len(spec.greens)
    return max(sum(d for _, d in spec.transition(a, b, yellow))
               for a in range(n) for b in range(n) if a != b)


@dataclass(frozen=True)
class Window:
    """A run of consecutive committed green blocks of one link: blocks ``first`` ..
    ``first + blocks - 1`` after the announcing block k (k itself is 0)."""

    first: int
    blocks: int
    alert: bool  # the link turns green at the run's start (after a transition)


def link_windows(spec: SignalSpec, committed: tuple[int, ...],
                 before: int | None) -> dict[int, tuple[Window, ...]]:
    """Per link of ``spec``, its green runs over the ``committed`` greens of blocks
    k .. k + d_a, ``before`` being the green of block k - 1 (None: none, block 0)."""
    greens = [green_links(spec, g) for g in committed]
    was = green_links(spec, before) if before is not None else None
    out = {}
    for link in sorted({k.index for k in spec.links}):
        runs: list[Window] = []
        j = 0
        while j < len(greens):
            if link not in greens[j]:
                j += 1
                continue
            start = j
            while j < len(greens) and link in greens[j]:
                j += 1
            prior = greens[start - 1] if start > 0 else was
            runs.append(Window(start, j - start, prior is not None and link not in prior))
        out[link] = tuple(runs)
    return out


class HorizonFleet(Fleet):
    """The paper's leaders fleet, planning against the committed horizon of the AV's own
    link (module docstring): the windows are set before each broadcast. The red guard
    reads the windows committed last (:meth:`set_light`), the planning those of the
    broadcast heard (:meth:`set_horizon`): the same with ideal V2I, the older ones while a
    late broadcast is in flight (as on the built-in net, where the guard reads the plan
    installed and the AV the decision it heard)."""

    def __init__(self, planners: PlannerFactory, delay_blocks: int, **kw) -> None:
        super().__init__(planners(0, 1), **kw)
        self.planners = planners
        self.delay_blocks = delay_blocks
        self.windows: dict[int, tuple[Window, ...]] = {}
        self._t_k = 0.0
        self._light: tuple[float, dict[int, tuple[Window, ...]]] = (0.0, {})

    def set_horizon(self, t_k: float, windows: dict[int, tuple[Window, ...]]) -> None:
        """The windows of the broadcast sent at ``t_k`` that the AVs plan against now."""
        self._t_k, self.windows = t_k, windows

    def set_light(self, t_k: float, windows: dict[int, tuple[Window, ...]]) -> None:
        """The windows committed at ``t_k``, block k: the light the red guard reads."""
        self._light = (t_k, windows)

    def _reachable(self, r: AVReading, t_now: float | None) -> Window | None:
        """The first green run of the AV's link whose end it can reach at v_max."""
        t0 = self._t_k if t_now is None else t_now
        block = self.planner.T_RL
        margin = self.planner.end_margin
        for w in self.windows.get(r.lane, ()):
            end = self._t_k + (w.first + w.blocks) * block - margin
            if t0 + (self.control_zone - r.pos) / self.v_max <= end:
                return w
        return None

    def _green_for(self, r: AVReading, green_lanes: tuple[int, ...],
                   t_now: float | None) -> bool:
        return self._reachable(r, t_now) is not None

    def light(self, link: int, t: float) -> str:
        """The committed light of ``link`` at time ``t`` [s]: 'G' in its green runs, 'r'
        elsewhere, in a transition and beyond the horizon (for the red guard)."""
        block = self.planner.T_RL
        t_k, windows = self._light
        rel = t - t_k
        j = math.floor(rel / block)
        for w in windows.get(link, ()):
            if w.first <= j < w.first + w.blocks:
                opening = w.alert and j == w.first and rel - j * block < self.planner.T_alert
                return "r" if opening else "G"
        return "r"

    def _plan_for(self, r: AVReading, green: bool, t_k: float, amber: bool,
                  t_now: float | None) -> Plan | None:
        w = self._reachable(r, t_now) if green else None
        if w is not None:
            return self.planners(w.first, w.blocks).green(t_k, r.pos, r.speed, w.alert,
                                                          t_now=t_now)
        t0 = t_k if t_now is None else t_now
        horizon = self.delay_blocks + 1
        end = t_k + horizon * self.planner.T_RL - self.planner.end_margin
        if t0 + (self.control_zone - r.pos) / self.v_max >= end:
            # it cannot cross before the horizon's end (less the margin that clears the box
            # before a next transition): no light is known for its crossing yet
            return None
        # it would reach the line on a committed red: stop there at the horizon's end
        return self.planners(horizon, 1).red(t_k, r.pos, r.speed, t_now=t_now)


class PlannerFactory:
    """The planners of one signal by (first block, blocks) of their window: each built
    once (its QPs with it) and re-solved with every AV's data."""

    def __init__(self, config: PlannerConfig, control_zone: float, v_max: float,
                 block: float, alert: float, avs: AVs) -> None:
        self._args = (config, control_zone, v_max, block, alert, avs)
        self._built: dict[tuple[int, int], Planner] = {}

    def __call__(self, first: int, blocks: int) -> Planner:
        key = (first, blocks)
        p = self._built.get(key)
        if p is None:
            config, cz, v_max, block, alert, avs = self._args
            p = self._built[key] = Planner(
                config, cz, v_max, blocks * block, first * block, alert,
                green_margin=avs.green_margin, end_margin=avs.end_margin,
                regain_accel=avs.regain_accel if avs.price_regain else 0.0)
        return p


class NetAVs:
    """The AV fleets of a user's net, one per signal, fed plain :class:`Approach`
    readings; it says which speeds to command (-1: back to SUMO)."""

    def __init__(self, specs: Iterable[SignalSpec], avs: AVs, planner: PlannerConfig,
                 control_zone: float, block: float, delay_blocks: int, yellow: float,
                 v_max: Mapping[str, float]) -> None:
        """``v_max`` [m/s] per signal id; ``block`` [s] T_RL; ``yellow`` [s] where a
        program has no transition of its own."""
        self.control_zone = float(control_zone)
        self.fleets: dict[str, HorizonFleet] = {}
        self._commanded: dict[str, set[str]] = {}  # per signal: AVs given a speed last step
        self.specs = {s.tl_id: s for s in specs}
        for tl, spec in self.specs.items():
            alert = longest_transition(spec, yellow)
            if alert >= block:
                raise ConfigError(f"signal {tl!r}: its longest transition between greens "
                                  f"({alert:g} s) must be shorter than the block "
                                  f"({block:g} s) for its AVs to plan")
            planners = PlannerFactory(planner, self.control_zone, v_max[tl], block, alert, avs)
            self.fleets[tl] = HorizonFleet(planners, delay_blocks, d_follow=avs.d_follow,
                                           v_max=v_max[tl], control_zone=self.control_zone,
                                           late_tolerance=avs.late_tolerance,
                                           regain_accel=avs.regain_accel)

    def _reading(self, a: Approach) -> AVReading:
        return AVReading(a.vehicle, a.link, self.control_zone - a.dist, a.speed, a.gap)

    def commit(self, tl: str, t_k: float, committed: tuple[int, ...],
               before: int | None) -> dict[int, tuple[Window, ...]]:
        """Signal ``tl`` at ``t_k``, block k: its ``committed`` greens of blocks
        k .. k + d_a (the last one decided now), after ``before`` in block k - 1 (None:
        block 0). The red guard reads them from now; the windows, for the broadcast."""
        windows = link_windows(self.specs[tl], committed, before)
        self.fleets[tl].set_light(t_k, windows)
        return windows

    def hear(self, tl: str, t_k: float, windows: dict[int, tuple[Window, ...]],
             approaching: Iterable[Approach], t_now: float | None = None,
             heard: set[str] | None = None) -> None:
        """Signal ``tl``'s broadcast of ``t_k`` (its :meth:`commit` windows) arrives at
        ``t_now`` (None: at ``t_k``), heard by ``approaching`` (those in ``heard`` only,
        unless None: lossy V2I, :class:`avsignal.avs.fleet.Fleet`'s rules)."""
        fleet = self.fleets[tl]
        fleet.set_horizon(t_k, windows)
        fleet.broadcast(t_k, (), False, [self._reading(a) for a in approaching],
                        t_now=t_now, heard=heard)

    def announce(self, tl: str, t_k: float, committed: tuple[int, ...], before: int | None,
                 approaching: Iterable[Approach]) -> None:
        """Ideal V2I: :meth:`commit` and :meth:`hear` at once."""
        self.hear(tl, t_k, self.commit(tl, t_k, committed, before), approaching)

    def speeds(self, tl: str, t: float, approaching: Mapping[str, Approach],
               dt: float) -> dict[str, float]:
        """The speeds [m/s] for the step ending at ``t`` of the AVs signal ``tl`` drives;
        an AV new in ``approaching`` joins it (it holds its speed until the next
        announcement), one it drove that is no longer there is past the line, and one it
        let go since the last step (at an announcement: a follower, or no plan) gets -1,
        back to SUMO (a speed SUMO was given stays until it is taken back)."""
        fleet = self.fleets[tl]
        for vid, a in approaching.items():
            if vid not in fleet.avs:
                fleet.enter(self._reading(a))
        past = self.control_zone + 1.0
        readings = {vid: (self._reading(a) if (a := approaching.get(vid)) is not None
                          else AVReading(vid, -1, past, math.inf, math.inf))
                    for vid in fleet.driven}
        out = fleet.speeds(t, readings, fleet.light, dt=dt)
        commanded = self._commanded.get(tl, set())
        for vid in sorted(commanded - out.keys()):
            out[vid] = -1.0
        self._commanded[tl] = {vid for vid, v in out.items() if v >= 0.0}
        return out

    def summary(self, v2i: Channel | None = None) -> dict:
        """Per run: AVs that planned, plans, and AVs that fell back to SUMO for good; with
        lossy or late V2I (``v2i``, the net's channel) its counts under ``v2i``, the
        built-in run's keys (:meth:`avsignal.avs.fleet.Fleet.v2i_summary`)."""
        states = [st for f in self.fleets.values() for st in f.avs.values()]
        return {"av_approaches": len(states),
                "av_planned": sum(1 for st in states if st.plans > 0),
                "av_plans": sum(st.plans for st in states),
                "av_solver_failed": sum(st.failed for st in states),
                "av_fell_back": sum(1 for st in states if st.fell_back),
                **({} if v2i is None else {"v2i": v2i_summary(v2i, self.fleets.values())})}
