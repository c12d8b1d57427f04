"""The text of REPORT.md: the claims with their verdicts, one function per section of the
report (the section "AVs in real queues" is :mod:`experiments.report.avs`'s), and the
deviations from the paper (their numbers formatted from the scenarios' configuration)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from avsignal.config import ARMS, Scenario
from avsignal.files import atomic_write
from avsignal.measures.metrics import integral_complete
from experiments.report.avs import section as avs_section
from experiments.report.load import METRICS, _num, vehicles
from experiments.report.stats import (
    ALPHA,
    CAPPED,
    EQUIVALENCE,
    FAR_LESS,
    PAPER_TABLE_I,
    U2,
    WINS_NEEDED,
    _all,
    _flat_from_start,
    _q,
    beats_fixed_criterion,
    curve,
    table_i_stats,
    u2_less,
    versus,
    waiting_test,
)
from experiments.report.tables import _cell, _fmt, _md_table


def table_i(runs: pd.DataFrame, base: tuple[str, str], column: str = "u2_cz",
            controller: str = "qlearning") -> tuple[str, dict]:
    """Table I from the ``controller`` runs of the two scenarios ``base`` (50 % AVs,
    100 % HDVs), over the domain of ``column`` (u2_cz: the control zone; u2_integral: the
    trip): the Markdown table and its statistics (:func:`stats.table_i_stats`)."""
    stats_out = table_i_stats(runs, base, column, controller)
    rows = []
    for key, paper in PAPER_TABLE_I.items():
        d = stats_out[key]
        ours = [d["mean"], d["median"], d["mode"], d["std"]]
        rows.append([key[0], key[1], d["count"]]
                    + [f"{_fmt(o, 3)} ({p:.5g})" for o, p in zip(ours, paper)]
                    + [_fmt(d["min"], 3)])
        if key == ("50% AVs", "AVs"):
            k = stats_out["kept"]
            rows.append(["50% AVs", "AVs that kept their plan (not in the paper)", k["count"]]
                        + [_fmt(x, 3) for x in (k["mean"], k["median"], k["mode"], k["std"])]
                        + [_fmt(k["min"], 3)])
    header = ["scenario", "vehicles", "n", "mean (paper)", "median (paper)", "mode (paper)",
              "std (paper)", "min"]
    return _md_table(header, rows), stats_out


def _versus_line(runs, study: str) -> str:
    parts = []
    for b in ("fixed", "maxpressure", "actuated"):
        v = versus(runs, study, "qlearning", b)
        parts.append(f"{b} {v['b']:.1f} s (difference {v['diff']:+.1f} s, paired p = "
                     f"{v['p']:.3g})")
    return (f"{study}: qlearning {versus(runs, study, 'qlearning', 'fixed')['a']:.1f} s against "
            + "; ".join(parts))


def _beats_fixed(runs, study: str) -> str:
    names = []
    for c in dict.fromkeys(runs.loc[runs["study"] == study, "controller"]):
        if c == "fixed":
            continue
        v = versus(runs, study, c, "fixed")
        if v["diff"] < 0 and v["p"] < ALPHA:
            pct = 100 * v["diff"] / v["b"]
            names.append(f"{c} ({v['a']:.1f} s vs {v['b']:.1f} s, {pct:+.0f} %)")
    return ", ".join(names) if names else "none"


def _kept(runs, study: str) -> str:
    r = runs[(runs["study"] == study) & (runs["controller"] == "qlearning")]
    m = r["AVs kept plan [%]"].mean()
    return f"{m:.1f} %" if math.isfinite(m) else "none"


def _ratio(runs, study: str) -> str:
    r = runs[(runs["study"] == study) & (runs["controller"] == "qlearning")]
    ratio = r["AV u2 CZ"].mean() / r["HDV u2 CZ"].mean()
    return f"{ratio:.2f} times" if math.isfinite(ratio) else "(no data)"


# --- the tables and the claims ---------------------------------------------------------------
def results_table(runs: pd.DataFrame, studies: list[str], columns: list[str]) -> str:
    rows = []
    for st in studies:
        for c in dict.fromkeys(runs.loc[runs["study"] == st, "controller"]):
            r = runs[(runs["study"] == st) & (runs["controller"] == c)]
            rows.append([st, c] + [_cell(r[k], METRICS[k][1]) for k in columns])
    return _md_table(["scenario", "controller"] + columns, rows)


def _verdict(ok: bool | None) -> str:
    return {True: "**reproduced**", False: "**not reproduced**", None: "undecided"}[ok]


def claims(runs, logs, base: tuple[str, str], label: str) -> tuple[list[list[str]], dict]:
    """Each claim of the paper with its verdict, for the scenario pair ``base``."""
    av, hdv = base
    out = []
    conv = {n: {k: curve(logs[n], k) for k in ("mean_waiting", "reward")} for n in base}
    ok = _all(conv[n]["mean_waiting"]["flat"] for n in base)
    q = {n: _q(runs, n) for n in base}
    better = {n: q[n]["qlearning"] < q[n]["fixed"] for n in base}
    text = "; ".join(
        f"{n}: waiting {conv[n]['mean_waiting']['ninth']:.1f} → "
        f"{conv[n]['mean_waiting']['last']:.1f} s over the last two deciles "
        f"(first {conv[n]['mean_waiting']['first']:.1f}); greedy policy "
        f"{q[n]['qlearning']:.1f} s vs fixed {q[n]['fixed']:.1f} s" for n in base)
    from_start = all(_flat_from_start(conv[n]["mean_waiting"]) for n in base)
    note = "" if not ok or all(better.values()) else (
        " (flat, but hardly below its first decile: little was learnt, and the greedy "
        "policy does not beat fixed time)" if from_start else
        " (the curve is flat, but the greedy policy does not beat fixed time)")
    out.append(["Q-learning converges in both scenarios", label, _verdict(ok) + note,
                text + " (Fig. 2, Table 2)"])
    qc = {n: curve(logs[n].assign(queue=logs[n][[f"queue_{j}" for j in ARMS]]
                                  .sum(axis=1)), "queue") for n in base}
    share = {n: float(runs.loc[(runs["study"] == n) & (runs["controller"] == "qlearning"),
                               "n_max share"].mean()) for n in base}
    ok = _all(qc[n]["flat"] for n in base)
    capped = [n for n in base if share[n] > CAPPED]
    note = ""
    if ok and capped:  # flat because the cap holds it: says nothing about the controller
        ok, note = None, f" (flat, but held by the N_max cap in {', '.join(capped)})"
    out.append(["queues stabilise", label, _verdict(ok) + note,
                "; ".join(f"{n}: queue {qc[n]['ninth']:.1f} → {qc[n]['last']:.1f} veh over the "
                          f"last two deciles; N_max binding at {100 * share[n]:.0f} % of "
                          "evaluation blocks" for n in base) + " (Fig. 3)"])
    t = waiting_test(runs, av, hdv)
    # "no significant difference" is claimed only if the paired test finds none AND the
    # 95 % CI of the paired difference lies inside +-EQUIVALENCE of the mean waiting time
    margin = EQUIVALENCE * 0.5 * (t["mean_a"] + t["mean_b"])
    lo, hi = t["diff"] - t["diff_ci95"], t["diff"] + t["diff_ci95"]
    if not math.isfinite(t["p_paired"]) or not math.isfinite(t["diff_ci95"]):
        ok, note = None, ""
    elif t["p_paired"] <= ALPHA:
        ok, note = False, ""
    elif -margin <= lo and hi <= margin:
        ok, note = True, ""
    else:
        ok, note = None, " (no significant difference, but too few seeds to show equivalence)"
    out.append(["no significant waiting-time difference between the scenarios", label,
                _verdict(ok) + note,
                f"{av} {t['mean_a']:.1f} s vs {hdv} {t['mean_b']:.1f} s; paired difference "
                f"{t['diff']:+.1f} s, 95 % CI [{lo:+.1f}, {hi:+.1f}] against an equivalence "
                f"margin of ±{margin:.1f} s ({100 * EQUIVALENCE:.0f} %); paired t-test over "
                f"{t['n_seeds']} seeds p = {t['p_paired']:.3g}; Mann-Whitney over "
                f"{t['n_vehicles'][0]} + {t['n_vehicles'][1]} vehicles p = "
                f"{t['p_mannwhitney']:.3g} (vehicles of one run are not independent); "
                f"{_kept(runs, av)} of the planning AVs kept their plan to the line, so the "
                "scenarios differ by that much planned driving (Table 2, planner table)"])
    v_av = vehicles(runs, av, "qlearning")
    v_hdv = vehicles(runs, hdv, "qlearning")
    # the integral of u^2 over the control zone: the domain of the paper's P1 / P2
    done_av = v_av[integral_complete(v_av, U2)]
    done_hdv = v_hdv[integral_complete(v_hdv, U2)]
    trip_av = v_av[integral_complete(v_av, "u2_integral")]
    a = u2_less(done_av.loc[done_av["vtype"] == "av", U2],
                done_av.loc[done_av["vtype"] == "hdv", U2])
    a_trip = u2_less(trip_av.loc[trip_av["vtype"] == "av", "u2_integral"],
                     trip_av.loc[trip_av["vtype"] == "hdv", "u2_integral"])
    ok = a["ratio"] <= FAR_LESS and a["p"] < ALPHA if math.isfinite(a["ratio"]) else None
    alone = _num(done_hdv.loc[done_hdv["vtype"] == "hdv", U2].mean())
    out.append(["AVs spend far less integral of u² than HDVs", label, _verdict(ok),
                f"{av}, control zone: AV mean {a['mean_x']:.2f} vs HDV {a['mean_y']:.2f} "
                f"(ratio {a['ratio']:.2f}; 'far less' = at most {FAR_LESS}); one-sided "
                f"Mann-Whitney p = {a['p']:.3g}; over the whole trip AV {a_trip['mean_x']:.2f}"
                f" vs HDV {a_trip['mean_y']:.2f} (ratio {a_trip['ratio']:.2f}); the HDVs of "
                f"{hdv} (no AVs) spend {alone:.2f}"
                ", so a ratio met because the HDVs beside AVs spend more is no saving by the "
                "AVs (Table I)"])
    b = u2_less(done_av.loc[done_av["vtype"] == "hdv", U2],
                done_hdv.loc[done_hdv["vtype"] == "hdv", U2])
    ok = b["mean_x"] < b["mean_y"] and b["p"] < ALPHA if math.isfinite(b["p"]) else None
    out.append(["HDVs spend less beside AVs than alone (the paper's text, Section IV; its "
                "own Table I shows the opposite: mean 1.35e4 beside AVs, 1.62e3 alone)",
                label, _verdict(ok),
                f"control zone: HDV mean {b['mean_x']:.2f} in {av} vs {b['mean_y']:.2f} in "
                f"{hdv}; one-sided Mann-Whitney p = {b['p']:.3g} (Table I)"])
    crit = {n: beats_fixed_criterion(runs, n) for n in base}
    ok = _all(c["ok"] for c in crit.values())
    out.append(["the delayed policy does not cost waiting time (Conclusion: \"without "
                "increasing the wait-time\"; decided as: beats fixed time on at least "
                f"{WINS_NEEDED} of the held-out seeds, all vehicles counted, with no larger "
                "total delay)", label, _verdict(ok),
                "; ".join(f"{n}: {c['text']}" for n, c in crit.items())])
    return out, {"convergence": conv, "queue": qc, "waiting_test": t, "av_vs_hdv": a,
                 "av_vs_hdv_trip": a_trip, "hdv_beside_avs": b, "n_max_share": share,
                 "beats_fixed": crit}


WORLDS = (  # (label, (50 % AV study, all-HDV study)): every claim is decided in each
    ("SUMO's world, τ = 5 s", ("50av", "hdv")),
    ("the paper's world", ("paper-50av", "paper-hdv")),
    ("SUMO's world, τ = 1.5 s", ("50av-tau1.5", "hdv-tau1.5")),
)
# the studies of the two worlds' plausibility table and the controllers' figure
BOTH = ["50av", "hdv", "paper-50av", "paper-hdv"]
MAIN_COLS = ["waiting [s]", "delay [s]", "queue [veh]", "throughput [veh/h]",
             "blocked arrivals", "AV u2 CZ", "HDV u2 CZ", "AV u2", "HDV u2", "AV fuel [g]",
             "HDV fuel [g]", "AV CO2 [g]", "HDV CO2 [g]"]


def plausibility_table(runs: pd.DataFrame, studies: list[str]) -> str:
    """Per study and controller: demand served and N_max (mean ± CI over seeds), and the
    plausibility counters aggregated over the seeds as extremes or totals."""
    rows = []
    for st in studies:
        for c in dict.fromkeys(runs.loc[runs["study"] == st, "controller"]):
            r = runs[(runs["study"] == st) & (runs["controller"] == c)]
            rows.append([st, c, _cell(r["served [%]"], 1), _cell(r["blocked arrivals"], 0),
                         _cell(100 * r["n_max share"], 0),
                         _fmt(r["peak decel [m/s²]"].max(), 1),
                         _fmt(r["steps beyond emergencyDecel"].mean(), 0),
                         _fmt(r["min gap [m]"].min(), 2), _fmt(r["collisions"].sum(), 0),
                         _fmt(r["entered on red"].sum(), 0),
                         _fmt(r["box yield steps"].mean(), 0)])
    return _md_table(["scenario", "controller", "served [%]", "blocked arrivals",
                      "N_max binding [% of blocks]", "peak decel [m/s²] (max)",
                      "vehicle-steps beyond emergencyDecel (mean per run)",
                      "min gap [m] (min)", "collisions (all runs)",
                      "entered on red (all runs)",
                      "vehicle-steps held by the box rule (mean per run)"], rows)


def claims_table(claim_sets: dict[str, list[list[str]]]) -> str:
    """One row per claim, one verdict column per world; the evidence follows as lists."""
    labels = list(claim_sets)
    first = claim_sets[labels[0]]
    rows = [[c[0]] + [claim_sets[lb][i][2] for lb in labels] for i, c in enumerate(first)]
    table = _md_table(["claim"] + labels, rows)
    details = []
    for lb in labels:
        details.append(f"**{lb}**\n")
        details += [f"- *{c[0].split(' (')[0]}*: {c[3]}" for c in claim_sets[lb]]
        details.append("")
    return table + "\n\nThe numbers behind each verdict:\n\n" + "\n".join(details)


def per_seed_table(runs: pd.DataFrame, study: str) -> str:
    """Q-learning against fixed time seed by seed: waiting (all vehicles) and total delay."""
    rows = []
    for seed in sorted(runs.loc[runs["study"] == study, "seed"].unique()):
        r = runs[(runs["study"] == study) & (runs["seed"] == seed)].set_index("controller")
        q, f = r.loc["qlearning"], r.loc["fixed"]
        rows.append([study, seed, _fmt(q["waiting [s]"], 1), _fmt(f["waiting [s]"], 1),
                     "yes" if q["waiting [s]"] < f["waiting [s]"] else "no",
                     _fmt(q["delay [s]"], 1), _fmt(f["delay [s]"], 1),
                     _fmt(100 * q["switch share"], 0)])
    return _md_table(["scenario", "seed", "qlearning waiting [s]", "fixed waiting [s]",
                      "qlearning wins", "qlearning delay [s]", "fixed delay [s]",
                      "qlearning switches [% of blocks; fixed: 100]"], rows)


def _pipeline_line(out: Path, proto, pipeline: dict | None) -> str:
    if pipeline is None and (out / "pipeline.json").exists():
        pipeline = {**json.loads((out / "pipeline.json").read_text()), "rebuilt": True}
    if pipeline is None:
        return "(Report rebuilt from existing runs: no pipeline wall time measured.)"
    if not pipeline.get("rebuilt"):
        atomic_write(out / "pipeline.json", json.dumps(pipeline, indent=2) + "\n")
    return (f"This pipeline ran {pipeline['ran']} jobs and reused "
            f"{pipeline['reused']} complete ones in **{pipeline['wall_seconds'] / 60:.1f}"
            f" min** of wall time on {pipeline['jobs']} worker processes "
            f"({proto_line(proto)})."
            + (" The report text was rebuilt from those runs afterwards "
               "(`--report-only`)." if pipeline.get("rebuilt") else ""))


def _train_rows(tsum: dict) -> list[list]:
    rows = []
    for n, t in tsum.items():
        rows.append([n, f"{t['training']['simulated_hours']:.1f}",
                     t["training"]["episodes"], t["training"]["episode_blocks"] or "∞",
                     f"{t['wall_seconds_this_session'] / 60:.1f}", t["states_visited"],
                     f"{_fmt(_num(t['first_10pct']['mean_waiting']), 1)} → "
                     f"{_fmt(_num(t['last_10pct']['mean_waiting']), 1)}",
                     f"{t['first_10pct']['reward']:+.3f} → {t['last_10pct']['reward']:+.3f}"])
    return rows


def _step_sensitivity(runs: pd.DataFrame, scenarios: dict) -> str:
    """Table I's means under fixed time at T_S = 0.1 s and at the coarse step."""
    coarse = scenarios["paper-50av-coarse"].timing.step
    rows = []
    for label, (a, h) in ((f"T_S = {scenarios['paper-50av'].timing.step} s",
                           ("paper-50av", "paper-hdv")),
                          (f"T_S = {coarse} s", ("paper-50av-coarse", "paper-hdv-coarse")),
                          ("Treiber's Δv sign, T_S = 0.1 s",
                           ("paper-50av-treiber", "paper-hdv-treiber"))):
        _, st = table_i(runs, (a, h), U2, "fixed")
        rows.append([label] + [f"{_fmt(st[k]['mean'], 1)} / {_fmt(st[k]['median'], 1)}"
                               for k in (("50% AVs", "AVs"), ("50% AVs", "HDVs"),
                                         ("100% HDVs", "HDVs"))]
                    + [_cell(runs.loc[(runs["study"] == s_) & (runs["controller"] == "fixed"),
                                      "waiting [s]"], 1) for s_ in (a, h)]
                    + [_fmt(runs.loc[runs["study"].isin([a, h]), "collisions"].sum(), 0)])
    return _md_table(["paper's world, fixed time", "50 % AV: AVs mean / median",
                      "50 % AV: HDVs mean / median", "100 % HDV: HDVs mean / median",
                      "waiting 50 % AV [s]", "waiting 100 % HDV [s]", "collisions"], rows)


