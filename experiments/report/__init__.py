"""REPORT.md and its figures from the run directories the paper pipeline wrote.

Every number in the report is read from a run directory (summary.json, vehicles.csv,
blocks.csv, training.csv); nothing here runs SUMO. Units: waiting time and delay [s],
queue [veh] (sum of the four CZ counts), throughput [veh/h], u2_integral [m^2/s^3],
fuel and CO2 [g per vehicle].

The package: ``load`` (the run directories -> tables), ``stats`` (tests, curves, criteria),
``figures`` (matplotlib), ``tables`` (numbers, cells and tables in Markdown), ``text`` (the
Markdown, one function per section), ``avs`` (the section "AVs in real queues"); this module
puts them together (:func:`write_report`) and re-exports what the scripts use.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from avsignal.files import atomic_write
from experiments.report.figures import _plt, controller_figure, learning_figures
from experiments.report.load import METRICS, ReportError, _num, load_runs, vehicles
from experiments.report.stats import (
    ALPHA,
    PAPER_TABLE_I,
    U2,
    _all,
    beats_fixed_criterion,
    curve,
    paired,
    table_i_stats,
    u2_less,
    versus,
    waiting_test,
)
from experiments.report.tables import _cell, _fmt, _md_table
from experiments.report.text import (
    BOTH,
    MAIN_COLS,
    WORLDS,
    Context,
    claims,
    deviations,
    markdown,
    proto_line,
    table_i,
)

__all__ = [
    "ALPHA", "BOTH", "MAIN_COLS", "METRICS", "PAPER_TABLE_I", "U2", "WORLDS",
    "Context", "ReportError", "_all", "_cell", "_fmt", "_md_table", "_num", "_plt",
    "beats_fixed_criterion", "claims", "controller_figure", "curve", "deviations",
    "learning_figures", "load_runs", "markdown", "paired", "proto_line", "table_i",
    "table_i_stats", "u2_less", "vehicles", "versus", "waiting_test", "write_report",
]


def write_report(out: Path, proto, studies, scenarios, pipeline: dict | None,
                 av_cells=()) -> None:
    """REPORT.md, results.csv, claims.json and the figures under ``out``; ``pipeline``: what
    the pipeline just did (jobs run and reused, wall seconds), None for --report-only;
    ``av_cells``: the "AVs in real queues" grid (experiments/report/avs.py), if any."""
    out = Path(out)
    runs = load_runs(out, proto, studies)
    atomic_write(out / "results.csv", runs.drop(columns=["dir"]).to_csv(
        index=False, float_format="%.6g"))
    trained = [s.name for s in studies if s.train]
    logs = {n: pd.read_csv(out / "runs" / "train" / n / "training.csv") for n in trained}
    tsum = {n: json.loads((out / "runs" / "train" / n / "summary.json").read_text())
            for n in trained}
    block_s = scenarios["50av"].timing.block
    learning_figures({n: logs[n] for n in ("50av", "hdv")}, out, block_s=block_s)
    figs_paper = learning_figures({n: logs[n] for n in ("paper-50av", "paper-hdv")}, out,
                                  "_paper", block_s=block_s)
    figs_tau = learning_figures({n: logs[n] for n in ("50av-tau1.5", "hdv-tau1.5")}, out,
                                "_tau1.5", block_s=block_s)
    controller_figure(runs[runs["study"].isin(BOTH)], BOTH, out)
    claim_sets, claim_stats, tables_i = {}, {}, {}
    for label, base in WORLDS:
        claim_sets[label], claim_stats[label] = claims(runs, logs, base, label)
        tables_i[label] = table_i(runs, base)
    md = markdown(Context(out, proto, runs, scenarios, pipeline, tsum, claim_sets, claim_stats,
                          tables_i, figs_paper, figs_tau, av_cells))
    atomic_write(out / "REPORT.md", md)
    atomic_write(out / "claims.json", json.dumps(
        {label: claim_stats[label] for label, _ in WORLDS}, indent=2,
        default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))
