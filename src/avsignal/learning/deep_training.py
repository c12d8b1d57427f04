"""Training a stable-baselines3 agent (``training.agent`` = dqn | ppo), with exact resume.

The run directory is the tabular agent's: ``policy.json`` (schema
``avsignal.deep-policy``, naming ``model.zip``, SB3's format),
``training.csv`` (one row per block), the learning-curve figures, ``summary.json`` and
``checkpoints/``. policy.json carries the sha256 of the weights, not of the zip (whose
pickled SB3 metadata holds wall-clock times), so one seed gives an identical policy.json.
A checkpoint falls at an episode's start between two updates
(``training.checkpoint_every``, a multiple of the episode): ``blockNNNNNNN.zip`` (the
network and the optimiser, SB3's format, read back weights only), ``blockNNNNNNN.json``
(counters, the generators' states) and ``blockNNNNNNN.npz`` (torch's generator and, for
DQN, the replay buffer; the two newest checkpoints keep theirs). ``--resume`` rebuilds
the model from the newest and learns on: the same ``policy.json``, ``training.csv`` and
weights as an uninterrupted training (tested).

stable-baselines3 draws from numpy's and torch's global generators; they are seeded from
the run seed (``seed=`` of SB3) and their states are checkpointed, so runs reproduce.
"""

from __future__ import annotations

import json
import math
import random
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

import avsignal
from avsignal.config import (
    Agent,
    ConfigError,
    RewardKind,
    Scenario,
    short,
    stored_scenario,
)
from avsignal.files import atomic_write, newest_checkpoint, prepare_run_dir
from avsignal.kernel.sumo import sumo_version
from avsignal.learning.deep import (
    OPTIMIZER_MEMBER,
    POLICY_MEMBER,
    AgentView,
    make_model,
    read_weights,
    require_sb3,
)
from avsignal.learning.deep import save_model as save_zip
from avsignal.learning.deep_controller import (
    DEEP_POLICY_SCHEMA,
    DEEP_POLICY_VERSION,
    MAX_DEEP_JSON_BYTES,
)
from avsignal.learning.env import AVSignalEnv, episode_seed
from avsignal.learning.training import (
    COLUMNS,
    TrainState,
    _csv_rows,
    _row,
    guarded,
    learning_figures,
    learning_summary,
    logged_before,
)
from avsignal.measures.metrics import write_json

DEEP_CHECKPOINT_SCHEMA = "avsignal.deep-checkpoint"
DEEP_VERSION = 1
MODEL_FILE = "model.zip"
# the checkpoints that keep their NPZ (the replay buffer: up to ~1 MB each): the newest
# resumes; the one before it, if the newest was lost
KEEP_NPZ = 2
_REPLAY = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


@dataclass
class _Run:
    """What the callback writes as the model learns."""

    sc: Scenario
    seed: int
    out: Path
    st: TrainState
    logged: str
    rows: list
    bar: object = None
    resumed_at: int = -1  # [blocks] the checkpoint resumed from (not written again)


def _make_callback(run: _Run):
    from stable_baselines3.common.callbacks import BaseCallback

    class DeepTrainingCallback(BaseCallback):
        """One training.csv row per block; a checkpoint at each due rollout start (the
        last update done, the next rollout not begun)."""

        def _on_step(self) -> bool:
            st, rec = run.st, self.locals["infos"][0]["record"]
            # DQN's exploration rate this block's action was drawn with (uniform before
            # its first gradient step); PPO samples its policy instead: nan
            eps = getattr(self.model, "exploration_rate", math.nan)
            if st.block < getattr(self.model, "learning_starts", -1):
                eps = 1.0
            st.cumulative_reward += rec.reward
            run.rows.append(_row(st, int(self.locals["actions"][0]), rec.reward, rec,
                                 float(eps), math.nan))
            st.block += 1
            if self.locals["dones"][0]:  # truncated: the vector env began the next one
                st.episode += 1
                st.episode_start = st.block
            if run.bar is not None:
                run.bar.update(1)
            return True

        def _on_rollout_start(self) -> None:
            b = run.st.block
            if b and b % run.sc.training.checkpoint_every == 0 and b != run.resumed_at:
                _checkpoint(run, self.model)

    return DeepTrainingCallback()


def _flush(run: _Run) -> None:
    run.logged += _csv_rows(run.rows)
    run.rows = []
    atomic_write(run.out / "training.csv", run.logged)


def _checkpoint(run: _Run, model) -> None:
    """training.csv so far, then the checkpoint (:func:`save_state`)."""
    _flush(run)
    save_state(model, run.out / "checkpoints" / f"block{run.st.block:07d}", {
        "schema": DEEP_CHECKPOINT_SCHEMA, "schema_version": DEEP_VERSION,
        "scenario": run.sc.to_dict(), "seed": run.seed, "block": run.st.block,
        "episode": run.st.episode, "cumulative_reward": run.st.cumulative_reward})


