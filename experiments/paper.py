"""Regenerate the paper's results: train, evaluate on held-out seeds, write REPORT.md.

    python experiments/paper.py --out results/paper            # make paper
    python experiments/paper.py --quick --out results/paper-quick  # make paper-quick

One TOML per result lives in experiments/paper/. The Q-learning agent is trained on each
scenario that has a ``train`` entry below (seed 1, the scenario's own budget); every
controller is then evaluated on seeds training never saw. Runs already complete under
``--out`` with the same configuration (and the same policy file) are reused. The report
(REPORT.md, its PNG figures and results.csv) is built from the run directories only.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path

from avsignal.config import ConfigError, Scenario, load_toml
from avsignal.controllers.qlearning import load_policy
from avsignal.runs import run_is_complete, simulate
from avsignal.training import train

HERE = Path(__file__).resolve().parent
CONFIGS = HERE / "paper"
CONTROLLERS = ("qlearning", "fixed", "maxpressure", "actuated")


@dataclass(frozen=True)
class Protocol:
    """How much to run: the full report, or the quick end-to-end check of the pipeline."""

    train_seed: int = 1
    train_blocks: int | None = None  # [blocks] None: each scenario's training.blocks
    episode_blocks: int | None = None  # [blocks] None: each scenario's training.episode_blocks
    eval_seeds: tuple[int, ...] = (1001, 1002, 1003, 1004, 1005)
    duration: float = 3600.0  # [s] simulated time of each evaluation run


FULL = Protocol()
QUICK = Protocol(train_blocks=24, episode_blocks=12, eval_seeds=(1001, 1002), duration=180.0)


@dataclass(frozen=True)
class Study:
    """One scenario file: whether a policy is trained on it, and which policy it runs."""

    name: str
    train: bool  # a policy is trained on this scenario
    policy_from: str  # the scenario whose policy drives its qlearning runs
    controllers: tuple[str, ...] = CONTROLLERS


STUDIES = (
    Study("50av", True, "50av"),
    Study("hdv", True, "hdv"),
    Study("50av-glosa", False, "50av", ("qlearning",)),
    Study("50av-tau1.5", True, "50av-tau1.5"),
    Study("hdv-tau1.5", True, "hdv-tau1.5"),
    Study("50av-asym", True, "50av-asym"),
    # the paper's own world (driver.model = "paper"), and its Table I at a coarser step
    Study("paper-50av", True, "paper-50av"),
    Study("paper-hdv", True, "paper-hdv"),
    Study("paper-50av-asym", True, "paper-50av-asym"),
    Study("paper-50av-coarse", False, "paper-50av", ("fixed",)),
    Study("paper-hdv-coarse", False, "paper-hdv", ("fixed",)),
    Study("paper-50av-treiber", False, "paper-50av", ("fixed",)),
    Study("paper-hdv-treiber", False, "paper-hdv", ("fixed",)),
)


def scenario_for(study: str, proto: Protocol) -> Scenario:
    sc = load_toml(CONFIGS / f"{study}.toml")
    t = sc.training
    blocks = proto.train_blocks or t.blocks
    episode = t.episode_blocks if proto.episode_blocks is None else proto.episode_blocks
    return replace(sc, training=replace(t, blocks=blocks, episode_blocks=episode,
                                        checkpoint_every=min(t.checkpoint_every, blocks)))


def training_is_complete(out: Path, sc: Scenario, seed: int) -> bool:
    """``out`` holds a finished training of this configuration and seed."""
    try:
        policy = load_policy(out / "policy.json")
    except Exception:  # any unreadable policy is simply trained again
        return False
    return (policy.scenario == sc and policy.training.get("seed") == seed
            and policy.training.get("blocks") == sc.training.blocks
            and (out / "training.csv").exists() and (out / "summary.json").exists())


# --- the jobs (run in worker processes; each writes only its own directory) ---------------
def train_job(study: str, proto: Protocol, out: Path) -> bool:
    """Train unless a complete training is there; True if it ran."""
    sc = scenario_for(study, proto)
    if training_is_complete(out, sc, proto.train_seed):
        return False
    train(sc, proto.train_seed, out, overwrite=True, progress=False)
    return True


def eval_job(study: str, proto: Protocol, controller: str, seed: int, out: Path,
             policy: Path | None) -> bool:
    """Run unless a complete run is there; True if it ran."""
    sc = scenario_for(study, proto)
    if run_is_complete(out, sc, controller, seed, proto.duration, policy):
        return False
    simulate(sc, controller, seed, proto.duration, out, overwrite=True, policy=policy)
    return True


def train_dir(out: Path, study: str) -> Path:
    return out / "runs" / "train" / study


def eval_dir(out: Path, study: str, controller: str, seed: int) -> Path:
    return out / "runs" / "eval" / study / controller / f"seed{seed}"


class PipelineError(Exception):
    """A study the pipeline cannot run as configured (a one-line message)."""


def run_all(proto: Protocol, out: Path, jobs: int, log: Callable[[str], None]) -> dict:
    """Every training and evaluation, trainings first, on ``jobs`` worker processes.

    Returns how many jobs ran and how many were reused. On the first failure the queued
    jobs are cancelled and the error is raised."""
    trained = {s.name for s in STUDIES if s.train}
    for s in STUDIES:
        if s.policy_from not in trained:
            raise PipelineError(f"study {s.name}: its policy scenario {s.policy_from} is not "
                                "trained")
    if set(proto.eval_seeds) & {proto.train_seed}:
        raise PipelineError(f"evaluation seeds {proto.eval_seeds} include the training seed")
    counts = {"ran": 0, "reused": 0}
    pool = ProcessPoolExecutor(max_workers=jobs)
    try:
        pending: dict[Future, str] = {}
        for s in STUDIES:
            if s.train:
                pending[pool.submit(train_job, s.name, proto, train_dir(out, s.name))] = \
                    f"train {s.name}"
        for s in STUDIES:
            for c in s.controllers:
                if c == "qlearning":
                    continue
                for seed in proto.eval_seeds:
                    f = pool.submit(eval_job, s.name, proto, c, seed,
                                    eval_dir(out, s.name, c, seed), None)
                    pending[f] = f"eval {s.name} {c} seed{seed}"
        while pending:
            done = wait(list(pending), return_when=FIRST_COMPLETED).done.pop()
            what = pending.pop(done)
            ran = done.result()  # a failed job stops the pipeline with its error
            counts["ran" if ran else "reused"] += 1
            log(f"{'done' if ran else 'reused'}: {what}")
            if what.startswith("train "):
                name = what.split()[1]
                policy = train_dir(out, name) / "policy.json"
                trained_on = set(load_policy(policy).training.get("episode_seeds", []))
                if trained_on & set(proto.eval_seeds):
                    raise PipelineError(f"{policy}: trained on evaluation seeds "
                                        f"{sorted(trained_on & set(proto.eval_seeds))}")
                for s in STUDIES:
                    if s.policy_from == name and "qlearning" in s.controllers:
                        for seed in proto.eval_seeds:
                            f = pool.submit(eval_job, s.name, proto, "qlearning", seed,
                                            eval_dir(out, s.name, "qlearning", seed), policy)
                            pending[f] = f"eval {s.name} qlearning seed{seed}"
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)  # the running jobs finish their files
        raise
    pool.shutdown(wait=True)
    return counts


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="results directory (report + runs)")
    p.add_argument("--quick", action="store_true", help="tiny budgets: checks the pipeline")
    p.add_argument("--jobs", type=int, default=2, help="worker processes")
    p.add_argument("--report-only", action="store_true",
                   help="rebuild REPORT.md from the runs already under --out")
    args = p.parse_args(argv)
    if args.jobs < 1:
        print(f"error: --jobs={args.jobs}: must be an integer >= 1", file=sys.stderr)
        return 2
    proto = QUICK if args.quick else FULL
    wall0 = time.perf_counter()
    from report import ReportError, write_report

    try:
        counts = None
        if not args.report_only:
            counts = run_all(proto, args.out, args.jobs, lambda m: print(m, flush=True))
        pipeline = None if counts is None else {
            **counts, "wall_seconds": time.perf_counter() - wall0, "jobs": args.jobs}
        write_report(args.out, proto, STUDIES,
                     {s.name: scenario_for(s.name, proto) for s in STUDIES}, pipeline)
    except (ConfigError, PipelineError, ReportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out / 'REPORT.md'} ({time.perf_counter() - wall0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