TRAIN_HEADER = ["scenario", "simulated h", "episodes", "episode [blocks]", "wall [min]",
                "states visited", "waiting first → last 10 % [s]", "reward first → last 10 %"]


def proto_line(proto) -> str:
    budget = "each scenario's training budget" if proto.train_blocks is None else \
        f"{proto.train_blocks} training blocks"
    return f"{budget}, {len(proto.eval_seeds)} evaluation seeds of {proto.duration:.0f} s"


# --- the sections of REPORT.md -------------------------------------------------------------
@dataclass(frozen=True)
class Context:
    """What the sections are written from: the runs and trainings read, the claims decided,
    the figures drawn; ``pipeline`` and ``av_cells`` as :func:`write_report` takes them."""

    out: Path
    proto: Any
    runs: pd.DataFrame
    scenarios: dict[str, Scenario]
    pipeline: dict | None
    tsum: dict
    claim_sets: dict
    claim_stats: dict
    tables_i: dict
    figs_paper: list[str]
    figs_tau: list[str]
    av_cells: Any = ()


def _intro(c: Context) -> str:
    """The title, the pipeline and the protocol."""
    out, proto, pipeline, runs = c.out, c.proto, c.pipeline, c.runs
    sc = c.scenarios["50av"]
    eval_wall = runs["wall [s]"].sum()
    return f"""# avsignal: the paper's results, regenerated in two worlds

Generated by `make paper` (`experiments/paper.py`, report built by `experiments/report.py`)
from the run directories under `runs/` (not committed: `make paper` rebuilds them). Every
number below is a mean over the evaluation seeds with its 95 % Student-t confidence
interval (± half-width), unless the text says otherwise. {_pipeline_line(out, proto, pipeline)}
Evaluation runs: {len(runs)}, {eval_wall / 60:.1f} min of run wall time in all.

Protocol: the Q-learning agent trains on seed {proto.train_seed} (its episodes draw their own
seeds from it, recorded in `policy.json`); every controller is evaluated on seeds
{list(proto.eval_seeds)}, which training never saw, for {proto.duration:.0f} s from an empty
intersection each. The 50av and hdv runs of one seed share arrival times and entry speeds;
only the vehicle types differ. Scenario files: `experiments/paper/*.toml`; everything else is
the package default (README "Choices"). Paper values: τ = {sc.driver.tau} s,
N_max = {sc.demand.n_max}, d_a = {sc.timing.delay_blocks}, T_RL = {sc.timing.block} s,
{_g(sc.demand.rate)} veh/h per lane.

"""


