"""The best cyclic fixed-time pattern of a scenario, searched on training seeds only.

A cyclic pattern is a list of pairs, one per block, repeated (``fixed.pattern``, run by
``--controller cyclic``). :func:`patterns` enumerates the distinct ones up to a length;
:func:`search` simulates each on the given training seeds (never the evaluation seeds
:data:`EVALUATION_SEEDS`), scores it by the all-vehicle mean waiting time of summary.json
averaged over the seeds (ties: the mean total delay), and writes ``cyclic_search.csv`` (a
row per pattern and seed) and ``best.json``; :func:`load_best` reads the pattern back for
``simulate --controller cyclic --cyclic-best best.json`` on held-out seeds.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd

import avsignal
from avsignal.config import (
    EVALUATION_SEEDS,
    ConfigError,
    Pair,
    Scenario,
    check_seed,
    path_error,
    quoted,
    run_blocks,
    scenario_from_dict,
    short,
)
from avsignal.files import check_out_dir, out_path, read_json
from avsignal.kernel.sumo import sumo_version
from avsignal.measures import metrics
from avsignal.measures.trip_measures import current
from avsignal.runs.rundir import run_is_complete, simulate

DEFAULT_MAX_LENGTH = 4
MAX_SEARCH_LENGTH = 10  # [blocks] 224 patterns of length 2-10; 12 would be 670
MAX_SEEDS = 100
MAX_JOBS = 64
BEST_SCHEMA = "avsignal-cyclic-best"
BEST_VERSION = 1
MAX_BEST_BYTES = 1 << 20  # [bytes] a best.json of 224 patterns is ~40 kB
ALTERNATION = (Pair.P13, Pair.P24)


# --- the patterns ------------------------------------------------------------------------
def canonical(pattern: tuple[Pair, ...]) -> tuple[Pair, ...]:
    """The representative of ``pattern``'s cycle: its smallest rotation (13 before 24) of
    its shortest period ((13, 24, 13, 24) -> (13, 24); (24, 13, 13) -> (13, 13, 24))."""
    p = tuple(Pair(x) for x in pattern)
    n = len(p)
    period = next(k for k in range(1, n + 1) if n % k == 0 and p == p[k:] + p[:k])
    p = p[:period]
    return min(p[i:] + p[:i] for i in range(period))


def patterns(max_length: int = DEFAULT_MAX_LENGTH) -> list[tuple[Pair, ...]]:
    """One pattern per distinct cycle of 2 to ``max_length`` blocks that switches: the
    binary Lyndon words of those lengths, shortest first, then 13 before 24.

    Left out, as no cycle of their own: a rotation of a kept pattern (the same cycle
    started at another block: over a run it differs only in the first cycle), a repetition
    of a shorter one ((13, 24, 13, 24) is alternation block for block), and a pattern that
    never switches (one pair red for ever). Strict alternation (13, 24) is the first;
    lengths 2, 3, 4 give 1, 3 and 6 patterns in all."""
    out = []
    for n in range(2, max_length + 1):
        for p in itertools.product((Pair.P13, Pair.P24), repeat=n):
            if len(set(p)) == 2 and canonical(p) == p:
                out.append(p)
    return out


def label(pattern: tuple[int, ...]) -> str:
    """'13-13-24': a pattern in file names and tables."""
    return "-".join(str(int(x)) for x in pattern)


# --- checks ------------------------------------------------------------------------------
def check_training_seeds(seeds: Any) -> tuple[int, ...]:
    """1 to MAX_SEEDS distinct run seeds, none of them an evaluation seed."""
    if (not isinstance(seeds, (list, tuple)) or not 1 <= len(seeds) <= MAX_SEEDS):
        raise ConfigError(f"--seeds={short(seeds)}: must be 1 to {MAX_SEEDS} seeds")
    for s in seeds:
        check_seed(s, "--seeds")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds={short(list(seeds))}: must be distinct seeds")
    held = sorted(set(seeds) & set(EVALUATION_SEEDS))
    if held:
        raise ConfigError(
            f"--seeds={short(list(seeds))}: must be training seeds, not the evaluation seeds "
            f"{EVALUATION_SEEDS[0]}-{EVALUATION_SEEDS[-1]} ({', '.join(map(str, held))}): "
            "a pattern picked on them would be judged on its own data")
    return tuple(int(s) for s in seeds)


def _check_int(where: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f"{where}={short(value)}: must be an integer in [{lo}, {hi}]")
    return value


def with_pattern(scenario: Scenario, pattern: Any) -> Scenario:
    """``scenario`` with ``fixed.pattern`` = ``pattern`` (validated: a ConfigError)."""
    return replace(scenario, fixed=replace(scenario.fixed, pattern=pattern))


class SearchFailed(RuntimeError):
    """Some runs of a search failed (each reported; no best.json)."""


# --- the search --------------------------------------------------------------------------
def _run_one(scenario: Scenario, seed: int, duration: float, out: Path) -> dict:
    """Simulate one pattern on one seed (unless a complete run is there); its scores."""
    if not run_is_complete(out, scenario, "cyclic", seed, duration):
        simulate(scenario, "cyclic", seed, duration, out, overwrite=True)
    s = current(json.loads((out / "summary.json").read_text()))
    return {"eq2_waiting_s": s["eq2_waiting_s"]["all"],
            "eq2_delay_s": s["eq2_delay_s"], "throughput": s["throughput"],
            "vehicles_never_inserted": s["vehicles_never_inserted"]}


def _key(row: dict) -> tuple[float, float]:
    """Sort key of a pattern's mean scores: waiting, then total delay (NaN last)."""
    def num(x: Any) -> float:
        return math.inf if x is None or math.isnan(x) else x

    return num(row["eq2_waiting_s"]), num(row["eq2_delay_s"])


