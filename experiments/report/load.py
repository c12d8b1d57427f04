"""Reading the run directories the paper pipeline wrote: one row per evaluation run (the
METRICS columns of its summary.json, the shares read from its blocks.csv) and the pooled
vehicles of a (study, controller)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from avsignal.measures.metrics import VEHICLE_LEGACY
from avsignal.measures.trip_measures import current


def _vt(s: dict, vt: str, key: str) -> float | None:
    return (s["vtypes"][vt].get(key) or {}).get("mean")


def _plaus(s: dict, key: str, agg) -> float | None:
    vals = [d[key] for d in (s.get("plausibility") or {}).values() if d.get(key) is not None]
    return agg(vals) if vals else None


METRICS = {  # report column -> (function of summary.json, decimals)
    # Eq. 2's waiting of the inserted vehicles and its delay from the scheduled arrival
    "waiting [s]": (lambda s: s["eq2_waiting_s"]["all"], 1),
    "delay [s]": (lambda s: s["eq2_delay_s"], 1),
    # arrivals that left the box within the run, over those scheduled (the last ~35 s of
    # arrivals cannot leave it at free flow: a perfect junction shows ~98 %)
    "served [%]": (lambda s: 100.0 * s["throughput"] / s["vehicles_scheduled"]
                   if s["vehicles_scheduled"] else None, 1),
    "queue [veh]": (lambda s: s["mean_queue"]["all"], 1),
    "throughput [veh/h]": (lambda s: s["throughput_per_hour"], 0),
    "blocked arrivals": (lambda s: s["blocked_arrivals"], 0),
    "AV u2": (lambda s: _vt(s, "av", "u2_integral"), 2),
    "HDV u2": (lambda s: _vt(s, "hdv", "u2_integral"), 2),
    # over the control zone (insertion to the stop line: the domain of P1 / P2)
    "AV u2 CZ": (lambda s: _vt(s, "av", "u2_cz"), 2),
    "HDV u2 CZ": (lambda s: _vt(s, "hdv", "u2_cz"), 2),
    "peak decel [m/s²]": (lambda s: _plaus(s, "peak_decel", max), 1),
    "steps beyond emergencyDecel": (lambda s: _plaus(s, "steps_beyond_emergency_decel", sum),
                                    0),
    "min gap [m]": (lambda s: _plaus(s, "min_gap", min), 2),
    "collisions": (lambda s: s["safety"]["collisions"], 0),
    "entered on red": (lambda s: sum(s["safety"]["entered_on_red"].values()), 0),
    "box yield steps": (lambda s: s["safety"].get("box_yield_steps", 0), 0),
    "AV fuel [g]": (lambda s: (s["vtypes"]["av"]["fuel_g"] or {}).get("mean"), 1),
    "HDV fuel [g]": (lambda s: (s["vtypes"]["hdv"]["fuel_g"] or {}).get("mean"), 1),
    "AV CO2 [g]": (lambda s: (s["vtypes"]["av"]["co2_g"] or {}).get("mean"), 0),
    "HDV CO2 [g]": (lambda s: (s["vtypes"]["hdv"]["co2_g"] or {}).get("mean"), 0),
    "AVs planned": (lambda s: (s["planner"] or {}).get("avs_planned"), 0),
    "AVs kept plan [%]": (lambda s: None if not (s["planner"] or {}).get("avs_planned") else
                          100.0 * (1 - s["planner"]["avs_fell_back"]
                                   / s["planner"]["avs_planned"]), 1),
    "plans expired": (lambda s: (s["planner"] or {}).get("plans_expired"), 0),
}


def _num(x: float | None) -> float:
    return math.nan if x is None else float(x)


class ReportError(Exception):
    """The runs the report needs are not there (a one-line message)."""


# --- reading the runs ---------------------------------------------------------------------
def load_runs(out: Path, proto, studies) -> pd.DataFrame:
    """One row per evaluation run: study, controller, seed and every METRICS column."""
    rows = []
    for s in studies:
        for c in s.controllers:
            for seed in proto.eval_seeds:
                d = out / "runs" / "eval" / s.name / c / f"seed{seed}"
                if not (d / "summary.json").exists():
                    raise ReportError(f"{d}: no finished run (run the pipeline without "
                                      "--report-only first)")
                summ = current(json.loads((d / "summary.json").read_text()))
                row = {"study": s.name, "controller": c, "seed": seed, "dir": str(d),
                       "wall [s]": summ["wall_seconds"],
                       "n_max share": _n_max_share(d, summ),
                       "switch share": _switch_share(d)}
                row.update({k: _num(f(summ)) for k, (f, _) in METRICS.items()})
                rows.append(row)
    return pd.DataFrame(rows)


def _n_max_share(d: Path, summ: dict) -> float:
    """Share of blocks that started with N_max vehicles inside (the cap binding)."""
    blocks = pd.read_csv(d / "blocks.csv")
    n_max = json.loads((d / "config.json").read_text())["scenario"]["demand"]["n_max"]
    return float((blocks["in_system"] >= n_max).mean())


def _switch_share(d: Path) -> float:
    """Share of blocks that opened with amber (the pair changed): 1 for alternation."""
    return float(pd.read_csv(d / "blocks.csv")["amber"].mean())


def vehicles(runs: pd.DataFrame, study: str, controller: str) -> pd.DataFrame:
    """The vehicles of every seed of one (study, controller), pooled, with their seed (the
    columns of a run written before today's names renamed to them)."""
    parts = []
    for _, r in runs[(runs["study"] == study) & (runs["controller"] == controller)].iterrows():
        v = pd.read_csv(Path(r["dir"]) / "vehicles.csv").rename(columns=VEHICLE_LEGACY)
        v["seed"] = r["seed"]
        parts.append(v)
    return pd.concat(parts, ignore_index=True)
