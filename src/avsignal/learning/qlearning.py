"""Delayed-action Q-learning (Section III): the information state, the agent, the policy file.

Pure (numpy only). The paper reduces the delayed MDP to an MDP over the information state
I_k = (X_k, a_{k-d_a}, ..., a_{k-1}): the CZ counts and the d_a decisions already taken.
The counts are binned (``QLearning.count_edges``); the table is sparse (a dict from the
binned state to the two action values), so only visited states cost memory.

Policies are JSON with a schema version, never pickle.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

import avsignal
from avsignal.config import (
    MAX_TRAINING_BLOCKS,
    N_ARMS,
    ConfigError,
    Pair,
    QLearning,
    Scenario,
    short,
    stored_scenario,
)
from avsignal.files import atomic_write, read_json
from avsignal.signals.protocol import ACTIONS, Observation, action_of

POLICY_SCHEMA = "avsignal.policy"
POLICY_VERSION = 1

State = tuple[int, ...]


def bin_counts(counts, edges: tuple[int, ...]) -> State:
    """Each count's bin: the index of the last lower edge at or below it."""
    return tuple(int(np.searchsorted(edges, q, side="right")) - 1 for q in counts)


def information_state(queues, pending, edges: tuple[int, ...]) -> State:
    """I_k binned: (bin(X_1) .. bin(X_4), a_{k-d_a} .. a_{k-1}) with actions as 0 / 1."""
    return bin_counts(queues, edges) + tuple(action_of(p) for p in pending)


@dataclass
class QTable:
    """Sparse Q(I, a) over ``n_actions`` actions (the paper's two pairs by default; a
    user's signal: its green phases); unseen states are 0 for all."""

    values: dict[State, np.ndarray] = field(default_factory=dict)
    n_actions: int = len(ACTIONS)

    def get(self, state: State) -> np.ndarray:
        q = self.values.get(state)
        return q if q is not None else np.zeros(self.n_actions)

    def greedy(self, state: State) -> int:
        """argmax_a Q(I, a); ties go to the lowest index, (1,3): deterministic."""
        return int(np.argmax(self.get(state)))

    def update(self, state: State, action: int, reward: float, next_state: State,
               alpha: float, gamma: float) -> float:
        """Watkins' update Q += alpha (r + gamma max_a' Q(I', a') - Q); returns the TD error."""
        q = self.values.setdefault(state, np.zeros(self.n_actions))
        target = reward + gamma * float(np.max(self.get(next_state)))
        td = target - q[action]
        q[action] += alpha * td
        return float(td)

    def to_json(self) -> list[list[Any]]:
        return [[list(s), *map(float, q)] for s, q in sorted(self.values.items())]

    @classmethod
    def from_json(cls, rows: Any, where: str, n_bins: int, delay_blocks: int,
                  n_lanes: int = N_ARMS, n_actions: int = len(ACTIONS),
                  tail: tuple[int, ...] | None = None) -> QTable:
        """A table from its JSON rows [state, q(13), q(24)] (a user's signal: a Q-value
        per action), checked strictly: a state is ``n_lanes`` bin indices in [0, n_bins)
        and then ``delay_blocks`` actions in [0, n_actions) (``tail``: one integer in
        [0, b) per bound b), all integers (no float is truncated); a Q-value is a finite
        number with |q| <= MAX_Q; no state twice."""
        head = "[state, q(13), q(24)]" if n_actions == len(ACTIONS) and tail is None else \
            f"[state, {n_actions} Q-values]"
        if not isinstance(rows, list):
            raise ConfigError(f"{where}: q={short(rows)}: must be a list of {head} rows")
        values: dict[State, np.ndarray] = {}
        if tail is None:
            tail = (n_actions,) * delay_blocks
            acts = "0 / 1" if n_actions == 2 else f"in [0, {n_actions - 1}]"
            rest = f"{delay_blocks} actions {acts}"
        else:
            rest = ", ".join(f"one in [0, {b - 1}]" for b in tail)
        width = n_lanes + len(tail)
        for i, row in enumerate(rows):
            ok = (isinstance(row, list) and len(row) == 1 + n_actions
                  and isinstance(row[0], list) and len(row[0]) == width
                  and all(type(x) is int for x in row[0])
                  and all(0 <= b < n_bins for b in row[0][:n_lanes])
                  and all(0 <= a < b for a, b in zip(row[0][n_lanes:], tail)))
            if not ok:
                raise ConfigError(
                    f"{where}: q[{i}]={short(row)}: must be {head} with a state "
                    f"of {n_lanes} bins in [0, {n_bins - 1}] and {rest} (integers)")
            q = row[1:]
            if not all(type(x) in (int, float) and math.isfinite(x) and abs(x) <= MAX_Q
                       for x in q):
                raise ConfigError(f"{where}: q[{i}]={short(row)}: its Q-values must be "
                                  f"finite numbers in [-{MAX_Q:g}, {MAX_Q:g}]")
            state = tuple(row[0])
            if state in values:
                raise ConfigError(f"{where}: q[{i}]: state {list(state)} is listed twice")
            values[state] = np.array(q, dtype=float)
        return cls(values, n_actions)


