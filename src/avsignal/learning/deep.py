"""stable-baselines3 agents on the environment: the networks, their files (pure of SUMO).

A deep agent sees the environment through :class:`AgentView` (the observation scaled into
[0, 1], the reward times ``deep.reward_scale``); :func:`agent_observation` gives a
controller the same vector from the loop's Observation. Model files are SB3's own zip
format (``model.save``); they are read back with weights only (:func:`read_weights`:
``torch.load(weights_only=True)`` of the zip's state dicts), never through SB3's ``load``,
which unpickles the zip's ``data`` entries. The network is rebuilt from the scenario.
"""

from __future__ import annotations

import hashlib
import io
import pickle  # for its exception class only: nothing is unpickled
import zipfile
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from avsignal.config import Agent, ConfigError, ObservationKind, Scenario
from avsignal.files import atomic_write
from avsignal.learning.observations import encode, scale, scaled_space
from avsignal.learning.observations import space as observation_space
from avsignal.signals.protocol import Observation

# the zip members read back, as SB3 writes them (torch state dicts)
POLICY_MEMBER, OPTIMIZER_MEMBER = "policy.pth", "policy.optimizer.pth"
MAX_MODEL_BYTES = 64 << 20  # [bytes] a 2 x 64 MLP's zip is ~0.1 MB; 64 MiB is ample
MAX_MEMBER_BYTES = 256 << 20  # [bytes] uncompressed: no zip bomb gets through


def require_sb3(agent: Agent) -> None:
    """A one-line ConfigError unless stable-baselines3 and torch import."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"training.agent={agent.value!r}: needs stable-baselines3 and "
                          f"torch (pip install -e '.[sb3]'; {exc})") from None


def agent_space(sc: Scenario) -> gym.Space:
    """The observation space a deep agent of ``sc`` sees."""
    kind, d_a = sc.deep.observation, sc.timing.delay_blocks
    if kind is ObservationKind.PAPER:
        return observation_space(kind, sc.demand.n_max, d_a, 1.0)
    return scaled_space(kind, d_a)


def agent_vector(sc: Scenario, vector: np.ndarray) -> np.ndarray:
    """The environment's vector of ``deep.observation`` as the agent sees it."""
    kind = sc.deep.observation
    if kind is ObservationKind.PAPER:
        return vector
    return scale(kind, sc.demand.n_max, sc.timing.delay_blocks, vector)


def agent_observation(sc: Scenario, obs: Observation) -> np.ndarray:
    """What a deep agent of ``sc`` sees of the loop's Observation."""
    return agent_vector(sc, encode(sc.deep.observation, sc.demand.n_max, obs))


