"""The paper's tabular agent on a user's net: one independent learner per signal.

Each signal learns delayed-action Q-learning (Section III) on its own information state,
with one action per green phase of its program. The paper's state is the binned count of
each lane's control zone and the d_a pending decisions (four lanes, two actions). On a
user's junction that table grows as bins^lanes (6^8 = 1.7 M states for the four-arm test
net, mostly unvisited after hours of training, and an unvisited state's greedy tie holds
the first green). So the state here is per green phase (choice, policy schema 2): the
binned count (``qlearning.count_edges``) of the vehicles in the control zones of the
lanes that green serves (a lane with a link green in it), then the pending greens; the
paper's pairs are the case of one green per pair. Schema-1 policies (per lane) still load.

The learners share the simulation and nothing else (independent learners, as sumo-rl's
and RESCO's IQL): each gets its own reward from its own lanes, ``reward.kind`` of the
scenario: ``paper``, the drop of its CZ count over the block (Eq. 12 on its lanes), or
``count``, minus its CZ count at the block's end. Episodes of ``training.episode_blocks``
run on seeds drawn from the training seed (``avsignal.env.episode_seed``). The policy is
JSON (schema ``avsignal.net-policy``): per signal its table, with the net's and routes'
sha256.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import avsignal
from avsignal.config import EVALUATION_SEEDS, ConfigError, Reward, Scenario, check_seed, plain
from avsignal.controllers.qlearning import (
    MAX_POLICY_BYTES,
    QLearningAgent,
    QTable,
    State,
    bin_counts,
)
from avsignal.env import episode_seed
from avsignal.files import (
    atomic_write,
    check_out_dir,
    csv_prefix,
    file_sha256,
    out_path,
    prepare_run_dir,
    read_json,
)
from avsignal.netloop import (
    NetLoop,
    NetSetup,
    SignalObservation,
    check_net_reward,
    net_reward,
)
from avsignal.netpolicy import check_trained_for, stored_signals
from avsignal.netspec import SignalSpec, read_signals
from avsignal.sumo import sumo_version

NET_POLICY_SCHEMA = "avsignal.net-policy"
NET_POLICY_VERSION = 2
NET_POLICY_VERSIONS = (1, 2)  # 1: the state per incoming lane; 2: per green phase


def served_lanes(spec: SignalSpec) -> tuple[tuple[int, ...], ...]:
    """Per green phase of ``spec``, the indices (into ``spec.incoming``) of the lanes it
    serves: those with a link green ('G' or 'g') in it."""
    lane = {name: i for i, name in enumerate(spec.incoming)}
    return tuple(tuple(sorted({lane[k.from_lane] for k in spec.links
                               if g.state[k.index] in "Gg"})) for g in spec.greens)


def net_state(counts, pending, edges: tuple[int, ...],
              served: tuple[tuple[int, ...], ...] | None = None) -> State:
    """I_k of one signal, binned: per green phase the vehicles on the lanes it serves
    (``served``; None: per incoming lane, schema 1), then the pending greens."""
    if served is not None:
        counts = [sum(counts[i] for i in lanes) for lanes in served]
    return bin_counts(counts, edges) + tuple(int(p) for p in pending)


def _net_sha256(setup: NetSetup) -> str:
    return file_sha256(setup.net, "net", "a readable SUMO net")


LOG_COLUMNS = ["block", "signal", "action", "reward", "epsilon", "td_error"]


def _log_text(rows: list[dict[str, Any]], header: bool) -> str:
    """training.csv's text of ``rows`` (each value formatted alone: chunks concatenate to
    the text of all of them)."""
    return pd.DataFrame(rows, columns=LOG_COLUMNS).to_csv(index=False, header=header,
                                                          float_format="%.9g")


def _run_config(setup: NetSetup, sc: Scenario, seed: int) -> dict:
    """What a checkpoint must share with the run resuming it (JSON-ready)."""
    return {"seed": seed, "net_sha256": _net_sha256(setup),
            "routes_sha256": file_sha256(setup.routes, "routes", "a readable routes file"),
            "setup": {k: v for k, v in plain(asdict(setup)).items() if k not in ("net", "routes")},
            "qlearning": plain(asdict(sc.qlearning)), "reward": sc.reward.kind.value,
            "episode_blocks": sc.training.episode_blocks, "state": "per green phase"}


def train_net(setup: NetSetup, sc: Scenario, seed: int, out: Path, blocks: int | None = None,
              overwrite: bool = False, resume: bool = False) -> dict:
    """Train one learner per signal of ``setup``'s net for ``blocks`` (default
    ``training.blocks``) blocks; write ``out``/policy.json, training.csv and a checkpoint
    after each episode (:mod:`avsignal.netcheckpoint`; ``resume`` goes on from the last,
    exactly); the summary."""
    from avsignal.netcheckpoint import Progress, load_checkpoint, save_checkpoint

    check_seed(seed)
    out = out_path(out)
    # a file, mount point or unwritable place; what it holds is prepare_run_dir's
    check_out_dir(out, overwrite=True)
    check_net_reward(sc.reward.kind)
    if sc.reward.weights != Reward().weights:
        raise ConfigError(f"reward.weights={list(sc.reward.weights)}: must be left at 1 on a "
                          "user's net (it weighs the built-in net's four arms)")
    total = sc.training.blocks if blocks is None else blocks
    per_episode = sc.training.episode_blocks or total
    if total < 1 or per_episode < 1:
        raise ConfigError(f"training.blocks={total}: must be >= 1 (and episodes >= 1 block)")
    signals = read_signals(setup.net)
    rngs = np.random.SeedSequence(seed).spawn(len(signals))
    agents = {s.tl_id: QLearningAgent(sc.qlearning, setup.delay_blocks,
                                      np.random.default_rng(r), n_actions=len(s.greens))
              for s, r in zip(signals, rngs)}
    served = {s.tl_id: served_lanes(s) for s in signals}
    edges = sc.qlearning.count_edges
    # every episode's seed checked before anything is written
    episode_seeds = [episode_seed(seed, e) for e in range(-(-total // per_episode))]
    held = [(e, s) for e, s in enumerate(episode_seeds) if s in EVALUATION_SEEDS]
    if held:
        raise ConfigError(f"--seed={seed}: episode {held[0][0]} would run on evaluation seed "
                          f"{held[0][1]}; must be held out (another seed)")
    config = _run_config(setup, sc, seed)
    if resume and not sc.training.episode_blocks:
        raise ConfigError("--resume=True: needs training.episode_blocks >= 1 on a user's net "
                          "(a checkpoint is an episode's end; with 0 the run is one episode)")
    prepare_run_dir(out, resume, overwrite)
    if resume:
        shapes = {s.tl_id: (len(served[s.tl_id]), len(s.greens)) for s in signals}
        progress = load_checkpoint(out, config, agents, len(edges), shapes)
        if progress.done > total:
            raise ConfigError(f"training.blocks={total}: must be >= the {progress.done} "
                              "blocks the run has done (--resume goes on, never back)")
        if progress.done % per_episode:
            raise ConfigError(f"--resume=True: the run's last episode ran "
                              f"{progress.done % per_episode} of its {per_episode} blocks "
                              "(its budget ended it), so going on would not be the run "
                              "never stopped; train again with --overwrite")
        log = csv_prefix(out / "training.csv", progress.done * len(signals),
                         _log_text([], header=True), f"its last checkpoint ({progress.done} "
                         "blocks)")
    else:
        progress, log = Progress(0, 0, []), _log_text([], header=True)
    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="avsignal-net-") as work:
        while progress.done < total:
            n = min(per_episode, total - progress.done)
            ep_seed = episode_seeds[progress.episode]
            loop = NetLoop(setup, signals, ep_seed, n * setup.step * setup.block_steps,
                           Path(work) / f"episode{progress.episode}")
            rows: list[dict[str, Any]] = []
            try:
                obs = loop.reset()
                states = {tl: net_state(o.counts, o.pending, edges, served[tl])
                          for tl, o in obs.items()}
                for k in range(n):
                    actions = {tl: agents[tl].act(states[tl]) for tl in agents}
                    nxt = loop.step_block(actions)
                    for tl, agent in agents.items():
                        r = net_reward(sc.reward.kind, obs[tl], nxt[tl])
                        s2 = net_state(nxt[tl].counts, nxt[tl].pending, edges, served[tl])
                        td = agent.learn(states[tl], actions[tl], r, s2)
                        rows.append({"block": progress.done + k, "signal": tl,
                                     "action": actions[tl], "reward": r,
                                     "epsilon": agent.epsilon, "td_error": td})
                        states[tl] = s2
                    obs = nxt
            finally:
                loop.close()
            progress = Progress(progress.done + n, progress.episode + 1,
                                [*progress.seeds, ep_seed])
            log += _log_text(rows, header=False)
            atomic_write(out / "training.csv", log)
            save_checkpoint(out, config, progress, agents)
    training = {"seed": seed, "blocks": total, "episode_blocks": per_episode,
                "episodes": progress.episode, "episode_seeds": progress.seeds,
                "simulated_hours": total * setup.step * setup.block_steps / 3600.0}
    policy = {
        "schema": NET_POLICY_SCHEMA, "schema_version": NET_POLICY_VERSION,
        "versions": {"avsignal": avsignal.__version__, "sumo": sumo_version()},
        "net": {"file": Path(setup.net).name, "sha256": config["net_sha256"]},
        "routes": {"file": Path(setup.routes).name, "sha256": config["routes_sha256"]},
        "setup": config["setup"],
        "qlearning": {"state": "per green phase", "count_edges": list(edges),
                      "alpha": sc.qlearning.alpha,
                      "gamma": sc.qlearning.gamma},
        "reward": sc.reward.kind.value, "training": training,
        "signals": [{"tl_id": s.tl_id, "incoming": list(s.incoming),
                     "greens": [g.state for g in s.greens], "q": agents[s.tl_id].table.to_json()}
                    for s in signals],
    }
    atomic_write(out / "policy.json", json.dumps(policy, indent=1) + "\n")
    return {"training": training, "wall_seconds": time.perf_counter() - wall0,
            "states_visited": {tl: len(a.table.values) for tl, a in agents.items()}}


@dataclass
class NetQLearning:
    """A trained signal's greedy policy (ties: the first green)."""

    table: QTable
    edges: tuple[int, ...]
    served: tuple[tuple[int, ...], ...] | None  # per green its lanes (None: per lane, v1)
    name: str = "qlearning"

    def decide(self, obs: SignalObservation) -> int:
        return self.table.greedy(net_state(obs.counts, obs.pending, self.edges, self.served))


