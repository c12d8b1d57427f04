"""Training the delayed-action Q-learning agent on the environment, with exact resume.

The paper trains one infinite-horizon run from an empty intersection
(``training.episode_blocks`` = 0); episodes are supported too. A training run directory
holds ``policy.json``, ``training.csv`` (one row per block), the learning-curve figures,
``summary.json`` and ``checkpoints/``.

Resume is exact: a checkpoint holds the agent (Q-table, step count, its generator's state)
and the actions taken since the current episode started; ``--resume`` rebuilds that episode
and replays those actions (SUMO is deterministic for one seed), then learns on. A resumed
training therefore writes the same ``policy.json`` as an uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from avsignal.config import (
    Agent,
    ConfigError,
    PathError,
    RewardKind,
    Scenario,
    check_longest_run,
    check_seed,
    reason,
    run_blocks,
    stored_scenario,
)
from avsignal.files import (
    atomic_write,
    csv_prefix,
    newest_checkpoint,
    out_path,
    prepare_run_dir,
)
from avsignal.kernel.loop import rng_streams
from avsignal.kernel.sumo import sumo_version
from avsignal.learning.env import AVSignalEnv, episode_seed
from avsignal.learning.qlearning import (
    MAX_POLICY_BYTES,
    MAX_Q,
    QLearningAgent,
    QTable,
    generator_from_state,
    save_policy,
)
from avsignal.measures.metrics import write_json
from avsignal.signals.protocol import ARMS

CHECKPOINT_SCHEMA = "avsignal.checkpoint"
CHECKPOINT_VERSION = 1
COLUMNS = (["block", "episode", "action", "reward", "cumulative_reward",
            "average_cumulative_reward"]
           + [f"waiting_{j}" for j in ARMS] + ["mean_waiting"]
           + [f"queue_{j}" for j in ARMS] + ["epsilon", "td_error"])


@dataclass
class TrainState:
    """Where a training run stands (what a checkpoint stores besides the agent)."""

    block: int = 0  # next training block to run
    episode: int = 0
    episode_start: int = 0  # training block at which the current episode started
    cumulative_reward: float = 0.0

    def episode_length(self, sc: Scenario) -> int:
        t = sc.training
        return t.episode_blocks or t.blocks


def _checkpoint(path: Path, sc: Scenario, seed: int, st: TrainState,
                agent: QLearningAgent, actions: list[int]) -> None:
    data = {
        "schema": CHECKPOINT_SCHEMA, "schema_version": CHECKPOINT_VERSION,
        "scenario": sc.to_dict(), "seed": seed,
        "block": st.block, "episode": st.episode, "episode_start": st.episode_start,
        "cumulative_reward": st.cumulative_reward, "episode_actions": actions,
        "agent": {"steps": agent.steps, "rng": agent.rng.bit_generator.state,
                  "q": agent.table.to_json()},
    }
    atomic_write(path, json.dumps(data) + "\n")


def _int_in(value, lo: int, hi: int) -> bool:
    return type(value) is int and lo <= value <= hi


def _load_checkpoint(run_dir: Path, sc: Scenario, seed: int):
    """The last checkpoint, checked before anything is built from it (size, strict JSON,
    schema, configuration and seed, every count, action, Q-value and the generator)."""
    _, where, data = newest_checkpoint(run_dir, MAX_POLICY_BYTES)
    if not isinstance(data, dict) or data.get("schema") != CHECKPOINT_SCHEMA or \
            type(data.get("schema_version")) is not int or \
            data["schema_version"] != CHECKPOINT_VERSION:
        raise ConfigError(f"{where}: must be an avsignal checkpoint, version "
                          f"{CHECKPOINT_VERSION}")
    made = stored_scenario(data.get("scenario"), where)
    # the budget may grow on resume (an infinite-horizon run goes on); nothing else may
    same = replace(made, training=replace(made.training, blocks=sc.training.blocks)) == sc
    block: Any = data.get("block")  # JSON values (Any): each is checked before its use
    if not same or type(data.get("seed")) is not int or data["seed"] != seed or \
            not _int_in(block, 1, sc.training.blocks):
        raise ConfigError(f"{where}: was made with another configuration or seed")
    start: Any
    episode: Any
    agent: Any
    start, episode, agent = data.get("episode_start"), data.get("episode"), data.get("agent")
    actions: Any = data.get("episode_actions")
    reward: Any = data.get("cumulative_reward")
    ok = (_int_in(start, 0, block) and _int_in(episode, 0, block)
          and isinstance(actions, list) and len(actions) == block - start
          and all(a in (0, 1) and type(a) is int for a in actions)
          and type(reward) in (int, float) and math.isfinite(reward)
          and abs(reward) <= MAX_Q * block
          and isinstance(agent, dict) and _int_in(agent.get("steps"), block, block))
    if not ok:
        raise ConfigError(f"{where}: must be a consistent checkpoint (block, episode, "
                          "episode_start, episode_actions, cumulative_reward, agent.steps)")
    d, n_bins = sc.timing.delay_blocks, len(sc.qlearning.count_edges)
    table = QTable.from_json(agent.get("q"), where, n_bins, d)
    rng = generator_from_state(agent.get("rng"), f"{where}: agent.rng")
    st = TrainState(block, episode, start, float(reward))
    return st, rng, table, agent["steps"], list(actions)


def _row(st: TrainState, action: int, reward: float, rec, epsilon: float, td: float) -> dict:
    row = {"block": st.block, "episode": st.episode, "action": action, "reward": reward,
           "cumulative_reward": st.cumulative_reward,
           "average_cumulative_reward": st.cumulative_reward / (st.block + 1)}
    row.update({f"waiting_{j}": w for j, w in zip(ARMS, rec.waiting)})
    row["mean_waiting"] = rec.mean_waiting
    row.update({f"queue_{j}": q for j, q in zip(ARMS, rec.queues)})
    row.update(epsilon=epsilon, td_error=td)
    return row


def _csv_rows(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    for r in rows:
        w.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def train(sc: Scenario, seed: int, out: Path, resume: bool = False, overwrite: bool = False,
          progress: bool = True) -> dict:
    """Train on ``sc`` with ``seed`` into ``out``; returns the training summary."""
    if sc.training.agent is not Agent.QLEARNING:
        raise ConfigError(f"training.agent={sc.training.agent.value!r}: must be qlearning "
                          "here (avsignal.learning.deep_training.train_deep trains the others)")
    return guarded(_train, sc, seed, out, resume, overwrite, progress)


def guarded(trainer, sc: Scenario, seed: int, out: Path, *args) -> dict:
    """``trainer(sc, seed, out, *args)`` once the seed and the longest single run (an
    episode, or the whole budget) are checked; a file-system error as a PathError."""
    out = out_path(out)
    check_seed(seed)
    check_longest_run(sc.training, sc.timing.block, lambda d: run_blocks(sc, d))
    try:
        return trainer(sc, seed, out, *args)
    except OSError as exc:
        raise PathError(f"--out={str(out)!r}: the training could not be written "
                        f"({reason(exc)})") from None


def logged_before(out: Path, block: int) -> str:
    """training.csv's header and its first ``block`` rows, where a resume goes on from."""
    return csv_prefix(out / "training.csv", block, ",".join(COLUMNS) + "\n",
                      f"the checkpoint at block {block}")


