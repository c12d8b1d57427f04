"""The one control loop: SUMO -> observation -> decision -> signal plan -> metrics.

``ControlLoop`` advances one block per call, so ``avsignal simulate`` (``run``) and the
gymnasium environment drive the very same code. Time is an integer step count.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from avsignal import demand as demand_mod
from avsignal import network
from avsignal.config import ConfigError, Pair, Scenario, whole_steps
from avsignal.files import atomic_write
from avsignal.signal import Block, SignalMonitor, SignalSchedule, block_states
from avsignal.sumo import Sumo, SumoRun

ARMS = (1, 2, 3, 4)


def rng_streams(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators derived from the one run seed (SUMO gets the seed itself)."""
    demand_ss, agent_ss = np.random.SeedSequence(seed).spawn(2)
    return {"demand": np.random.default_rng(demand_ss), "agent": np.random.default_rng(agent_ss)}


@dataclass(frozen=True)
class Observation:
    """What a controller sees at the start of block ``block`` (plain data)."""

    block: int
    time: float  # [s] t_k
    queues: tuple[int, int, int, int]  # [veh] X_k: vehicles in each lane's CZ
    halting: tuple[int, int, int, int]  # [veh] of those, halting (speed < 0.1 m/s)
    pending: tuple[Pair, ...]  # decisions already taken for blocks k .. k + d_a - 1
    previous: Pair | None  # pair applied in block k - 1


class Controller(Protocol):
    name: str

    def decide(self, observation: Observation) -> Pair: ...


@dataclass(frozen=True)
class BlockRecord:
    """One row of blocks.csv."""

    block: int
    t_start: float  # [s]
    decided: int
    applied: int
    amber: bool
    queues: tuple[int, ...]
    halting: tuple[int, ...]
    reward: float
    outflow: int  # [veh] vehicles that left the box during the block
    in_system: int  # [veh] running at the block start
    blocked_arrivals: int  # [veh] arrivals due in the block while N_max was reached


@dataclass(slots=True)
class VehicleRecord:
    """One vehicle's trip as the loop sees it (times [s], u2 [m^2/s^3])."""

    vehicle: str
    vtype: str
    lane: int
    scheduled: float
    depart: float = float("nan")
    box_enter: float = float("nan")
    box_exit: float = float("nan")
    arrival: float = float("nan")
    u2_integral: float = 0.0
    hard_braking_steps: int = 0
    emergency_braking_steps: int = 0
    entered_on_red: bool = False
    held_by_n_max: bool = False


@dataclass
class RunResult:
    """Everything a run produced, as plain data, for metrics.py."""

    scenario: Scenario
    controller: str
    seed: int
    duration: float
    blocks: list[BlockRecord]
    vehicles: dict[str, VehicleRecord]
    monitor: SignalMonitor
    collisions: set[tuple[str, str]]
    max_in_system: int
    wall_seconds: float
    steps: int
    tripinfo: Path | None
    extras: dict = field(default_factory=dict)


