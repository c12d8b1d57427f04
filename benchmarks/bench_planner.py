"""AV planner speed: P1 and P2 over random feasible instances, next to the closed form.

    python benchmarks/bench_planner.py [--n 1000] [--seed 1] [--intervals 50] [--solver daqp]

Draws instances of the paper's scenario (L_C = 400 m, v_max = 13 m/s, T_RL = 15 s,
T_delay = 30 s, T_alert = 3 s), keeps the first ``--n`` per problem whose plan has status OK
(feasible as announced), then times one planner call per instance (the whole call: window
logic, QP, plan arrays) and the unconstrained closed form on the same instances. Prints the
median and p99 wall time per call. Also times the fallback path on instances that cannot
meet the window (d_a = 1), for information. A report, never a timed assertion; the target
is median <= 0.5 ms and p99 <= 5 ms.

planning = all (avsignal.avs.follow): instances behind a predicted vehicle ahead (a queue at the
line, released by the announced green, predicted by avsignal.avs.predict) under random lights;
times each QP solve (the issue's target is per solve) and each whole plan call (windows,
bisection of the crossing or stop time: several solves).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from avsignal.avs import follow, predict
from avsignal.avs.planner import Planner, PlannerConfig, PlanStatus, closed_form

L_C, V_MAX, T_RL, T_DELAY, T_ALERT, DELTA = 400.0, 13.0, 15.0, 30.0, 3.0, 12.0


def timed(calls: list[Callable[[], object]]) -> np.ndarray:
    """Wall seconds of each call, after one untimed pass over all of them."""
    for call in calls:
        call()
    out = np.empty(len(calls))
    for i, call in enumerate(calls):
        t0 = time.perf_counter()
        call()
        out[i] = time.perf_counter() - t0
    return out


def feasible(planner: Planner, kind: str, n: int, rng: np.random.Generator) -> list[tuple]:
    """``n`` random instances (t_k, p0, v0, amber) whose plan has status OK."""
    out = []
    while len(out) < n:
        t_k = T_RL * float(rng.integers(0, 240))
        p0, v0, amber = rng.uniform(0.0, 385.0), rng.uniform(0.0, V_MAX), bool(rng.random() < .5)
        plan = (planner.green(t_k, p0, v0, amber) if kind == "P1"
                else planner.red(t_k, p0, v0))
        if plan.status is PlanStatus.OK:
            out.append((t_k, p0, v0, amber, plan.t_end - plan.t0))
    return out


def row(name: str, seconds: np.ndarray) -> None:
    med, p99 = np.median(seconds) * 1e3, np.percentile(seconds, 99) * 1e3
    print(f"{name:34} {len(seconds):6d} {med:10.4f} {p99:10.4f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--intervals", type=int, default=50)
    p.add_argument("--solver", default="daqp")
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    config = PlannerConfig(n_intervals=args.intervals, solver=args.solver)
    t0 = time.perf_counter()
    planner = Planner(config, L_C, V_MAX, T_RL, T_DELAY, T_ALERT)
    build = time.perf_counter() - t0
    p1 = feasible(planner, "P1", args.n, rng)
    p2 = feasible(planner, "P2", args.n, rng)

    print(f"solver {args.solver}, N = {args.intervals}, built in {build * 1e3:.1f} ms")
    print(f"{'per call':34} {'n':>6} {'median ms':>10} {'p99 ms':>10}")
    row("P1 green (t_cross free)", timed(
        [lambda a=a: planner.green(a[0], a[1], a[2], a[3]) for a in p1]))
    row("P1 closed form (same T)", timed(
        [lambda a=a: closed_form(a[1], a[2], L_C, None, a[4]) for a in p1]))
    row("P2 red (stop at L_C - delta_a)", timed(
        [lambda a=a: planner.red(a[0], a[1], a[2]) for a in p2]))
    row("P2 closed form (same T)", timed(
        [lambda a=a: closed_form(a[1], a[2], L_C - DELTA, 0.0, a[4]) for a in p2]))

    # Fallback path, for information: with d_a = 1 an AV far from the line cannot make it.
    short = Planner(config, L_C, V_MAX, T_RL, T_RL, T_ALERT)
    late = [(0.0, x, 9.0 + 2.0 * rng.random(), False) for x in rng.uniform(0.0, 5.0, 100)]
    statuses = {short.green(*a).status for a in late}
    row(f"P1 fallback, d_a = 1 ({', '.join(sorted(s.value for s in statuses))})",
        timed([lambda a=a: short.green(*a) for a in late]))
    bench_follow(planner, args.n, rng)


def follow_instances(n: int, rng: np.random.Generator) -> list[tuple]:
    """(t0, p0, v0, light, ahead, t_flow, v_flow) behind a predicted vehicle."""
    d = predict.Discharge(lag=1.7, spacing=7.0, accel=2.6, decel=4.5, v_max=V_MAX)
    out = []
    for _ in range(n):
        red = rng.uniform(0.0, 30.0)
        light = predict.Light(((0.0, red),), horizon=red + rng.uniform(10.0, 30.0))
        times = predict.grid(0.0, light.horizon + 30.0, 0.5)
        x_lead = rng.uniform(100.0, L_C - 1.0)
        lead = predict.follower(times, x_lead, rng.uniform(0.0, V_MAX), None, 0.0, light,
                                L_C, d)
        p0, v0 = rng.uniform(0.0, x_lead - 10.0), rng.uniform(0.0, V_MAX)
        own = predict.follower(times, p0, v0, lead, 0.0, light, L_C, d, eager=True)
        t_flow = predict.crossing_time(times, own, L_C)
        out.append((0.0, p0, v0, light, follow.Ahead(times, lead - 5.0, 0.0), t_flow,
                    predict.speed_at(times, own, t_flow)))
    return out


def bench_follow(planner: Planner, n: int, rng: np.random.Generator) -> None:
    fp = follow.FollowPlanner(planner, 2.0, 2.0)
    cases = follow_instances(n, rng)
    solves: list[float] = []
    for qp in fp._qp.values():  # time every QP solve of the plan calls
        def timed_solve(*a, _solve=qp.solve, **k):
            t0 = time.perf_counter()
            out = _solve(*a, **k)
            solves.append(time.perf_counter() - t0)
            return out
        qp.solve = timed_solve
    calls = timed([lambda c=c: fp.plan(*c) for c in cases])
    n_solves = len(solves) // 2  # timed() runs every call twice; the second pass counts
    row("follow: one QP solve", np.array(solves[-n_solves:]))
    row("follow: one plan call (all solves)", calls)


if __name__ == "__main__":
    main()
