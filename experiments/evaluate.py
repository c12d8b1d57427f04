"""Evaluate controllers on held-out seeds: mean +- 95 % CI per metric, and paired by seed.

    python experiments/evaluate.py --scenario asym --policy runs/asym/dqn-seed1/policy.json \
        --cyclic-best results/cyclic/asym/best.json --seeds 1001 1002 1003 1004 1005 \
        --out results/eval/asym

Each (controller, seed) is one ``avsignal simulate`` run directory under ``--out``; a run
that is already complete there with the same configuration is reused. ``--policy`` (the
tabular agent's or a deep one's policy.json) adds its controller (``qlearning``, ``dqn``
or ``ppo``, read from the file); seeds it was trained on are refused (they are listed in
its policy.json). ``--cyclic-best`` adds the
``cyclic`` controller with the pattern an ``avsignal search-cyclic`` found. Controllers are
compared on what users pay: the mean waiting time over all vehicles (those still inside
too) and the total delay from the scheduled arrival; besides each controller's mean, every
one is set against the ``--baseline`` seed by seed (the difference's mean +- 95 % CI and the
seeds it is lower on), since the seeds share their arrivals. Writes evaluation.csv (a row
per controller and seed) and paired.csv atomically.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from avsignal.config import ConfigError, load_toml, scenario
from avsignal.controllers import POLICY_CONTROLLERS, load_any_policy
from avsignal.files import atomic_write
from avsignal.measures.metrics import ci95_text
from avsignal.measures.trip_measures import current
from avsignal.runs.cyclic_search import load_best
from avsignal.runs.rundir import run_is_complete, simulate

METRICS = {  # Eq. 2's waiting and its delay from the scheduled arrival (summary.json)
    "waiting [s]": lambda s: s["eq2_waiting_s"]["all"],
    "total delay [s]": lambda s: s["eq2_delay_s"],
    "queue [veh]": lambda s: s["mean_queue"]["all"],
    "throughput [veh/h]": lambda s: s["throughput_per_hour"],
    "blocked arrivals": lambda s: s["blocked_arrivals"],
}
PAIRED = ("waiting [s]", "total delay [s]")  # what users pay, compared seed by seed


def paired(df: pd.DataFrame, baseline: str) -> pd.DataFrame:
    """Per controller, its difference to ``baseline`` on each seed: mean +- 95 % CI and the
    number of seeds on which it is lower (rows: controllers other than the baseline)."""
    base = df[df["controller"] == baseline].set_index("seed")
    rows = []
    for c, g in df[df["controller"] != baseline].groupby("controller", sort=False):
        g = g.set_index("seed")
        row = {"controller": c, "against": baseline, "seeds": len(g)}
        for m in PAIRED:
            diff = (g[m] - base[m]).dropna()  # aligned by seed: a seed missing drops out
            row[f"{m} difference"] = ci95_text(diff)
            row[f"{m} lower on"] = f"{int((diff < 0).sum())} of {len(diff)}"
        rows.append(row)
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scenario", default="50av")
    src.add_argument("--config", type=Path)
    p.add_argument("--policy", type=Path)
    p.add_argument("--cyclic-best", type=Path, help="best.json of avsignal search-cyclic")
    p.add_argument("--controllers", nargs="+",
                   default=["policy", "cyclic", "fixed", "maxpressure", "actuated"],
                   help="'policy': the --policy file's own controller")
    p.add_argument("--baseline", default="fixed", help="the controller the others are "
                   "paired against")
    p.add_argument("--seeds", nargs="+", type=int, default=[1001, 1002, 1003, 1004, 1005])
    p.add_argument("--duration", type=float, default=3600.0)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        sc = load_toml(args.config) if args.config else scenario(args.scenario)
        cyclic = load_best(args.cyclic_best, sc) if args.cyclic_best else None
        kind, policy = load_any_policy(args.policy) if args.policy else (None, None)
        named = [kind if c == "policy" else c for c in args.controllers]
        controllers = [c for c in dict.fromkeys(named) if c is not None
                       and (c not in POLICY_CONTROLLERS or c == kind)
                       and (c != "cyclic" or cyclic)]
        if args.baseline not in controllers:
            raise ConfigError(f"--baseline={args.baseline!r}: must be one of the controllers "
                              f"evaluated ({', '.join(controllers)})")
        if policy is not None:
            trained = set(policy.training.get("episode_seeds", []))
            if trained & set(args.seeds):
                raise ConfigError(f"--seeds={args.seeds}: must not include the seeds the "
                                  f"policy was trained on ({sorted(trained & set(args.seeds))})")
        rows = []
        for c in controllers:
            run_sc = cyclic if c == "cyclic" else sc
            for seed in args.seeds:
                out = args.out / c / f"seed{seed}"
                policy = args.policy if c == kind else None
                if not run_is_complete(out, run_sc, c, seed, args.duration, policy):
                    simulate(run_sc, c, seed, args.duration, out, overwrite=True,
                             policy=policy)
                s = current(json.loads((out / "summary.json").read_text()))
                rows.append({"controller": c, "seed": seed,
                             **{k: f(s) for k, f in METRICS.items()}})
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    df = pd.DataFrame(rows)
    pairs = paired(df, args.baseline)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / "evaluation.csv", df.to_csv(index=False))
    atomic_write(args.out / "paired.csv", pairs.to_csv(index=False))
    table = df.groupby("controller", sort=False)[list(METRICS)].agg(ci95_text)
    print(f"{sc.name}, seeds {args.seeds}, {args.duration:.0f} s each (mean +- 95 % CI)")
    print(table.to_string())
    print(f"\npaired by seed against {args.baseline} (negative: lower)")
    print(pairs.to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
