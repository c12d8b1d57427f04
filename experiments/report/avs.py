"""The report's section "AVs in real queues": AV share x world x AV behaviour, fixed time.

Every AV behaviour (``leaders``: only a leading AV plans, the paper; ``all``: every AV in a
control zone plans against a prediction of the vehicle ahead; ``glosa``: SUMO's GLOSA
device) hears the same announced plan, fixed-time alternation, so the arms differ only in
how the AVs drive. A seed's value is the mean over that run's vehicles; a cell's is the
mean over the seeds with its 95 % CI. Columns added to vehicles.csv after some runs were
made (NEW_COLUMNS) print "n/a" where a run lacks them. Nothing here runs SUMO.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pandas as pd

from avsignal.files import atomic_write
from avsignal.measures.metrics import ci95, integral_complete
from experiments.report.figures import _plt
from experiments.report.load import vehicles
from experiments.report.tables import _cell, _fmt, _md_table

FUEL_SAVING_TARGET = 10.0  # [%] the issue: `all` AVs burn at least this much less than HDVs
WAITING_MARGIN = 0.02  # [-] ... with the all-vehicle waiting at most this far above leaders'
DECISION = ("tau1.5", 0.5)  # the world (a key of paper.AV_WORLDS) and AV share decided at
FIGURE = "avs_fuel_saving.png"
NEW_COLUMNS = ("fuel_cz", "co2_cz", "stops", "leader_vtype")
VTYPES = ("av", "hdv")
RUN_COLUMNS = {"waiting": "waiting [s]", "delay": "delay [s]",  # from summary.json (load_runs)
               "throughput": "throughput [veh/h]", "collisions": "collisions"}
# figure: colour, marker and x offset [percentage points] of each behaviour (coincident
# lines stay visible)
STYLE = {"leaders": ("tab:blue", "o", -1.5), "all": ("tab:red", "s", 0.0),
         "glosa": ("tab:green", "^", 1.5)}


# --- one run ------------------------------------------------------------------------------
def vehicle_mean(v: pd.DataFrame, col: str, vtype: str | None = None,
                 leader: str | None = None) -> float:
    """Mean of ``col`` over the vehicles whose value is complete (past the stop line for a
    control-zone total, the trip's end for a trip total, stops included: summary.json's
    rule), of ``vtype`` and with a vehicle of type ``leader`` ahead at insertion. NaN when
    the run lacks a column it needs or has no such vehicle."""
    if col not in v or (leader is not None and "leader_vtype" not in v):
        return math.nan
    keep = integral_complete(v, "u2_cz" if col.endswith("_cz") else col)
    if vtype is not None:
        keep &= v["vtype"] == vtype
    if leader is not None:
        keep &= v["leader_vtype"] == leader
    x = v.loc[keep, col].dropna()
    return float(x.mean()) if len(x) else math.nan


def saving(av: float, hdv: float) -> float:
    """The AVs' saving against the HDVs [%]: 100 (1 - av / hdv); NaN without both."""
    if not (math.isfinite(av) and math.isfinite(hdv)) or hdv == 0:
        return math.nan
    return 100.0 * (1.0 - av / hdv)


def run_stats(v: pd.DataFrame) -> dict:
    """One run's per-vehicle means by vtype and its safety counts, from vehicles.csv."""
    out = {}
    for vt in VTYPES:
        for col in ("fuel", "fuel_cz", "co2", "co2_cz", "u2_cz", "stops"):
            out[f"{col}_{vt}"] = vehicle_mean(v, col, vt)
        mine = v[v["vtype"] == vt]
        out[f"emergency_braking_{vt}"] = int(mine["emergency_braking_events"].sum())
        out[f"red_entries_{vt}"] = int(mine["entered_on_red"].astype(bool).sum())
    for leader in VTYPES:
        for col in ("fuel", "u2_cz"):
            out[f"{col}_hdv_behind_{leader}"] = vehicle_mean(v, col, "hdv", leader)
    out["stops"] = vehicle_mean(v, "stops")
    out["saving"] = saving(out["fuel_av"], out["fuel_hdv"])
    out["saving_cz"] = saving(out["fuel_cz_av"], out["fuel_cz_hdv"])
    out.update({f"has_{c}": c in v for c in NEW_COLUMNS})
    return out