def _two_worlds(c: Context) -> str:
    """The two driver models, what each serves and how physical it drives."""
    runs, sc, psc = c.runs, c.scenarios["50av"], c.scenarios["paper-50av"]
    both = BOTH
    s0, tau, rate = _g(sc.driver.min_gap), _g(sc.driver.tau), _g(sc.demand.rate)
    return f"""## Two worlds

Every claim is decided twice, because the paper's human driver is not SUMO's:

- **SUMO's world** (`driver.model = "sumo"`, scenarios `50av`, `hdv`): SUMO's IDM
  (s0 = {s0} m, T = {tau} s) sees its leader far ahead, brakes for a red light with SUMO's junction
  model and is inserted only where its own gap is safe. At {rate} veh/h per lane the junction
  is **oversaturated**: N_max binds and SUMO's insertion queue grows.
- **The paper's world** (`driver.model = "paper"`, scenarios `paper-50av`, `paper-hdv`): the
  loop commands every vehicle's speed each step (SUMO speed mode 0) from the paper's
  Section II-B model: IDM with ε = {psc.driver.epsilon} m, the leader and a red line sensed
  only within d_follow = {psc.driver.d_follow} m, amber passed only by a vehicle within
  d_follow at its onset, Δv with the paper's printed sign; vehicles enter at p = 0 with
  their sampled speed (SUMO checks only that they do not overlap); AVs jump to v_max past
  the line. SUMO still owns the net, insertion, N_max, collisions and every output. Here a
  lane discharges about twice as fast and the junction is **undersaturated**.

What each world serves and how physical its driving is, per controller over the seeds:
served = vehicles that left the box over the arrivals scheduled (the last ~35 s of
arrivals cannot reach it at free flow, so a perfect junction shows ~99 %); peak
deceleration of any vehicle (a car brakes at most ~10 m/s²; SUMO's emergencyDecel is
9 m/s²); min gap = the smallest bumper-to-bumper gap to the vehicle ahead on the same arm.

{plausibility_table(runs, both)}

In the paper's world a vehicle that first senses a standing obstacle 5 m ahead at 13 m/s
stops within one 0.1 s step (130 m/s²): that is the paper's model, physically impossible,
and it is what makes its HDVs' integral of u² large (each such stop adds v² / T_S).

"""


