"""A run on a user's net: its measures, its run directory and its sumo-gui replay.

The controllers are :mod:`avsignal.netcontrollers`'s. Measures, from SUMO's tripinfo
(unfinished trips written too) and statistics outputs, over every vehicle the routes
scheduled:

- ``mean_time_loss``: SUMO's timeLoss of the inserted vehicles (the delay of the RL
  benchmarks: time lost against driving at the desired speed);
- ``mean_total_delay``: from the scheduled departure: departDelay + timeLoss of the
  inserted, and the depart delay so far of those still waiting for insertion;
- ``mean_waiting_time``: departDelay + SUMO's waitingTime (time at < 0.1 m/s), over all
  vehicles, the still-waiting ones with their depart delay.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import asdict
from pathlib import Path

import pandas as pd
import sumolib

import avsignal
from avsignal import metrics
from avsignal.config import ConfigError, Scenario, check_seed, plain
from avsignal.files import Staging, check_out_dir, file_sha256, out_path
from avsignal.netcontrollers import (
    NET_CONTROLLERS,
    NetController,
    make_net_controllers,
    net_program,
)
from avsignal.netloop import NetLoop, NetSetup, NetSignal
from avsignal.netspec import SignalSpec, read_signals
from avsignal.protocol import SumoProgram
from avsignal.sumo import sumo_version


def run_net(loop: NetLoop, controllers: dict[str, NetController] | None,
            screenshot: Path | None = None) -> None:
    """Drive ``loop`` to its end; SUMO is closed whatever happens. ``screenshot``: sumo-gui
    saves its view there at the start of the last block."""
    try:
        obs = loop.reset()
        for k in range(loop.n_blocks):
            if screenshot is not None and k == loop.n_blocks - 1:
                assert loop.sim is not None, "reset() started SUMO"
                loop.sim.screenshot(screenshot)  # taken at the next step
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
    """A row per inserted vehicle from tripinfo (unfinished ones: arrival NaN), with SUMO's
    emissions device's fuel and CO2 over the trip so far [g] (NaN for a vehicle whose
    vType turned the device off)."""
    # the device sums mg over the trip; read apart, so that a trip without it is kept
    emitted = {t.id: (float(em.fuel_abs) * 1e-3, float(em.CO2_abs) * 1e-3)
               for t, em in sumolib.xml.parse_fast_nested(
                   str(tripinfo), "tripinfo", ["id"], "emissions", ["CO2_abs", "fuel_abs"])}
    rows = []
    for t in sumolib.xml.parse_fast(str(tripinfo), "tripinfo", TRIP_FIELDS):
        arrival = float(t.arrival)
        fuel, co2 = emitted.get(t.id, (math.nan, math.nan))
        rows.append({"vehicle": t.id, "vtype": t.vType, "depart": float(t.depart),
                     "depart_delay": float(t.departDelay),
                     "arrival": arrival if arrival >= 0 else math.nan,
                     "waiting_time": float(t.waitingTime), "time_loss": float(t.timeLoss),
                     "route_length": float(t.routeLength), "fuel": fuel, "co2": co2})
    cols = ["vehicle", "vtype", "depart", "depart_delay", "arrival", "waiting_time",
            "time_loss", "route_length", "fuel", "co2"]
    return pd.DataFrame(rows, columns=cols)


def _statistics(path: Path) -> tuple[int, int, float]:
    """(loaded, still waiting for insertion, their mean depart delay [s])."""
    veh = next(sumolib.xml.parse_fast(str(path), "vehicles", ["loaded", "waiting"]))
    trips = next(sumolib.xml.parse_fast(str(path), "vehicleTripStatistics",
                                        ["departDelayWaiting"]))
    return int(veh.loaded), int(veh.waiting), max(float(trips.departDelayWaiting), 0.0)


def safety(loop: NetLoop) -> dict:
    """The run's safety checks, as the built-in run's ``safety`` block names them: SUMO's
    collisions, and over every signal (:class:`~avsignal.signal.SignalMonitor`) the steps
    with foe links open and neither yielding, the amber faults, and the steps whose light
    differs from the committed plan (0 under a SUMO program: no plan to differ from)."""
    monitors = loop.monitors.values()
    return {"collisions": len(loop.collisions),
            "conflicting_green_steps": sum(m.conflict_steps for m in monitors),
            "amber_violations": sum(m.amber_violations for m in monitors),
            "plan_mismatch_steps": sum(m.mismatch_steps for m in monitors)}


def summary(loop: NetLoop, vehicles: pd.DataFrame, controller: str) -> dict:
    loaded, waiting, wait_delay = _statistics(loop.statistics_path)
    n_all = len(vehicles) + waiting
    # a vehicle never inserted has waited its depart delay so far, nothing else
    held = waiting * wait_delay

    def over_all(col: pd.Series) -> float:
        return float((col.sum() + held) / n_all) if n_all else math.nan

    finished = vehicles["arrival"].notna()
    done, avs = vehicles[finished], list(loop.setup.av_types)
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
        # [g] per vType, the mean over the vehicles that completed their trips
        "mean_fuel_by_vtype": {vt: float(g["fuel"].mean()) for vt, g in
                               vehicles[finished].groupby("vtype")},
        # [g] the same over the vehicles of the AV vTypes and over the others
        "mean_fuel": {k: float(part["fuel"].mean()) if len(part) else math.nan
                      for k, part in (("av", done[done["vtype"].isin(avs)]),
                                      ("other", done[~done["vtype"].isin(avs)]))},
        "collisions": len(loop.collisions),
        # the built-in run's checks and keys, summed over the signals (signal-steps)
        "safety": safety(loop),
        "av_types": list(loop.setup.av_types),
        **(loop.avs.summary() if loop.avs is not None else {}),
        # per signal, blocks whose green differs from the block before (None: the program)
        "switches": {tl: (None if loop.program else int((g["applied"].diff().fillna(0) != 0)
                                                        .sum()))
                     for tl, g in blocks.groupby("signal")} if len(blocks) else {},
        "wall_seconds": loop.wall_seconds,
    }


def setup_of(sc: Scenario, net: Path, routes: Path,
             av_types: tuple[str, ...] = ()) -> NetSetup:
    """A user's net run with a scenario's timing (T_S, T_RL, d_a, T_alert as the yellow
    where the program has none), control-zone length, and its AVs' and planner's settings
    for the vehicles of ``av_types``. The vehicles drive as their vTypes say (SUMO's
    world): the paper's commanded drivers are refused."""
    if sc.driver.paper:
        raise ConfigError(f"driver.model={sc.driver.model.value!r}: must be sumo on a user's "
                          "net (its vTypes' own car following drives every vehicle)")
    t = sc.timing
    return NetSetup(net=Path(net), routes=Path(routes), step=t.step,
                    block_steps=t.block_steps, delay_blocks=t.delay_blocks,
                    control_zone=sc.geometry.control_zone, yellow=t.amber,
                    av_types=tuple(av_types), avs=sc.avs, planner=sc.planner)


