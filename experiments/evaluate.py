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
import math
from pathlib import Path

import pandas as pd
from scipy import stats

from avsignal.config import load_toml, scenario
from avsignal.controllers.qlearning import load_policy
from avsignal.runs import run_config, simulate

METRICS = {
    "waiting [s]": lambda s: s["mean_waiting_time"]["all"],
    "total delay [s]": lambda s: s["mean_total_delay"],
    "queue [veh]": lambda s: s["mean_queue"]["all"],
    "throughput [veh/h]": lambda s: s["throughput_per_hour"],
    "blocked arrivals": lambda s: s["blocked_arrivals"],
}


def ci95(x: pd.Series) -> str:
    n = len(x)
    half = stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n) if n > 1 else float("nan")
    return f"{x.mean():.1f} +- {half:.1f}"


def complete(out: Path, sc, controller: str, seed: int, duration: float,
             policy: Path | None) -> bool:
    """The run in ``out`` finished with this very configuration (and policy file)."""
    try:
        cfg = json.loads((out / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    want = run_config(sc, controller, seed, duration, [], policy)
    same_policy = (cfg.get("policy") or {}).get("sha256") == (want["policy"] or {}).get("sha256")
    return (cfg["scenario"] == want["scenario"] and cfg["controller"] == controller
            and cfg["seed"] == seed and cfg["duration"] == duration and same_policy
            and (out / "summary.json").exists())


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
            if not complete(out, sc, c, seed, args.duration, policy):
                simulate(sc, c, seed, args.duration, out, overwrite=True, policy=policy)
            s = json.loads((out / "summary.json").read_text())
            rows.append({"controller": c, "seed": seed, **{k: f(s) for k, f in METRICS.items()}})
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "evaluation.csv", index=False)
    table = df.groupby("controller", sort=False)[list(METRICS)].agg(ci95)
    print(f"{sc.name}, seeds {args.seeds}, {args.duration:.0f} s each (mean +- 95 % CI)")
    print(table.to_string())


if __name__ == "__main__":
    main()