class ControlLoop:
    """Owns SUMO for one run; ``reset`` then ``step_block`` until ``done``, then ``close``."""

    def __init__(self, scenario: Scenario, seed: int, duration: float, work_dir: Path,
                 gui: bool = False, sumo_extra: tuple[str, ...] = ()) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"--seed={seed!r}: must be an integer >= 0")
        t = scenario.timing
        self.n_blocks = whole_steps("--duration", duration, t.block)
        self.scenario = scenario
        self.seed = seed
        self.duration = duration
        self.work_dir = Path(work_dir)
        self.gui = gui
        self.sumo_extra = sumo_extra
        self.sim: Sumo | None = None

    # --- set-up ---------------------------------------------------------------------------
    def reset(self) -> Observation:
        """Build the inputs, start SUMO on an empty intersection, observe block 0."""
        self.close()
        sc, t = self.scenario, self.scenario.timing
        self.work_dir.mkdir(parents=True, exist_ok=True)
        net_path = network.net_for(sc.geometry, self.work_dir)
        self.net = network.read_net(net_path)
        rngs = rng_streams(self.seed)
        self.arrivals = demand_mod.generate(sc.demand, t, self.duration, rngs["demand"])
        self.routes_path = self.work_dir / "routes.rou.xml"
        demand_mod.write_routes(self.routes_path, self.arrivals, sc.driver, sc.geometry)
        self.tls_path = self.work_dir / "tls_states.xml"
        additional = self.work_dir / "tls_output.add.xml"
        atomic_write(
            additional,
            "<additional>\n"
            f'    <timedEvent type="SaveTLSSwitchStates" source="{self.net.tl_id}" '
            f'dest="{self.tls_path.resolve()}"/>\n'
            "</additional>\n")
        self.tripinfo_path = self.work_dir / "tripinfo.xml"
        statistics = self.work_dir / "statistics.xml"
        self.sumo_run = SumoRun(
            net=net_path.resolve(), routes=self.routes_path.resolve(), step=t.step,
            seed=self.seed, n_max=sc.demand.n_max, tripinfo=self.tripinfo_path.resolve(),
            additional=(additional.resolve(),), gui=self.gui,
            extra=("--statistic-output", str(statistics.resolve()), *self.sumo_extra))
        self._due: dict[int, list[str]] = defaultdict(list)
        self.vehicles: dict[str, VehicleRecord] = {}
        for a in self.arrivals:
            self._due[a.step].append(a.vehicle)
            self.vehicles[a.vehicle] = VehicleRecord(a.vehicle, a.vtype, a.lane, a.time)
        self.schedule = SignalSchedule(t)
        self.monitor = SignalMonitor(t.amber_steps)
        self.blocks: list[BlockRecord] = []
        self.collisions: set[tuple[str, str]] = set()
        self.max_in_system = 0
        self._wall0 = time.perf_counter()
        self.sim = Sumo(self.sumo_run)
        self._cz_lanes = [self.net.cz_lane[j] for j in ARMS]
        self._in_box: set[str] = set()
        self._obs = self._observe()
        return self._obs

    @property
    def block(self) -> int:
        return len(self.blocks)

    @property
    def done(self) -> bool:
        return self.block >= self.n_blocks

    @property
    def observation(self) -> Observation:
        return self._obs

    def _observe(self) -> Observation:
        queues, halting = self.sim.lane_counts(self._cz_lanes)
        return Observation(
            block=self.block, time=self.sim.steps * self.scenario.timing.step,
            queues=tuple(queues), halting=tuple(halting), pending=self.schedule.pending,
            previous=self.schedule.previous)

    # --- one block ------------------------------------------------------------------------
    def step_block(self, decision: Pair) -> Observation:
        """Commit ``decision`` for block k + d_a, run block k in SUMO, observe block k + 1."""
        assert self.sim is not None and not self.done, "reset() first; run ended"
        sim, t = self.sim, self.scenario.timing
        obs = self._obs
        in_system = sim.running()
        prev = self.schedule.previous
        block = self.schedule.commit(Pair(decision))
        sim.install_program(self.net.tl_id, self.schedule.phases(block, prev))
        outflow, blocked = self._run_steps(block, block_states(block, prev, t))
        next_queues, _ = sim.lane_counts(self._cz_lanes)
        w = self.scenario.reward.weights
        # Eq. 12: g = ||W X_k||_1 - ||W X_{k+1}||_1 (counts are >= 0, W diagonal >= 0).
        reward = float(np.dot(w, obs.queues) - np.dot(w, next_queues))
        self.blocks.append(BlockRecord(
            block=block.index, t_start=obs.time, decided=int(block.decided),
            applied=int(block.applied), amber=block.amber, queues=obs.queues,
            halting=obs.halting, reward=reward, outflow=outflow, in_system=in_system,
            blocked_arrivals=blocked))
        self._obs = self._observe()
        return self._obs

    def _run_steps(self, block: Block, expected: list[str]) -> tuple[int, int]:
        sim, dt = self.sim, self.scenario.timing.step
        tl = self.net.tl_id
        n_max = self.scenario.demand.n_max
        decel = self.scenario.driver.decel
        # SUMO warns of emergency braking when a vehicle brakes at its emergencyDecel
        # (severity 1 at --emergencydecel.warning-threshold 1, the default).
        emergency = self.scenario.driver.emergency_decel - 1e-3
        vehicles, monitor, in_box = self.vehicles, self.monitor, self._in_box
        box_lanes = [self.net.box_lane[j] for j in ARMS]
        outflow = blocked = 0
        for i in range(len(expected)):
            sim.step()
            step = sim.steps
            # SUMO labels a step's events with its time before the clock advances
            # (tripinfo's depart and arrival): the step just done is step - 1.
            now = (step - 1) * dt
            state = sim.tls_state(tl)
            monitor.observe(state, expected[i])
            for vid in sim.departed():
                vehicles[vid].depart = now
            for vid in sim.arrived():
                vehicles[vid].arrival = now
            accelerations = sim.accelerations()
            running = len(accelerations)
            self.max_in_system = max(self.max_in_system, running)
            due = self._due.get(step - 1)
            if due and running >= n_max:
                for vid in due:
                    v = vehicles[vid]
                    if v.depart != v.depart and not v.held_by_n_max:  # not inserted: NaN
                        v.held_by_n_max = True
                        blocked += 1
            for c in sim.collisions():
                self.collisions.add(c)
            for vid, a in accelerations.items():
                v = vehicles[vid]
                v.u2_integral += a * a * dt
                if a < -decel - 1e-6:
                    v.hard_braking_steps += 1
                    if a <= -emergency:
                        v.emergency_braking_steps += 1
            # The box: a vehicle first seen on its arm's internal lane enters it; one that
            # was in the box and is on none of its lanes now has left it for the exit zone.
            now_in_box = set()
            for arm, ids in zip(ARMS, sim.lane_vehicles(box_lanes)):
                for vid in ids:
                    now_in_box.add(vid)
                    if vid not in in_box:
                        v = vehicles[vid]
                        v.box_enter = now
                        v.entered_on_red = state[arm - 1] == "r"
            for vid in in_box - now_in_box:
                vehicles[vid].box_exit = now
                outflow += 1
            in_box = now_in_box
        self._in_box = in_box
        return outflow, blocked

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
        return RunResult(
            scenario=self.scenario, controller=controller, seed=self.seed,
            duration=self.duration, blocks=self.blocks, vehicles=self.vehicles,
            monitor=self.monitor, collisions=self.collisions, max_in_system=self.max_in_system,
            wall_seconds=time.perf_counter() - self._wall0, steps=steps,
            tripinfo=self.tripinfo_path)


def run(loop: ControlLoop, controller: Controller, progress: bool = False) -> RunResult:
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
