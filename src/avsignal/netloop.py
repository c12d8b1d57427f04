"""The delayed block loop on a user's own SUMO net: one decision per signal and block.

The built-in intersection's loop (:mod:`avsignal.loop`) with the geometry taken from the
net instead of built in: every traffic light of the net (or those chosen) is a signal
whose action at block k is the green phase of its own program that runs in block k + d_a
(:class:`~avsignal.phase_plan.PhaseSchedule`, with the program's own transitions). What
each signal's controller sees at a block's start (:class:`SignalObservation`) is the
information state of the paper on its approaches: the vehicles on each incoming lane
within the control zone of its stop line, and the d_a decisions pending. With
a ``program`` SUMO runs programs by itself and nothing is decided: the net's own
(:data:`NET_PROGRAMS`, the fixed-time baseline) or ones loaded beside it (SUMO's actuated
logic). Every step, each signal's :class:`~avsignal.signal.SignalMonitor` checks what
SUMO shows against the net's foes, the planned amber and the committed plan, as the
built-in loop's does. The routes are the user's; the vehicles of the vTypes named in
``NetSetup.av_types`` hear their signal's committed plan and plan their approach
(:class:`NetAVDriver`, :mod:`avsignal.netavs`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from avsignal.config import (
    AVMode,
    AVs,
    ConfigError,
    PlannerConfig,
    RewardKind,
    short,
)
from avsignal.files import atomic_write, check_sumo_dir
from avsignal.netavs import Approach, NetAVs, check_net_avs
from avsignal.netspec import SignalSpec, control_zone_lengths
from avsignal.phase_plan import PhaseBlock, PhaseSchedule, program_amber_runs
from avsignal.protocol import SumoProgram
from avsignal.signal import Phase, SignalMonitor
from avsignal.sumo import Sumo, SumoRun

# the net's own programs: SUMO runs what it loaded with the net, nothing is added
NET_PROGRAMS = SumoProgram(program_id="", xml="")


@dataclass(frozen=True)
class NetSetup:
    """How to run a user's net (the net's part of the configuration)."""

    net: Path  # the .net.xml
    routes: Path  # its routes (.rou.xml: vehicles, flows, trips with routes)
    step: float = 0.1  # [s] T_S
    block_steps: int = 150  # T_RL / T_S (15 s)
    delay_blocks: int = 2  # d_a
    control_zone: float = 400.0  # [m] counted before each stop line (or the whole lane)
    yellow: float = 3.0  # [s] a yellow where the program has no transition between greens
    n_max: int = 10_000  # [veh] SUMO's --max-num-vehicles
    # the vTypes whose vehicles are AVs: they hear their signal's plan and plan their
    # approach (:mod:`avsignal.netavs`); none: every vehicle drives as SUMO drives it
    av_types: tuple[str, ...] = ()
    avs: AVs = AVs()  # how AVs plan (mode planner or idm, the paper's leaders, ideal V2I)
    planner: PlannerConfig = PlannerConfig()  # the P1 / P2 planner's settings

    def __post_init__(self) -> None:
        def bad(field: str, allowed: str) -> None:
            raise ConfigError(f"{field}={getattr(self, field)!r}: must be {allowed}")

        for field in ("net", "routes"):
            path = Path(getattr(self, field))
            if not path.is_file():
                bad(field, "an existing file")
            check_sumo_dir(path.resolve(), field)
        numbers = {"step": (self.step, 0.0), "control_zone": (self.control_zone, 0.0),
                   "yellow": (self.yellow, 0.0)}
        for field, (value, lo) in numbers.items():
            if not isinstance(value, int | float) or isinstance(value, bool) or \
                    not math.isfinite(value) or value <= lo:
                bad(field, f"a finite number > {lo:g}")
        for field, lo in (("block_steps", 1), ("delay_blocks", 0), ("n_max", 1)):
            value = getattr(self, field)
            if not isinstance(value, int) or isinstance(value, bool) or value < lo:
                bad(field, f"an integer >= {lo}")
        if not isinstance(self.av_types, tuple) or not all(
                isinstance(t, str) and t for t in self.av_types):
            bad("av_types", "a tuple of vType ids (non-empty strings)")
        if not isinstance(self.avs, AVs) or not isinstance(self.planner, PlannerConfig):
            raise ConfigError(f"avs={short(self.avs)}, planner={short(self.planner)}: must "
                              "be an AVs and a PlannerConfig")
        check_net_avs(self.avs)


@dataclass(frozen=True)
class SignalObservation:
    """What one signal's controller sees at the start of block ``block``."""

    signal: str
    block: int
    time: float  # [s]
    counts: tuple[int, ...]  # [veh] per incoming lane (SignalSpec.incoming), within its CZ
    outgoing: tuple[int, ...]  # [veh] per outgoing lane of its links (NetSignal.outgoing)
    pending: tuple[int, ...]  # greens decided for blocks k .. k + d_a - 1
    previous: int | None  # the green of the block before (None at block 0)
    last: int | None  # the green of block k + d_a - 1, the latest decided (None: none yet)
    held: int  # [blocks] how many in a row, up to k + d_a - 1, run ``last``
    backlog: int  # [veh] due to depart on its incoming edges, not inserted yet
    # [s] SUMO's accumulated waiting of the vehicles in its CZs (None: not measured, the
    # loop's ``waiting`` off)
    cz_waiting: float | None


