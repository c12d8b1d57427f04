"""Does a learned delayed controller earn its place? (issue 12's decision)

    python experiments/learned.py --out results/learned [--agent dqn] [--jobs 2]

For each scenario (demand that moves, in both worlds; asymmetric demand; the paper's
scenario in the paper's world) it finds the best cyclic fixed-time pattern on training
seeds 1-3 (``avsignal search-cyclic``), trains the deep agent (``--agent``, reward
``count``, the extended observation) on training seed 1 at d_a = 2 (and, for ``--ablate``,
at d_a = 0 and 1: the price of announcing ahead), and evaluates every controller on the
held-out seeds 1001-1005 for an hour each: the learned one, the cyclic best, delayed
max-pressure, fixed alternation and SUMO's actuated lights (no delay: the reactive
reference). Every task is one process on the Ray executor (``--address`` for a cluster);
complete runs and trainings are reused.

Writes ``evaluation.csv`` (a row per scenario, d_a, controller and seed), ``paired.csv``
(the learned controller against each baseline seed by seed: the difference's mean +- 95 %
CI and the seeds it is lower on, for the all-vehicle waiting time and the total delay)
and ``REPORT.md``, atomically.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from avsignal.config import ConfigError, Scenario, scenario, scenario_from_dict
from avsignal.files import atomic_write
from avsignal.measures.metrics import ci95_text
from avsignal.measures.trip_measures import current
from avsignal.runs.cyclic_search import EVALUATION_SEEDS, label, load_best, search
from avsignal.runs.executor import Task, outcome_line, run_tasks, summary_line
from avsignal.runs.rundir import run_is_complete, simulate

if not __package__:  # run as a file: the repository root on sys.path, for `experiments`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from experiments.report import _md_table  # noqa: E402

SCENARIOS = ("asym", "tidal", "paper-tidal", "peak", "paper-peak", "paper-50av")
SEARCH_SEEDS = (1, 2, 3)
ABLATION = (0, 1, 2)  # [blocks] d_a: the price of announcing ahead
TRAIN_SEED = 1
BASELINES = ("cyclic", "maxpressure", "fixed", "actuated")
# what the learned agent is trained with (beside --agent and --blocks)
AGENT = {"reward": {"kind": "count"}, "deep": {"observation": "extended"}}
METRICS = {  # Eq. 2's waiting and its delay from the scheduled arrival (summary.json)
    "waiting [s]": lambda s: s["eq2_waiting_s"]["all"],
    "total delay [s]": lambda s: s["eq2_delay_s"],
    "throughput [veh/h]": lambda s: s["throughput_per_hour"],
}
PAIRED = ("waiting [s]", "total delay [s]")
BLOCK = scenario("50av").timing.block  # [s] T_RL of every scenario here
DEFAULT_BLOCKS = 9600  # [blocks] the default training budget: 40 simulated hours


@dataclass(frozen=True)
class Plan:
    """One invocation's choices."""

    out: Path
    agent: str = "dqn"
    blocks: int = DEFAULT_BLOCKS  # [blocks] training budget
    scenarios: tuple[str, ...] = SCENARIOS
    # the scenarios whose agent is also trained at the other d_a of ABLATION
    ablate: tuple[str, ...] = ("asym",)
    seeds: tuple[int, ...] = EVALUATION_SEEDS
    duration: float = 3600.0  # [s] each evaluation run
    search_duration: float = 3600.0  # [s] each run of the cyclic search
    max_length: int = 4  # [blocks] the longest cyclic pattern searched
    episode_blocks: int = 240  # [blocks] training episodes (1 h)

    def delays_for(self, name: str) -> tuple[int, ...]:
        """d_a = 2 (the paper's) first, then the ablation's others for ``ablate``."""
        extra = tuple(d for d in ABLATION if d != 2) if name in self.ablate else ()
        return (2, *extra)

    def trained(self, name: str, d_a: int) -> Scenario:
        sc = scenario(name)
        data = json.loads(json.dumps(AGENT))
        data["training"] = {"agent": self.agent, "blocks": self.blocks,
                            "episode_blocks": self.episode_blocks,
                            "checkpoint_every": self.episode_blocks}
        data["timing"] = {"delay_blocks": d_a}
        data["name"] = self.label(name, d_a)
        if self.episode_blocks < 240:  # quick runs: PPO's rollout within an episode
            data["deep"] = {**data["deep"], "ppo_n_steps": self.episode_blocks,
                            "batch_size": self.episode_blocks}
        return scenario_from_dict(data, base=sc)

    def at_delay(self, name: str, d_a: int) -> Scenario:
        sc = scenario(name)
        return replace(sc, timing=replace(sc.timing, delay_blocks=d_a))

    def label(self, name: str, d_a: int) -> str:
        """The training's name: ``asym-dqn-da2``, with the budget when not the default
        (``asym-dqn-da2-80h``), so that trainings of two budgets can sit side by side."""
        hours = "" if self.blocks == DEFAULT_BLOCKS else f"-{self.blocks * BLOCK / 3600:g}h"
        return f"{name}-{self.agent}-da{d_a}{hours}"

    def search_dir(self, name: str) -> Path:
        return self.out / "runs" / "search" / name

    def train_dir(self, name: str, d_a: int) -> Path:
        return self.out / "runs" / "train" / self.label(name, d_a)

    def eval_dir(self, name: str, d_a: int, controller: str, seed: int) -> Path:
        return self.out / "runs" / "eval" / f"{name}-da{d_a}" / controller / f"seed{seed}"