def _train(sc: Scenario, seed: int, out: Path, resume: bool, overwrite: bool,
           progress: bool) -> dict:
    prepare_run_dir(out, resume, overwrite)
    if resume:
        st, rng, table, steps, actions = _load_checkpoint(out, sc, seed)
        agent = QLearningAgent(sc.qlearning, sc.timing.delay_blocks, rng, table, steps)
        logged = logged_before(out, st.block)
    else:
        st, actions = TrainState(), []
        agent = QLearningAgent(sc.qlearning, sc.timing.delay_blocks, rng_streams(seed)["agent"])
        logged = ",".join(COLUMNS) + "\n"
    total, ep_len, every = sc.training.blocks, st.episode_length(sc), sc.training.checkpoint_every
    env = AVSignalEnv(sc, seed=seed, episode_blocks=ep_len)
    env.episode = st.episode - 1
    wall0 = time.perf_counter()
    pending_rows: list[dict] = []
    try:
        obs, info = env.reset()
        for a in actions:  # exact replay of the current episode up to the checkpoint
            obs, *_ = env.step(a)
        assert env.loop is not None, "reset() began an episode (so does each reset below)"
        state = agent.state(env.loop.observation.queues, env.loop.observation.pending)
        bar: Any = range(st.block, total)
        if progress:
            from tqdm import tqdm

            bar = tqdm(bar, initial=st.block, total=total, unit="block",
                       desc=f"train {sc.name} seed{seed}")
        recent: list[float] = []
        for _ in bar:
            epsilon = agent.epsilon  # the rate this block's action was drawn with
            action = agent.act(state)
            obs, reward, _, truncated, info = env.step(action)
            nxt = env.loop.observation
            next_state = agent.state(nxt.queues, nxt.pending)
            td = agent.learn(state, action, reward, next_state)
            st.cumulative_reward += reward
            pending_rows.append(_row(st, action, reward, env.loop.blocks[-1], epsilon, td))
            actions.append(action)
            recent = (recent + [reward])[-240:]
            st.block += 1
            state = next_state
            if progress:
                bar.set_postfix(reward=f"{np.mean(recent):+.2f}", eps=f"{agent.epsilon:.3f}")
            if truncated and st.block < total:
                st.episode += 1
                st.episode_start, actions = st.block, []
                env.reset()
                o = env.loop.observation
                state = agent.state(o.queues, o.pending)
            if st.block % every == 0 or st.block == total:
                logged += _csv_rows(pending_rows)
                pending_rows = []
                atomic_write(out / "training.csv", logged)
                _checkpoint(out / "checkpoints" / f"block{st.block:07d}.json", sc, seed, st,
                            agent, actions)
    finally:
        env.close()
    wall = time.perf_counter() - wall0
    seeds = [episode_seed(seed, e) for e in range(st.episode + 1)]
    training = {"seed": seed, "blocks": total, "episode_blocks": sc.training.episode_blocks,
                "episodes": st.episode + 1, "episode_seeds": seeds,
                "simulated_hours": total * sc.timing.block / 3600.0}
    save_policy(out / "policy.json", agent.table, sc, training, sumo_version())
    log = pd.read_csv(out / "training.csv")
    summary = learning_summary(log)
    summary.update(training=training, wall_seconds_this_session=wall,
                   states_visited=len(agent.table.values))
    write_json(out / "summary.json", summary)
    learning_figures(log, out, sc.name,
                     unit="s" if sc.reward.kind is RewardKind.WAITING else "veh")
    return summary