NET_REWARDS = (RewardKind.PAPER, RewardKind.COUNT, RewardKind.WAITING)


def check_net_reward(kind: RewardKind) -> None:
    """A ConfigError unless ``kind`` is a reward a user's net can give (NET_REWARDS)."""
    if kind not in NET_REWARDS:
        raise ConfigError(f"reward.kind={kind.value!r}: must be one of "
                          f"{', '.join(k.value for k in NET_REWARDS)} on a user's net")


def net_reward(kind: RewardKind, before: SignalObservation, after: SignalObservation) -> float:
    """One signal's reward of the block just run, from its own lanes: ``paper``, the drop
    of its CZ count (Eq. 12 on its lanes); ``count``, minus its CZ count and the insertion
    backlog of its incoming edges at the block's end (as the built-in net's ``count``: the
    CZ count alone saturates at the lanes' jam while the queue grows behind); ``waiting``,
    sumo-rl's diff-waiting-time, the drop of its CZ vehicles' accumulated waiting [s] (a
    vehicle that crosses takes its waiting with it, so serving the long-waiting pays)."""
    if kind is RewardKind.PAPER:
        return float(sum(before.counts) - sum(after.counts))
    if kind is RewardKind.COUNT:
        return -float(sum(after.counts) + after.backlog)
    if kind is RewardKind.WAITING:
        assert before.cz_waiting is not None and after.cz_waiting is not None, \
            "the loop measures the CZ waiting (NetLoop waiting=True)"
        return before.cz_waiting - after.cz_waiting
    check_net_reward(kind)
    raise AssertionError(kind)


@dataclass(frozen=True)
class NetSignal:
    """A signal of the run: its spec, its lanes' control zones and its outgoing lanes."""

    spec: SignalSpec
    zones: tuple[float, ...]  # [m] per incoming lane: counted within this of the line
    outgoing: tuple[str, ...]  # its links' outgoing lanes, first appearance
    edges: tuple[str, ...]  # the edges of its incoming lanes, first appearance
    starts: tuple[float, ...]  # [m] per incoming lane: where along it its CZ starts

    @classmethod
    def of(cls, spec: SignalSpec, control_zone: float) -> NetSignal:
        zones = control_zone_lengths(spec, control_zone)
        # SUMO names a lane <edge id>_<index>
        return cls(spec, zones, tuple(dict.fromkeys(link.to_lane for link in spec.links)),
                   tuple(dict.fromkeys(lane.rsplit("_", 1)[0] for lane in spec.incoming)),
                   tuple(length - zone for length, zone in zip(spec.lane_lengths, zones)))


@dataclass(frozen=True)
class NetBlock:
    """One block of one signal, for blocks.csv (decided/applied: -1 under the program)."""

    signal: str
    block: int
    t_start: float  # [s]
    decided: int
    applied: int
    counts: tuple[int, ...]  # [veh] the observation's, at the block's start