def save_state(model, stem: Path, header: dict) -> None:
    """Checkpoint ``stem``: the model's zip, its NPZ and (last: it marks the checkpoint
    complete) its JSON, ``header`` then SB3's counters and the generators' states; the
    NPZ of all but the :data:`KEEP_NPZ` newest checkpoints beside it removed. (Also the
    net's, :mod:`avsignal.learning.netdeep_checkpoint`.)"""
    import torch

    save_zip(model, stem.with_suffix(".zip"))
    arrays = {"torch_rng": torch.get_rng_state().numpy()}
    buf = getattr(model, "replay_buffer", None)
    if buf is not None:
        arrays |= {k: getattr(buf, k) for k in _REPLAY}
        arrays |= {"pos": np.array(buf.pos), "full": np.array(buf.full)}
    _save_npz(stem.with_suffix(".npz"), arrays)
    legacy = np.random.get_state()
    py = random.getstate()
    data = {
        **header,
        "sb3": {"num_timesteps": int(model.num_timesteps), "n_updates": int(model._n_updates),
                "n_calls": int(getattr(model, "_n_calls", 0)),
                "episode_num": int(model._episode_num),
                # DQN's rate for the next action (it is set after each step)
                "exploration_rate": float(getattr(model, "exploration_rate", 0.0))},
        "rng": {"numpy": [legacy[0], legacy[1].tolist(), *map(_plain, legacy[2:])],
                "python": [py[0], list(py[1]), py[2]],
                "action_space": model.action_space.np_random.bit_generator.state},
    }
    atomic_write(stem.with_suffix(".json"), json.dumps(data) + "\n")
    for old in sorted(stem.parent.glob("block*.npz"))[:-KEEP_NPZ]:
        old.unlink()


def first_difference(a, b, prefix: str = "") -> str:
    """The dotted name of the first configuration field where ``a`` and ``b`` differ."""
    import dataclasses

    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if x != y:
            if dataclasses.is_dataclass(x):
                return first_difference(x, y, f"{prefix}{f.name}.")
            return f"{prefix}{f.name}"
    return prefix.rstrip(".") or "the configuration"


def _plain(x):
    return x.item() if isinstance(x, np.generic) else x


def _save_npz(path: Path, arrays: dict) -> None:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(path, buf.getvalue())


def restore_state(model, stem: Path, data: dict) -> None:
    """The model, its optimiser, its counters and every generator as at checkpoint
    ``stem`` (:func:`save_state`; ``data``, its JSON)."""
    import torch

    where = f"--resume={str(stem.with_suffix('.zip'))!r}"
    policy, optim = read_weights(stem.with_suffix(".zip"), where,
                                 (POLICY_MEMBER, OPTIMIZER_MEMBER))
    model.policy.load_state_dict(policy)
    model.policy.optimizer.load_state_dict(optim)
    s = data["sb3"]
    model.num_timesteps, model._n_updates = s["num_timesteps"], s["n_updates"]
    model._episode_num = s["episode_num"]
    if hasattr(model, "_n_calls"):
        model._n_calls, model.exploration_rate = s["n_calls"], s["exploration_rate"]
    with np.load(stem.with_suffix(".npz"), allow_pickle=False) as z:
        torch.set_rng_state(torch.from_numpy(z["torch_rng"].copy()))
        buf = getattr(model, "replay_buffer", None)
        if buf is not None:
            for k in _REPLAY:
                getattr(buf, k)[...] = z[k]
            buf.pos, buf.full = int(z["pos"]), bool(z["full"])
    r = data["rng"]
    np.random.set_state((r["numpy"][0], np.array(r["numpy"][1], dtype=np.uint32),
                         *r["numpy"][2:]))
    random.setstate((r["python"][0], tuple(r["python"][1]), r["python"][2]))
    model.action_space.np_random.bit_generator.state = r["action_space"]


def _load_checkpoint(out: Path, sc: Scenario, seed: int) -> tuple[Path, dict]:
    newest, where, data = newest_checkpoint(out, MAX_DEEP_JSON_BYTES)
    if not isinstance(data, dict) or data.get("schema") != DEEP_CHECKPOINT_SCHEMA or \
            data.get("schema_version") != DEEP_VERSION:
        raise ConfigError(f"{where}: must be an avsignal deep-agent checkpoint, version "
                          f"{DEEP_VERSION}")
    made = stored_scenario(data.get("scenario"), where)
    block = data.get("block")
    # the budget may grow on resume, as the tabular agent's; nothing else may
    grown = replace(made, training=replace(made.training, blocks=sc.training.blocks))
    if data.get("seed") != seed:
        why = f"seed {short(data.get('seed'))}, not {seed}"
    elif grown != sc:
        why = f"{first_difference(grown, sc)} differs"
    elif type(block) is not int or not 0 < block <= sc.training.blocks:
        why = f"at block {short(block)}, beyond training.blocks={sc.training.blocks}"
    else:
        why = ""
    if why:
        raise ConfigError(f"{where}: was made with another configuration or seed ({why})")
    check_resumed_budget(sc, made.training.blocks)
    return newest.with_suffix(""), data


