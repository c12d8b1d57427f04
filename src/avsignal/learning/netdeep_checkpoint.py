"""Checkpoints of ``avsignal train --net --agent dqn|ppo`` (the shared network), for
``--resume``.

A checkpoint falls at an episode's start between two updates, every
``training.checkpoint_every`` blocks (a multiple of the episode and, for PPO, of its
rollout, as the scenario checks), and at the budget's end: the state the built-in net's
deep training saves (:func:`avsignal.learning.deep_training.save_state`: ``blockNNNNNNN.zip``, the
network and its optimiser in SB3's format, read back weights only; ``.npz``, torch's
generator and DQN's replay buffer, kept by the two newest; ``.json``, SB3's counters and
the generators' states), its JSON (schema ``avsignal.net-deep-checkpoint`` 1) headed by
the run: the seed, the net's and routes' sha256, the setup and the scenario. Resuming
checks them (only the budget ``training.blocks`` may change) and refuses a checkpoint
whose last episode the budget cut short: SUMO cannot go on inside an episode, so a run
resumed there would not be the run never stopped.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from avsignal.config import ConfigError, Scenario, short, stored_scenario
from avsignal.files import newest_checkpoint
from avsignal.learning.deep_training import (
    check_resumed_budget,
    first_difference,
    restore_state,
    save_state,
)

NET_DEEP_CHECKPOINT_SCHEMA = "avsignal.net-deep-checkpoint"
NET_DEEP_CHECKPOINT_VERSION = 1
MAX_CHECKPOINT_JSON_BYTES = 16 << 20  # [bytes] ~0.1 MB: the generators' states and the run
_SB3_COUNTS = ("num_timesteps", "n_updates", "n_calls", "episode_num")


def save_net_checkpoint(model, out: Path, sc: Scenario, seed: int, run: dict, block: int,
                        episode: int) -> None:
    """``out/checkpoints/blockNNNNNNN.*`` of the run at ``block`` (``episode`` begun)."""
    save_state(model, out / "checkpoints" / f"block{block:07d}", {
        "schema": NET_DEEP_CHECKPOINT_SCHEMA, "schema_version": NET_DEEP_CHECKPOINT_VERSION,
        "run": run, "scenario": sc.to_dict(), "seed": seed, "block": block,
        "episode": episode})


def _mismatch(data: dict, sc: Scenario, seed: int, run: dict, where: str) -> str:
    """How the checkpoint ``data`` differs from this run ('' if not, the budget aside)."""
    if data.get("seed") != seed:
        return f"seed {short(data.get('seed'))}, not {seed}"
    stored: Any = data.get("run") if isinstance(data.get("run"), dict) else {}
    for key, name in (("net_sha256", "the net file"), ("routes_sha256", "the routes file")):
        if stored.get(key) != run[key]:
            return f"{name} differs"
    made = stored_scenario(data.get("scenario"), where)
    grown = replace(made, training=replace(made.training, blocks=sc.training.blocks))
    if grown != sc:
        return f"{first_difference(grown, sc)} differs"
    theirs = stored.get("setup") if isinstance(stored.get("setup"), dict) else {}
    for key in run["setup"]:
        if theirs.get(key) != run["setup"][key]:
            return f"setup.{key} differs"
    return ""


def load_net_checkpoint(out: Path, sc: Scenario, seed: int, run: dict, signals: int
                        ) -> tuple[Path, dict]:
    """The newest checkpoint of ``out`` (its stem, its JSON), checked: made by this run
    (``seed``, ``run`` of :func:`avsignal.learning.netpolicy.net_identity`, ``sc`` but its budget)
    of ``signals`` signals, at the start of an episode within ``sc``'s budget, and, for
    DQN, with the same exploration (it lasts min(deep.dqn_exploration_blocks,
    training.blocks) blocks). Reads only; a one-line ConfigError otherwise."""
    newest, where, data = newest_checkpoint(out, MAX_CHECKPOINT_JSON_BYTES)
    if not isinstance(data, dict) or data.get("schema") != NET_DEEP_CHECKPOINT_SCHEMA or \
            data.get("schema_version") != NET_DEEP_CHECKPOINT_VERSION:
        raise ConfigError(f"{where}: must be a net deep-agent checkpoint, version "
                          f"{NET_DEEP_CHECKPOINT_VERSION}")
    why = _mismatch(data, sc, seed, run, where)
    if why:
        raise ConfigError(f"{where}: was made with another net, configuration or seed "
                          f"({why})")
    block, episode, counts = data.get("block"), data.get("episode"), data.get("sb3")
    per, total = sc.training.episode_blocks, sc.training.blocks
    if not (type(block) is int and block >= 1 and type(episode) is int
            and episode == -(-block // per) and isinstance(counts, dict)
            and all(type(counts.get(k)) is int and counts[k] >= 0 for k in _SB3_COUNTS)
            and counts["num_timesteps"] == block * signals
            and type(counts.get("exploration_rate")) is float
            and isinstance(data.get("rng"), dict)):
        raise ConfigError(f"{where}: must be a consistent checkpoint (block, episode, sb3 "
                          "counters, rng)")
    if block > total:
        raise ConfigError(f"training.blocks={total}: must be >= the {block} blocks the run "
                          "has done (--resume goes on, never back)")
    if block % per:
        raise ConfigError(f"--resume=True: the run's last episode ran {block % per} of its "
                          f"{per} blocks (its budget ended it), so going on would not be the "
                          "run never stopped; train again with --overwrite")
    check_resumed_budget(sc, stored_scenario(data["scenario"], where).training.blocks)
    return newest.with_suffix(""), data


def restore_net_checkpoint(model, stem: Path, data: dict) -> None:
    """``model`` as at checkpoint ``stem`` (:func:`avsignal.learning.deep_training.restore_state`);
    a one-line ConfigError if its files do not fit it."""
    try:
        restore_state(model, stem, data)
    except ConfigError:
        raise
    except (OSError, KeyError, IndexError, TypeError, ValueError, RuntimeError) as exc:
        why = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise ConfigError(f"--resume={str(stem.with_suffix('.json'))!r}: must be a "
                          f"consistent checkpoint with its .zip and .npz ({why})") from None