class NetAVDriver:
    """The AVs of a user's net in the loop: it reads them from SUMO as plain
    :class:`~avsignal.netavs.Approach` data for :class:`~avsignal.netavs.NetAVs` (pure)
    and sets the speeds it returns."""

    def __init__(self, avs: NetAVs, av_types: tuple[str, ...], signals: tuple[NetSignal, ...],
                 sim: Sumo, step: float) -> None:
        self.fleets, self.av_types, self.signals = avs, av_types, signals
        self.sim, self.step = sim, step
        self._is_av: dict[str, bool] = {}  # vehicle -> of an AV vType (while it runs)

    @classmethod
    def of(cls, setup: NetSetup, signals: tuple[NetSignal, ...], sim: Sumo,
           program: SumoProgram | None) -> NetAVDriver | None:
        """The driver when AVs hear a plan: AV vTypes named, mode planner, and the signals
        deciding (under a program nothing is announced: they drive as SUMO)."""
        su = setup
        if not su.av_types or su.avs.mode is not AVMode.PLANNER or program is not None:
            return None
        avs = NetAVs((s.spec for s in signals), su.avs, su.planner, su.control_zone,
                     su.step * su.block_steps, su.delay_blocks, su.yellow,
                     {s.spec.tl_id: min(s.spec.lane_speeds) for s in signals})
        return cls(avs, su.av_types, signals, sim, su.step)

    def approaching(self, s: NetSignal) -> dict[str, Approach]:
        """The AVs on signal ``s``'s incoming lanes within their control zones."""
        sim, is_av, tl = self.sim, self._is_av, s.spec.tl_id
        out = {}
        for vids, zone in zip(sim.lane_vehicles(s.spec.incoming), s.zones):
            for vid in vids:
                av = is_av.get(vid)
                if av is None:
                    av = is_av[vid] = sim.vehicle_type(vid) in self.av_types
                if av and (a := sim.approach(vid, tl)) is not None and a[1] <= zone:
                    out[vid] = Approach(vid, *a)
        return out

    def announce(self, s: NetSignal, committed: tuple[int, ...], before: int | None,
                 t_k: float) -> None:
        """Signal ``s``'s committed greens of blocks k .. k + d_a, to its AVs."""
        self.fleets.announce(s.spec.tl_id, t_k, committed, before,
                             self.approaching(s).values())

    def drive(self) -> None:
        """Command the speeds of the AVs each signal drives, for the next step. SUMO's
        default speed mode stays: its safe speed, right of way and red lights cap every
        command (measured on the T-junction, seed 1001: modes 7, 15 and 31 give the same
        delay to 0.1 s)."""
        t = round((self.sim.steps + 1) * self.step, 3)  # the step ending at t
        running = self._is_av  # every vehicle seen on an approach that has not arrived
        for s in self.signals:
            speeds = self.fleets.speeds(s.spec.tl_id, t, self.approaching(s), self.step)
            for vid, v in speeds.items():
                if vid in running:
                    self.sim.set_speed(vid, v)

    def forget(self, arrived) -> None:
        """Vehicles that left the net."""
        for vid in arrived:
            self._is_av.pop(vid, None)

    def summary(self) -> dict:
        return self.fleets.summary()