def learning_summary(log: pd.DataFrame) -> dict:
    """The learning curve's first and last 10 % (reward, waiting time, queue)."""
    n = max(1, len(log) // 10)
    first, last = log.iloc[:n], log.iloc[-n:]
    queue = [f"queue_{j}" for j in ARMS]

    def part(df):
        return {"reward": float(df["reward"].mean()),
                "mean_waiting": float(df["mean_waiting"].mean()),
                "queue": float(df[queue].sum(axis=1).mean())}

    return {"blocks_logged": int(len(log)), "first_10pct": part(first), "last_10pct": part(last)}


def learning_figures(log: pd.DataFrame, out: Path, name: str, window: int = 240,
                     unit: str = "veh") -> None:
    """The paper's Fig. 2 (waiting time per lane, average cumulative reward) and Fig. 3
    (queue length per lane) over training, as PNG; running means over ``window`` blocks.
    ``unit``: the reward's (``reward.kind``: s for waiting, else veh)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hours = (log["block"] + 1) * 15.0 / 3600.0
    roll = dict(window=min(window, max(1, len(log))), min_periods=1)
    panels = [
        ("fig2_waiting.png", "average waiting time [s]", [f"waiting_{j}" for j in ARMS]),
        ("fig3_queues.png", "average queue length [veh]", [f"queue_{j}" for j in ARMS]),
    ]
    for fname, ylabel, cols in panels:
        fig, ax = plt.subplots(figsize=(7, 3.5), dpi=110)
        for j, c in zip(ARMS, cols):
            ax.plot(hours, log[c].rolling(**roll).mean(), label=f"lane {j}", lw=1)
        ax.set(xlabel="training time [simulated h]", ylabel=ylabel, title=f"{name}: {ylabel}")
        ax.legend(ncol=4, fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / fname)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=110)
    ax.plot(hours, log["average_cumulative_reward"], lw=1, label="cumulative / blocks")
    ax.plot(hours, log["reward"].rolling(**roll).mean(), lw=1, label=f"running mean ({window})")
    ax.set(xlabel="training time [simulated h]", ylabel=f"reward [{unit} / block]",
           title=f"{name}: average cumulative reward")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig2_reward.png")
    plt.close(fig)
