"""The gymnasium environment against the real SUMO."""

import json
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium.utils.env_checker import check_env

import avsignal
from avsignal.cli import main
from avsignal.config import ConfigError, Pair, Reward, RewardKind, Training, scenario
from avsignal.controllers.fixed import FixedTimeController
from avsignal.kernel.loop import ControlLoop, run
from avsignal.learning.env import AVSignalEnv, episode_seed
from avsignal.learning.qlearning import load_policy
from avsignal.learning.training import train
from avsignal.signals.protocol import ACTIONS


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


# --- observations and rewards by name ------------------------------------------------------
@pytest.mark.parametrize("observation", ["paper-box", "extended"])
def test_the_box_observations_pass_gymnasiums_checker(observation):
    env = gym.make(avsignal.ENV_ID, scenario="50av", seed=3, episode_blocks=4,
                   observation=observation)
    try:
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box) and space.dtype == np.float32
        assert space.shape == ((6,) if observation == "paper-box" else (15,))
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # not even a warning
            check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_the_extended_box_is_the_records_and_stays_in_its_bounds(tmp_path):
    n = 16
    actions = [0] * 7 + [1] * 5 + [0, 1, 0, 1]  # long greens, then alternation
    env = AVSignalEnv("paper-50av", seed=2, episode_blocks=n, observation="extended")
    paper = AVSignalEnv("paper-50av", seed=2, episode_blocks=n, observation="paper-box")
    space = env.observation_space
    assert space.low.tolist() == [0.0] * 15
    assert space.high.tolist() == [100.0] * 12 + [n * 15.0, 1.0, 1.0]  # N_max, duration
    seen = []
    try:
        obs, info = env.reset()
        seen.append((obs, info["observation"]))
        for a in actions:
            obs, *_, info = env.step(a)
            seen.append((obs, info["observation"]))
        blocks = env.loop.blocks
        short, _ = paper.reset()
        assert short.tolist() == seen[0][0][[0, 1, 2, 3, 13, 14]].tolist()
        for k, a in enumerate(actions):
            short, *_ = paper.step(a)
            assert short.tolist() == seen[k + 1][0][[0, 1, 2, 3, 13, 14]].tolist()
    finally:
        env.close()
        paper.close()
    applied = [b.applied for b in blocks]
    for k, (vec, o) in enumerate(seen):
        assert space.contains(vec), (k, vec)
        # the last switch: the last block before k whose pair differs from its predecessor
        last = max([j for j in range(k) if j == 0 or applied[j] != applied[j - 1]],
                   default=0)
        assert o.time_since_switch == 15.0 * (k - last) == vec[12]
        assert vec[:12].tolist() == [*o.queues, *o.halting, *o.backlog]
        assert vec[13:].tolist() == [ACTIONS.index(p) for p in o.pending]
    assert max(v[12] for v, _ in seen) >= 4 * 15.0 and sum(v[4:8].sum() for v, _ in seen) > 0


def test_a_reward_by_name_or_callable_replaces_the_step_reward():
    def rewards(**kwargs):
        env = AVSignalEnv("paper-50av", seed=4, episode_blocks=5, **kwargs)
        try:
            env.reset()
            out = [env.step(k % 2)[1] for k in range(5)]
            return out, [b.reward for b in env.loop.blocks]
        finally:
            env.close()

    queue, recorded = rewards(reward_fn="queue")
    assert queue == recorded and any(r < 0 for r in queue)
    mine, recorded = rewards(reward_fn=lambda before, after: -float(sum(after.halting)))
    assert mine == queue
    paper, _ = rewards()
    assert recorded == paper != queue  # the records keep the scenario's reward.kind
    env = AVSignalEnv("hdv", seed=1, episode_blocks=2, reward_fn=lambda b, a: float("nan"))
    try:
        env.reset()
        with pytest.raises(ValueError, match="^reward_fn returned nan: must be a finite number$"):
            env.step(0)
    finally:
        env.close()


@pytest.mark.parametrize("kwargs,message", [
    (dict(observation="Extended"), "observation='Extended': must be one of paper, "
     "paper-box, extended"),
    (dict(observation=None), "observation=None: must be one of"),
    (dict(reward_fn="queu"), "reward_fn='queu': must be None, one of paper, waiting, "
     "pressure, queue, count, or a callable (before, after) -> float"),
    (dict(reward_fn=3), "reward_fn=3: must be None, one of"),
])
def test_bad_observation_or_reward_names_are_one_line(kwargs, message):
    for make in (AVSignalEnv, lambda **kw: gym.make(avsignal.ENV_ID, **kw)):
        with pytest.raises(ConfigError) as exc:
            make(**kwargs)
        assert str(exc.value).startswith(message) and "\n" not in str(exc.value)


def test_qlearning_trains_on_another_reward_and_its_policy_runs_anywhere(tmp_path):
    sc = replace(scenario("50av"), name="queue-small", reward=Reward(kind=RewardKind.QUEUE),
                 training=Training(blocks=6, episode_blocks=3, checkpoint_every=3))
    train(sc, 1, tmp_path / "t", progress=False)
    log = pd.read_csv(tmp_path / "t" / "training.csv")
    assert (log["reward"] <= 0).all()  # minus a count of halting vehicles
    policy = tmp_path / "t" / "policy.json"
    data = json.loads(policy.read_text())
    assert data["scenario"]["reward"]["kind"] == "queue"
    assert load_policy(policy).scenario.reward.kind is RewardKind.QUEUE
    # evaluated on the paper's reward: the information state is the same
    assert main(["simulate", "--scenario", "50av", "--controller", "qlearning", "--policy",
                 str(policy), "--seed", "9", "--duration", "45", "--out",
                 str(tmp_path / "eval")]) == 0
    cfg = json.loads((tmp_path / "eval" / "config.json").read_text())
    assert cfg["scenario"]["reward"]["kind"] == "paper"