def _claims(c: Context) -> str:
    """The claims of the paper, one verdict per world."""
    claim_sets = c.claim_sets
    return f"""## Claims of the paper

{claims_table(claim_sets)}

"""


def _table_i(c: Context) -> str:
    """Table I in each world, over the trip, and the step sensitivity."""
    runs, scenarios, tables_i = c.runs, c.scenarios, c.tables_i
    table_i_text = "\n\n".join(f"{label}:\n\n{tables_i[label][0]}" for label, _ in WORLDS)
    t1_trip, _ = table_i(runs, ("50av", "hdv"), "u2_integral")
    t1_trip_paper, _ = table_i(runs, ("paper-50av", "paper-hdv"), "u2_integral")
    return f"""## Table I: integral of u² per vehicle (Q-learning policy, pooled seeds)

Over the **control zone** (insertion to the stop line, for every vehicle that crossed it):
the domain of the paper's P1 / P2, whose cost ½∫u² runs from t_k to t_cross, after which
"we set a constant maximum speed profile" (Section II-C); the paper's Table I is the
statistic of that integral. Our value first, the paper's in brackets; "mode" is the
centre of the fullest Freedman-Diaconis bin of log10(u²) (the paper's MATLAB `mode` returns
the minimum of an all-distinct sample, so `min` is given beside it).

{table_i_text}

Over the whole trip (completed trips; includes the AVs' regain of v_max past the line,
which the paper does not count), SUMO's world:

{t1_trip}

The paper's world:

{t1_trip_paper}

### The step T_S and the sign of Δv (the paper gives neither)

Under fixed time in the paper's world (mean / median over the control zone). A stop within
one step adds v² / T_S, so the integral grows as the step shrinks; at T_S = 0.5 s vehicles
step over the 5 m sensing window and collide, so {scenarios['paper-50av-coarse'].timing.step} s
is the coarsest step measured clean. Of Table I, only the all-HDV mean is matched, at
0.1 s; its medians, modes and the 50 % AV rows are not at any step.

{_step_sensitivity(runs, scenarios)}

"""


