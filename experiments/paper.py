"""Regenerate the paper's results: train, evaluate on held-out seeds, write REPORT.md.

    python -m experiments.paper --out results/paper            # make paper
    python -m experiments.paper --quick --out results/paper-quick  # make paper-quick
    python -m experiments.paper --out results/paper --address HEAD:6379  # on a Ray cluster
    python experiments/paper.py --quick --out DIR               # as a file, from any directory

One TOML per result lives in experiments/paper/. The Q-learning agent is trained on each
scenario that has a ``train`` entry below (seed 1, the scenario's own budget); every
controller is then evaluated on seeds training never saw. The "AVs in real queues" grid
(AV share x world x AV behaviour, fixed time only) is generated from three of those TOMLs
with overrides (``av_cells``). Every job is a task of avsignal.runs.executor (Ray: a local
instance on the cores or ``--jobs``, or a cluster by ``--address``). Runs already complete under
``--out`` with the same configuration (and the same policy file) are reused. The report
(REPORT.md, its PNG figures and results.csv) is built from the run directories only.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from avsignal.config import ConfigError, Scenario, load_toml, scenario_from_dict
from avsignal.learning.qlearning import load_policy
from avsignal.learning.training import train
from avsignal.runs.executor import Outcome, Task, run_tasks
from avsignal.runs.rundir import run_is_complete, simulate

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
    # [-] the AV shares of the "AVs in real queues" grid (AV_WORLDS x AV_BEHAVIOURS)
    av_shares: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)


FULL = Protocol()
QUICK = Protocol(train_blocks=24, episode_blocks=12, eval_seeds=(1001, 1002), duration=180.0,
                 av_shares=(0.5,))


@dataclass(frozen=True)
class Study:
    """One scenario: whether a policy is trained on it, and which policy it runs. The
    scenario is experiments/paper/<base or name>.toml with ``overrides`` (tables as in a
    TOML file) merged on top and the study's name."""

    name: str
    train: bool  # a policy is trained on this scenario
    policy_from: str  # the scenario whose policy drives its qlearning runs
    controllers: tuple[str, ...] = CONTROLLERS
    base: str | None = None  # the TOML file's stem; None: ``name``
    overrides: Mapping = field(default_factory=dict, hash=False)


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


# --- the "AVs in real queues" grid: fixed time, AV share x world x AV behaviour -----------
AV_WORLDS = {"tau5": "50av", "tau1.5": "50av-tau1.5", "paper": "paper-50av"}  # -> base TOML
AV_REFERENCE = {"tau5": "hdv", "tau1.5": "hdv-tau1.5", "paper": "paper-hdv"}  # all-HDV study
AV_BEHAVIOURS = {
    "leaders": {"avs": {"planning": "leaders"}},  # the paper: only a leading AV plans
    "all": {"avs": {"planning": "all"}},  # every AV plans against its predicted leader
    "glosa": {"avs": {"mode": "glosa"}},  # SUMO's GLOSA device on the same plan
}


@dataclass(frozen=True)
class AVCell:
    """One cell of the grid and the study whose fixed-time runs hold it."""

    world: str  # a key of AV_WORLDS
    share: float  # [-] demand.av_share
    behaviour: str  # a key of AV_BEHAVIOURS
    study: str
    reference: str  # the all-HDV study of the same world (same seeds, same arrivals)
    own: bool  # the grid's own study; False: an existing study with this configuration


# planning = all: the follow gap per world (the default, 4.5 s, is the calibrated lag of
# SUMO's IDM discharge at tau = 5 s); at tau = 1.5 s the lag is 1.7 s and SUMO's safe speed
# wants ~1.5 s: 2.0 s (measured on 5 seeds: 1.7 s left more plans crowded, 2.0 s no AV
# emergency braking); the paper's drivers queue 1.2 m apart and leave 1.5 s after their
# leader: 2.0 s as well
AV_FOLLOW = {"tau5": {}, "tau1.5": {"follow_time_gap": 2.0}, "paper": {"follow_time_gap": 2.0}}


def _grid_overrides(share: float, behaviour: str, world: str) -> dict:
    over = {"demand": {"av_share": share}, **AV_BEHAVIOURS[behaviour]}
    if behaviour == "all" and AV_FOLLOW[world]:
        over["avs"] = {**over["avs"], **AV_FOLLOW[world]}
    return over


def _grid_name(world: str, share: float, behaviour: str) -> str:
    return f"avs-{world}-share{round(100 * share)}-{behaviour}"


def av_cells(shares: tuple[float, ...]) -> list[AVCell]:
    """Every cell of the grid at these shares. GLOSA only where the config allows it (not
    in the paper's world, whose loop commands every speed). A cell whose scenario is an
    existing fixed-time study's (50av: share 0.5, leaders) reuses that study's runs."""
    fixed = {s.name for s in STUDIES if "fixed" in s.controllers}
    cells = []
    for world, base in AV_WORLDS.items():
        base_sc = load_toml(CONFIGS / f"{base}.toml")
        for share in shares:
            for behaviour in AV_BEHAVIOURS:
                if behaviour == "glosa" and base_sc.driver.paper:
                    continue
                sc = scenario_from_dict(_grid_overrides(share, behaviour, world),
                                        base=base_sc)
                same = sc == base_sc and base in fixed
                cells.append(AVCell(world, share, behaviour,
                                    base if same else _grid_name(world, share, behaviour),
                                    AV_REFERENCE[world], not same))
    return cells


def av_studies(shares: tuple[float, ...]) -> tuple[Study, ...]:
    """The grid's own studies (fixed time only; the cells that reuse a study excluded)."""
    return tuple(Study(c.study, False, AV_WORLDS[c.world], ("fixed",), AV_WORLDS[c.world],
                       _grid_overrides(c.share, c.behaviour, c.world))
                 for c in av_cells(shares) if c.own)