def load_net_policy(path: Path, setup: NetSetup, signals: tuple[SignalSpec, ...],
                    seed: int | None = None) -> dict[str, NetQLearning]:
    """Each signal's controller from a net policy trained on this very net (same file,
    lanes and greens) with the same timing and control zone; ``seed``, the run's, must
    not be one its training episodes ran on. Else a one-line ConfigError."""
    where = f"--policy={str(path)!r}"
    data = read_json(Path(path), "--policy", MAX_POLICY_BYTES, "a complete JSON policy file")
    if not isinstance(data, dict) or data.get("schema") != NET_POLICY_SCHEMA:
        raise ConfigError(f"{where}: must be a net policy (schema {NET_POLICY_SCHEMA!r}) of "
                          "avsignal train --net")
    version = data.get("schema_version")
    if version not in NET_POLICY_VERSIONS:
        raise ConfigError(f"{where}: schema_version={version!r}: must be one of "
                          f"{', '.join(map(str, NET_POLICY_VERSIONS))}")
    check_trained_for(data, where, setup, seed)
    edges = tuple((data.get("qlearning") or {}).get("count_edges") or ())
    if not edges or any(type(e) is not int for e in edges):
        raise ConfigError(f"{where}: qlearning.count_edges={list(edges)}: must be integers")
    stored = stored_signals(data, signals, where)
    out = {}
    for spec in signals:
        s = stored[spec.tl_id]
        served = served_lanes(spec) if version >= 2 else None
        table = QTable.from_json(s.get("q"), f"{where}: signal {spec.tl_id!r}", len(edges),
                                 setup.delay_blocks,
                                 len(spec.incoming) if served is None else len(served),
                                 len(spec.greens))
        out[spec.tl_id] = NetQLearning(table, edges, served)
    return out
