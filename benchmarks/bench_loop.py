"""Loop speed against `sumo` alone on the same net, routes and step, measured in one run.

    python benchmarks/bench_loop.py [--duration 3600] [--seed 1] [--scenario 50av hdv]
                                    [--repeat 1]

A scenario name ending in ``:all`` runs it with every AV planning (``avs.planning = all``).

For each scenario (SUMO's world and the paper's, where the loop commands every vehicle) it
runs the control loop (fixed-time controller, libsumo, all the per-step bookkeeping, SUMO's
outputs; from SUMO's start to its close, as ``wall_seconds`` of ``summary.json``) and then
the `sumo` binary alone on the routes that run wrote, with the same step length, seed and
N_max and the net's static program (the fixed controller's steady state). It prints steps
per wall second of both and their ratio: a ratio, never a timed assertion. On a shared
machine wall time counts the other processes too, so it also prints the ratio of CPU
seconds (the loop's process, with libsumo in it, against the `sumo` child), and
``--repeat`` keeps the fastest of several runs of each.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from avsignal.config import Planning, scenario
from avsignal.controllers import make_controller
from avsignal.kernel.loop import ControlLoop, run
from avsignal.kernel.sumo import SumoRun
from avsignal.world.network import net_for


def loop_alone(sc, seed: int, duration: float, work: Path) -> tuple[float, float, int]:
    """Wall and CPU seconds of the loop for ``duration`` (fixed time), and its steps; the
    routes it ran are left in ``work``."""
    loop = ControlLoop(sc, seed, duration, work)
    cpu0 = time.process_time()
    res = run(loop, make_controller("fixed", sc))
    return res.wall_seconds, time.process_time() - cpu0, res.steps


def sumo_alone(sc, seed: int, duration: float, routes: Path, work: Path) -> tuple[float, float]:
    """Wall and CPU seconds of `sumo` alone for ``duration`` on ``routes``, with the loop's
    tripinfo output and the emissions device it brings, so the two do the same SUMO work."""
    run = SumoRun(net=net_for(sc.geometry, work), routes=routes, step=sc.timing.step,
                  seed=seed, n_max=sc.demand.n_max, tripinfo=work / "alone-tripinfo.xml",
                  insertion_checks=sc.driver.insertion_checks, extra=("--end", repr(duration)))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(run.command(), check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3600.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--scenario", nargs="+", default=["50av", "hdv", "paper-50av", "paper-hdv",
                                                     "50av:all", "paper-50av:all"])
    p.add_argument("--repeat", type=int, default=1, help="runs of each; the fastest counts")
    args = p.parse_args()
    print(f"{'scenario':14} {'loop steps/s':>13} {'sumo steps/s':>13} {'ratio':>6} {'cpu':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenario:
            base, _, planning = name.partition(":")
            sc = scenario(base)
            if planning:
                sc = replace(sc, avs=replace(sc.avs, planning=Planning(planning)))
            loop_wall = loop_cpu = sumo_wall = sumo_cpu = float("inf")
            for k in range(args.repeat):
                work = Path(tmp) / f"{name.replace(':', '-')}-{k}"
                wall, cpu, steps = loop_alone(sc, args.seed, args.duration, work)
                loop_wall, loop_cpu = min(loop_wall, wall), min(loop_cpu, cpu)
                wall, cpu = sumo_alone(sc, args.seed, args.duration, work / "routes.rou.xml",
                                       Path(tmp))
                sumo_wall, sumo_cpu = min(sumo_wall, wall), min(sumo_cpu, cpu)
            print(f"{name:14} {steps / loop_wall:13.0f} {steps / sumo_wall:13.0f} "
                  f"{loop_wall / sumo_wall:5.2f}x {loop_cpu / sumo_cpu:5.2f}x"
                  f"   (loop {loop_wall:.1f} s, cpu {loop_cpu:.1f} s; sumo {sumo_wall:.1f} s, "
                  f"cpu {sumo_cpu:.1f} s; {steps} steps)")


if __name__ == "__main__":
    main()
