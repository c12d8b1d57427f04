"""The statistics of the report: paired tests over the evaluation seeds, the u² tests over
pooled vehicles, the learning curves' deciles, Table I's statistics and the criterion of
"beats fixed time". Numbers and verdict flags only; the text is experiments.report.text."""

from __future__ import annotations

import math

import pandas as pd
from scipy import stats

from avsignal.measures.metrics import ci95, describe, integral_complete
from experiments.report.load import vehicles

# The paper's Table I (integral of u^2 per vehicle).
PAPER_TABLE_I = {
    ("50% AVs", "AVs"): (7.5483, 0.9414, 6.6331e-05, 13.4863),
    ("50% AVs", "HDVs"): (1.3509e04, 211.6577, 2.8527, 2.5678e04),
    ("100% HDVs", "HDVs"): (1.6233e03, 85.5469, 1.1249, 4.4520e03),
}
ALPHA = 0.05  # significance level of every test in the report
FAR_LESS = 0.5  # "far less": at most this fraction of the other mean
FLAT = 0.05  # a curve is flat when its last two deciles differ by less than this fraction
EQUIVALENCE = 0.10  # waiting times are "not different" within +-10 % of their mean
CAPPED = 0.5  # N_max binds at more than this share of blocks: queues are held by the cap
WINS_NEEDED = 4  # the trained policy "beats fixed time" on at least this many held-out seeds
U2 = "u2_cz"  # Table I and the energy claims: the integral of u^2 over the control zone


def table_i_stats(runs: pd.DataFrame, base: tuple[str, str], column: str = "u2_cz",
                  controller: str = "qlearning") -> dict:
    """The statistics of Table I (:func:`avsignal.measures.metrics.describe`) from the
    ``controller`` runs of the two scenarios ``base`` (50 % AVs, 100 % HDVs), over the domain of
    ``column`` (u2_cz: the control zone; u2_integral: the trip): one per key of
    PAPER_TABLE_I, and "kept" (the AVs of the 50 % AV scenario that kept their plan)."""
    av_study, hdv_study = base
    sel = {("50% AVs", "AVs"): (av_study, "av"), ("50% AVs", "HDVs"): (av_study, "hdv"),
           ("100% HDVs", "HDVs"): (hdv_study, "hdv")}
    stats_out = {}
    for key, (study, vt) in sel.items():
        v = vehicles(runs, study, controller)
        done = integral_complete(v, column)
        x = v.loc[(v["vtype"] == vt) & done, column]
        stats_out[key] = describe(x)
        if key == ("50% AVs", "AVs"):
            kept = v.loc[(v["vtype"] == "av") & done & (v["plans"] > 0)
                         & ~v["fell_back"].astype(bool), column]
            stats_out["kept"] = describe(kept)
    return stats_out


def paired(runs: pd.DataFrame, a: tuple[str, str], b: tuple[str, str],
           col: str = "waiting [s]") -> dict:
    """(study, controller) a against b over the seeds, paired by seed (one seed gives every
    study and controller the same arrival times and speeds): means, the mean difference
    with its 95 % CI half-width, and the paired t-test's p."""
    def values(key):
        study, controller = key
        r = runs[(runs["study"] == study) & (runs["controller"] == controller)]
        return r.sort_values("seed")[col].to_numpy()

    x, y = values(a), values(b)
    _, half = ci95(x - y)
    p = float(stats.ttest_rel(x, y).pvalue) if len(x) > 1 else math.nan
    return {"a": float(x.mean()), "b": float(y.mean()), "diff": float((x - y).mean()),
            "diff_ci95": half, "p": p, "n": len(x)}


def waiting_test(runs: pd.DataFrame, a: str, b: str, controller: str = "qlearning") -> dict:
    """Mean waiting time, scenario a against b: :func:`paired` over the seeds (only the
    vehicle types differ) and, as a secondary check, Mann-Whitney U over pooled vehicles."""
    t = paired(runs, (a, controller), (b, controller))
    wa = vehicles(runs, a, controller)["eq2_waiting"].dropna()
    wb = vehicles(runs, b, controller)["eq2_waiting"].dropna()
    mw = stats.mannwhitneyu(wa, wb, alternative="two-sided")
    return {"a": a, "b": b, "controller": controller, "mean_a": t["a"], "mean_b": t["b"],
            "diff": t["diff"], "diff_ci95": t["diff_ci95"], "p_paired": t["p"],
            "n_seeds": t["n"], "p_mannwhitney": float(mw.pvalue),
            "n_vehicles": (len(wa), len(wb))}