# --- the commands ------------------------------------------------------------------------
def _checked(setup: NetSetup, controller: str, seed: int, duration: float,
             tl_ids: list[str] | None, policy: Path | None
             ) -> tuple[tuple[SignalSpec, ...], dict[str, NetController] | None,
                        SumoProgram | None]:
    """Every argument of a run checked (a policy read) before anything runs or is written:
    the signals, their controllers and the program SUMO runs (one of the two is None)."""
    check_seed(seed)
    if controller not in NET_CONTROLLERS:
        raise ConfigError(f"--controller={controller!r}: must be one of "
                          f"{', '.join(NET_CONTROLLERS)} on a user's net")
    block = setup.step * setup.block_steps
    if duration <= 0 or not math.isclose(round(duration / block) * block, duration):
        raise ConfigError(f"--duration={duration!r}: must be a whole positive multiple of "
                          f"the block ({block:g} s)")
    specs = read_signals(setup.net, tl_ids)
    signals = tuple(NetSignal.of(s, setup.control_zone) for s in specs)
    controllers = make_net_controllers(controller, setup, signals, seed, policy)
    return specs, controllers, net_program(controller, signals)


def simulate_net(setup: NetSetup, controller: str, seed: int, duration: float, out: Path,
                 overwrite: bool = False, tl_ids: list[str] | None = None,
                 policy: Path | None = None) -> dict:
    """Run ``controller`` on the user's net of ``setup`` and write the run directory
    ``out`` (blocks.csv, vehicles.csv, summary.json, config.json, SUMO's tripinfo and
    statistics); its summary."""
    out = out_path(out)
    check_out_dir(out, overwrite)
    signals, controllers, program = _checked(setup, controller, seed, duration, tl_ids,
                                             policy)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Staging(out)
    try:
        loop = NetLoop(setup, signals, seed, duration, staging.path, program=program)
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
            "policy_sha256": None if policy is None else file_sha256(policy, "--policy",
                                                                     "a policy"),
            "setup": plain(asdict(setup)),
            "versions": {"avsignal": avsignal.__version__, "sumo": sumo_version()}})
        staging.swap_into()
        return result
    finally:
        staging.release()


def replay_net(setup: NetSetup, controller: str, seed: int, duration: float,
               tl_ids: list[str] | None = None, policy: Path | None = None,
               screenshot: Path | None = None, delay_ms: int = 20) -> dict:
    """The same run in sumo-gui, the whole net in view (SUMO draws each link's light at
    its stop line); ``screenshot`` saves the view at the start of the last block. The
    display and every argument are checked before sumo-gui starts; nothing is written but
    the screenshot. Its summary."""
    from avsignal.runs import check_display, check_gui_args, gui_options

    check_display()
    check_gui_args(delay_ms, screenshot)
    signals, controllers, program = _checked(setup, controller, seed, duration, tl_ids,
                                             policy)
    (x0, y0), (x1, y1) = sumolib.net.readNet(str(setup.net)).getBBoxXY()
    with tempfile.TemporaryDirectory(prefix="avsignal-replay-") as tmp:
        extra = gui_options(Path(tmp), 90.0, ((x0 + x1) / 2, (y0 + y1) / 2), delay_ms)
        loop = NetLoop(setup, signals, seed, duration, Path(tmp) / "run", program=program,
                       gui=True, sumo_extra=extra)
        shot = None if screenshot is None else Path(screenshot).resolve()
        run_net(loop, controllers, screenshot=shot)
        return summary(loop, vehicles_frame(loop.tripinfo_path), controller)