# --- the grid -----------------------------------------------------------------------------
def seed_frame(runs: pd.DataFrame, cells) -> pd.DataFrame:
    """One row per cell and seed: :func:`run_stats`, the run's summary numbers and the AVs'
    saving against the HDVs of the all-HDV study of the same world and seed."""
    rows = []
    for c in cells:
        mine = runs[(runs["study"] == c.study) & (runs["controller"] == "fixed")]
        ref = runs[(runs["study"] == c.reference) & (runs["controller"] == "fixed")]
        ref_fuel = ref.set_index("seed")["HDV fuel [g]"]
        for seed, r in mine.set_index("seed", drop=False).sort_index().iterrows():
            row = {"world": c.world, "share": c.share, "behaviour": c.behaviour,
                   "study": c.study, "seed": seed}
            # one run at a time: an old run's missing columns stay missing
            row.update(run_stats(vehicles(mine[mine["seed"] == seed], c.study, "fixed")))
            row.update({k: r[col] for k, col in RUN_COLUMNS.items()})
            row["fuel_reference"] = float(ref_fuel.get(seed, math.nan))
            row["saving_reference"] = saving(row["fuel_av"], row["fuel_reference"])
            rows.append(row)
    return pd.DataFrame(rows)


def arm(seeds: pd.DataFrame, world: str, share: float, behaviour: str) -> pd.DataFrame:
    """The seeds of one cell, by seed."""
    sel = ((seeds["world"] == world) & np.isclose(seeds["share"], share)
           & (seeds["behaviour"] == behaviour))
    return seeds[sel].set_index("seed").sort_index()


def paired_ratio(seeds: pd.DataFrame, world: str, share: float, a: str, b: str,
                 col: str) -> dict:
    """Behaviour a's ``col`` over b's, seed by seed (one seed: the same arrivals, entry
    speeds and vehicle types in every arm): the ratios, their mean and 95 % CI half-width."""
    r = (arm(seeds, world, share, a)[col] / arm(seeds, world, share, b)[col]).dropna()
    m, h = ci95(r)
    return {"ratios": r, "mean": m, "half": h, "n": len(r)}


def decision(seeds: pd.DataFrame, sumo_worlds: list[str]) -> dict:
    """The issue's decision: at DECISION, do ``all`` AVs burn at least FUEL_SAVING_TARGET %
    less fuel per vehicle than the HDVs of the same runs (trip, mean over seeds), with the
    all-vehicle waiting at most WAITING_MARGIN above ``leaders`` (paired ratio, mean over
    seeds); and are the AV emergency-braking events, AV red entries and collisions of
    ``all`` zero at every share in SUMO's worlds? None where the grid lacks the runs."""
    world, share = DECISION
    a = arm(seeds, world, share, "all")
    fuel = dict(zip(("mean", "half"), ci95(a["saving"])))
    fuel["n_met"] = int((a["saving"] >= FUEL_SAVING_TARGET).sum())
    fuel["n"] = int(a["saving"].notna().sum())
    fuel["av"], fuel["hdv"] = a["fuel_av"].mean(), a["fuel_hdv"].mean()
    fuel["ok"] = (bool(fuel["mean"] >= FUEL_SAVING_TARGET) if math.isfinite(fuel["mean"])
                  else None)
    wait = paired_ratio(seeds, world, share, "all", "leaders", "waiting")
    wait["n_met"] = int((wait["ratios"] <= 1 + WAITING_MARGIN).sum())
    wait["ok"] = bool(wait["mean"] <= 1 + WAITING_MARGIN) if math.isfinite(wait["mean"]) \
        else None
    sel = seeds[seeds["world"].isin(sumo_worlds) & (seeds["behaviour"] == "all")]
    counts = sel.groupby(["world", "share"])[
        ["emergency_braking_av", "red_entries_av", "collisions"]].sum()
    safety = {"counts": counts, "ok": bool((counts == 0).all().all()) if len(counts) else None,
              "shares": sorted(sel["share"].unique())}
    parts = [fuel["ok"], wait["ok"], safety["ok"]]
    ok = False if False in parts else (None if None in parts else True)
    return {"ok": ok, "fuel": fuel, "waiting": wait, "safety": safety}