# --- the tasks (module-level: Ray pickles them by reference) -----------------------------
def search_task(plan: Plan, name: str) -> str:
    best = search(scenario(name), list(SEARCH_SEEDS), plan.search_duration,
                  plan.search_dir(name), max_length=plan.max_length, overwrite=True,
                  progress=False)
    return label(best["pattern"])


def train_task(plan: Plan, name: str, d_a: int) -> dict:
    """Train unless a complete training is there; resume a killed one from its last
    checkpoint (checkpoints of another configuration or seed: trained again)."""
    from avsignal.learning.deep_training import train_deep
    from avsignal.runs.sweep import training_is_complete

    sc, out = plan.trained(name, d_a), plan.train_dir(name, d_a)
    if not training_is_complete(out, sc, TRAIN_SEED):
        try:
            train_deep(sc, TRAIN_SEED, out, resume=True, progress=False)
        except ConfigError:  # nothing (or nothing of this configuration) to resume
            train_deep(sc, TRAIN_SEED, out, overwrite=True, progress=False)
    s = json.loads((out / "summary.json").read_text())
    return {"wall_seconds": s["wall_seconds_this_session"],
            "simulated_hours": s["training"]["simulated_hours"]}


def eval_task(plan: Plan, name: str, d_a: int, controller: str, seed: int) -> dict:
    sc, policy = plan.at_delay(name, d_a), None
    if controller == "cyclic":
        sc = load_best(plan.search_dir(name) / "best.json", sc)
    elif controller == plan.agent:
        policy = plan.train_dir(name, d_a) / "policy.json"
    out = plan.eval_dir(name, d_a, controller, seed)
    if not run_is_complete(out, sc, controller, seed, plan.duration, policy):
        simulate(sc, controller, seed, plan.duration, out, overwrite=True, policy=policy)
    s = current(json.loads((out / "summary.json").read_text()))
    return {k: f(s) for k, f in METRICS.items()}


def tasks(plan: Plan) -> list[Task]:
    """The d_a = 2 trainings, the searches, their evaluations, then the ablation's (in
    this order: the tasks start in list order as their dependencies finish)."""
    out = []
    for first in (True, False):
        for name in plan.scenarios:
            for d_a in plan.delays_for(name):
                if (d_a == 2) == first:
                    out.append(Task(f"train {name} d_a={d_a}", train_task, (plan, name, d_a)))
        if first:  # the long trainings first, the searches beside them
            out += [Task(f"search {name}", search_task, (plan, name))
                    for name in plan.scenarios]
        for name in plan.scenarios:
            for d_a in plan.delays_for(name):
                if (d_a == 2) != first:
                    continue
                for c in (plan.agent, *BASELINES):
                    if c in ("actuated", "cyclic") and d_a != 2:
                        continue  # SUMO's program has no delay; a cyclic plan is known ahead
                    after = (f"search {name}",) if c == "cyclic" else (
                        (f"train {name} d_a={d_a}",) if c == plan.agent else ())
                    for seed in plan.seeds:
                        out.append(Task(f"eval {name} d_a={d_a} {c} {seed}", eval_task,
                                        (plan, name, d_a, c, seed), after=after))
    return out