def generator_from_state(state: Any, field: str) -> np.random.Generator:
    """numpy's default generator set to a stored ``bit_generator.state`` (a checkpoint's);
    a one-line ConfigError naming ``field`` if it is not one."""
    rng = np.random.default_rng()
    try:
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError, OverflowError):
        raise ConfigError(f"{field} must be the state of numpy's "
                          f"{type(rng.bit_generator).__name__} generator") from None
    return rng


class QLearningAgent:
    """The learner: epsilon-greedy behaviour, Watkins updates, its own seeded generator."""

    def __init__(self, config: QLearning, delay_blocks: int, rng: np.random.Generator,
                 table: QTable | None = None, steps: int = 0,
                 n_actions: int = len(ACTIONS)) -> None:
        self.config, self.delay_blocks, self.rng = config, delay_blocks, rng
        self.table = table if table is not None else QTable(n_actions=n_actions)
        self.steps = steps  # training blocks seen (drives epsilon)

    def state(self, queues, pending) -> State:
        return information_state(queues, pending, self.config.count_edges)

    @property
    def epsilon(self) -> float:
        return self.config.epsilon(self.steps)

    def act(self, state: State, explore: bool = True) -> int:
        """An action index; explores with probability epsilon (one draw per call)."""
        if explore:
            u, a = self.rng.random(), int(self.rng.integers(self.table.n_actions))
            if u < self.epsilon:
                return a
        return self.table.greedy(state)

    def learn(self, state: State, action: int, reward: float, next_state: State) -> float:
        td = self.table.update(state, action, reward, next_state, self.config.alpha,
                               self.config.gamma)
        self.steps += 1
        return td


@dataclass(frozen=True)
class Policy:
    """A trained greedy policy with what it was trained for."""

    table: QTable
    scenario: Scenario
    training: dict

    def check_compatible(self, scenario: Scenario, where: str) -> None:
        """A ConfigError if ``scenario`` differs from the policy's in what its states mean."""
        mine, theirs = self.scenario, scenario
        if mine.timing.delay_blocks != theirs.timing.delay_blocks:
            raise ConfigError(
                f"{where}: trained for timing.delay_blocks={mine.timing.delay_blocks}, "
                f"not {theirs.timing.delay_blocks}")
        if mine.qlearning.count_edges != theirs.qlearning.count_edges:
            raise ConfigError(
                f"{where}: trained with qlearning.count_edges="
                f"{list(mine.qlearning.count_edges)}, not {list(theirs.qlearning.count_edges)}")


def policy_json(table: QTable, scenario: Scenario, training: dict, sumo: str) -> dict:
    return {
        "schema": POLICY_SCHEMA,
        "schema_version": POLICY_VERSION,
        "versions": {"avsignal": avsignal.__version__, "sumo": sumo},
        "scenario": scenario.to_dict(),
        "discretisation": {"count_edges": list(scenario.qlearning.count_edges),
                           "state": "bins of X_1..X_4, then a_{k-d_a}..a_{k-1} (0: 13, 1: 24)"},
        "delay_blocks": scenario.timing.delay_blocks,
        "training": training,
        "q": table.to_json(),
    }