def _training(c: Context) -> str:
    """The trainings and the learning curves (Fig. 2, Fig. 3)."""
    tsum, figs_paper, figs_tau = c.tsum, c.figs_paper, c.figs_tau
    return f"""## Training (Fig. 2, Fig. 3)

{_md_table(TRAIN_HEADER, _train_rows(tsum))}

SUMO's world:

![Fig. 2: average waiting time per lane over training](fig2_waiting.png)

![Fig. 2: average cumulative reward over training](fig2_reward.png)

![Fig. 3: average queue length per lane over training](fig3_queues.png)

The paper's world:

![Fig. 2 (paper's world): average waiting time per lane over training]({figs_paper[0]})

![Fig. 2 (paper's world): average cumulative reward over training]({figs_paper[2]})

![Fig. 3 (paper's world): average queue length per lane over training]({figs_paper[1]})

The reward telescopes: an episode's rewards sum to ||W X_0||_1 − ||W X_T||_1, minus the CZ
count at its end (every episode starts empty), so the average cumulative reward settles at
minus the final queue over the episode length whatever the policy; the waiting time is the
more telling curve.

τ = 1.5 s: [waiting]({figs_tau[0]}), [queues]({figs_tau[1]}), [reward]({figs_tau[2]}).

"""


def _controllers(c: Context) -> str:
    """Every controller in both scenarios and both worlds (Table 2)."""
    runs = c.runs
    return f"""## All controllers, both scenarios, both worlds (Table 2)

waiting = mean waiting time (Eq. 2, vehicles still inside counted with their wait so far);
delay = the same from the scheduled arrival (the wait before insertion included, never
inserted arrivals too); queue = mean CZ vehicles (four lanes) at block starts; blocked =
arrivals that waited for insertion while N_max vehicles were inside; u2 CZ per vehicle that
crossed the stop line, u2 (trip), fuel, CO2 per vehicle that completed its trip; fuel and
CO2 from SUMO's emissions device (HBEFA 4, `HBEFA4/PC_petrol_Euro-4`), which computes them
from the realised speeds and accelerations also in the paper's world. `actuated` runs
SUMO's own program and announces nothing, so its AVs drive as HDVs: its 50av and hdv runs
of one seed are the same run.

SUMO's world:

{results_table(runs, ["50av", "hdv"], MAIN_COLS)}

The paper's world:

{results_table(runs, ["paper-50av", "paper-hdv"], MAIN_COLS)}

![controllers](controllers.png)

"""


