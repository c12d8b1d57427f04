"""results/sweeps/REPORT.md and one figure per sweep, from the sweeps' tidy tables.

    python experiments/sweeps_report.py [--root results/sweeps]

For every folder under ``--root`` holding sweep.json and results.csv (``avsignal sweep``):
a PNG of the waiting and the total delay over all vehicles (the measures of every net,
``measures.trip_measures``; a built-in table written before them: Eq. 2's waiting and delay) and
the AVs' and HDVs' fuel against
the sweep's x (its ``x`` grid key), one line per controller and value of the other grid
keys, each with its 95 % Student-t confidence band over the evaluation seeds; and a
section of REPORT.md with the answer (per line, what going from the first x to the last
changes in waiting, delay and fuel: differences paired by seed, with their 95 % CI), that
figure and the table behind it. Nothing here runs SUMO.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

import pandas as pd

from avsignal.files import atomic_write
from avsignal.measures.metrics import ci95

FUEL = {"av_fuel_g": "AV fuel [g per vehicle]", "hdv_fuel_g": "HDV fuel [g per vehicle]"}
PANELS = {  # tidy-table column -> axis label: the waiting first, the delay second
    "waiting_all_s": "mean waiting from the scheduled departure, all vehicles [s]",
    "total_delay_s": "mean total delay (departDelay + timeLoss), all vehicles [s]", **FUEL}
# a built-in table written before the measures of every net: Eq. 2's only
EQ2_PANELS = {"eq2_waiting_s": "mean Eq. 2 waiting, inserted vehicles [s]",
              "eq2_delay_s": "mean Eq. 2 delay from the scheduled arrival [s]", **FUEL}
# the columns of a table written before today's names: a user's net's were the measures
# of every net, the built-in's Eq. 2's
LEGACY = {True: {"waiting_s": "waiting_all_s", "delay_s": "total_delay_s"},
          False: {"waiting_s": "eq2_waiting_s", "delay_s": "eq2_delay_s"}}


def read_table(folder: Path, spec: dict) -> tuple[pd.DataFrame, dict[str, str]]:
    """A sweep's results.csv (an older one's columns renamed to today's names) and its
    panels: the measures of every net, or Eq. 2's where the table has only those."""
    frame = pd.read_csv(folder / "results.csv")
    frame = frame.rename(columns={old: new for old, new in LEGACY["net" in spec].items()
                                  if new not in frame.columns})
    return frame, (PANELS if "waiting_all_s" in frame.columns else EQ2_PANELS)


def _fmt(m: float, h: float, digits: int = 1) -> str:
    if not math.isfinite(m):
        return "-"
    return f"{m:.{digits}f}" + ("" if not math.isfinite(h) else f" ± {h:.{digits}f}")


def lines_of(frame: pd.DataFrame, others: list[str]):
    """(line label, its rows): one line per controller and value of the other grid keys."""
    keys = ["controller"] + others
    for values, part in frame.groupby(keys, sort=False, dropna=False):
        values = values if isinstance(values, tuple) else (values,)
        yield ", ".join([str(values[0])] + [f"{k.rsplit('.', 1)[-1]} = {v}"
                                            for k, v in zip(others, values[1:])]), part


def series(frame: pd.DataFrame, x: str, others: list[str], panels: dict[str, str] = PANELS
           ) -> dict[str, pd.DataFrame]:
    """{line label: per-x mean and CI half-width of every panel column}."""
    out = {}
    for label, part in lines_of(frame, others):
        rows = []
        for xv, g in part.groupby(x, sort=True):
            row = {x: xv, "n": len(g)}
            for col in panels:
                row[col], row[col + "_ci"] = ci95(g[col])
            rows.append(row)
        out[label] = pd.DataFrame(rows)
    return out


def paired_change(part: pd.DataFrame, x: str, col: str, order: list | None = None
                  ) -> tuple[Any, Any, float, float, int]:
    """(first x, last x, mean and CI half-width of the per-seed difference last - first,
    the seeds paired): one line's change along x (in the grid's ``order``, else sorted),
    paired by evaluation seed (several training seeds: their mean per evaluation seed)."""
    present = set(part[x].dropna())
    xs = [v for v in order if v in present] if order else sorted(present)
    if len(xs) < 2:
        return (xs[0] if xs else None), None, math.nan, math.nan, 0
    at = {v: part[part[x] == v].groupby("seed")[col].mean() for v in (xs[0], xs[-1])}
    d = (at[xs[-1]] - at[xs[0]]).dropna()
    m, h = ci95(d)
    return xs[0], xs[-1], m, h, len(d)