def save_policy(path: Path, table: QTable, scenario: Scenario, training: dict,
                sumo: str) -> None:
    atomic_write(path, json.dumps(policy_json(table, scenario, training, sumo), indent=1) + "\n")


# [bytes] the largest policy or checkpoint read: a table holds at most one row per
# training block (<= MAX_TRAINING_BLOCKS = 200,000 rows of < 250 bytes with indent=1), so
# 64 MiB is never reached by a real file and keeps the parse under ~1 GB of memory
MAX_POLICY_BYTES = 64 << 20
# the largest |Q| read: |g| <= sum(W) N_max <= 4 x 100 x 10^4 and 1 / (1 - gamma) <= 1000
# (the config's bounds) give |Q| <= 4e9
MAX_Q = 1e10
_TRAINING_KEYS = {"seed": int, "blocks": int, "episode_blocks": int, "episodes": int,
                  "episode_seeds": list, "simulated_hours": float}


def check_training_info(training: Any, where: str) -> dict:
    """policy.json's ``training`` entry: known keys with values of their type (the seeds
    in [0, 2^32 - 1]; ``seed`` is what replay runs with)."""
    if not isinstance(training, dict):
        raise ConfigError(f"{where}: training={short(training)}: must be a table")
    for key, value in training.items():
        kind = _TRAINING_KEYS.get(key)
        if kind is None:
            raise ConfigError(f"{where}: training.{short(key)}: must be a known key; known: "
                              f"{', '.join(_TRAINING_KEYS)}")
        if kind is float:
            ok = type(value) in (int, float) and math.isfinite(value) and 0 <= value <= 1e7
        elif kind is int:
            ok = type(value) is int and 0 <= value < 2**32
        else:
            ok = (isinstance(value, list) and len(value) <= MAX_TRAINING_BLOCKS
                  and all(type(x) is int and 0 <= x < 2**32 for x in value))
        if not ok:
            raise ConfigError(f"{where}: training.{key}={short(value)}: must be "
                              + ("a number in [0, 1e7]" if kind is float else
                                 "an integer in [0, 2^32 - 1]" if kind is int else
                                 "a list of integers in [0, 2^32 - 1]"))
    return dict(training)


def load_policy(path: str | Path) -> Policy:
    """A policy file, checked before anything is built from it: a regular file of at most
    MAX_POLICY_BYTES, strict JSON, the schema and version, a valid scenario, and every
    state and Q-value (:meth:`QTable.from_json`); else a one-line ConfigError."""
    where = f"--policy={str(path)!r}"
    data = read_json(Path(path), "--policy", MAX_POLICY_BYTES, "a complete JSON policy file")
    if not isinstance(data, dict) or data.get("schema") != POLICY_SCHEMA:
        raise ConfigError(f"{where}: must be an avsignal policy (schema {POLICY_SCHEMA!r})")
    version = data.get("schema_version")
    if type(version) is not int or version != POLICY_VERSION:
        raise ConfigError(f"{where}: schema_version={short(version)}: "
                          f"must be {POLICY_VERSION}")
    missing = [k for k in ("scenario", "q", "training", "discretisation", "delay_blocks")
               if k not in data]
    if missing:
        raise ConfigError(f"{where}: must hold {missing[0]!r}")
    sc = stored_scenario(data["scenario"], where)
    disc = data["discretisation"]
    edges = disc.get("count_edges") if isinstance(disc, dict) else None
    d = data["delay_blocks"]
    if type(d) is not int or d != sc.timing.delay_blocks or edges != list(
            sc.qlearning.count_edges):
        raise ConfigError(f"{where}: its delay_blocks / count_edges disagree with its scenario")
    table = QTable.from_json(data["q"], where, len(sc.qlearning.count_edges), d)
    training = check_training_info(data["training"], where)
    return Policy(table, sc, training)


@dataclass
class QLearningController:
    """The greedy policy as a controller for ``avsignal simulate``."""

    policy: Policy
    name: str = "qlearning"
    program: ClassVar[None] = None

    def decide(self, observation: Observation) -> Pair:
        edges = self.policy.scenario.qlearning.count_edges
        state = information_state(observation.queues, observation.pending, edges)
        return ACTIONS[self.policy.table.greedy(state)]