def search(scenario: Scenario, seeds: Any, duration: float, out: Path,
           max_length: int = DEFAULT_MAX_LENGTH, overwrite: bool = False, jobs: int = 1,
           progress: bool = False, address: str | None = None) -> dict:
    """Simulate every pattern of :func:`patterns` (``max_length``) on each training seed
    into ``out``/runs/<pattern>/seed<N>, write ``out``/cyclic_search.csv and
    ``out``/best.json (atomically, at the end) and return best.json's content.

    Every argument is checked before SUMO starts. ``out`` must be new or empty unless
    ``overwrite``; then complete runs of exactly this configuration already in it are
    reused (a run is deterministic: rerunning it would write the same), the rest run
    again. ``jobs`` > 1 (or a Ray cluster's ``address``) runs the simulations as Ray tasks
    (:mod:`avsignal.runs.executor`, one libsumo per process), at most ``jobs`` at once; a failed
    run raises :class:`SearchFailed` once all have ended, and writes no best.json."""
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario={short(scenario)}: must be a Scenario")
    seeds = check_training_seeds(seeds)
    max_length = _check_int("--max-length", max_length, 2, MAX_SEARCH_LENGTH)
    jobs = _check_int("--jobs", jobs, 1, MAX_JOBS)
    if address is not None:
        from avsignal.runs.executor import check_address

        check_address(address)
    run_blocks(scenario, duration)
    out = out_path(out)
    check_out_dir(out, overwrite)
    candidates = patterns(max_length)
    tasks = [(p, seed, out / "runs" / label(p) / f"seed{seed}")
             for p in candidates for seed in seeds]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise path_error("--out", out, "a writable directory", exc) from None
    bar = None
    if progress and jobs == 1 and address is None:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"{scenario.name}/search-cyclic", unit="run")
    scores: dict[int, dict] = {}
    if jobs == 1 and address is None:  # in this process, one run after another
        try:
            for i, (p, seed, run_dir) in enumerate(tasks):
                if bar is not None:
                    bar.set_postfix_str(f"{label(p)} seed {seed}")
                scores[i] = _run_one(with_pattern(scenario, p), seed, duration, run_dir)
                if bar is not None:
                    bar.update()
        finally:
            if bar is not None:
                bar.close()
    else:  # Ray: a process per run, locally or on a cluster
        from avsignal.runs.executor import Task, run_tasks

        outcomes = run_tasks(
            [Task(f"{label(p)} seed{seed}", _run_one,
                  (with_pattern(scenario, p), seed, duration, run_dir))
             for p, seed, run_dir in tasks],
            jobs=jobs, address=address, progress=progress,
            desc=f"{scenario.name}/search-cyclic")
        failed = [o for o in outcomes if not o.ok]
        if failed:
            raise SearchFailed(f"{len(failed)} of {len(tasks)} runs failed (best.json not "
                               f"written); the first: {failed[0].key}: {failed[0].error}")
        scores = {i: o.value for i, o in enumerate(outcomes)}

    rows = []
    for i, (p, seed, run_dir) in enumerate(tasks):
        rows.append({"pattern": label(p), "length": len(p),
                     "share_13": sum(x is Pair.P13 for x in p) / len(p),
                     "switches_per_cycle": sum(p[j] != p[j - 1] for j in range(len(p))),
                     "seed": seed, **scores[i],
                     "run": os.path.relpath(run_dir, out)})
    table = pd.DataFrame(rows)
    means = (table.groupby("pattern", sort=False)[["eq2_waiting_s", "eq2_delay_s"]]
             .mean(skipna=False))  # a seed without a score leaves its pattern without one
    ranking: list[dict[str, Any]] = [{"pattern": [int(x) for x in p],
                "eq2_waiting_s": float(means.loc[label(p), "eq2_waiting_s"]),
                "eq2_delay_s": float(means.loc[label(p), "eq2_delay_s"])}
               for p in candidates]
    ranking.sort(key=_key)  # stable: on a full tie the shorter, earlier pattern wins
    best = ranking[0]
    alternation = next(r for r in ranking if tuple(r["pattern"]) == ALTERNATION)
    result = {
        "schema": BEST_SCHEMA,
        "schema_version": BEST_VERSION,
        "pattern": best["pattern"],
        # averaged over the seeds: Eq. 2's mean waiting time of the inserted vehicles
        # (summary.json's eq2_waiting_s.all), then its delay from the scheduled arrival
        # (eq2_delay_s)
        "score": {"eq2_waiting_s": best["eq2_waiting_s"],
                  "eq2_delay_s": best["eq2_delay_s"]},
        "seeds": list(seeds),
        "duration": float(duration),
        "max_length": max_length,
        "scenario": with_pattern(scenario, best["pattern"]).to_dict(),
        "alternation": alternation,
        "ranking": ranking,
        "versions": {"avsignal": avsignal.__version__, "sumo": sumo_version()},
    }
    metrics.write_csv(out / "cyclic_search.csv", table)
    metrics.write_json(out / "best.json", result)
    return result


