"""The report's figures (matplotlib, Agg): Fig. 2 and Fig. 3 from the training logs, the
controllers' bar chart from the evaluation runs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from avsignal.config import ARMS
from avsignal.measures.metrics import ci95


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def learning_figures(logs: dict[str, pd.DataFrame], out: Path, suffix: str = "",
                     window: int = 240, block_s: float = 15.0) -> list[str]:
    """Fig. 2 (waiting per lane; average cumulative reward) and Fig. 3 (queue per lane),
    files named ``fig*{suffix}.png``."""
    plt = _plt()
    names = []
    for fname, prefix, ylabel in (
            (f"fig2_waiting{suffix}.png", "waiting_", "average waiting time [s]"),
            (f"fig3_queues{suffix}.png", "queue_", "average queue length [veh]")):
        fig, axes = plt.subplots(1, len(logs), figsize=(5.2 * len(logs), 3.4), dpi=110,
                                 sharey=True, squeeze=False)
        for ax, (name, log) in zip(axes[0], logs.items()):
            hours = (log["block"] + 1) * block_s / 3600.0
            roll = dict(window=min(window, len(log)), min_periods=1)
            for j in ARMS:
                ax.plot(hours, log[f"{prefix}{j}"].rolling(**roll).mean(), lw=1,
                        label=f"lane {j}")
            ax.set(title=name, xlabel="training [simulated h]")
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel(ylabel)
        axes[0][0].legend(ncol=2, fontsize=8)
        fig.suptitle(f"{ylabel} over training (running mean of {window} blocks)", fontsize=10)
        fig.tight_layout()
        fig.savefig(out / fname)
        plt.close(fig)
        names.append(fname)
    fig, ax = plt.subplots(figsize=(7, 3.4), dpi=110)
    for (name, log), style in zip(logs.items(), ("-", "--", ":", "-.")):
        hours = (log["block"] + 1) * block_s / 3600.0
        ax.plot(hours, log["average_cumulative_reward"], lw=1.2, ls=style, label=name)
    ax.set(xlabel="training [simulated h]", ylabel="average cumulative reward [veh / block]",
           title="average cumulative reward over training")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"fig2_reward{suffix}.png")
    plt.close(fig)
    return names + [f"fig2_reward{suffix}.png"]


def controller_figure(runs: pd.DataFrame, studies: list[str], out: Path) -> str:
    """Waiting time and u2 per controller and scenario, means with 95 % CIs."""
    plt = _plt()
    cols = ["waiting [s]", "AV u2", "HDV u2", "HDV fuel [g]"]
    fig, axes = plt.subplots(1, len(cols), figsize=(4.0 * len(cols), 3.4), dpi=110)
    controllers = list(dict.fromkeys(runs["controller"]))
    width = 0.8 / len(studies)
    for ax, col in zip(axes, cols):
        for i, st in enumerate(studies):
            means, halves = [], []
            for c in controllers:
                m, h = ci95(runs.loc[(runs["study"] == st) & (runs["controller"] == c), col])
                means.append(m)
                halves.append(0.0 if not math.isfinite(h) else h)
            x = np.arange(len(controllers)) + (i - (len(studies) - 1) / 2) * width
            ax.bar(x, means, width, yerr=halves, capsize=2, label=st)
        ax.set_xticks(np.arange(len(controllers)), controllers, rotation=30, fontsize=8)
        ax.set_title(col, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "controllers.png")
    plt.close(fig)
    return "controllers.png"