def identical_arms(seeds: pd.DataFrame, a: str, b: str,
                   cols=("waiting", "fuel_av", "fuel_hdv")) -> bool:
    """Behaviours a and b gave the same numbers on every shared cell and seed (e.g. a
    behaviour that is not implemented yet and falls back to the other)."""
    key = ["world", "share", "seed"]
    x = seeds[seeds["behaviour"] == a].set_index(key)[list(cols)]
    y = seeds[seeds["behaviour"] == b].set_index(key)[list(cols)]
    both = x.index.intersection(y.index)
    return len(both) > 0 and bool(np.allclose(x.loc[both], y.loc[both], equal_nan=True))


# --- tables -------------------------------------------------------------------------------
ENERGY = [  # (column of the seed frame, header, decimals, vehicles.csv column it needs)
    ("fuel_av", "AV fuel [g]", 1, None), ("fuel_hdv", "HDV fuel [g]", 1, None),
    ("saving", "AV saving vs HDVs [%]", 1, None),
    ("fuel_cz_av", "AV fuel CZ [g]", 1, "fuel_cz"), ("fuel_cz_hdv", "HDV fuel CZ [g]", 1,
                                                     "fuel_cz"),
    ("saving_cz", "AV saving CZ [%]", 1, "fuel_cz"),
    ("saving_reference", "AV saving vs all-HDV junction [%]", 1, None),
    ("co2_av", "AV CO2 [g]", 0, None), ("co2_hdv", "HDV CO2 [g]", 0, None),
    ("u2_cz_av", "AV u2 CZ", 2, None), ("u2_cz_hdv", "HDV u2 CZ", 2, None),
]
TRAFFIC = [
    ("waiting", "waiting, all vehicles [s]", 1, None), ("delay", "total delay [s]", 1, None),
    ("throughput", "throughput [veh/h]", 0, None), ("stops", "stops / vehicle", 2, "stops"),
    ("stops_av", "AV stops", 2, "stops"), ("stops_hdv", "HDV stops", 2, "stops"),
]
SAFETY = [  # sums over the seeds
    ("emergency_braking_av", "AV emergency braking events", 0, None),
    ("emergency_braking_hdv", "HDV emergency braking events", 0, None),
    ("red_entries_av", "AV red entries", 0, None),
    ("red_entries_hdv", "HDV red entries", 0, None), ("collisions", "collisions", 0, None),
]
LEADERS = [
    ("fuel_hdv_behind_av", "HDV fuel behind an AV [g]", 1, "leader_vtype"),
    ("fuel_hdv_behind_hdv", "HDV fuel behind an HDV [g]", 1, "leader_vtype"),
    ("u2_cz_hdv_behind_av", "HDV u2 CZ behind an AV", 2, "leader_vtype"),
    ("u2_cz_hdv_behind_hdv", "HDV u2 CZ behind an HDV", 2, "leader_vtype"),
]


def cell_value(r: pd.DataFrame, col: str, digits: int, needs: str | None,
               total: bool = False) -> str:
    """A cell's mean ± 95 % CI over its seeds (``total``: the sum), "n/a" when a run lacks
    the vehicles.csv column the value needs."""
    if needs is not None and not r[f"has_{needs}"].all():
        return "n/a"
    return _fmt(r[col].sum(), digits) if total else _cell(r[col], digits)


def grid_table(seeds: pd.DataFrame, spec, labels: dict[str, str], total: bool = False) -> str:
    """One row per world, share and behaviour (in the grid's order), one column per spec."""
    rows = []
    for (world, share, behaviour), r in seeds.groupby(["world", "share", "behaviour"],
                                                      sort=False):
        rows.append([labels[world], f"{100 * share:.0f} %", behaviour]
                    + [cell_value(r, col, d, needs, total) for col, _, d, needs in spec])
    return _md_table(["world", "AV share", "AVs"] + [h for _, h, _, _ in spec], rows)