# the studies of "Does the trained policy beat fixed time?", in the report's order
VERSUS_STUDIES = ("paper-50av", "paper-hdv", "paper-50av-asym", "50av", "hdv", "50av-tau1.5",
                  "hdv-tau1.5", "50av-asym")


def _beats_fixed_section(c: Context) -> str:
    """The trained policy against fixed time seed by seed, and against every baseline."""
    runs = c.runs
    return f"""## Does the trained policy beat fixed time?

Seed by seed, all vehicles counted (those still inside with their wait so far). Why
alternation is hard to beat here: with 15 s blocks the shortest cycle is 30 s (each pair
green one block, 3 s of amber at each change), and in the paper's world it is also about
Webster's optimal cycle, C0 = (1.5 L + 5) / (1 − Y) = 28 s, with L = 6 s lost per cycle
(two ambers) and Y = 2 × 450 / 1800 = 0.5 (a lane discharges ~1800 veh/h of green: ~720
veh/h under 12 s of green in 30). A controller that decides d_a = 2 blocks ahead can beat
it only by skipping a switch at the right moments; every skipped switch makes a 45 s or
longer cycle. The switch share says how far the greedy policy is from alternation:

{per_seed_table(runs, "paper-50av")}

{per_seed_table(runs, "paper-hdv")}

{per_seed_table(runs, "50av")}

Controllers that wait less than fixed-time alternation (paired t-test, p < {ALPHA}):
""" + "\n".join(f"- {st}: {_beats_fixed(runs, st)}" for st in VERSUS_STUDIES) + """

Mean waiting time of the greedy policy against each baseline on the same seeds:

""" + "\n".join(f"- {_versus_line(runs, st)}" for st in VERSUS_STUDIES) + "\n\n"


def _glosa(c: Context) -> str:
    """SUMO's GLOSA device against the paper's planner."""
    runs, sc = c.runs, c.scenarios["50av"]
    glosa_cols = ["waiting [s]", "throughput [veh/h]", "AV u2 CZ", "HDV u2 CZ",
                  "AV fuel [g]", "HDV fuel [g]", "AV CO2 [g]"]
    glosa_runs = runs[runs["study"].isin(["50av", "50av-glosa"])
                      & (runs["controller"] == "qlearning")]
    return f"""## GLOSA against the paper's planner (SUMO's world, 50av, the same policy and seeds)

SUMO's GLOSA device reads the program the controller installs every block (the committed
plan of blocks k .. k + d_a with real switch times, red beyond), with range
{sc.avs.glosa_range:.0f} m (the CZ) and minimum speed {sc.avs.glosa_min_speed} m/s.

{results_table(glosa_runs, ["50av", "50av-glosa"], glosa_cols)}

"""


