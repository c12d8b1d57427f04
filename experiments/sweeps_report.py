"""results/sweeps/REPORT.md and one figure per sweep, from the sweeps' tidy tables.

    python experiments/sweeps_report.py [--root results/sweeps]

For every folder under ``--root`` holding sweep.json and results.csv (``avsignal sweep``):
a PNG of the all-vehicle waiting time, the total delay and the AVs' and HDVs' fuel against
the sweep's x (its ``x`` grid key), one line per controller and value of the other grid
keys, each with its 95 % Student-t confidence band over the evaluation seeds; and a
section of REPORT.md with that figure, the table behind it and a sentence per line from
the first x to the last. Nothing here runs SUMO.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from pathlib import Path

import pandas as pd

from avsignal.files import atomic_write
from avsignal.metrics import ci95

PANELS = {  # tidy-table column -> axis label
    "waiting_s": "mean waiting, all vehicles [s]",
    "delay_s": "mean total delay [s]",
    "av_fuel_g": "AV fuel [g per vehicle]",
    "hdv_fuel_g": "HDV fuel [g per vehicle]",
}


def _fmt(m: float, h: float, digits: int = 1) -> str:
    if not math.isfinite(m):
        return "-"
    return f"{m:.{digits}f}" + ("" if not math.isfinite(h) else f" ± {h:.{digits}f}")


def series(frame: pd.DataFrame, x: str, others: list[str]) -> dict[str, pd.DataFrame]:
    """{line label: per-x mean and CI half-width of every panel column}."""
    out = {}
    keys = ["controller"] + others
    for values, part in frame.groupby(keys, sort=False, dropna=False):
        values = values if isinstance(values, tuple) else (values,)
        label = ", ".join([str(values[0])] + [f"{k.rsplit('.', 1)[-1]} = {v}"
                                             for k, v in zip(others, values[1:])])
        rows = []
        for xv, g in part.groupby(x, sort=True):
            row = {x: xv, "n": len(g)}
            for col in PANELS:
                row[col], row[col + "_ci"] = ci95(g[col])
            rows.append(row)
        out[label] = pd.DataFrame(rows)
    return out


def figure(name: str, lines: dict[str, pd.DataFrame], x: str, out: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for ax, (col, ylabel) in zip(axes.flat, PANELS.items()):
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


def section(folder: Path, root: Path) -> str | None:
    try:
        spec = json.loads((folder / "sweep.json").read_text())
        frame = pd.read_csv(folder / "results.csv")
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
             f"`{folder.name}/results.csv`).\n\n")
    if x is None or frame.empty:
        return head + "No grid or no complete run yet.\n"
    others = [k for k in spec["grid"] if k != x]
    lines = series(frame, x, others)
    png = figure(name, lines, x, root)
    text = [head + f"![{name}]({png})\n"]
    for label, d in lines.items():
        w = d["waiting_s"]
        if len(d) >= 2 and w.notna().iloc[[0, -1]].all():
            change = w.iloc[-1] - w.iloc[0]
            text.append(f"- {label}: waiting {w.iloc[0]:.1f} s at {x} = {d[x].iloc[0]} and "
                        f"{w.iloc[-1]:.1f} s at {d[x].iloc[-1]} ({change:+.1f} s).")
    rows = ["| line | " + x + " | n | " + " | ".join(PANELS) + " |",
            "|---|---|---|" + "---|" * len(PANELS)]
    for label, d in lines.items():
        for r in d.to_dict("records"):
            rows.append(f"| {label} | {r[x]} | {int(r['n'])} | " + " | ".join(
                _fmt(r[c], r[c + "_ci"]) for c in PANELS) + " |")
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
