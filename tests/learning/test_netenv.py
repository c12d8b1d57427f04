"""The PettingZoo environment of a user's net, in the real SUMO."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from avsignal.config import ConfigError, RewardKind, scenario
from avsignal.learning.netenv import NetParallelEnv
from avsignal.runs.netrun import setup_of
from nets import corridor


@pytest.fixture(scope="module")
def net(tmp_path_factory):
    return corridor(tmp_path_factory.mktemp("corridor"), n=2)


def _env(net, **kw):
    return NetParallelEnv(setup_of(scenario("50av"), net.net, net.routes), **kw)


def test_it_passes_pettingzoos_parallel_api_test(net):
    env = _env(net, episode_blocks=6)
    try:
        parallel_api_test(env, num_cycles=20)
    finally:
        env.close()


def test_one_agent_per_signal_and_episodes_are_reproducible(net):
    def episode(seed):
        env = _env(net, seed=seed, episode_blocks=8, reward=RewardKind.COUNT)
        try:
            obs, infos = env.reset()
            assert env.agents == ["J0", "J1"] and infos["J0"]["seed"] == seed
            trace, rng = [], np.random.default_rng(0)
            while env.agents:
                acts = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}
                obs, rew, term, trunc, _ = env.step(acts)
                trace.append((obs, rew))
            assert all(trunc.values()) and not any(term.values()) and len(trace) == 8
            assert all(r <= 0 for r in rew.values())  # count: minus the CZ vehicles
            return trace
        finally:
            env.close()
    a, b = episode(7), episode(7)
    for (oa, ra), (ob, rb) in zip(a, b):
        assert ra == rb and all(np.array_equal(oa[k], ob[k]) for k in oa)


def test_a_bad_action_or_reward_is_a_config_error(net):
    with pytest.raises(ConfigError, match="reward.kind='pressure': must be one of paper, "
                       "count, waiting on a user's net"):
        _env(net, reward=RewardKind.PRESSURE)
    env = _env(net, episode_blocks=2)
    try:
        env.reset(seed=3)
        with pytest.raises(ConfigError, match=r"actions\['J0'\]=9: must be a green phase "
                           r"index 0..1"):
            env.step({"J0": 9, "J1": 0})
    finally:
        env.close()
