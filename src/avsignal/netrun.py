"""A run on a user's net: its controllers, its measures and its run directory.

Controllers see one signal's :class:`~avsignal.netloop.SignalObservation` and return the
index of the green phase for block k + d_a (``decide(obs) -> int``), one controller per
signal. Baselines on any net: ``fixed`` (the net's own programs, run by SUMO: its fixed
time, or its actuated logic where the net has one) and ``maxpressure`` (delayed
max-pressure over the program's green phases). Measures, from SUMO's tripinfo (unfinished
trips written too) and statistics outputs, over every vehicle the routes scheduled:

- ``mean_time_loss``: SUMO's timeLoss of the inserted vehicles (the delay of the RL
  benchmarks: time lost against driving at the desired speed);
- ``mean_total_delay``: from the scheduled departure: departDelay + timeLoss of the
  inserted, and the depart delay so far of those still waiting for insertion;
- ``mean_waiting_time``: departDelay + SUMO's waitingTime (time at < 0.1 m/s), over all
  vehicles, the still-waiting ones with their depart delay.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

import pandas as pd
import sumolib

import avsignal
from avsignal import metrics
from avsignal.config import ConfigError, Scenario, check_seed
from avsignal.files import Staging, out_path
from avsignal.netloop import NetLoop, NetSetup, NetSignal, SignalObservation
from avsignal.netspec import read_signals
from avsignal.runs import check_out_dir
from avsignal.sumo import sumo_version

# fixed: the net's own programs, run by SUMO; qlearning: avsignal train --net's policy
NET_CONTROLLERS = ("fixed", "maxpressure", "qlearning")


class NetController(Protocol):
    """One signal's controller: the green phase (index of its greens) for block k + d_a."""

    name: str

    def decide(self, obs: SignalObservation) -> int: ...


@dataclass
class NetMaxPressure:
    """Delayed max-pressure over green phases: the green whose green links carry the most
    vehicles in the control zones minus on their outgoing lanes (ties: the first)."""

    signal: NetSignal
    name: str = "maxpressure"

    def __post_init__(self) -> None:
        spec = self.signal.spec
        lane_in = {lane: i for i, lane in enumerate(spec.incoming)}
        lane_out = {lane: i for i, lane in enumerate(self.signal.outgoing)}
        # per green, the (incoming, outgoing) lane indices of its green links
        self._moves = [[(lane_in[k.from_lane], lane_out[k.to_lane]) for k in spec.links
                        if g.state[k.index] in "Gg"] for g in spec.greens]

    def decide(self, obs: SignalObservation) -> int:
        pressure = [sum(obs.counts[i] - obs.outgoing[o] for i, o in moves)
                    for moves in self._moves]
        return max(range(len(pressure)), key=lambda g: (pressure[g], -g))


def make_net_controllers(name: str, setup: NetSetup, signals: tuple[NetSignal, ...],
                         seed: int, policy: Path | None = None
                         ) -> dict[str, NetController] | None:
    """One controller per signal (None: ``fixed``, SUMO runs the net's programs);
    ``qlearning`` reads each signal's table from ``policy`` (avsignal train --net), which
    must not have trained on the run's ``seed``."""
    if (policy is None) == (name == "qlearning"):
        raise ConfigError(f"--policy={str(policy)!r}: " + (
            "must name the policy.json of avsignal train --net for --controller qlearning"
            if policy is None else f"is read only by --controller qlearning, not {name}"))
    if name == "fixed":
        return None
    if name == "maxpressure":
        return {s.spec.tl_id: NetMaxPressure(s) for s in signals}
    if name == "qlearning":
        from avsignal.netlearning import load_net_policy

        assert policy is not None
        return dict(load_net_policy(policy, setup, tuple(s.spec for s in signals),
                                    seed=seed))
    raise ConfigError(f"--controller={name!r}: must be one of {', '.join(NET_CONTROLLERS)} "
                      "on a user's net")


def run_net(loop: NetLoop, controllers: dict[str, NetController] | None) -> None:
    """Drive ``loop`` to its end; SUMO is closed whatever happens."""
    try:
        obs = loop.reset()
        for _ in range(loop.n_blocks):
            decisions = None if controllers is None else {
                tl: c.decide(obs[tl]) for tl, c in controllers.items()}
            obs = loop.step_block(decisions)
    finally:
        loop.close()


# --- measures ----------------------------------------------------------------------------
# in the order SUMO writes them (sumolib's parse_fast reads attributes in order)
TRIP_FIELDS = ["id", "depart", "departDelay", "arrival", "routeLength", "waitingTime",
               "timeLoss", "vType"]


def vehicles_frame(tripinfo: Path) -> pd.DataFrame:
    """A row per inserted vehicle from tripinfo (unfinished ones: arrival NaN)."""
    rows = []
    for t in sumolib.xml.parse_fast(str(tripinfo), "tripinfo", TRIP_FIELDS):
        arrival = float(t.arrival)
        rows.append({"vehicle": t.id, "vtype": t.vType, "depart": float(t.depart),
                     "depart_delay": float(t.departDelay),
                     "arrival": arrival if arrival >= 0 else math.nan,
                     "waiting_time": float(t.waitingTime), "time_loss": float(t.timeLoss),
                     "route_length": float(t.routeLength)})
    cols = ["vehicle", "vtype", "depart", "depart_delay", "arrival", "waiting_time",
            "time_loss", "route_length"]
    return pd.DataFrame(rows, columns=cols)