# --- the figure ---------------------------------------------------------------------------
def saving_figure(seeds: pd.DataFrame, labels: dict[str, str], out: Path) -> str:
    """The AVs' fuel saving against the HDVs of the same runs [%] against the AV share, a
    panel per world, a line per behaviour with its 95 % CI band; written atomically."""
    plt = _plt()
    worlds = list(dict.fromkeys(seeds["world"]))
    fig, axes = plt.subplots(1, len(worlds), figsize=(4.4 * len(worlds), 3.4), dpi=110,
                             sharey=True, squeeze=False)
    for ax, world in zip(axes[0], worlds):
        mine = seeds[seeds["world"] == world]
        for behaviour in dict.fromkeys(mine["behaviour"]):
            by_share = mine[mine["behaviour"] == behaviour].groupby("share")["saving"]
            stats = pd.DataFrame([ci95(x) for _, x in by_share], index=list(by_share.groups),
                                 columns=["mean", "half"]).dropna(subset=["mean"])
            color, marker, dx = STYLE.get(behaviour, ("black", "x", 0.0))
            x = 100 * stats.index.to_numpy() + dx
            m, h = stats["mean"], stats["half"].fillna(0)
            ax.plot(x, m, color=color, marker=marker, label=behaviour)
            ax.fill_between(x, m - h, m + h, color=color, alpha=0.2, lw=0)
            ax.errorbar(x, m, yerr=h, color=color, ls="none", capsize=3)
        ax.axhline(FUEL_SAVING_TARGET, color="grey", ls=":", lw=1)
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set(title=labels[world], xlabel="AV share [%]", xlim=(0, 105))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("AV fuel saving vs HDVs [%]")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("AVs' fuel per vehicle against the HDVs of the same runs (trip, fixed time;"
                 f" dotted: the {FUEL_SAVING_TARGET:g} % target)", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write(out / FIGURE, buf.getvalue())
    return FIGURE


# --- the section --------------------------------------------------------------------------
def world_labels(cells, scenarios: dict) -> dict[str, str]:
    """World key -> its name in the report, from the scenario of its cells."""
    out = {}
    for c in cells:
        d = scenarios[c.study].driver
        out[c.world] = "the paper's world" if d.paper else f"SUMO's world, τ = {d.tau:g} s"
    return out


def _verdict(ok: bool | None) -> str:
    return {True: "**met**", False: "**not met**", None: "undecided"}[ok]


def decision_text(d: dict, labels: dict[str, str]) -> str:
    """The decision as a list, every number from ``d``."""
    world, share = DECISION
    f, w, s = d["fuel"], d["waiting"], d["safety"]
    where = f"{labels.get(world, world)}, {100 * share:.0f} % AVs"
    lines = [
        f"- fuel ({where}, `all`): AVs {_fmt(f['av'], 1)} g against the HDVs' "
        f"{_fmt(f['hdv'], 1)} g per vehicle (trip); saving {_fmt(f['mean'], 1)} ± "
        f"{_fmt(f['half'], 1)} % over the seeds (target ≥ {FUEL_SAVING_TARGET:g} %; met on "
        f"{f['n_met']} of {f['n']} seeds): {_verdict(f['ok'])}",
        f"- waiting ({where}): `all` over `leaders`, all vehicles, paired by seed "
        f"{_fmt(w['mean'], 3)} ± {_fmt(w['half'], 3)} (at most {1 + WAITING_MARGIN:g}; met on "
        f"{w['n_met']} of {w['n']} seeds): {_verdict(w['ok'])}"]
    counts = s["counts"]
    bad = counts[(counts > 0).any(axis=1)]
    shares = ", ".join(f"{100 * x:.0f} %" for x in s["shares"]) or "none run"
    detail = "all zero" if bad.empty else "; ".join(
        f"{labels[wd]} at {100 * sh:.0f} %: {int(r['emergency_braking_av'])} AV emergency "
        f"braking, {int(r['red_entries_av'])} AV red entries, {int(r['collisions'])} "
        "collisions" for (wd, sh), r in bad.iterrows())
    lines.append(f"- safety (SUMO's worlds, `all`, shares {shares}; AV emergency-braking "
                 f"events, AV red entries, collisions, summed over the seeds): {detail}: "
                 f"{_verdict(s['ok'])}")
    return "\n".join(lines)


def _notes(seeds: pd.DataFrame, cells) -> str:
    """What the reader must know about these runs: arms that cannot be told apart, columns
    old runs lack."""
    notes = []
    if identical_arms(seeds, "all", "leaders"):
        notes.append("`all` and `leaders` gave identical numbers on every seed: the runs do "
                     "not tell them apart.")
    missing = [c for c in NEW_COLUMNS if not seeds[f"has_{c}"].all()]
    if missing:
        notes.append("Runs made before vehicles.csv had these columns print n/a for them: "
                     + ", ".join(f"`{c}`" for c in missing) + ".")
    return "\n\n" + " ".join(notes) if notes else ""


def section(out: Path, runs: pd.DataFrame, cells, scenarios: dict, proto) -> str:
    """The section's markdown; writes its figure and avs.csv (one row per cell and seed)."""
    cells = list(cells)
    seeds = seed_frame(runs, cells)
    atomic_write(out / "avs.csv", seeds.to_csv(index=False, float_format="%.6g"))
    labels = world_labels(cells, scenarios)
    d = decision(seeds, sorted({c.world for c in cells if not scenarios[c.study].driver.paper}))
    fig = saving_figure(seeds, labels, out)
    reused = ", ".join(sorted({c.study for c in cells if not c.own})) or "none"
    shares = ", ".join(f"{100 * x:.0f} %" for x in sorted({c.share for c in cells}))
    no_hdvs = ("\nThe figure has no point at 100 % AVs (no HDVs in those runs): there the "
               "energy table's saving against the all-HDV junction compares them.\n"
               if any(c.share == 1.0 for c in cells) else "")
    return f"""## AVs in real queues (beyond the paper: AV share × world × AV behaviour)

Every arm runs fixed-time alternation, so every AV hears the same announced plan and the
arms differ only in how the AVs drive: `leaders` (`avs.planning = "leaders"`, the paper:
an AV plans only while it leads), `all` (`avs.planning = "all"`: every AV in a control
zone plans against a prediction of the vehicle ahead), `glosa` (`avs.mode = "glosa"`:
SUMO's GLOSA device on the same plan; SUMO's world only). AV shares {shares}; seeds
{list(proto.eval_seeds)} (one seed gives every arm the same arrivals, entry speeds and
vehicle types), {proto.duration:.0f} s each: {len({c.study for c in cells})} studies,
{len(seeds)} runs (a cell whose configuration is an existing study's reuses its fixed-time
runs: {reused}). A seed's value is the mean over its vehicles: fuel, CO2 per completed trip;
over the control zone (CZ) per vehicle past the stop line; u2 CZ as in Table I; waiting
over all inserted vehicles (those still inside with their wait so far, as in Table 2);
stops (halts) per completed trip; the saving 100 (1 − AV / HDV) per seed, against the HDVs
of the same runs, or against the HDVs of the all-HDV study of the same world and seed
(defined at 100 % AVs too).{_notes(seeds, cells)}

The issue's decision: {_verdict(d['ok'])} (each part decided on the mean over the seeds):

{decision_text(d, labels)}

Energy per vehicle (mean ± 95 % CI over the seeds):

{grid_table(seeds, ENERGY, labels)}

Traffic:

{grid_table(seeds, TRAFFIC, labels)}

Safety (counts summed over the seeds):

{grid_table(seeds, SAFETY, labels, total=True)}

HDVs by the type of the vehicle ahead of them at insertion (an HDV inserted with no vehicle
ahead counts in neither):

{grid_table(seeds, LEADERS, labels)}

![AVs' fuel saving against the HDVs of the same runs versus the AV share]({fig})
{no_hdvs}
"""