# --- the tables --------------------------------------------------------------------------
# the baselines whose runs do not depend on d_a (SUMO's program; a plan known ahead)
ANY_DELAY = ("actuated", "cyclic")


def paired(df: pd.DataFrame, learned: str) -> pd.DataFrame:
    """Per scenario and d_a: the learned controller against each baseline, seed by seed
    (aligned by seed; the cyclic best and actuated as they ran, at d_a = 2)."""
    rows = []
    for (name, d_a), g in df[df["controller"] == learned].groupby(["scenario", "d_a"]):
        mine = g.set_index("seed")
        for base in BASELINES:
            b = df[(df["scenario"] == name) & (df["controller"] == base)]
            if base not in ANY_DELAY:
                b = b[b["d_a"] == d_a]
            if b.empty:
                continue
            b = b.set_index("seed")
            row = {"scenario": name, "d_a": d_a, "against": base}
            for m in PAIRED:
                diff = (mine[m] - b[m]).dropna()
                row["seeds"] = len(diff)
                row[f"{m} difference"] = ci95_text(diff)
                row[f"{m} mean difference"] = float(diff.mean()) if len(diff) else math.nan
                row[f"{m} lower on"] = int((diff < 0).sum())
            rows.append(row)
    return pd.DataFrame(rows)


def decision(pairs: pd.DataFrame, n_seeds: int) -> pd.DataFrame:
    """The issue's test at d_a = 2: beats the cyclic best and delayed max-pressure on the
    all-vehicle waiting on >= n - 1 of n seeds (4 of 5), without a larger total delay (its
    paired mean difference not above 0). A baseline without runs fails the test."""
    need = max(1, n_seeds - 1)
    rows = []
    for name, g in pairs[pairs["d_a"] == 2].groupby("scenario", sort=False):
        g = g.set_index("against")
        row = {"scenario": name}
        for base in ("cyclic", "maxpressure"):
            if base not in g.index:
                row[f"vs {base}"] = "no runs"
                continue
            r = g.loc[base]
            lower = int(r["waiting [s] lower on"])
            delay = r["total delay [s] mean difference"]
            ok = lower >= need and r["seeds"] >= need and delay <= 0
            row[f"vs {base}"] = (f"{'met' if ok else 'missed'}: waiting lower on {lower} of "
                                 f"{int(r['seeds'])}, delay {delay:+.1f} s")
        row["met"] = all(str(row.get(f"vs {b}", "")).startswith("met")
                         for b in ("cyclic", "maxpressure"))
        rows.append(row)
    return pd.DataFrame(rows)


def _md(df: pd.DataFrame) -> str:
    return _md_table([str(c) for c in df.columns], df.astype(str).values.tolist())


def _shown(out: Path) -> str:
    """``out`` as the report's command names it: relative to the repository when inside it
    (a committed report names no path of one machine), else as given."""
    root = Path(__file__).resolve().parents[1]
    try:
        return str(Path(out).resolve().relative_to(root))
    except ValueError:
        return str(out)