def _planner(c: Context) -> str:
    """The planner in the loop: the AVs that kept their plan."""
    runs = c.runs
    return f"""## The planner in the loop (Q-learning runs)

In SUMO's world the AVs spend {_ratio(runs, "50av")} the HDVs' mean u² over the control
zone; in the paper's world {_ratio(runs, "paper-50av")}. An AV keeps its plan only while
nothing is within d_follow ahead: in SUMO's world its safe speed holds a planned AV behind
a slower vehicle until its green window has passed (the plan *expires*) or it closes within
d_follow (it *falls back*); from then on it drives the world's IDM like an HDV. The share
of planning AVs that kept their plan to the line:

{results_table(runs[runs["controller"] == "qlearning"],
               ["paper-50av", "50av", "50av-tau1.5", "50av-asym"],
               ["AVs planned", "AVs kept plan [%]", "plans expired", "AV u2 CZ", "HDV u2 CZ"])}

"""


def _sensitivity(c: Context) -> str:
    """The sensitivity to tau = 1.5 s."""
    runs, tau15 = c.runs, c.scenarios["50av-tau1.5"]
    c5, c15 = c.claim_stats[WORLDS[0][0]], c.claim_stats[WORLDS[2][0]]
    return f"""## Sensitivity: τ = 1.5 s (SUMO's world)

Under Q-learning N_max binds at {100 * c5['n_max_share']['50av']:.0f} % of the 50av blocks at
τ = 5 s and at {100 * c15['n_max_share']['50av-tau1.5']:.0f} % at τ = {tau15.driver.tau} s; where
it binds, queues are held by the cap rather than by the controller.

{results_table(runs, ["50av-tau1.5", "hdv-tau1.5"], MAIN_COLS)}

"""


def _asymmetric(c: Context) -> str:
    """Asymmetric demand, both worlds."""
    runs = c.runs
    return f"""## Asymmetric demand (beyond the paper, both worlds)

`50av-asym` and `paper-50av-asym` have lanes 1 and 3 at 450 veh/h and lanes 2 and 4 at
135 veh/h, where alternating every block wastes green; the agent is the same, with the
same budget:

{results_table(runs, ["50av-asym", "paper-50av-asym"], MAIN_COLS)}

"""


def _avs_in_real_queues(c: Context) -> str:
    """The section "AVs in real queues" (experiments.report.avs), if the grid ran."""
    return avs_section(c.out, c.runs, c.av_cells, c.scenarios, c.proto) if c.av_cells else ""


SECTIONS = (_intro, _two_worlds, _claims, _table_i, _training, _controllers,
            _beats_fixed_section, _glosa, _planner, _sensitivity, _asymmetric,
            _avs_in_real_queues)


def markdown(c: Context) -> str:
    """REPORT.md: the sections in order, then the deviations from the paper."""
    return ("".join(section(c) for section in SECTIONS)
            + "## Deviations from the paper and choices where it is silent\n\n"
            + deviations(c.scenarios["50av"], c.scenarios["paper-50av"]) + "\n")


def _g(x: float) -> str:
    """A configured number as the text writes it (2.0 -> 2, 0.05 -> 0.05)."""
    return f"{x:g}"


def _e(x: float) -> str:
    """A large configured weight in short exponent form (1e4)."""
    return f"{x:.0e}".replace("e+0", "e").replace("e+", "e")


