"""A trained stable-baselines3 network (DQN or PPO) as a controller: its greedy action."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from avsignal.config import (
    Agent,
    ConfigError,
    Pair,
    Scenario,
    short,
    stored_scenario,
)
from avsignal.files import read_json
from avsignal.learning.qlearning import check_training_info
from avsignal.signals.protocol import ACTIONS, Observation

if TYPE_CHECKING:  # a type only: the network is loaded when a policy is
    from avsignal.learning.deep import DeepPolicy

DEEP_POLICY_SCHEMA = "avsignal.deep-policy"
DEEP_POLICY_VERSION = 1
# [bytes] a deep agent's policy.json or training checkpoint JSON on the built-in net: a
# few kB
MAX_DEEP_JSON_BYTES = 1 << 20


def load_deep_policy(path: str | Path, agent: Agent | None = None):
    """policy.json of a deep agent and the network of the model zip it names (its sha256
    checked, its weights read weights-only), checked before anything is built from it;
    a one-line ConfigError otherwise. ``agent``: the kind the caller expects."""
    from avsignal.learning.deep import DeepPolicy, load_network, require_sb3

    path = Path(path)
    where = f"--policy={str(path)!r}"
    data = read_json(path, "--policy", MAX_DEEP_JSON_BYTES, "a complete JSON policy file")
    if not isinstance(data, dict) or data.get("schema") != DEEP_POLICY_SCHEMA:
        raise ConfigError(f"{where}: must be an avsignal deep-agent policy (schema "
                          f"{DEEP_POLICY_SCHEMA!r}; `avsignal train --agent dqn|ppo` writes "
                          "one)")
    if data.get("schema_version") != DEEP_POLICY_VERSION:
        raise ConfigError(f"{where}: schema_version={short(data.get('schema_version'))}: "
                          f"must be {DEEP_POLICY_VERSION}")
    sc = stored_scenario(data.get("scenario"), where)
    if data.get("agent") != sc.training.agent.value or sc.training.agent is Agent.QLEARNING:
        raise ConfigError(f"{where}: agent={short(data.get('agent'))}: must be dqn or ppo, "
                          "as its scenario's training.agent")
    if agent is not None and sc.training.agent is not agent:
        raise ConfigError(f"{where}: holds a {sc.training.agent.value} agent, not "
                          f"{agent.value} (use --controller {sc.training.agent.value})")
    model = data.get("model")
    if not isinstance(model, str) or Path(model).name != model:
        raise ConfigError(f"{where}: model={short(model)}: must name a file beside it")
    zip_path = path.parent / model
    digest = data.get("weights_sha256")
    if not isinstance(digest, str):
        raise ConfigError(f"{where}: weights_sha256={short(digest)}: must be the weights' "
                          "sha256 (hex)")
    require_sb3(sc.training.agent)
    training = check_training_info(data.get("training", {}), where)
    net = load_network(sc, zip_path, f"--policy model {str(zip_path)!r}", digest)
    return DeepPolicy(sc.training.agent, sc, net, training)


def check_compatible(trained: Scenario, scenario: Scenario, where: str) -> None:
    """A ConfigError unless the network's inputs mean the same in ``scenario``."""
    for field, a, b in (
            ("timing.delay_blocks", trained.timing.delay_blocks, scenario.timing.delay_blocks),
            ("demand.n_max", trained.demand.n_max, scenario.demand.n_max),
            ("timing.block", trained.timing.block, scenario.timing.block)):
        if a != b:
            raise ConfigError(f"{where}: the scenario's {field}={b:g}: must be {a:g}, as the "
                              "network was trained with")


@dataclass
class DeepController:
    """The network's greedy action; it sees the loop's Observation as in training."""

    policy: DeepPolicy
    name: str = "dqn"
    program: ClassVar[None] = None

    @classmethod
    def load(cls, path: Path | None, scenario: Scenario, agent: Agent) -> DeepController:
        if path is None:
            raise ConfigError(f"--policy=None: must name a policy.json for --controller "
                              f"{agent.value}")
        policy = load_deep_policy(path, agent)
        check_compatible(policy.scenario, scenario, f"--policy={str(path)!r}")
        # the scenario's deep section is the network's (its observation, its layers)
        policy = replace(policy, scenario=replace(scenario, deep=policy.scenario.deep,
                                                  training=policy.scenario.training))
        return cls(policy, agent.value)

    def decide(self, observation: Observation) -> Pair:
        return ACTIONS[self.policy.act(observation)]
