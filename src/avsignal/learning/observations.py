"""The observation vectors an agent sees, from the loop's plain Observation (pure).

One definition serves the gymnasium environment (``AVSignalEnv(observation=...)``) and
the controllers that replay a trained network in ``avsignal simulate``, so that what an
agent was trained on and what it is evaluated on cannot drift apart.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from avsignal.config import N_ARMS, ObservationKind
from avsignal.signals.protocol import Observation, action_of

# ObservationKind by name, with its layout
OBSERVATIONS = {
    "paper": "X_1..X_4, a_{k-d_a}..a_{k-1} (MultiDiscrete)",
    "paper-box": "X_1..X_4, a_{k-d_a}..a_{k-1} (float32 Box)",
    "extended": "X_1..X_4, H_1..H_4, B_1..B_4, time since switch, a_{k-d_a}..a_{k-1} "
                "(float32 Box)",
}
# [s] the time since the last switch at which a scaled observation saturates (at 1):
# 20 blocks, longer than any green a sensible plan holds on a 4-arm junction
SWITCH_SCALE = 300.0


def space(kind: ObservationKind, n_max: int, d_a: int, duration: float) -> gym.Space:
    """The observation space of ``kind`` (``duration`` [s]: the episode's)."""
    if kind is ObservationKind.PAPER:
        return gym.spaces.MultiDiscrete([n_max + 1] * N_ARMS + [2] * d_a)
    return gym.spaces.Box(low=0.0, high=_high(kind, n_max, d_a, duration), dtype=np.float32)


def _high(kind: ObservationKind, n_max: int, d_a: int, switch: float) -> np.ndarray:
    high = [float(n_max)] * (3 * N_ARMS if kind is ObservationKind.EXTENDED else N_ARMS)
    if kind is ObservationKind.EXTENDED:
        high.append(float(switch))
    return np.array(high + [1.0] * d_a, dtype=np.float32)


def encode(kind: ObservationKind, n_max: int, obs: Observation) -> np.ndarray:
    """``obs`` as the vector of ``kind`` (counts capped at N_max)."""
    counts = [min(int(q), n_max) for q in obs.queues]
    pending = [action_of(p) for p in obs.pending]
    if kind is ObservationKind.PAPER:
        return np.array(counts + pending, dtype=np.int64)
    if kind is ObservationKind.PAPER_BOX:
        return np.array(counts + pending, dtype=np.float32)
    halting = [min(int(h), n_max) for h in obs.halting]
    backlog = [min(int(b), n_max) for b in obs.backlog]
    return np.array(counts + halting + backlog + [obs.time_since_switch] + pending,
                    dtype=np.float32)


def scaled_space(kind: ObservationKind, d_a: int) -> gym.Space:
    """What a deep agent sees: a Box kind scaled into [0, 1] (:func:`scale`); the
    MultiDiscrete kind as it is (stable-baselines3 one-hot encodes it)."""
    if kind is ObservationKind.PAPER:
        raise AssertionError("scaled_space is for the Box kinds")
    return gym.spaces.Box(low=0.0, high=1.0, shape=(len(_high(kind, 1, d_a, 1.0)),),
                          dtype=np.float32)


def scale(kind: ObservationKind, n_max: int, d_a: int, vector: np.ndarray) -> np.ndarray:
    """A Box kind's vector divided by its range, clipped into [0, 1]: counts by N_max,
    the time since the last switch by SWITCH_SCALE (not the episode's duration, so that a
    network means the same on an evaluation run of another length)."""
    high = _high(kind, n_max, d_a, SWITCH_SCALE)
    assert len(vector) == len(high), "a vector of another kind or d_a"
    return np.clip(np.asarray(vector, dtype=np.float32) / high, 0.0, 1.0)