def answer(frame: pd.DataFrame, x: str, others: list[str], order: list | None = None,
           panels: dict[str, str] = PANELS) -> list[str]:
    """The sweep's answer: per line, what going from the first x to the last changes, as
    paired differences with their 95 % CI; first a sentence on the largest and smallest."""
    waiting, delay = list(panels)[:2]
    eq2 = waiting.startswith("eq2")
    found = []
    for label, part in lines_of(frame, others):
        x0, x1, m, h, n = paired_change(part, x, waiting, order)
        if n:
            found.append((label, x0, x1, m, h, n, part))
    if not found:
        return []
    hi = max(found, key=lambda f: f[3])
    lo = min(found, key=lambda f: f[3])
    # a change beyond its 95 % CI (none where one seed gives no interval)
    up = sum(f[3] - f[4] > 0 for f in found if math.isfinite(f[4]))
    down = sum(f[3] + f[4] < 0 for f in found if math.isfinite(f[4]))
    what = "Eq. 2 waiting time" if eq2 else "all-vehicle waiting time"
    out = [f"**Answer.** From {x} = {hi[1]} to {hi[2]}, the {what} rises "
           f"on {up} and falls on {down} of {len(found)} lines beyond its 95 % CI (paired "
           f"by seed); the most: {hi[0]}, {_fmt(hi[3], hi[4])} s; the least: {lo[0]}, "
           f"{_fmt(lo[3], lo[4])} s.", ""]
    for label, x0, x1, m, h, n, part in found:
        rest = []
        for col, what, unit in ((delay, "Eq. 2 delay" if eq2 else "total delay", "s"),
                                ("av_fuel_g", "AV fuel", "g"),
                                ("hdv_fuel_g", "HDV fuel", "g")):
            _, _, cm, ch, cn = paired_change(part, x, col, order)
            if cn:
                rest.append(f"{what} {_fmt(cm, ch)} {unit}")
        out.append(f"- {label}: from {x} = {x0} to {x1}, waiting {_fmt(m, h)} s"
                   + (", " + ", ".join(rest) if rest else "") + f" (n = {n}).")
    return out


def figure(name: str, lines: dict[str, pd.DataFrame], x: str, out: Path,
           panels: dict[str, str] = PANELS) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for ax, (col, ylabel) in zip(axes.flat, panels.items()):
        for label, d in lines.items():
            xs = d[x].astype(float)
            m, h = d[col], d[col + "_ci"].fillna(0.0)
            (ln,) = ax.plot(xs, m, marker="o", ms=3, label=label)
            ax.fill_between(xs, m - h, m + h, color=ln.get_color(), alpha=0.2, lw=0)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel(x)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"sweep {name}: mean and 95 % CI over the evaluation seeds")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    png = f"{name}.png"
    atomic_write(out / png, buf.getvalue())
    return png


def _trained(spec: dict) -> str:
    """How the sweep's learned controllers were trained, in a sentence ('' if none)."""
    learned = [c for c in spec["controllers"] if c in ("qlearning", "dqn", "ppo")]
    if not learned or not spec["cells"]:
        return ""
    cell = spec["cells"][0]
    trainings = cell.get("trainings") or {learned[0]: cell["scenario"]}
    budgets = sorted({sc["training"]["blocks"] * sc["timing"]["block"] / 3600.0
                      for sc in trainings.values()})
    hours = " / ".join(f"{h:g}" for h in budgets)
    where = (f"once, at the base's values of {', '.join(spec['eval_only'])} (`eval_only`), "
             "the policy judged in every cell" if spec.get("eval_only") else "in every cell")
    return (f" {', '.join(learned)} trained {hours} simulated hours on training seeds "
            f"{', '.join(map(str, spec['train_seeds']))}, {where}.")


def section(folder: Path, root: Path) -> str | None:
    try:
        spec = json.loads((folder / "sweep.json").read_text())
        frame, panels = read_table(folder, spec)
    except (OSError, ValueError):
        return None
    name, x = spec["name"], spec.get("x")
    head = f"## {name}\n\n" + (f"{spec['description']}.\n\n" if spec.get("description")
                                 else "")
    expected = len(spec["cells"]) * len(spec["eval_seeds"]) * sum(
        len(spec["train_seeds"]) if c in ("qlearning", "dqn", "ppo") else 1
        for c in spec["controllers"])
    head += (f"{len(frame)} of {expected} runs complete ({spec['duration']:g} s each, "
             f"evaluation seeds {', '.join(map(str, spec['eval_seeds']))}; "
             f"`{folder.name}/results.csv`).{_trained(spec)}\n\n")
    if x is None or frame.empty:
        return head + "No grid or no complete run yet.\n"
    others = [k for k in spec["grid"] if k != x]
    lines = series(frame, x, others, panels)
    png = figure(name, lines, x, root, panels)
    text = [head + "\n".join(answer(frame, x, others, list(spec["grid"][x]), panels))
            + f"\n\n![{name}]({png})\n"]
    rows = ["| line | " + x + " | n | " + " | ".join(panels) + " |",
            "|---|---|---|" + "---|" * len(panels)]
    for label, d in lines.items():
        for r in d.to_dict("records"):
            rows.append(f"| {label} | {r[x]} | {int(r['n'])} | " + " | ".join(
                _fmt(r[c], r[c + "_ci"]) for c in panels) + " |")
    return "\n".join(text) + "\n\n" + "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=Path("results/sweeps"))
    args = p.parse_args(argv)
    folders = sorted(d for d in args.root.glob("*") if (d / "sweep.json").exists())
    parts = [s for s in (section(d, args.root) for d in folders) if s]
    if not parts:
        print(f"error: --root={str(args.root)!r}: holds no sweep with results.csv (run "
              "avsignal sweep first)", file=sys.stderr)
        return 2
    md = ("# Sweeps\n\nEach section: a sweep of `experiments/sweeps/` (`avsignal sweep`), "
          "its figure (mean and 95 % Student-t confidence band over the evaluation seeds) "
          "and the table behind it. Units: seconds, grams of fuel per vehicle.\n\n"
          + "\n".join(parts))
    atomic_write(args.root / "REPORT.md", md)
    print(f"wrote {args.root / 'REPORT.md'} ({len(parts)} sweeps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
