"""The gymnasium environment against the real SUMO."""

import numpy as np
from gymnasium.utils.env_checker import check_env

from avsignal.config import Pair, scenario
from avsignal.controllers.fixed import FixedTimeController
from avsignal.controllers.qlearning import ACTIONS
from avsignal.env import AVSignalEnv, episode_seed
from avsignal.loop import ControlLoop, run


def test_passes_gymnasiums_checker():
    env = AVSignalEnv(scenario("50av"), seed=3, episode_blocks=6)
    check_env(env, skip_render_check=True)
    env.close()


def test_a_random_agent_trains_through_the_plain_api():
    env = AVSignalEnv(scenario("hdv"), seed=5, episode_blocks=12)
    obs, info = env.reset(seed=5)
    assert env.observation_space.contains(obs) and obs[:4].sum() == 0  # empty at start
    rng = np.random.default_rng(0)
    total, truncated, steps = 0.0, False, 0
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(2)))
        assert not terminated and env.observation_space.contains(obs)
        total += reward
        steps += 1
    assert steps == 12
    # the rewards telescope: sum_k ||X_k|| - ||X_{k+1}|| = ||X_0|| - ||X_12||
    assert total == -obs[:4].sum()
    obs, info = env.reset()  # the next episode has its own seed
    assert info["episode"] == 1 and info["seed"] == episode_seed(5, 1) != 5
    env.close()


def test_same_seed_and_actions_give_identical_episodes():
    def episode():
        env = AVSignalEnv(scenario("50av"), seed=11, episode_blocks=10)
        out = [env.reset()[0].tolist()]
        for k in range(10):
            obs, r, *_ = env.step(k % 2)
            out.append((obs.tolist(), r))
        env.close()
        return out

    assert episode() == episode()


def test_the_environment_is_the_simulate_loop(tmp_path):
    sc = scenario("50av")
    fixed = FixedTimeController.from_scenario(sc)
    ref = run(ControlLoop(sc, 2, 150.0, tmp_path / "ref"), fixed)
    env = AVSignalEnv(sc, seed=2, episode_blocks=10)
    obs, info = env.reset()
    o = info["observation"]
    for _ in range(10):
        obs, r, _, _, info = env.step(ACTIONS.index(fixed.decide(o)))
        o = info["observation"]
    assert env.loop.blocks == ref.blocks
    assert all(isinstance(b.decided, int) for b in ref.blocks) and ACTIONS[0] is Pair.P13
    env.close()