def _statistics(path: Path) -> tuple[int, int, float]:
    """(loaded, still waiting for insertion, their mean depart delay [s])."""
    veh = next(sumolib.xml.parse_fast(str(path), "vehicles", ["loaded", "waiting"]))
    trips = next(sumolib.xml.parse_fast(str(path), "vehicleTripStatistics",
                                        ["departDelayWaiting"]))
    return int(veh.loaded), int(veh.waiting), max(float(trips.departDelayWaiting), 0.0)


def summary(loop: NetLoop, vehicles: pd.DataFrame, controller: str) -> dict:
    loaded, waiting, wait_delay = _statistics(loop.statistics_path)
    n_all = len(vehicles) + waiting
    # a vehicle never inserted has waited its depart delay so far, nothing else
    held = waiting * wait_delay

    def over_all(col: pd.Series) -> float:
        return float((col.sum() + held) / n_all) if n_all else math.nan

    finished = vehicles["arrival"].notna()
    blocks = pd.DataFrame([asdict(b) for b in loop.blocks])
    return {
        "controller": controller, "seed": loop.seed, "duration": loop.duration,
        "signals": [s.spec.tl_id for s in loop.signals],
        "vehicles_scheduled": n_all, "vehicles_loaded": loaded,
        "vehicles_inserted": len(vehicles), "vehicles_never_inserted": waiting,
        "throughput": int(finished.sum()),
        "throughput_per_hour": float(finished.sum()) * 3600.0 / loop.duration,
        "mean_waiting_time": over_all(vehicles["depart_delay"] + vehicles["waiting_time"]),
        "mean_total_delay": over_all(vehicles["depart_delay"] + vehicles["time_loss"]),
        "mean_time_loss": float(vehicles["time_loss"].mean()) if len(vehicles) else math.nan,
        "collisions": len(loop.collisions),
        # per signal, blocks whose green differs from the block before (None: the program)
        "switches": {tl: (None if loop.program else int((g["applied"].diff().fillna(0) != 0)
                                                        .sum()))
                     for tl, g in blocks.groupby("signal")} if len(blocks) else {},
        "wall_seconds": loop.wall_seconds,
    }


def setup_of(sc: Scenario, net: Path, routes: Path) -> NetSetup:
    """A user's net run with a scenario's timing (T_S, T_RL, d_a, T_alert as the yellow
    where the program has none) and control-zone length."""
    t = sc.timing
    return NetSetup(net=Path(net), routes=Path(routes), step=t.step,
                    block_steps=t.block_steps, delay_blocks=t.delay_blocks,
                    control_zone=sc.geometry.control_zone, yellow=t.amber)


# --- the command -------------------------------------------------------------------------
def simulate_net(setup: NetSetup, controller: str, seed: int, duration: float, out: Path,
                 overwrite: bool = False, tl_ids: list[str] | None = None,
                 policy: Path | None = None) -> dict:
    """Run ``controller`` on the user's net of ``setup`` and write the run directory
    ``out`` (blocks.csv, vehicles.csv, summary.json, config.json, SUMO's tripinfo and
    statistics); its summary."""
    out = out_path(out)
    check_out_dir(out, overwrite)
    check_seed(seed)
    if controller not in NET_CONTROLLERS:
        raise ConfigError(f"--controller={controller!r}: must be one of "
                          f"{', '.join(NET_CONTROLLERS)} on a user's net")
    block = setup.step * setup.block_steps
    if duration <= 0 or not math.isclose(round(duration / block) * block, duration):
        raise ConfigError(f"--duration={duration!r}: must be a whole positive multiple of "
                          f"the block ({block:g} s)")
    signals = read_signals(setup.net, tl_ids)
    # the controllers (a policy checked) before anything is written
    controllers = make_net_controllers(
        controller, setup, tuple(NetSignal.of(s, setup.control_zone) for s in signals), seed,
        policy)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Staging(out)
    try:
        loop = NetLoop(setup, signals, seed, duration, staging.path,
                       program=controller == "fixed")
        run_net(loop, controllers)
        folder = staging.path
        vehicles = vehicles_frame(loop.tripinfo_path)
        blocks = pd.DataFrame([{**asdict(b), "counts": " ".join(map(str, b.counts))}
                               for b in loop.blocks])
        metrics.write_csv(folder / "blocks.csv", blocks)
        metrics.write_csv(folder / "vehicles.csv", vehicles)
        result = summary(loop, vehicles, controller)
        metrics.write_json(folder / "summary.json", result)
        metrics.write_json(folder / "config.json", {
            "schema": "avsignal.net-run", "schema_version": 1, "controller": controller,
            "seed": seed, "duration": duration,
            "policy": None if policy is None else str(Path(policy).resolve()),
            "setup": {k: (str(v) if isinstance(v, Path) else v)
                      for k, v in asdict(setup).items()},
            "versions": {"avsignal": avsignal.__version__, "sumo": sumo_version()}})
        staging.swap_into()
        return result
    finally:
        staging.release()
