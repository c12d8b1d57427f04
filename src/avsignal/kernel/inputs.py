"""The inputs of one run on the built-in net, written into its work directory: the net,
the seeded demand as SUMO routes, the additional files, and how SUMO is started.

:class:`~avsignal.kernel.loop.ControlLoop` stages these at each ``reset`` and then only
sequences blocks.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avsignal.config import AVMode, Integration, RewardKind, Scenario
from avsignal.files import atomic_write
from avsignal.kernel.sumo import SumoRun
from avsignal.signals.protocol import SumoProgram
from avsignal.world import demand as demand_mod
from avsignal.world import network


@dataclass(frozen=True)
class RunInputs:
    """What :func:`stage_inputs` wrote and how SUMO runs on it."""

    net: network.NetInfo
    arrivals: tuple[demand_mod.Arrival, ...]
    routes: Path  # the demand as SUMO routes
    tls_states: Path  # where SUMO writes the light's switches (its timed event)
    tripinfo: Path | None  # None: no file outputs
    sumo_run: SumoRun


def stage_inputs(sc: Scenario, seed: int, duration: float, work_dir: Path,
                 demand_rng: np.random.Generator,
                 arrivals: tuple[demand_mod.Arrival, ...] | None = None,
                 program: SumoProgram | None = None, outputs: bool = True,
                 gui: bool = False, sumo_extra: tuple[str, ...] = ()) -> RunInputs:
    """Write the run's inputs into ``work_dir`` (``arrivals``: a scripted demand instead
    of the scenario's Poisson demand drawn from ``demand_rng``; ``program``: SUMO's own
    program as an additional file; ``outputs`` False: no tripinfo, signal states or
    statistics) and say how SUMO starts on them."""
    t = sc.timing
    work_dir.mkdir(parents=True, exist_ok=True)
    net_path = network.net_for(sc.geometry, work_dir)
    if outputs and net_path.parent.resolve() != work_dir.resolve():
        # the committed net: a copy makes the run directory self-contained
        shutil.copyfile(net_path, work_dir / net_path.name)
        net_path = work_dir / net_path.name
    net = network.read_net(net_path)
    if arrivals is None:
        arrivals = demand_mod.generate(sc.demand, t, duration, demand_rng)
    routes = work_dir / "routes.rou.xml"
    demand_mod.write_routes(
        routes, arrivals, sc.driver, sc.geometry,
        demand_mod.glosa_params(sc.avs) if sc.avs.mode is AVMode.GLOSA else None)
    tls_path = work_dir / "tls_states.xml"
    additional = work_dir / "tls_output.add.xml"
    atomic_write(
        additional,
        "<additional>\n"
        f'    <timedEvent type="SaveTLSSwitchStates" source="{net.tl_id}" '
        # relative: SUMO resolves it from the additional file's folder
        f'dest="{tls_path.name}"/>\n'
        "</additional>\n")
    own: tuple[Path, ...] = ()
    if program is not None and program.xml:  # (no xml: the net's own program)
        own = (work_dir / "program.add.xml",)
        atomic_write(own[0], f"<additional>\n{program.xml}</additional>\n")
    tripinfo: Path | None = work_dir / "tripinfo.xml"
    if outputs:
        files = (additional.resolve(), *(p.resolve() for p in own))
        extra: tuple[str, ...] = ("--statistic-output",
                                  str((work_dir / "statistics.xml").resolve()))
    else:
        tripinfo, files, extra = None, tuple(p.resolve() for p in own), ()
    # the waiting reward reads SUMO's accumulated waiting time, whose memory (default
    # 100 s) then spans the whole run (it changes no vehicle's motion: measured)
    if sc.reward.kind is RewardKind.WAITING:
        extra = (*extra, "--waiting-time-memory", repr(float(duration)))
    sumo_run = SumoRun(
        net=net_path.resolve(), routes=routes.resolve(), step=t.step,
        seed=seed, n_max=sc.demand.n_max,
        tripinfo=None if tripinfo is None else tripinfo.resolve(),
        insertion_checks=sc.driver.insertion_checks,
        ballistic=sc.driver.integration is Integration.BALLISTIC,
        # the paper's drivers queue closer than s0 (the eps term rests at
        # sqrt(s0^2 - eps^2) = 1.2 m): only a physical overlap is a collision there
        collision_mingap_factor=0.0 if sc.driver.paper else None,
        additional=files, gui=gui, extra=(*extra, *sumo_extra))
    return RunInputs(net, tuple(arrivals), routes, tls_path, tripinfo, sumo_run)
