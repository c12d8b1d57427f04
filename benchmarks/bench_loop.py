"""Loop speed against `sumo` alone on the same net, routes and step, measured in one run.

    python benchmarks/bench_loop.py [--duration 3600] [--seed 1] [--scenario 50av hdv]

For each scenario (SUMO's world and the paper's, where the loop commands every vehicle) it
runs ``avsignal simulate`` (fixed-time controller, libsumo, all the
per-step bookkeeping) and then the `sumo` binary alone on the routes that run wrote, with
the same step length, seed and N_max and the net's static program (the fixed controller's
steady state). It prints steps per wall second of both and their ratio: a ratio, never a
timed assertion.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

from avsignal.config import scenario
from avsignal.network import net_for
from avsignal.runs import simulate
from avsignal.sumo import SumoRun


def sumo_alone(sc, seed: int, duration: float, routes: Path, work: Path) -> float:
    """Wall seconds of `sumo` alone for ``duration`` on ``routes``, with the loop's tripinfo
    output and the emissions device it brings, so the two do the same SUMO work."""
    run = SumoRun(net=net_for(sc.geometry, work), routes=routes, step=sc.timing.step,
                  seed=seed, n_max=sc.demand.n_max, tripinfo=work / "alone-tripinfo.xml",
                  insertion_checks=sc.driver.insertion_checks, extra=("--end", repr(duration)))
    t0 = time.perf_counter()
    subprocess.run(run.command(), check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3600.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--scenario", nargs="+", default=["50av", "hdv", "paper-50av", "paper-hdv"])
    args = p.parse_args()
    print(f"{'scenario':8} {'loop steps/s':>13} {'sumo steps/s':>13} {'ratio':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenario:
            sc = scenario(name)
            out = Path(tmp) / name
            res = simulate(sc, "fixed", args.seed, args.duration, out)
            alone = sumo_alone(sc, args.seed, args.duration, out / "routes.rou.xml", Path(tmp))
            steps = res.steps
            loop_rate, sumo_rate = steps / res.wall_seconds, steps / alone
            print(f"{name:8} {loop_rate:13.0f} {sumo_rate:13.0f} {sumo_rate / loop_rate:6.2f}x"
                  f"   (loop {res.wall_seconds:.1f} s, sumo {alone:.1f} s, {steps} steps)")


if __name__ == "__main__":
    main()