def deviations(sc: Scenario, psc: Scenario) -> str:
    """The deviations from the paper and the choices where it is silent; their numbers are
    the configuration's: ``sc`` the SUMO world's scenario (50av), ``psc`` the paper world's
    (paper-50av)."""
    d, t, q, p, a, pd_ = sc.driver, sc.timing, sc.qlearning, sc.planner, sc.avs, psc.driver
    s0, delta, umax, umin = _g(d.min_gap), _g(d.delta), _g(d.accel), _g(d.decel)
    tau = _g(pd_.tau)  # the paper's world's T
    rest = f"{math.sqrt(pd_.min_gap ** 2 - pd_.epsilon ** 2):.1f}"  # its queues' gap [m]
    ts, amber, d_a = _g(t.step), _g(t.amber), t.delay_blocks
    nmax, v0, v1 = sc.demand.n_max, _g(sc.demand.entry_speed_min), _g(sc.demand.entry_speed_max)
    alpha, gamma, eps0, eps1 = _g(q.alpha), _g(q.gamma), _g(q.epsilon_start), _g(q.epsilon_end)
    decay, edges = _g(q.epsilon_decay), tuple(q.count_edges)
    kv, k1, k2, kt = _e(p.k_vmax), _g(p.k1_tcross), _g(p.k2_tcross), _g(p.k_tstop)
    gm, em, dfol = _g(a.green_margin), _g(a.end_margin), _g(a.d_follow)
    return f"""\
- **Simulator.** SUMO 1.28 (microscopic, {ts} s semi-implicit Euler steps: a vehicle moves
  by its new speed) instead of the authors' MATLAB simulator, in two worlds:
  - *SUMO's world*: HDVs use SUMO's IDM (s0 = {s0} m, T = τ, δ = {delta}), which has no
    ε-regularised gap, senses its leader far ahead and brakes for lights with its own
    junction model; SUMO's safe-speed and insertion checks apply to every vehicle.
  - *The paper's world*: the loop computes every vehicle's acceleration from the paper's
    Eqs. 1, 3, 4 (`avsignal.world.paper_driver`) and commands v + a T_S (clipped at 0) with SUMO
    speed mode 0. Choices there: when the leader and a red line are both sensed the nearer
    one governs (the larger gap term); the amber rule is decided once, at the amber's onset
    (a vehicle that comes within d_follow during the amber treats it as red); the dynamic
    part of s* is clipped at 0 as in Treiber's IDM (it never binds at T = {tau} s); Δv has the
    paper's printed sign (v_leader − v_i; Treiber's sign is measured above); insertion
    checks only overlap (`--insertion-checks collision`), as the paper inserts at p = 0 with
    the sampled speed; a collision is a physical overlap (`--collision.mingap-factor 0`),
    since the paper's queues rest at sqrt(s0² − ε²) = {rest} m, closer than s0. Two rules
    not in the paper: a vehicle does not enter the box while a vehicle of the crossing pair
    is still in it (`driver.box_yield`; felt like a red line within d_follow, planned AVs
    included): the paper's point vehicles clear the box within the amber, SUMO's let go
    from a standstill at the line need ~5 s, and without the rule a planned AV hit one
    (1 collision in 25 Q-learning hours); its vehicle-steps are counted above. And the
    drivers see the light as the last step left it (SUMO switches a light at the start of
    a step, so a change is seen 0.1 s late).
  - u_max / u_min (not given) are SUMO's passenger defaults {umax} / {umin} m/s² in both (with
    1.0 / 1.5 SUMO's IDM braked at emergencyDecel at amber onsets).
- **u² integral.** Σ a² T_S over SUMO's realised accelerations, over the control zone
  (Table I and the energy claims, the domain of P1 / P2) and over the whole trip (CZ, box
  and exit zone). In SUMO's world accelerations are bounded, so HDV values are far below
  the paper's; in the paper's world a stop within one step adds v² / T_S, which is how the
  paper's HDVs reach their Table I values.
- **Step T_S = {ts} s; amber** at the start of a block whose pair changes (T_alert = {amber} s).
- **N_max.** SUMO's `--max-num-vehicles {nmax}`: arrivals wait in SUMO's insertion queue and
  enter in order when a place frees; their wait is reported apart (depart delay) and the
  waiting time of Eq. 2 starts at insertion. "blocked arrivals" counts them.
- **Entry.** Speed uniform in [{v0}, {v1}] m/s; the entry acceleration (uniform [0, 0.5] m/s²)
  is not imposed: the driver model sets it from the first step.
- **Q-learning.** α = {alpha} (a common tabular rate; 0.05 with slower exploration did worse),
  γ = {gamma} (a horizon of ~10 blocks, well past the {d_a}-block delay; 0.5 at τ = 5 s and 0.99
  at τ = 1.5 s did worse), ε from {eps0} to {eps1} with a {decay}-block time constant (most of the
  budget near-greedy), counts binned at edges {edges} (fine where one
  vehicle changes the choice, coarse near the CZ's jam capacity of ~57; (0, 15) and (0,
  10, 20) did worse); training in episodes of 240 blocks (1 simulated hour, the evaluation
  horizon) from an empty intersection instead of the paper's single infinite-horizon run:
  under oversaturation SUMO's insertion backlog grows by ~340 vehicles an hour, so an
  infinite run drifts into a state no evaluation hour reaches and slows SUMO ~10x (the
  infinite run is `training.episode_blocks = 0`). The same settings in both worlds.
- **Planner.** P1/P2 as quadratic programs in CasADi (daqp), solved with hard constraints
  where feasible and penalty-relaxed (exact L1 penalties, weights K) only where not
  (K_vmax = K_vmin = {kv}, K1 = {k1}, K2 = {k2}, k_tstop = {kt}: exact penalties, so they only
  shape the fallbacks; reasons in `PlannerConfig`); t_cross = clip(D / v0, window), the
  optimum of the paper's free t_cross in closed form; plans start {gm} s after the green and
  end {em} s before the block's end. In SUMO's world a planned AV's speed is commanded in
  speed mode 7 and past the line it regains v_max through SUMO's IDM; in the paper's world
  in speed mode 0, and past the line it takes v_max in one step (the paper's constant
  maximum speed, outside the control-zone integral). An AV that closes within
  d_follow = {dfol} m, or whose plan expires behind slower traffic, follows the world's IDM.
- **Mode** of a continuous sample: centre of the fullest Freedman-Diaconis bin of
  log10(x), `min` beside it.
- **Baselines** (not in the paper): fixed alternation every block, max-pressure on the CZ
  counts with the same delay d_a, SUMO's actuated program (no delay, no announcement).
- **Fuel / CO2** (not in the paper): SUMO's emissions device, HBEFA 4 petrol Euro 4, for
  every vehicle over its trip.
"""