def versus(runs: pd.DataFrame, study: str, a: str, b: str) -> dict:
    """Controller a against b on one study (:func:`paired` on the waiting time)."""
    return paired(runs, (study, a), (study, b))


def _flat_from_start(c: dict) -> bool:
    """The last decile is within FLAT of the first: the curve moved little at all."""
    return (math.isfinite(c["first"]) and math.isfinite(c["last"]) and c["last"] != 0
            and abs(c["first"] - c["last"]) / abs(c["last"]) < FLAT)


def u2_less(x: pd.Series, y: pd.Series) -> dict:
    """Is x's u2_integral smaller than y's? Means, ratio, one-sided Mann-Whitney U."""
    x, y = x.dropna(), y.dropna()
    if len(x) == 0 or len(y) == 0:
        return {"mean_x": math.nan, "mean_y": math.nan, "ratio": math.nan, "p": math.nan}
    p = float(stats.mannwhitneyu(x, y, alternative="less").pvalue)
    return {"mean_x": float(x.mean()), "mean_y": float(y.mean()),
            "ratio": float(x.mean() / y.mean()) if y.mean() else math.nan, "p": p,
            "median_x": float(x.median()), "median_y": float(y.median())}


def curve(log: pd.DataFrame, column: str) -> dict:
    """A learning curve's decile means: first, ninth, last; flat if the last two agree
    within FLAT (None when a decile has no value, e.g. no vehicle left the box in it)."""
    n = max(1, len(log) // 10)
    part = [float(log[column].iloc[i * n:(i + 1) * n].mean()) for i in range(10)]
    first, ninth, last = part[0], part[8], part[9]
    if not (math.isfinite(ninth) and math.isfinite(last)) or last == 0:
        return {"first": first, "ninth": ninth, "last": last, "rel_change": math.nan,
                "flat": None}
    rel = abs(last - ninth) / abs(last)
    return {"first": first, "ninth": ninth, "last": last, "rel_change": rel,
            "flat": bool(rel < FLAT)}


def _all(flags) -> bool | None:
    """True if all are True, False if any is False, else None (undecided)."""
    flags = list(flags)
    if any(f is False for f in flags):
        return False
    return None if any(f is None for f in flags) else True


def beats_fixed_criterion(runs: pd.DataFrame, study: str) -> dict:
    """The trained policy against fixed time, seed by seed: it wins a seed when its mean
    waiting time over all vehicles (those still inside included) is lower; the criterion
    holds when it wins at least WINS_NEEDED seeds and its mean total delay (from the
    scheduled arrival) is not larger, by the paired test's 95 % CI."""
    w = paired(runs, (study, "qlearning"), (study, "fixed"))
    d = paired(runs, (study, "qlearning"), (study, "fixed"), "delay [s]")

    def col(c, k):
        r = runs[(runs["study"] == study) & (runs["controller"] == c)]
        return r.sort_values("seed")[k].to_numpy()

    wins = int((col("qlearning", "waiting [s]") < col("fixed", "waiting [s]")).sum())
    n = len(col("fixed", "waiting [s]"))
    not_worse = math.isfinite(d["diff_ci95"]) and d["diff"] - d["diff_ci95"] <= 0
    ok = wins >= min(WINS_NEEDED, n) and not_worse if n else None
    return {"ok": ok, "wins": wins, "n": n, "waiting": w, "delay": d,
            "text": f"wins {wins} of {n} seeds, waiting {w['a']:.1f} vs {w['b']:.1f} s "
                    f"(paired difference {w['diff']:+.1f} ± {w['diff_ci95']:.1f} s), total "
                    f"delay {d['a']:.1f} vs {d['b']:.1f} s ({d['diff']:+.1f} ± "
                    f"{d['diff_ci95']:.1f} s)"}


def _q(runs, study: str) -> dict[str, float]:
    r = runs[runs["study"] == study]
    return {c: float(r.loc[r["controller"] == c, "waiting [s]"].mean())
            for c in dict.fromkeys(r["controller"])}