class NetLoop:
    """Steps SUMO block by block on a user's net; per signal one delayed decision."""

    def __init__(self, setup: NetSetup, signals: tuple[SignalSpec, ...], seed: int,
                 duration: float, work_dir: Path, program: SumoProgram | None = None,
                 gui: bool = False, sumo_extra: tuple[str, ...] = (),
                 waiting: bool = False) -> None:
        """``program``: SUMO runs it on every signal and no decision is committed (its
        ``xml``, one ``<tlLogic>`` per signal, is loaded as an additional file; empty,
        :data:`NET_PROGRAMS`: the net's own). ``gui``: sumo-gui, with ``sumo_extra``
        options (the replay's view). ``waiting``: each observation has its CZs'
        accumulated waiting (SUMO's memory of it set to the run's duration), for
        ``reward.kind = waiting``."""
        self.setup = setup
        self.signals = tuple(NetSignal.of(s, setup.control_zone) for s in signals)
        self.seed = seed
        self.n_blocks = round(duration / (setup.step * setup.block_steps))
        self.duration = duration
        self.work_dir = Path(work_dir)
        check_sumo_dir(self.work_dir.resolve(), "work_dir")
        self.program = program
        self.gui, self.sumo_extra, self.waiting = gui, tuple(sumo_extra), waiting
        self.sim: Sumo | None = None

    def reset(self) -> dict[str, SignalObservation]:
        """Start SUMO on the user's net and routes; observe block 0."""
        self.close()
        su = self.setup
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self.tripinfo_path = self.work_dir / "tripinfo.xml"
        self.statistics_path = self.work_dir / "statistics.xml"
        own: tuple[Path, ...] = ()
        if self.program is not None and self.program.xml:
            own = (self.work_dir / "program.add.xml",)
            atomic_write(own[0], f"<additional>\n{self.program.xml}</additional>\n")
        self.sumo_run = SumoRun(
            net=su.net.resolve(), routes=su.routes.resolve(), step=su.step, seed=self.seed,
            n_max=su.n_max, tripinfo=self.tripinfo_path.resolve(),
            additional=tuple(p.resolve() for p in own), gui=self.gui,
            extra=("--statistic-output", str(self.statistics_path.resolve()),
                   *(("--waiting-time-memory", repr(float(self.duration)))
                     if self.waiting else ()),
                   *self.sumo_extra))
        self.schedules = {s.spec.tl_id: PhaseSchedule(s.spec, su.step, su.block_steps,
                                                      su.delay_blocks, yellow=su.yellow)
                          for s in self.signals}
        # one safety monitor per signal, on the net's own foes; the amber it expects is
        # the schedule's transitions, or under a program SUMO runs its program's yellows
        # (the actuated one keeps the net program's)
        self.monitors = {s.spec.tl_id: SignalMonitor(
            s.spec.foes, s.spec.yields,
            self.schedules[s.spec.tl_id].amber_runs if self.program is None
            else program_amber_runs(s.spec, su.step)) for s in self.signals}
        self.blocks: list[NetBlock] = []
        self._block = 0
        self.collisions: set[tuple[str, str]] = set()
        self._wall0 = time.perf_counter()
        self.sim = Sumo(self.sumo_run)
        self.avs = NetAVDriver.of(self.setup, self.signals, self.sim, self.program)
        if own:
            assert self.program is not None, "own: the program's file"
            for s in self.signals:
                self.sim.set_program(s.spec.tl_id, self.program.program_id)
        self._obs = self._observe(0)
        return self._obs

    @property
    def block(self) -> int:
        return self._block

    @property
    def done(self) -> bool:
        return self.block >= self.n_blocks

    @property
    def observation(self) -> dict[str, SignalObservation]:
        return self._obs

    def _observe(self, block: int) -> dict[str, SignalObservation]:
        sim = self.sim
        assert sim is not None, "reset() first"
        now = round(sim.steps * self.setup.step, 3)
        out = {}
        for s in self.signals:
            spec = s.spec
            counts = tuple(sum(1 for x in pos if x >= x0)  # within the CZ of the line
                           for pos, x0 in zip(sim.lane_positions(spec.incoming), s.starts))
            outgoing, _ = sim.lane_counts(s.outgoing)
            sched = self.schedules[spec.tl_id]
            out[spec.tl_id] = SignalObservation(spec.tl_id, block, now, counts,
                                                tuple(outgoing), sched.pending, sched.previous,
                                                sched.last, sched.held,
                                                sum(sim.pending_on(s.edges)),
                                                self._cz_waiting(s))
        return out

    def _cz_waiting(self, s: NetSignal) -> float | None:
        if not self.waiting:
            return None
        assert self.sim is not None, "reset() first"
        return float(sum(self.sim.accumulated_waiting(s.spec.incoming, s.starts)))

    def step_block(self, decisions: Mapping[str, int] | None) -> dict[str, SignalObservation]:
        """Commit each signal's decision for block k + d_a, run block k, observe k + 1
        (``decisions`` None with ``program``)."""
        sim = self.sim
        assert sim is not None and not self.done, "reset() first; run ended"
        obs = self._obs
        expected: dict[str, list[str]] = {}  # per deciding signal, its state at each step
        for s in self.signals:
            tl = s.spec.tl_id
            decided = applied = -1
            if self.program is None:
                assert decisions is not None, "a decision per signal"
                sched = self.schedules[tl]
                prev = sched.previous
                block: PhaseBlock = sched.commit(decisions[tl])
                if self.avs is not None:
                    self.avs.announce(s, block.committed, prev, obs[tl].time)
                phases = sched.phases(block, prev)
                # past the committed horizon: all red (reinstalled each block, never shown)
                sim.install_program(tl, (*phases, Phase(self.setup.block_steps,
                                                        "r" * s.spec.states_len)))
                decided, applied = block.decided, block.applied
                expected[tl] = sched.block_states(block, prev)
            self.blocks.append(NetBlock(tl, self.block, obs[tl].time, decided, applied,
                                        obs[tl].counts))
        for i in range(self.setup.block_steps):
            if self.avs is not None:
                self.avs.drive()
            sim.step()
            for tl, monitor in self.monitors.items():
                plan = expected.get(tl)
                monitor.observe(sim.tls_state(tl), None if plan is None else plan[i])
            self.collisions.update(sim.collisions())
            if self.avs is not None:
                self.avs.forget(sim.arrived())
        self._block += 1
        self._obs = self._observe(self._block)
        return self._obs

    def close(self) -> None:
        """Stop SUMO (this writes tripinfo.xml and statistics.xml)."""
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    @property
    def wall_seconds(self) -> float:
        return time.perf_counter() - self._wall0
