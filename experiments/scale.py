"""How a sweep's wall time falls with the number of Ray workers (issue 13's "Scale").

    python -m experiments.scale [--sweep experiments/sweeps/v2i.toml] [--jobs 1 2]
        [--duration 600] [--blocks 240] [--eval-seeds 1001 1002 1003] [--out DIR]

Runs one sweep file, shrunk (each evaluation ``--duration`` seconds, each training
``--blocks`` blocks, the given evaluation seeds), from scratch once per ``--jobs`` value on
a local Ray instance, and writes ``scale.csv`` (a row per worker count: wall time, tasks,
the tasks' summed and longest times, speed-up against the first count) and ``SCALE.md``
with a projection for a cluster: an estimate, per stage (the trainings, then the runs)
max(sum / W, longest task), plus what the measured run spent beyond its own estimate (Ray's
start, the table, idle cores); beside it the lower bound no cluster beats, max(all work /
W, the longest training + the longest run on its policy). The task times are those
measured here (on a busy machine, inflated by the load; SCALE.md gives it).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

import pandas as pd

from avsignal.config import ConfigError, read_toml
from avsignal.files import atomic_write
from avsignal.runs.sweep import run_sweep, sweep_from_dict

PROJECT = (4, 8, 16, 32, 64)  # Ray workers of the projection


def shrunk(path: Path, duration: float, blocks: int, eval_seeds: list[int]):
    """The sweep of ``path`` with shorter runs and trainings and the given seeds."""
    data = read_toml(path, "sweep")
    data["duration"] = duration
    data["eval_seeds"] = eval_seeds
    base = data.setdefault("scenario", {"base": "50av"})
    if isinstance(base, str):
        base = data["scenario"] = {"base": base}
    training = base.setdefault("training", {})
    training.update(blocks=blocks, checkpoint_every=min(blocks, 240))
    if blocks < 240:
        training["episode_blocks"] = blocks
    return sweep_from_dict(data, path.stem)


def measure(sweep, jobs: int, out: Path) -> dict:
    """One run of ``sweep`` from scratch on ``jobs`` workers."""
    if out.exists():
        shutil.rmtree(out)
    r = run_sweep(sweep, out, jobs=jobs, progress=False, log=None)
    if r["failures"]:
        raise RuntimeError(f"jobs={jobs}: {len(r['failures'])} tasks failed, the first: "
                           f"{r['failures'][0]}")
    train = [s for k, s in r["task_seconds"] if k.startswith("train ")]
    runs = [s for k, s in r["task_seconds"] if not k.startswith("train ")]
    # a learned controller's run waits for its training: " train<N> seed" in its key
    learned = [s for k, s in r["task_seconds"] if " train" in k and not k.startswith("train ")]
    return {"jobs": jobs, "wall_s": r["wall_seconds"], "tasks": len(r["task_seconds"]),
            "trainings": len(train), "runs": len(runs), "train_sum_s": sum(train),
            "train_max_s": max(train, default=0.0), "run_sum_s": sum(runs),
            "run_max_s": max(runs, default=0.0),
            "learned_run_max_s": max(learned, default=0.0), "load": os.getloadavg()[0]}


def projection(row: dict, workers: int) -> float:
    """[s] the estimated wall time on ``workers``: per stage max(sum / W, longest), plus
    what the measured run spent beyond its own estimate (Ray's start, the table)."""
    def stages(w: int) -> float:
        return (max(row["train_sum_s"] / w, row["train_max_s"])
                + max(row["run_sum_s"] / w, row["run_max_s"]))

    return stages(workers) + max(row["wall_s"] - stages(row["jobs"]), 0.0)


def lower_bound(row: dict, workers: int) -> float:
    """[s] no run on ``workers`` is faster: all the work spread evenly, or the longest
    training followed by the longest run that needs a policy."""
    return max((row["train_sum_s"] + row["run_sum_s"]) / workers,
               row["train_max_s"] + row["learned_run_max_s"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sweep", type=Path, default=Path("experiments/sweeps/v2i.toml"))
    p.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    p.add_argument("--duration", type=float, default=600.0, help="[s] each evaluation run")
    p.add_argument("--blocks", type=int, default=240, help="[blocks] each training")
    p.add_argument("--eval-seeds", type=int, nargs="+", default=[1001, 1002, 1003])
    p.add_argument("--out", type=Path, default=Path("results/sweeps-scale"))
    args = p.parse_args(argv)
    try:
        sweep = shrunk(args.sweep, args.duration, args.blocks, args.eval_seeds)
        if any(j < 1 for j in args.jobs):
            raise ConfigError(f"--jobs={args.jobs}: must be counts of workers >= 1")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = [measure(sweep, j, args.out / "work" / f"jobs{j}") for j in args.jobs]
    shutil.rmtree(args.out / "work", ignore_errors=True)
    frame = pd.DataFrame(rows)
    frame["speedup"] = frame["wall_s"].iloc[0] / frame["wall_s"]
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / "scale.csv", frame.to_csv(index=False, float_format="%.3f"))
    last = rows[-1]
    loads = ", ".join(f"{r['load']:.1f}" for r in rows)
    lines = [
        "# Sweep wall time against Ray workers",
        "",
        f"`python -m experiments.scale --sweep {args.sweep} --jobs "
        f"{' '.join(map(str, args.jobs))} --duration {args.duration:g} --blocks {args.blocks} "
        f"--eval-seeds {' '.join(map(str, args.eval_seeds))}`: sweep `{sweep.name}`, "
        f"{len(sweep.cells)} cells, {last['trainings']} trainings of {args.blocks} blocks and "
        f"{last['runs']} runs of {args.duration:g} s, from scratch on a local Ray instance "
        f"of this machine ({os.cpu_count()} cores; load average "
        f"{loads} at the starts).",
        "",
        "| workers | wall [s] | speed-up | trainings: sum / longest [s] | runs: sum / longest "
        "[s] |",
        "|---|---|---|---|---|",
    ]
    for r, s in zip(rows, frame["speedup"]):
        lines.append(f"| {r['jobs']} | {r['wall_s']:.1f} | {s:.2f}x | {r['train_sum_s']:.1f} / "
                     f"{r['train_max_s']:.1f} | {r['run_sum_s']:.1f} / {r['run_max_s']:.1f} |")
    lines += ["", f"Projected from the {last['jobs']}-worker run: an estimate (per stage "
              "max(sum / W, longest task), plus its measured overhead) and the lower bound "
              "(max(all work / W, longest training + longest run on its policy)):", "",
              "| workers | estimate [s] | lower bound [s] |", "|---|---|---|"]
    lines += [f"| {w} | {projection(last, w):.1f} | {lower_bound(last, w):.1f} |"
              for w in PROJECT]
    atomic_write(args.out / "SCALE.md", "\n".join(lines) + "\n")
    print(f"wrote {args.out / 'SCALE.md'} and scale.csv: " + ", ".join(
        f"{r['jobs']} workers {r['wall_s']:.1f} s" for r in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
