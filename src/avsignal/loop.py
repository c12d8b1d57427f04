"""The one control loop: SUMO -> observation -> decision -> signal plan -> metrics.

``ControlLoop`` advances one block per call, so ``avsignal simulate`` (``run``) and the
gymnasium environment drive the very same code. Time is an integer step count.
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from avsignal import demand as demand_mod
from avsignal import frame as frame_mod
from avsignal import network, predict
from avsignal.config import (
    AVMode,
    Integration,
    Pair,
    Planning,
    RewardKind,
    Scenario,
    check_seed,
    run_blocks,
)
from avsignal.files import atomic_write, check_sumo_dir
from avsignal.fleet import AVReading, Fleet
from avsignal.follow import FollowPlanner
from avsignal.paper_driver import AmberRule, PaperIDM, crossing_in_box
from avsignal.planner import Planner
from avsignal.predict import Discharge
from avsignal.protocol import ARMS, AnyController, Observation, SumoProgram
from avsignal.queue_fleet import QueueFleet
from avsignal.recorder import Recorder
from avsignal.records import BlockRecord, RunResult
from avsignal.signal import (
    Block,
    Phase,
    SignalSchedule,
    block_states,
    state_string,
)
from avsignal.sumo import (
    COMMANDED_SPEED_MODE,
    DEFAULT_SPEED_MODE,
    PLANNED_SPEED_MODE,
    Snapshot,
    Sumo,
    SumoRun,
)
from avsignal.v2i import Channel


def rng_streams(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators derived from the one run seed (SUMO gets the seed itself).
    A new stream is spawned after the others: spawn keys are positional, so none moves."""
    demand_ss, agent_ss, v2i_ss = np.random.SeedSequence(seed).spawn(3)
    return {"demand": np.random.default_rng(demand_ss), "agent": np.random.default_rng(agent_ss),
            "v2i": np.random.default_rng(v2i_ss)}


def block_reward(kind: RewardKind, weights: tuple[float, ...], before: Observation,
                 after: Observation, waiting: tuple | None = None) -> float:
    """The reward g_k of the block from ``before`` (t_k) to ``after`` (t_{k+1}), W =
    ``weights`` (see :class:`~avsignal.config.RewardKind`); ``waiting``: (A(t_k),
    A(t_{k+1})), each lane's accumulated CZ waiting [s], for ``RewardKind.WAITING``."""
    w = weights
    if kind is RewardKind.PAPER:
        # Eq. 12: g = ||W X_k||_1 - ||W X_{k+1}||_1 (counts are >= 0, W diagonal >= 0).
        return float(np.dot(w, before.queues) - np.dot(w, after.queues))
    if kind is RewardKind.WAITING:
        assert waiting is not None, "the waiting reward needs (A(t_k), A(t_{k+1}))"
        return float(np.dot(w, waiting[0]) - np.dot(w, waiting[1]))
    if kind is RewardKind.PRESSURE:  # (0.0 - x: no -0.0 in blocks.csv)
        return 0.0 - abs(float(np.dot(w, np.subtract(after.queues, after.outgoing))))
    if kind is RewardKind.QUEUE:
        return 0.0 - float(np.dot(w, after.halting))
    if kind is RewardKind.COUNT:
        return 0.0 - float(np.dot(w, np.add(after.queues, after.backlog)))
    raise AssertionError(f"unhandled reward kind {kind!r}")


