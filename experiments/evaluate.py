"""Evaluate controllers on held-out seeds and print mean +- 95 % CI per metric.

    python experiments/evaluate.py --scenario 50av --policy runs/50av/seed1/policy.json \
        --seeds 1001 1002 1003 1004 1005 --out results/eval/50av

Each (controller, seed) is one ``avsignal simulate`` run directory under ``--out``; a run
that is already complete there with the same configuration is reused. Seeds a policy was
trained on are refused (they are listed in its policy.json).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from avsignal.config import load_toml, scenario
from avsignal.controllers.qlearning import load_policy
from avsignal.metrics import ci95_text
from avsignal.runs import run_is_complete, simulate

METRICS = {
    "waiting [s]": lambda s: s["mean_waiting_time"]["all"],
    "total delay [s]": lambda s: s["mean_total_delay"],
    "queue [veh]": lambda s: s["mean_queue"]["all"],
    "throughput [veh/h]": lambda s: s["throughput_per_hour"],
    "blocked arrivals": lambda s: s["blocked_arrivals"],
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scenario", default="50av")
    src.add_argument("--config", type=Path)
    p.add_argument("--policy", type=Path)
    p.add_argument("--controllers", nargs="+",
                   default=["qlearning", "fixed", "maxpressure", "actuated"])
    p.add_argument("--seeds", nargs="+", type=int, default=[1001, 1002, 1003, 1004, 1005])
    p.add_argument("--duration", type=float, default=3600.0)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    sc = load_toml(args.config) if args.config else scenario(args.scenario)
    controllers = [c for c in args.controllers if c != "qlearning" or args.policy]
    if args.policy:
        trained = set(load_policy(args.policy).training.get("episode_seeds", []))
        if trained & set(args.seeds):
            raise SystemExit(f"seeds {sorted(trained & set(args.seeds))} were used in training")
    rows = []
    for c in controllers:
        for seed in args.seeds:
            out = args.out / c / f"seed{seed}"
            policy = args.policy if c == "qlearning" else None
            if not run_is_complete(out, sc, c, seed, args.duration, policy):
                simulate(sc, c, seed, args.duration, out, overwrite=True, policy=policy)
            s = json.loads((out / "summary.json").read_text())
            rows.append({"controller": c, "seed": seed, **{k: f(s) for k, f in METRICS.items()}})
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "evaluation.csv", index=False)
    table = df.groupby("controller", sort=False)[list(METRICS)].agg(ci95_text)
    print(f"{sc.name}, seeds {args.seeds}, {args.duration:.0f} s each (mean +- 95 % CI)")
    print(table.to_string())


if __name__ == "__main__":
    main()
