"""What the AVs' planning does on a user's net: planning AVs against the same AVs driving as
SUMO drives them, paired by seed, for each d_a.

    python -m experiments.net_avs --net my.net.xml --routes my.rou.xml --av-type av
        [--controller maxpressure] [--delays 0 1 2] [--seeds 1001 ... 1005]
        [--duration 1800] [--out results/net-avs/NAME] [--runs DIR]

Per d_a and seed two runs of ``avsignal simulate --net`` with the same controller and
traffic: one with the AV vTypes planning (``--av-type``), one without. Writes ``runs.csv``
(a row per run: waiting and total delay over all scheduled vehicles, SUMO's time loss, the
mean fuel per vType, the AVs' plan counts) and ``REPORT.md`` (per d_a, planning minus
not, mean over seeds with its 95 % Student-t CI). The run folders go to a temporary
directory, or are kept in ``--runs DIR``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import pandas as pd

from avsignal.config import EVALUATION_SEEDS, ConfigError, scenario, scenario_from_dict
from avsignal.files import atomic_write
from avsignal.measures.metrics import ci95_text
from avsignal.runs.netrun import setup_of, simulate_net

# the measures of every net (avsignal.measures.trip_measures)
METRICS = {"waiting_all_s": "waiting [s]", "total_delay_s": "total delay [s]",
           "time_loss_s": "time loss [s]"}


def run_pairs(net: Path, routes: Path, av_types: tuple[str, ...], controller: str,
              delays: list[int], seeds: list[int], duration: float,
              out: Path) -> pd.DataFrame:
    """A row per (d_a, seed, planning or not) run; the run folders under ``out``."""
    rows = []
    for d in delays:
        sc = scenario_from_dict({"timing": {"delay_blocks": d}}, base=scenario("50av"))
        planned = setup_of(sc, net, routes, av_types)
        unplanned = dataclasses.replace(planned, av_types=())
        for seed in seeds:
            for plan, setup in ((False, unplanned), (True, planned)):
                tag = f"d{d}-{'plan' if plan else 'sumo'}-{seed}"
                s = simulate_net(setup, controller, seed, duration, out / tag,
                                 overwrite=True)
                fuel = s["mean_fuel_by_vtype"]
                rows.append({"delay_blocks": d, "seed": seed, "avs_plan": plan,
                             **{k: s[k] for k in METRICS},
                             **{f"fuel_{vt}": fuel.get(vt) for vt in sorted(fuel)},
                             "av_planned": s.get("av_planned"), "av_plans": s.get("av_plans"),
                             "av_fell_back": s.get("av_fell_back"),
                             "collisions": s["collisions"]})
    return pd.DataFrame(rows)


def report(df: pd.DataFrame, title: str) -> str:
    """Per d_a, planning minus not (paired by seed), with the unplanned mean beside it."""
    cols = {**METRICS, **{c: f"{c.removeprefix('fuel_')} fuel [g]" for c in df.columns
                          if c.startswith("fuel_")}}
    lines = [f"# {title}", "", "Planning AVs minus the same AVs driving as SUMO drives them, "
             "paired by seed: mean +- 95 % CI (the mean without planning in brackets).", "",
             "| d_a | " + " | ".join(cols.values()) + " |",
             "|---|" + "---|" * len(cols)]
    for d, part in df.groupby("delay_blocks"):
        a = part[~part["avs_plan"]].set_index("seed")
        b = part[part["avs_plan"]].set_index("seed")
        cells = [f"{ci95_text(b[c] - a[c])} ({a[c].mean():.1f})" for c in cols]
        lines.append(f"| {d} | " + " | ".join(cells) + " |")
    n = df["seed"].nunique()
    lines += ["", f"{n} seeds; AVs that fell back to SUMO for good: "
              f"{int(df['av_fell_back'].fillna(0).sum())} of "
              f"{int(df['av_planned'].fillna(0).sum())} that planned; collisions: "
              f"{int(df['collisions'].sum())}.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.net_avs", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--net", type=Path, required=True)
    ap.add_argument("--routes", type=Path, required=True)
    ap.add_argument("--av-type", action="append", dest="av_types", required=True)
    ap.add_argument("--controller", default="maxpressure", choices=("maxpressure",))
    ap.add_argument("--delays", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(EVALUATION_SEEDS))
    ap.add_argument("--duration", type=float, default=1800.0, help="[s] per run")
    ap.add_argument("--out", type=Path, default=None, help="default results/net-avs/NET")
    ap.add_argument("--runs", type=Path, default=None, help="keep the run folders here")
    args = ap.parse_args(argv)
    out = args.out or Path("results") / "net-avs" / args.net.name.removesuffix(".net.xml")
    try:
        with tempfile.TemporaryDirectory(prefix="avsignal-net-avs-") as tmp:
            df = run_pairs(args.net, args.routes, tuple(args.av_types), args.controller,
                           args.delays, args.seeds, args.duration, args.runs or Path(tmp))
    except ConfigError as exc:
        print(f"net_avs: error: {exc}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "runs.csv", df.to_csv(index=False, float_format="%.6g"))
    text = report(df, f"AVs planning on {args.net.name} ({args.controller}, "
                      f"{args.duration:g} s runs)")
    atomic_write(out / "REPORT.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
