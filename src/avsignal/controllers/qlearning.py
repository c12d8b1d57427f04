"""Delayed-action Q-learning (Section III): the information state, the agent, the policy file.

Pure (numpy only). The paper reduces the delayed MDP to an MDP over the information state
I_k = (X_k, a_{k-d_a}, ..., a_{k-1}): the CZ counts and the d_a decisions already taken.
The counts are binned (``QLearning.count_edges``); the table is sparse (a dict from the
binned state to the two action values), so only visited states cost memory.

Policies are JSON with a schema version, never pickle.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import avsignal
from avsignal.config import ConfigError, Pair, QLearning, Scenario, scenario_from_dict
from avsignal.files import atomic_write

ACTIONS = (Pair.P13, Pair.P24)  # action index -> pair (gymnasium Discrete(2))
POLICY_SCHEMA = "avsignal.policy"
POLICY_VERSION = 1

State = tuple[int, ...]


def action_of(pair: Pair) -> int:
    return ACTIONS.index(Pair(pair))


def information_state(queues, pending, edges: tuple[int, ...]) -> State:
    """I_k binned: (bin(X_1) .. bin(X_4), a_{k-d_a} .. a_{k-1}) with actions as 0 / 1."""
    bins = tuple(int(np.searchsorted(edges, q, side="right")) - 1 for q in queues)
    return bins + tuple(action_of(p) for p in pending)


@dataclass
class QTable:
    """Sparse Q(I, a) over two actions; unseen states are 0 for both."""

    values: dict[State, np.ndarray] = field(default_factory=dict)

    def get(self, state: State) -> np.ndarray:
        q = self.values.get(state)
        return q if q is not None else np.zeros(len(ACTIONS))

    def greedy(self, state: State) -> int:
        """argmax_a Q(I, a); ties go to the lowest index, (1,3): deterministic."""
        return int(np.argmax(self.get(state)))

    def update(self, state: State, action: int, reward: float, next_state: State,
               alpha: float, gamma: float) -> float:
        """Watkins' update Q += alpha (r + gamma max_a' Q(I', a') - Q); returns the TD error."""
        q = self.values.setdefault(state, np.zeros(len(ACTIONS)))
        target = reward + gamma * float(np.max(self.get(next_state)))
        td = target - q[action]
        q[action] += alpha * td
        return float(td)

    def to_json(self) -> list[list[Any]]:
        return [[list(s), *map(float, q)] for s, q in sorted(self.values.items())]

    @classmethod
    def from_json(cls, rows: list[list[Any]], where: str) -> QTable:
        values = {}
        for i, row in enumerate(rows):
            if (not isinstance(row, list) or len(row) != 1 + len(ACTIONS)
                    or not isinstance(row[0], list)):
                raise ConfigError(f"{where}.q[{i}]={row!r}: must be [state, q(13), q(24)]")
            values[tuple(int(x) for x in row[0])] = np.array(row[1:], dtype=float)
        return cls(values)


class QLearningAgent:
    """The learner: epsilon-greedy behaviour, Watkins updates, its own seeded generator."""

    def __init__(self, config: QLearning, delay_blocks: int, rng: np.random.Generator,
                 table: QTable | None = None, steps: int = 0) -> None:
        self.config, self.delay_blocks, self.rng = config, delay_blocks, rng
        self.table = table if table is not None else QTable()
        self.steps = steps  # training blocks seen (drives epsilon)

    def state(self, queues, pending) -> State:
        return information_state(queues, pending, self.config.count_edges)

    @property
    def epsilon(self) -> float:
        return self.config.epsilon(self.steps)

    def act(self, state: State, explore: bool = True) -> int:
        """An action index; explores with probability epsilon (one draw per call)."""
        if explore:
            u, a = self.rng.random(), int(self.rng.integers(len(ACTIONS)))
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


def load_policy(path: str | Path) -> Policy:
    """A policy file, checked; a one-line ConfigError for a truncated or foreign file."""
    where = f"--policy={str(path)!r}"
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(f"{where}: must be a readable policy file ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{where}: must be a complete JSON policy file ({exc})") from None
    if not isinstance(data, dict) or data.get("schema") != POLICY_SCHEMA:
        raise ConfigError(f"{where}: must be an avsignal policy (schema {POLICY_SCHEMA!r})")
    if data.get("schema_version") != POLICY_VERSION:
        raise ConfigError(f"{where}: schema_version={data.get('schema_version')!r}: "
                          f"must be {POLICY_VERSION}")
    try:
        sc = scenario_from_dict(data["scenario"], base=Scenario())
        table = QTable.from_json(data["q"], where)
        training = dict(data["training"])
        edges = data["discretisation"]["count_edges"]
    except KeyError as exc:
        raise ConfigError(f"{where}: must hold {exc.args[0]!r}") from None
    except (TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(f"{where}: must be a well-formed policy ({exc})") from None
    if data.get("delay_blocks") != sc.timing.delay_blocks or edges != list(
            sc.qlearning.count_edges):
        raise ConfigError(f"{where}: its delay_blocks / count_edges disagree with its scenario")
    d, n_bins = sc.timing.delay_blocks, len(sc.qlearning.count_edges)
    for s, q in table.values.items():
        if (len(s) != 4 + d or any(not 0 <= b < n_bins for b in s[:4])
                or any(a not in (0, 1) for a in s[4:])):
            raise ConfigError(f"{where}: state {list(s)} does not fit its discretisation")
        if not np.all(np.isfinite(q)):
            raise ConfigError(f"{where}: Q-values {q.tolist()} of state {list(s)} not finite")
    return Policy(table, sc, training)


@dataclass
class QLearningController:
    """The greedy policy as a controller for ``avsignal simulate``."""

    policy: Policy
    name: str = "qlearning"

    def decide(self, observation) -> Pair:
        edges = self.policy.scenario.qlearning.count_edges
        state = information_state(observation.queues, observation.pending, edges)
        return ACTIONS[self.policy.table.greedy(state)]
