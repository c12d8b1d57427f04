"""Checkpoints of ``avsignal train --net`` (the tabular learners), for ``--resume``.

A checkpoint is written after each episode, when the net is empty again: episode e + 1
starts from scratch on its own seed, so resuming there is exact (the same policy and
training.csv bytes as a run never stopped). It is JSON (schema ``avsignal.net-checkpoint``
1): the run's configuration (checked on resume: only the budget ``training.blocks`` may
grow), the blocks done, the episodes' seeds, and per signal its table, its step count and
its generator's state.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from avsignal.config import ConfigError
from avsignal.files import atomic_write, newest_checkpoint
from avsignal.learning.qlearning import (
    MAX_POLICY_BYTES,
    QLearningAgent,
    QTable,
    generator_from_state,
)

CHECKPOINT_SCHEMA = "avsignal.net-checkpoint"
CHECKPOINT_VERSION = 1


@dataclass
class Progress:
    """Where a net training stands at an episode's end."""

    done: int  # training blocks run
    episode: int  # episodes run
    seeds: list[int]  # their SUMO seeds


def save_checkpoint(out: Path, config: dict, progress: Progress,
                    agents: dict[str, QLearningAgent]) -> Path:
    """``out/checkpoints/blockNNNNNNN.json``, written atomically."""
    data = {"schema": CHECKPOINT_SCHEMA, "schema_version": CHECKPOINT_VERSION,
            "config": config, "done": progress.done, "episode": progress.episode,
            "episode_seeds": progress.seeds,
            "signals": [{"tl_id": tl, "steps": a.steps, "rng": a.rng.bit_generator.state,
                         "q": a.table.to_json()} for tl, a in agents.items()]}
    path = out / "checkpoints" / f"block{progress.done:07d}.json"
    atomic_write(path, json.dumps(data) + "\n")
    return path


def load_checkpoint(out: Path, config: dict, agents: dict[str, QLearningAgent],
                    n_bins: int, shapes: dict[str, tuple[int, int, tuple[int, ...]]]
                    ) -> Progress:
    """The last checkpoint of ``out`` restored into ``agents`` (their tables, steps and
    generators), after checking it: made with ``config`` (the budget aside), one entry per
    signal (``shapes``: its state's count entries, its actions and the bounds of the
    state's integers after them), every count consistent.
    A one-line ConfigError otherwise."""
    _, where, data = newest_checkpoint(out, MAX_POLICY_BYTES)
    if not isinstance(data, dict) or data.get("schema") != CHECKPOINT_SCHEMA or \
            data.get("schema_version") != CHECKPOINT_VERSION:
        raise ConfigError(f"{where}: must be a net training checkpoint, version "
                          f"{CHECKPOINT_VERSION}")
    if data.get("config") != config:
        raise ConfigError(f"{where}: was made with another net, configuration or seed")
    done: Any = data.get("done")  # JSON values (Any): each is checked before its use
    episode: Any = data.get("episode")
    seeds: Any = data.get("episode_seeds")
    stored: Any = data.get("signals")
    ok = (type(done) is int and done >= 1 and type(episode) is int and 1 <= episode <= done
          and isinstance(seeds, list) and len(seeds) == episode
          and all(type(s) is int for s in seeds)
          and isinstance(stored, list) and [s.get("tl_id") if isinstance(s, dict) else None
                                            for s in stored] == list(agents))
    if not ok:
        raise ConfigError(f"{where}: must be a consistent checkpoint (done, episode, "
                          "episode_seeds, one entry per signal in order)")
    for s in stored:
        tl, agent = s["tl_id"], agents[s["tl_id"]]
        if type(s.get("steps")) is not int or s["steps"] != done:
            raise ConfigError(f"{where}: signal {tl!r}: steps must be {done}, the blocks done")
        lanes, n_actions, tail = shapes[tl]
        agent.table = QTable.from_json(s.get("q"), f"{where}: signal {tl!r}", n_bins,
                                       agent.delay_blocks, lanes, n_actions, tail)
        agent.steps = done
        agent.rng = generator_from_state(s.get("rng"), f"{where}: signal {tl!r}: rng")
    return Progress(done, episode, list(seeds))