class ControlLoop:
    """Owns SUMO for one run; ``reset`` then ``step_block`` until ``done``, then ``close``."""

    def __init__(self, scenario: Scenario, seed: int, duration: float, work_dir: Path,
                 gui: bool = False, sumo_extra: tuple[str, ...] = (),
                 arrivals: tuple[demand_mod.Arrival, ...] | None = None,
                 outputs: bool = True,
                 on_step: Callable[[Sumo, str], None] | None = None,
                 program: SumoProgram | None = None) -> None:
        """``arrivals`` replaces the seeded demand (a scripted experiment); default: the
        scenario's Poisson demand drawn from ``seed``. ``outputs`` = False skips SUMO's
        file outputs (tripinfo, signal states, statistics): training needs none.
        ``on_step(sim, state)`` is called after every step with the light's state (the
        sumo-gui replay uses it to paint the lights). ``program``: SUMO runs this program
        of its own (the actuated baseline); no decision is committed, AVs get no
        announcement, and blocks.csv's ``decided`` is 0."""
        check_seed(seed)
        self.n_blocks = run_blocks(scenario, duration)  # whole blocks, bounded run and demand
        self.scenario = scenario
        self.seed = seed
        self.duration = duration
        self.work_dir = Path(work_dir)
        check_sumo_dir(self.work_dir.resolve(), "work_dir")
        self.gui = gui
        self.sumo_extra = sumo_extra
        self.sim: Sumo | None = None
        self._scripted_arrivals = arrivals
        self.outputs = outputs
        self.on_step = on_step
        self.program = program

    # --- set-up ---------------------------------------------------------------------------
    def reset(self) -> Observation:
        """Build the inputs, start SUMO on an empty intersection, observe block 0."""
        self.close()
        sc, t = self.scenario, self.scenario.timing
        self.work_dir.mkdir(parents=True, exist_ok=True)
        net_path = network.net_for(sc.geometry, self.work_dir)
        if self.outputs and net_path.parent.resolve() != self.work_dir.resolve():
            # the committed net: a copy makes the run directory self-contained
            shutil.copyfile(net_path, self.work_dir / net_path.name)
            net_path = self.work_dir / net_path.name
        self.net = network.read_net(net_path)
        rngs = rng_streams(self.seed)
        self.arrivals = (self._scripted_arrivals if self._scripted_arrivals is not None
                         else demand_mod.generate(sc.demand, t, self.duration, rngs["demand"]))
        self.routes_path = self.work_dir / "routes.rou.xml"
        demand_mod.write_routes(
            self.routes_path, self.arrivals, sc.driver, sc.geometry,
            demand_mod.glosa_params(sc.avs) if sc.avs.mode is AVMode.GLOSA else None)
        self.tls_path = self.work_dir / "tls_states.xml"
        additional = self.work_dir / "tls_output.add.xml"
        atomic_write(
            additional,
            "<additional>\n"
            f'    <timedEvent type="SaveTLSSwitchStates" source="{self.net.tl_id}" '
            # relative: SUMO resolves it from the additional file's folder
            f'dest="{self.tls_path.name}"/>\n'
            "</additional>\n")
        self.tripinfo_path: Path | None = self.work_dir / "tripinfo.xml"
        own: tuple[Path, ...] = ()
        if self.program is not None:
            own = (self.work_dir / "program.add.xml",)
            atomic_write(own[0], f"<additional>\n{self.program.xml}</additional>\n")
        statistics = self.work_dir / "statistics.xml"
        outputs: dict[str, Any] = dict(tripinfo=self.tripinfo_path.resolve(),
                       additional=(additional.resolve(), *(p.resolve() for p in own)),
                       extra=("--statistic-output", str(statistics.resolve())))
        if not self.outputs:
            outputs = dict(tripinfo=None, additional=tuple(p.resolve() for p in own), extra=())
            self.tripinfo_path = None
        paper = sc.driver.paper
        # the waiting reward reads SUMO's accumulated waiting time, whose memory (default
        # 100 s) then spans the whole run (it changes no vehicle's motion: measured)
        self._waiting = sc.reward.kind is RewardKind.WAITING
        memory = ("--waiting-time-memory", repr(float(self.duration))) if self._waiting else ()
        self.sumo_run = SumoRun(
            net=net_path.resolve(), routes=self.routes_path.resolve(), step=t.step,
            seed=self.seed, n_max=sc.demand.n_max, tripinfo=outputs["tripinfo"],
            insertion_checks=sc.driver.insertion_checks,
            ballistic=sc.driver.integration is Integration.BALLISTIC,
            # the paper's drivers queue closer than s0 (the eps term rests at
            # sqrt(s0^2 - eps^2) = 1.2 m): only a physical overlap is a collision there
            collision_mingap_factor=0.0 if paper else None,
            additional=outputs["additional"], gui=self.gui,
            extra=(*outputs["extra"], *memory, *self.sumo_extra))
        d = sc.driver
        self.recorder = Recorder(self.arrivals, t.step, d, sc.demand.n_max,
                                 sc.geometry.free_flow_to_box_exit, t.amber_steps)
        self.vehicles = self.recorder.vehicles
        self._paper = PaperIDM.from_driver(d, sc.geometry.v_max) if d.paper else None
        self._amber = AmberRule(d.d_follow)
        self.box_yields = 0  # vehicle-steps held at the line by a crossing vehicle in the box
        self.fleet = self._make_fleet()
        self.v2i = None  # lossy or late V2I (avsignal.v2i); None: ideal, as before it existed
        if self.fleet is not None and (sc.avs.v2i_loss > 0 or sc.avs.v2i_latency > 0):
            self.v2i = self.fleet.v2i = Channel(
                sc.avs.v2i_loss, round(sc.avs.v2i_latency / t.step), rngs["v2i"])
        self._av_speed = {a.vehicle: a.speed for a in self.arrivals if a.vtype == "av"}
        self.schedule = SignalSchedule(t)
        self.blocks: list[BlockRecord] = []
        self._wall0 = time.perf_counter()
        self.sim = Sumo(self.sumo_run)
        if self.program is not None:
            self.sim.set_program(self.net.tl_id, self.program.program_id)
        self._cz_lanes = [self.net.cz_lane[j] for j in ARMS]
        self._ez_lanes = [self.net.ez_lane[j] for j in ARMS]
        self._switch_time = 0.0  # [s] start of the last block that changed pair (or 0)
        self._cz_waiting = self.sim.accumulated_waiting(self._cz_lanes) if self._waiting else None
        self._lanes = frame_mod.LaneMap.from_net(self.net)
        self._frames = frame_mod.Frames(self._lanes, sc.driver.length)
        self._frame = self._frames.build(Snapshot.empty())
        self._plan_moded: set[str] = set()  # AVs in PLANNED_SPEED_MODE
        self._running_avs: set[str] = set()
        self._obs = self._observe(0)
        return self._obs

    def _make_fleet(self) -> Fleet | None:
        sc = self.scenario
        if (sc.avs.mode is not AVMode.PLANNER or self.program is not None
                or not any(a.vtype == "av" for a in self.arrivals)):
            return None
        planner = Planner.from_scenario(sc)
        common: dict[str, Any] = dict(d_follow=sc.avs.d_follow, v_max=sc.geometry.v_max,
                      control_zone=sc.geometry.control_zone,
                      late_tolerance=sc.avs.late_tolerance, guard_decel=sc.driver.decel,
                      # the paper: v = v_max at once past the line
                      regain_accel=math.inf if sc.jump_after_line else sc.avs.regain_accel)
        if sc.avs.planning is Planning.LEADERS:
            return Fleet(planner, **common)
        return QueueFleet(
            planner, **common,
            follow=FollowPlanner(planner, sc.avs.follow_time_gap, sc.avs.follow_standstill,
                                 sc.avs.follow_stop_offset),
            discharge=Discharge.from_driver(sc.driver, sc.geometry.v_max),
            length=sc.driver.length, replan_band=sc.avs.replan_band)

    def _av_readings(self, vids: list[str]) -> list[AVReading]:
        """Plain readings of AVs for the fleet (position from the CZ entry), from the frame
        of the last step."""
        f = self._frame
        if not vids:
            return []
        row = f.index
        arm, x, speed, gap = f.arm.tolist(), f.x.tolist(), f.speed.tolist(), f.gap.tolist()
        make = AVReading._make
        return [make((vid, arm[i], x[i], speed[i], gap[i]))
                for vid in vids if (i := row.get(vid)) is not None]

    def _broadcast(self, block: Block, t_k: float) -> None:
        """Block k's decision for block k + d_a, heard by the AVs that may plan."""
        fleet, sim = self.fleet, self.sim
        assert fleet is not None and sim is not None, "called with a fleet, after reset()"
        readings = self._av_readings(fleet.listening)
        start, phases = self._light_plan
        lights = predict.lights(start, [(ph.steps, ph.state) for ph in phases],
                                self.scenario.timing.step, ARMS)
        if self.v2i is None:
            fleet.broadcast(t_k, block.decided.lanes, block.decided_amber, readings,
                            lights=lights)
            return
        self.v2i.send(sim.steps, t_k, block.decided.lanes, block.decided_amber, lights)
        self._deliver()

    def _deliver(self) -> None:
        """Lossy or late V2I: the broadcasts arriving now, each heard by the AVs on the
        network that the channel's draws pick (every one with v2i_loss = 0)."""
        v2i, sim, fleet = self.v2i, self.sim, self.fleet
        assert v2i is not None and sim is not None, "called with V2I on, after reset()"
        assert fleet is not None, "reset() turns V2I on with a fleet only"
        now = sim.steps
        for msg in v2i.arrivals(now):
            heard = v2i.deliver(self._running_avs)
            fleet.broadcast(
                msg.t_sent, msg.green_lanes, msg.amber,
                self._av_readings(fleet.listening), lights=msg.lights,
                t_now=self.time if msg.sent_step != now else None,
                heard=heard if v2i.loss > 0 else None)

    def _light_at(self, lane: int, t: float) -> str:
        """The committed plan's state for ``lane`` at time ``t`` [s]; red past its end."""
        start, phases = self._light_plan
        dt = self.scenario.timing.step
        for ph in phases:
            start += ph.steps * dt
            if t < start:
                return ph.state[lane - 1]
        return "r"

    def _fleet_commands(self, t_next: float) -> dict[str, float]:
        """The fleet's speeds for the coming step (-1: an AV it hands back)."""
        fleet = self.fleet
        assert fleet is not None, "called with a fleet only"
        readings = {r.vehicle: r for r in self._av_readings(fleet.driven)}
        return fleet.speeds(t_next, readings, self._light_at, self.scenario.timing.step)

    def _apply_fleet(self, commands: dict[str, float]) -> None:
        """SUMO's world: a driven AV runs in PLANNED_SPEED_MODE; one the fleet lets go
        (here or at the broadcast) is handed back to its IDM with SUMO's default mode."""
        sim, fleet, moded = self.sim, self.fleet, self._plan_moded
        assert sim is not None and fleet is not None, "called with a fleet, after reset()"
        now_driven = set(fleet.driven)
        for vid in sorted(now_driven - moded):
            sim.set_speed_mode(vid, PLANNED_SPEED_MODE)
        set_speed = sim.set_speed
        for vid, v in commands.items():
            if v >= 0.0:  # a hand-back (-1) is done below, with the speed mode
                set_speed(vid, v)
        for vid in sorted(moded - now_driven):
            if vid in self._running_avs:
                sim.set_speed(vid, -1.0)
                sim.set_speed_mode(vid, DEFAULT_SPEED_MODE)
        self._plan_moded = now_driven

    def _command_paper(self, commands: dict[str, float], state: str) -> None:
        """The paper's world: every vehicle's speed for the coming step, from the paper's
        IDM (Section II-B) unless the fleet drives it (an AV on its plan)."""
        f = self._frame
        if not len(f):
            return
        light = {j: state[j - 1] for j in ARMS}
        stop = self._amber.stop_mask(light, f.ids, f.arm, f.to_line)
        yielding = None
        if self.scenario.driver.box_yield and (f.zone == frame_mod.BOX).any():
            # a crossing vehicle still in the box is a standing obstacle at the line
            yielding = (crossing_in_box(f.arm, f.zone == frame_mod.BOX)
                        & (f.to_line <= self.scenario.driver.d_follow) & ~stop)
            if yielding.any():
                stop = stop | yielding
            else:
                yielding = None
        assert self._paper is not None and self.sim is not None, "paper's world, after reset()"
        v = self._paper.speeds(f.speed, f.gap, f.v_leader, f.to_line, stop,
                               self.scenario.timing.step)
        if yielding is not None:
            self.box_yields += int(yielding.sum())
        if commands:
            protect = self.scenario.avs.planning is Planning.ALL
            row = f.index
            for vid, cmd in commands.items():
                if cmd >= 0.0 and vid in row:
                    i = row[vid]
                    # a planned AV yields to a crossing vehicle in the box as well; with
                    # every AV planning the paper's IDM is its safe speed (SUMO's is off)
                    v[i] = (min(cmd, v[i]) if protect or (yielding is not None
                                                          and yielding[i]) else cmd)
        self.sim.set_speeds(f.ids, v.tolist())

    @property
    def block(self) -> int:
        return len(self.blocks)

    @property
    def time(self) -> float:
        """[s] SUMO's time now: steps * T_S, rounded to SUMO's 1 ms resolution."""
        assert self.sim is not None, "reset() first"
        return round(self.sim.steps * self.scenario.timing.step, 3)

    @property
    def done(self) -> bool:
        return self.block >= self.n_blocks

    @property
    def observation(self) -> Observation:
        return self._obs

    def _observe(self, block: int) -> Observation:
        """What a controller sees at the start of ``block`` (now)."""
        sim = self.sim
        assert sim is not None, "reset() started SUMO"
        queues, halting = sim.lane_counts(self._cz_lanes)
        outgoing, _ = sim.lane_counts(self._ez_lanes)
        now = self.time
        return Observation(
            block=block, time=now,
            queues=tuple(queues), halting=tuple(halting), pending=self.schedule.pending,
            previous=self.schedule.previous,
            time_since_switch=round(now - self._switch_time, 3), outgoing=tuple(outgoing),
            backlog=tuple(self.recorder.backlog))

    # --- one block ------------------------------------------------------------------------
    def step_block(self, decision: Pair | None) -> Observation:
        """Commit ``decision`` for block k + d_a, run block k in SUMO, observe block k + 1.

        With a SUMO ``program`` the decision is ignored (None) and SUMO's program runs on.
        """
        assert self.sim is not None and not self.done, "reset() first; run ended"
        sim, t = self.sim, self.scenario.timing
        obs = self._obs
        in_system = sim.running()
        assert in_system == len(self._frame), "a vehicle off the approaches' lanes"
        if self.program is None:
            prev = self.schedule.previous
            assert decision is not None, "a decision for every block without a SUMO program"
            block = self.schedule.commit(Pair(decision))
            phases = self.schedule.phases(block, prev)
            # Past the committed horizon nothing is decided: the installed program shows
            # red there (never reached, it is reinstalled each block), so that SUMO's GLOSA,
            # which reads the program cyclically, never counts on a green not decided.
            sim.install_program(self.net.tl_id, (*phases, Phase(t.block_steps, state_string())))
            self._light_plan = (obs.time, phases)
            if self.fleet is not None:
                self._broadcast(block, obs.time)
            expected: Sequence[str | None] = block_states(block, prev, t)
            decided, applied = int(block.decided), int(block.applied)
        else:
            state = sim.tls_state(self.net.tl_id)
            expected = [None] * t.block_steps
            decided, applied = 0, int(Pair.P13 if state[0] != "r" else Pair.P24)
        if not self.blocks or self.blocks[-1].applied != applied:
            self._switch_time = obs.time  # this block switches (block 0: the first green)
        outflow, blocked, waiting, amber = self._run_steps(expected)
        nxt = self._observe(self.block + 1)
        r = self.scenario.reward
        cz_waiting = None
        if self._waiting:
            cz_waiting = (self._cz_waiting, self.sim.accumulated_waiting(self._cz_lanes))
            self._cz_waiting = cz_waiting[1]
        reward = block_reward(r.kind, r.weights, obs, nxt, cz_waiting)
        self.blocks.append(BlockRecord(
            block=self.block, t_start=obs.time, decided=decided, applied=applied,
            amber=amber if self.program is not None else block.amber, queues=obs.queues,
            halting=obs.halting, reward=reward, outflow=outflow, in_system=in_system,
            blocked_arrivals=blocked, waiting=waiting))
        self._obs = nxt
        return self._obs

    def _run_steps(self, expected: Sequence[str | None]) -> tuple:
        """Run the block's steps: drive the AVs, step SUMO, hand each step's readings to
        the recorder; the block's sums (:meth:`Recorder.end_block`)."""
        sim, dt = self.sim, self.scenario.timing.step
        assert sim is not None, "step_block() checked it"
        tl = self.net.tl_id
        vehicles, rec = self.vehicles, self.recorder
        fleet, paper = self.fleet, self._paper is not None
        lane_ids = self._lanes.lanes
        frames = self._frames
        emissions = self.outputs  # fuel and CO2 past the line (training needs none)
        state = None  # the light as the last step left it (the block's program is new)
        v2i = self.v2i
        rec.begin_block()
        for i in range(len(expected)):
            if v2i is not None:
                self._deliver()  # a late broadcast arriving at this step
            commands = self._fleet_commands((sim.steps + 1) * dt) if fleet is not None else {}
            if paper:
                self._command_paper(commands, state if state is not None else sim.tls_state(tl))
            elif fleet is not None:
                self._apply_fleet(commands)
            sim.step()
            step = sim.steps
            # SUMO labels a step's events with its time before the clock advances
            # (tripinfo's depart and arrival): the step just done is step - 1.
            now = (step - 1) * dt
            state = sim.tls_state(tl)
            if self.on_step is not None:
                self.on_step(sim, state)
            departed = sim.departed()
            if paper:
                for vid in departed:
                    sim.set_speed_mode(vid, COMMANDED_SPEED_MODE)
            arrived = sim.arrived()
            if fleet is not None:
                for vid in departed:
                    if vid in self._av_speed:
                        self._enter(vid, vehicles[vid].lane)
                for vid in arrived:
                    fleet.leave(vid)
                    self._running_avs.discard(vid)
            f = self._frame = frames.build(sim.snapshot(lane_ids))
            if fleet is not None:
                fleet.see(f)
            rec.step(step, now, state, expected[i], departed, arrived, f, sim.collisions())
            if emissions:
                rec.tally.add_emissions(*sim.emission_rates(rec.tally.past_line))
        return rec.end_block()

    def _enter(self, vid: str, lane: int) -> None:
        """An AV inserted this step joins the fleet (at speed, far from any leader)."""
        self._running_avs.add(vid)
        reading = AVReading(vid, lane, 0.0, self._av_speed[vid], math.inf)
        v2i, fleet = self.v2i, self.fleet
        assert fleet is not None, "called with a fleet only"
        if v2i is not None and v2i.loss > 0 and fleet.HEARS_ON_ENTRY:
            fleet.enter(reading, heard=v2i.hears_last(vid))
        else:
            fleet.enter(reading)

    # --- end ------------------------------------------------------------------------------
    def close(self) -> None:
        """Stop SUMO (this writes tripinfo.xml)."""
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    def result(self, controller: str) -> RunResult:
        """The run's records; closes SUMO first so its outputs are complete."""
        steps = self.sim.steps if self.sim is not None else 0
        self.close()
        rec = self.recorder
        rec.finish(emissions=self.outputs)
        return RunResult(
            scenario=self.scenario, controller=controller, seed=self.seed,
            duration=self.duration, blocks=self.blocks, vehicles=self.vehicles,
            monitor=rec.monitor, collisions=rec.collisions, max_in_system=rec.max_in_system,
            wall_seconds=time.perf_counter() - self._wall0, steps=steps,
            tripinfo=self.tripinfo_path, fleet=self.fleet, plausibility=rec.tally.summary(),
            box_yields=self.box_yields)


def run(loop: ControlLoop, controller: AnyController, progress: bool = False) -> RunResult:
    """Drive ``loop`` to its end with ``controller``; SUMO is closed whatever happens."""
    try:
        obs = loop.reset()
        blocks = range(loop.n_blocks)
        if progress:
            from tqdm import tqdm

            blocks = tqdm(blocks, desc=f"{loop.scenario.name}/{controller.name}", unit="block")
        for _ in blocks:
            obs = loop.step_block(controller.decide(obs))
        return loop.result(controller.name)
    finally:
        loop.close()
