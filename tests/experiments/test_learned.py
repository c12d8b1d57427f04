"""experiments/learned.py on tiny budgets: every task runs on the executor, the tables and
the report come out, and a second invocation reuses every run (real SUMO, local Ray).
Run as the script users run (its tasks are then pickled by value for Ray's workers)."""

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")
SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "learned.py"


def learned(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True,
                          text=True, timeout=600)


def test_the_quick_pipeline_writes_its_tables_and_reuses_its_runs(tmp_path):
    args = ["--quick", "--out", str(tmp_path), "--scenarios", "paper-50av", "--ablate",
            "paper-50av", "--jobs", "2"]
    first = learned(*args)
    assert first.returncode == 0, first.stdout[-2000:] + first.stderr[-2000:]
    runs = pd.read_csv(tmp_path / "evaluation.csv")
    at2 = runs[runs["d_a"] == 2]
    assert sorted(at2["controller"].unique()) == sorted(
        ["dqn", "cyclic", "maxpressure", "fixed", "actuated"])
    assert sorted(runs[runs["controller"] == "dqn"]["d_a"].unique()) == [0, 1, 2]
    assert runs["waiting [s]"].notna().all() and len(at2) == 5 * 2
    pairs = pd.read_csv(tmp_path / "paired.csv")
    assert set(pairs[pairs["d_a"] == 2]["against"]) == {"cyclic", "maxpressure", "fixed",
                                                          "actuated"}
    report = (tmp_path / "REPORT.md").read_text()
    for section in ("## Every controller", "## The issue's test (d_a = 2)",
                    "## The cyclic best", "## Training budgets"):
        assert section in report
    stamp = {p: p.stat().st_mtime_ns for p in tmp_path.glob("runs/**/summary.json")}
    assert learned(*args).returncode == 0  # everything complete: nothing is run again
    assert {p: p.stat().st_mtime_ns for p in stamp} == stamp


def test_an_unknown_scenario_is_one_line(tmp_path):
    done = learned("--out", str(tmp_path), "--scenarios", "nowhere")
    err = done.stderr.strip()
    assert done.returncode == 2
    assert err.startswith("error: --scenarios='nowhere': must be one of") and "\n" not in err