def studies_for(proto: Protocol) -> tuple[Study, ...]:
    """Every study the protocol runs: STUDIES, then the grid at its AV shares."""
    return STUDIES + av_studies(proto.av_shares)


def scenario_for(study: Study, proto: Protocol) -> Scenario:
    sc = load_toml(CONFIGS / f"{study.base or study.name}.toml")
    if study.overrides or study.base:
        sc = scenario_from_dict({**study.overrides, "name": study.name}, base=sc)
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


# --- the jobs (Ray tasks, one process each; each writes only its own directory) -----------
def train_job(study: Study, proto: Protocol, out: Path) -> bool:
    """Train unless a complete training is there; True if it ran. A policy trained on an
    evaluation seed is an error (its evaluations are then not run)."""
    sc = scenario_for(study, proto)
    ran = not training_is_complete(out, sc, proto.train_seed)
    if ran:
        train(sc, proto.train_seed, out, overwrite=True, progress=False)
    policy = out / "policy.json"
    trained_on = set(load_policy(policy).training.get("episode_seeds", []))
    if trained_on & set(proto.eval_seeds):
        raise PipelineError(f"{policy}: trained on evaluation seeds "
                            f"{sorted(trained_on & set(proto.eval_seeds))}")
    return ran


def eval_job(study: Study, proto: Protocol, controller: str, seed: int, out: Path,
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


def run_all(proto: Protocol, out: Path, jobs: int | None, log: Callable[[str], None],
            address: str | None = None, progress: bool = True) -> dict:
    """Every training and evaluation on the executor (avsignal.runs.executor: Ray, one process
    per job, at most ``jobs`` at once; ``address``: a Ray cluster's): trainings first, the
    evaluations of a trained policy once its training is done.

    Returns how many jobs ran and how many were reused. A failed job does not stop the
    others (the evaluations of a failed training are skipped); once all are done, a
    PipelineError names the failures."""
    studies = studies_for(proto)
    trained = {s.name for s in studies if s.train}
    for s in studies:
        if s.policy_from not in trained:
            raise PipelineError(f"study {s.name}: its policy scenario {s.policy_from} is not "
                                "trained")
    if set(proto.eval_seeds) & {proto.train_seed}:
        raise PipelineError(f"evaluation seeds {proto.eval_seeds} include the training seed")
    out = out.resolve()  # the workers' directory need not be ours
    tasks = [Task(f"train {s.name}", train_job, (s, proto, train_dir(out, s.name)))
             for s in studies if s.train]
    tasks += [Task(f"eval {s.name} {c} seed{seed}", eval_job,
                   (s, proto, c, seed, eval_dir(out, s.name, c, seed), None))
              for s in studies for c in s.controllers if c != "qlearning"
              for seed in proto.eval_seeds]
    tasks += [Task(f"eval {s.name} qlearning seed{seed}", eval_job,
                   (s, proto, "qlearning", seed, eval_dir(out, s.name, "qlearning", seed),
                    train_dir(out, s.policy_from) / "policy.json"),
                   after=(f"train {s.policy_from}",))
              for s in studies if "qlearning" in s.controllers for seed in proto.eval_seeds]

    def done(o: Outcome) -> None:
        log(f"{'done' if o.value else 'reused'}: {o.key}" if o.ok else
            f"{'skipped' if o.skipped else 'failed'}: {o.key}: {o.error}")

    outcomes = run_tasks(tasks, jobs=jobs, address=address, progress=progress, on_done=done,
                         desc="paper")
    failed = [o for o in outcomes if not o.ok]
    if failed:
        first = next((o for o in failed if not o.skipped), failed[0])
        raise PipelineError(f"{len(failed)} of {len(outcomes)} jobs failed or were skipped; "
                            f"first: {first.key}: {first.error}")
    ran = sum(bool(o.value) for o in outcomes)
    workers = jobs or (os.cpu_count() if address is None else "all the Ray cluster's")
    return {"ran": ran, "reused": len(outcomes) - ran, "jobs": workers}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="results directory (report + runs)")
    p.add_argument("--quick", action="store_true", help="tiny budgets: checks the pipeline")
    p.add_argument("--jobs", type=int, default=None,
                   help="jobs at once (default: the cores, or a cluster's CPUs)")
    p.add_argument("--address", help="a Ray cluster's address (ray start --head prints it); "
                   "default: a local Ray instance")
    p.add_argument("--report-only", action="store_true",
                   help="rebuild REPORT.md from the runs already under --out")
    args = p.parse_args(argv)
    if args.jobs is not None and args.jobs < 1:
        print(f"error: --jobs={args.jobs}: must be an integer >= 1", file=sys.stderr)
        return 2
    proto = QUICK if args.quick else FULL
    wall0 = time.perf_counter()
    from experiments.report import ReportError, write_report

    try:
        counts = None
        if not args.report_only:
            counts = run_all(proto, args.out, args.jobs, lambda m: print(m, flush=True),
                             address=args.address)
        pipeline = None if counts is None else {
            **counts, "wall_seconds": time.perf_counter() - wall0}
        studies = studies_for(proto)
        write_report(args.out, proto, studies,
                     {s.name: scenario_for(s, proto) for s in studies}, pipeline,
                     av_cells(proto.av_shares))
    except (ConfigError, PipelineError, ReportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out / 'REPORT.md'} ({time.perf_counter() - wall0:.0f} s)")
    return 0


if __name__ == "__main__":
    if not __package__:  # run as a file: the repository root on sys.path, for `experiments`
        sys.path.insert(0, str(HERE.parent))
    raise SystemExit(main())