def report(plan: Plan, df: pd.DataFrame, pairs: pd.DataFrame, budgets: list[dict],
           best: dict[str, str], jobs: int, cpus: int) -> str:
    lines = [f"# A learned delayed controller ({plan.agent}): does it earn its place?", "",
             "Made by `python experiments/learned.py --out "
             f"{_shown(plan.out)} --agent {plan.agent}`"
             f"; {len(plan.seeds)} held-out seeds ({', '.join(map(str, plan.seeds))}), "
             f"{plan.duration:.0f} s each; training seed {TRAIN_SEED}, {plan.blocks} blocks "
             f"({plan.blocks * BLOCK / 3600:g} simulated hours), reward `count`, the extended "
             "observation. Mean +- 95 % CI over seeds; waiting over all vehicles, those "
             "still inside included; total delay from the scheduled arrival.", ""]
    table = df.groupby(["scenario", "d_a", "controller"], sort=False)[list(METRICS)].agg(
        ci95_text).reset_index()
    lines += ["## Every controller", "", _md(table), ""]
    lines += ["## The learned controller, paired by seed",
              "(its value minus the baseline's; `lower on`: seeds of "
              f"{len(plan.seeds)} where it is lower)", "",
              _md(pairs.drop(columns=[c for c in pairs if c.endswith("mean difference")])),
              ""]
    dec = decision(pairs, len(plan.seeds))
    lines += ["## The issue's test (d_a = 2)", "", _md(dec), ""]
    lines += ["## The cyclic best (searched on seeds "
              f"{', '.join(map(str, SEARCH_SEEDS))}, patterns up to {plan.max_length} blocks)",
              "", _md(pd.DataFrame([{"scenario": k, "pattern": v} for k, v in best.items()])),
              "", f"## Training budgets ({jobs} tasks at once on {cpus} cores)", "",
              _md(pd.DataFrame(budgets)), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--agent", choices=["dqn", "ppo"], default="dqn")
    p.add_argument("--blocks", type=int, default=DEFAULT_BLOCKS,
                   help="[blocks] training budget")
    p.add_argument("--ablate", nargs="*", default=["asym"],
                   help="scenarios whose agent is also trained at d_a = 0 and 1")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--jobs", type=int, default=None, help="tasks at once (default: cores)")
    p.add_argument("--address", help="a Ray cluster's address (default: a local instance)")
    p.add_argument("--quick", action="store_true", help="tiny budgets (a smoke test)")
    args = p.parse_args(argv)
    try:
        for name in args.scenarios:
            scenario(name, "--scenarios")
        if args.quick:
            plan = Plan(args.out.resolve(), args.agent, 8, tuple(args.scenarios),
                        tuple(args.ablate), (1001, 1002), 60.0, 60.0, 2, 4)
        else:
            plan = Plan(args.out.resolve(), args.agent, args.blocks, tuple(args.scenarios),
                        tuple(args.ablate))
        for name in plan.ablate:
            scenario(name, "--ablate")
        plan.trained(plan.scenarios[0], 2)  # a bad budget: one line, now
        outcomes = run_tasks(tasks(plan), jobs=args.jobs, address=args.address,
                             on_done=lambda o: print(outcome_line(o), flush=True),
                             desc="learned")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(summary_line(outcomes))
    rows, budgets, best = [], [], {}
    for o in outcomes:
        if not o.ok:
            continue
        kind, name, *rest = o.key.split(" ")
        if kind == "search":
            best[name] = o.value
            continue
        d_a, rest = int(rest[0].split("=")[1]), rest[1:]
        if kind == "eval":
            rows.append({"scenario": name, "d_a": d_a, "controller": rest[0],
                         "seed": int(rest[1]), **o.value})
        elif kind == "train":
            budgets.append({"scenario": name, "d_a": d_a, "blocks": plan.blocks,
                            "simulated hours": f"{o.value['simulated_hours']:g}",
                            "wall [min]": f"{o.value['wall_seconds'] / 60:.1f}"})
    if not rows:
        print("error: no evaluation finished", file=sys.stderr)
        return 1
    df = pd.DataFrame(rows)
    pairs = paired(df, plan.agent)
    plan.out.mkdir(parents=True, exist_ok=True)
    atomic_write(plan.out / "evaluation.csv", df.to_csv(index=False))
    atomic_write(plan.out / "paired.csv", pairs.to_csv(index=False))
    cpus = os.cpu_count() or 1
    atomic_write(plan.out / "REPORT.md", report(plan, df, pairs, budgets, best,
                                                args.jobs or cpus, cpus))
    print(f"wrote {plan.out / 'REPORT.md'}")
    return 0 if all(o.ok for o in outcomes) else 1


if __name__ == "__main__":
    raise SystemExit(main())