class AgentView(gym.Wrapper):
    """The environment as a deep agent trains on it: observations by :func:`agent_vector`,
    rewards times ``deep.reward_scale``, and the block's record in ``info["record"]`` (the
    vector env resets a truncated episode before its callbacks see the loop)."""

    def __init__(self, env) -> None:
        super().__init__(env)
        self.sc: Scenario = env.unwrapped.scenario
        self.observation_space = agent_space(self.sc)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return agent_vector(self.sc, obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["record"] = self.env.unwrapped.loop.blocks[-1]
        return (agent_vector(self.sc, obs), reward * self.sc.deep.reward_scale, terminated,
                truncated, info)


def _algorithm(agent: Agent):
    from stable_baselines3 import DQN, PPO

    return {Agent.DQN: DQN, Agent.PPO: PPO}[agent]


def hyperparameters(sc: Scenario) -> dict:
    """SB3's keyword arguments for ``sc.training.agent`` from ``sc.deep`` (plain data)."""
    d, t = sc.deep, sc.training
    common = dict(learning_rate=d.learning_rate, gamma=d.gamma, batch_size=d.batch_size,
                  policy_kwargs={"net_arch": list(d.net_arch)})
    if t.agent is Agent.DQN:
        return common | dict(
            buffer_size=d.dqn_buffer, learning_starts=d.dqn_learning_starts,
            exploration_initial_eps=1.0, exploration_final_eps=d.dqn_epsilon_end,
            exploration_fraction=min(1.0, d.dqn_exploration_blocks / t.blocks),
            target_update_interval=d.dqn_target_update, train_freq=1, gradient_steps=1)
    return common | dict(n_steps=d.ppo_n_steps, n_epochs=d.ppo_n_epochs,
                         ent_coef=d.ppo_ent_coef)


def make_model(sc: Scenario, env, seed: int | None):
    """A new SB3 model of ``sc.training.agent`` on ``env`` (seeded unless ``seed`` is None:
    a resumed model gets its generators' states back instead)."""
    import torch

    torch.set_num_threads(sc.deep.threads)
    return _algorithm(sc.training.agent)("MlpPolicy", env, seed=seed, device="cpu",
                                         verbose=0, **hyperparameters(sc))


def save_model(model, path: Path) -> str:
    """``model`` in SB3's zip format at ``path``, atomically; returns its weights' digest
    (:func:`weights_digest`: the zip's own bytes carry SB3's pickled run metadata, wall
    clock included, so they differ between two identical trainings; the weights do not)."""
    buf = io.BytesIO()
    model.save(buf)
    atomic_write(path, buf.getvalue())
    return weights_digest(model.policy.state_dict())


def weights_digest(state: dict) -> str:
    """sha256 of a state dict: each tensor's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def read_weights(path: Path, where: str, members=(POLICY_MEMBER,)) -> list[dict]:
    """The state dicts ``members`` of an SB3 zip, with torch's weights-only loader (no
    pickle runs); a one-line ConfigError if the file is not such a zip."""
    import torch

    try:
        size = path.stat().st_size
        if size > MAX_MODEL_BYTES:
            raise ConfigError(f"{where}: must be at most {MAX_MODEL_BYTES >> 20} MiB, not "
                              f"{size / 2**20:.0f} MiB")
        out = []
        with zipfile.ZipFile(path) as z:
            for m in members:
                n = z.getinfo(m).file_size
                if n > MAX_MEMBER_BYTES:
                    raise ConfigError(f"{where}: {m} must be at most {MAX_MEMBER_BYTES >> 20} "
                                      f"MiB uncompressed, not {n / 2**20:.0f} MiB")
                out.append(torch.load(io.BytesIO(z.read(m)), map_location="cpu",
                                      weights_only=True))
        return out
    except ConfigError:
        raise
    except (OSError, KeyError, zipfile.BadZipFile, pickle.UnpicklingError, RuntimeError,
            ValueError, EOFError, AttributeError, TypeError) as exc:  # (weights_only refuses
        # any other object than tensors and plain containers with UnpicklingError)
        why = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise ConfigError(f"{where}: must be a stable-baselines3 model zip with "
                          f"{', '.join(members)} ({why})") from None


def policy_network(sc: Scenario, observation_space: gym.Space | None = None,
                   action_space: gym.spaces.Discrete | None = None):
    """An untrained SB3 policy network of ``sc`` (to load weights into); its spaces the
    built-in net's unless given (a user's net's, :mod:`avsignal.learning.netdeep`)."""
    import torch

    torch.set_num_threads(sc.deep.threads)
    if sc.training.agent is Agent.DQN:
        from stable_baselines3.dqn.policies import DQNPolicy as cls
    else:
        from stable_baselines3.common.policies import ActorCriticPolicy as cls
    lr = sc.deep.learning_rate
    return cls(observation_space if observation_space is not None else agent_space(sc),
               action_space if action_space is not None else gym.spaces.Discrete(2),
               lambda _: lr, net_arch=list(sc.deep.net_arch))


def load_network(sc: Scenario, path: Path, where: str, digest: str | None = None,
                 observation_space: gym.Space | None = None,
                 action_space: gym.spaces.Discrete | None = None):
    """The policy network of ``sc`` (spaces as :func:`policy_network`) with the weights
    of the model zip ``path`` (whose :func:`weights_digest` must be ``digest`` unless
    None)."""
    (state,) = read_weights(path, where)
    if digest is not None and weights_digest(state) != digest:
        raise ConfigError(f"{where}: must hold the weights its policy.json was saved with "
                          "(their sha256 differs)")
    net = policy_network(sc, observation_space, action_space)
    try:
        net.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError) as exc:
        raise ConfigError(f"{where}: its weights do not fit the network of its scenario "
                          f"({str(exc).splitlines()[0][:120]})") from None
    net.set_training_mode(False)
    return net


@dataclass(frozen=True)
class DeepPolicy:
    """A trained network with the scenario it was trained on."""

    agent: Agent
    scenario: Scenario
    network: object  # an SB3 BasePolicy
    training: dict

    def act(self, obs: Observation) -> int:
        """The greedy action (0: pair (1,3), 1: pair (2,4)) for ``obs``."""
        action, _ = self.network.predict(agent_observation(self.scenario, obs),
                                         deterministic=True)
        return int(action)