def check_resumed_budget(sc: Scenario, was: int) -> None:
    """A ConfigError if resuming a run of ``was`` blocks with ``sc``'s budget would not be
    the run never stopped: DQN explores over min(deep.dqn_exploration_blocks,
    training.blocks), so its budget may change only where both are past that."""
    total, explore = sc.training.blocks, sc.deep.dqn_exploration_blocks
    if sc.training.agent is Agent.DQN and was != total and min(was, total) < explore:
        raise ConfigError(f"training.blocks={total}: must be the run's {was} on --resume "
                          f"unless both are >= deep.dqn_exploration_blocks ({explore}): DQN "
                          "explores over the smaller of the two, so another budget would "
                          "not be the run never stopped")


def train_deep(sc: Scenario, seed: int, out: Path, resume: bool = False,
               overwrite: bool = False, progress: bool = True) -> dict:
    """Train ``sc.training.agent`` (dqn | ppo) on ``sc`` with ``seed`` into ``out``;
    returns the training summary."""
    if sc.training.agent is Agent.QLEARNING:
        raise ConfigError("training.agent='qlearning': must be dqn or ppo here "
                          "(avsignal.learning.training.train trains the paper's agent)")
    require_sb3(sc.training.agent)
    return guarded(_train_deep, sc, seed, out, resume, overwrite, progress)


def _train_deep(sc: Scenario, seed: int, out: Path, resume: bool, overwrite: bool,
                progress: bool) -> dict:
    prepare_run_dir(out, resume, overwrite)
    total = sc.training.blocks
    env = AgentView(AVSignalEnv(sc, seed=seed, episode_blocks=sc.training.episode_blocks,
                                observation=sc.deep.observation.value))
    try:
        if resume:
            stem, data = _load_checkpoint(out, sc, seed)
            st = TrainState(data["block"], data["episode"], data["block"],
                            float(data["cumulative_reward"]))
            run = _Run(sc, seed, out, st, logged_before(out, st.block), [])
            env.unwrapped.episode = st.episode - 1  # learn() resets into episode st.episode
            model = make_model(sc, env, seed=None)
            restore_state(model, stem, data)
            run.resumed_at = st.block
        else:
            run = _Run(sc, seed, out, TrainState(), ",".join(COLUMNS) + "\n", [])
            model = make_model(sc, env, seed=seed)
        wall0 = time.perf_counter()
        if progress:
            from tqdm import tqdm

            run.bar = tqdm(initial=run.st.block, total=total, unit="block",
                           desc=f"train {sc.training.agent.value} {sc.name} seed{seed}")
        try:
            model.learn(total - run.st.block, callback=_make_callback(run),
                        reset_num_timesteps=not resume)
        finally:
            if run.bar is not None:
                run.bar.close()
        if run.st.block % sc.training.checkpoint_every == 0:
            _checkpoint(run, model)
        _flush(run)
    finally:
        env.close()
    wall = time.perf_counter() - wall0
    # the episodes begun: the finished ones, and the last one if the budget cut it short
    episodes = run.st.episode + (run.st.block > run.st.episode_start)
    training = {"seed": seed, "blocks": total, "episode_blocks": sc.training.episode_blocks,
                "episodes": episodes,
                "episode_seeds": [episode_seed(seed, e) for e in range(episodes)],
                "simulated_hours": total * sc.timing.block / 3600.0}
    digest = save_zip(model, out / MODEL_FILE)  # the weights' sha256
    save_policy(out / "policy.json", sc, training, digest)
    log = pd.read_csv(out / "training.csv")
    summary = learning_summary(log)
    summary.update(training=training, wall_seconds_this_session=wall,
                   agent=sc.training.agent.value)
    write_json(out / "summary.json", summary)
    learning_figures(log, out, f"{sc.name} ({sc.training.agent.value})",
                     unit="s" if sc.reward.kind is RewardKind.WAITING else "veh")
    return summary


def policy_json(sc: Scenario, training: dict, digest: str) -> dict:
    import stable_baselines3
    import torch

    return {
        "schema": DEEP_POLICY_SCHEMA, "schema_version": DEEP_POLICY_VERSION,
        "versions": {"avsignal": avsignal.__version__, "sumo": sumo_version(),
                     "stable_baselines3": stable_baselines3.__version__,
                     "torch": torch.__version__},
        "agent": sc.training.agent.value, "scenario": sc.to_dict(), "training": training,
        "model": MODEL_FILE, "weights_sha256": digest,
        "observation": sc.deep.observation.value,
    }


def save_policy(path: Path, sc: Scenario, training: dict, digest: str) -> None:
    atomic_write(path, json.dumps(policy_json(sc, training, digest), indent=1) + "\n")