# --- reading the result back -------------------------------------------------------------
def load_best(path: Path, scenario: Scenario) -> Scenario:
    """``scenario`` with the pattern of the best.json at ``path``; a ConfigError unless
    that file is a search's result for this very scenario (its pattern aside)."""
    where = f"--cyclic-best={quoted(path)}"
    data = read_json(Path(path), "--cyclic-best", MAX_BEST_BYTES,
                     "a best.json written by avsignal search-cyclic")
    if (not isinstance(data, dict) or data.get("schema") != BEST_SCHEMA
            or data.get("schema_version") != BEST_VERSION):
        got = data.get("schema_version") if isinstance(data, dict) else None
        raise ConfigError(f"{where}: must be a best.json of avsignal search-cyclic, schema "
                          f"{BEST_SCHEMA!r} version {BEST_VERSION} (schema_version={short(got)})")
    try:
        pattern = with_pattern(scenario, data.get("pattern")).fixed.pattern
        searched = scenario_from_dict(data.get("scenario"), base=Scenario())
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if searched.fixed.pattern != pattern:
        raise ConfigError(f"{where}: pattern={list(pattern)} must be its scenario's "
                          f"fixed.pattern ({list(searched.fixed.pattern)})")
    if with_pattern(searched, scenario.fixed.pattern) != scenario:
        what = (f"scenario {searched.name!r}, not {scenario.name!r}"
                if searched.name != scenario.name
                else f"another configuration of scenario {searched.name!r}")
        raise ConfigError(f"{where}: was searched on {what} (evaluate it on the scenario it "
                          "was searched on, or set fixed.pattern in a --config TOML)")
    return with_pattern(scenario, pattern)
