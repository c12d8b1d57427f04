"""The Q-learning agent and the policy file, without SUMO."""

import json

import numpy as np
import pytest

from avsignal.config import ConfigError, Pair, QLearning, Scenario, Timing, scenario
from avsignal.controllers.qlearning import (
    QLearningAgent,
    QLearningController,
    QTable,
    information_state,
    load_policy,
    save_policy,
)
from avsignal.loop import Observation

EDGES = QLearning().count_edges  # (0, 3, 8, 15, 25, 40)


def test_one_update_matches_the_hand_computation():
    table = QTable({(1, 1, 1, 1, 0, 0): np.array([1.0, 3.0])})
    s = (0, 0, 0, 0, 0, 1)
    td = table.update(s, 1, reward=2.0, next_state=(1, 1, 1, 1, 0, 0), alpha=0.1, gamma=0.9)
    # target = 2 + 0.9 * max(1, 3) = 4.7; Q(s, 1) = 0 + 0.1 * (4.7 - 0)
    assert td == pytest.approx(4.7)
    assert table.get(s).tolist() == pytest.approx([0.0, 0.47])
    table.update(s, 1, reward=0.0, next_state=s, alpha=0.5, gamma=0.5)
    # target = 0 + 0.5 * 0.47; Q = 0.47 + 0.5 * (0.235 - 0.47)
    assert table.get(s)[1] == pytest.approx(0.3525)


def test_information_state_bins_counts_and_carries_the_pending_actions():
    s = information_state((0, 3, 14, 57), (Pair.P24, Pair.P13), EDGES)
    assert s == (0, 1, 2, 5, 1, 0)
    assert information_state((2, 7, 15, 39), (), EDGES) == (0, 1, 3, 4)


def test_greedy_ties_go_to_the_first_pair():
    t = QTable()
    assert t.greedy((0, 0, 0, 0)) == 0  # unseen: both 0
    t.values[(0, 0, 0, 0)] = np.array([2.0, 2.0])
    assert t.greedy((0, 0, 0, 0)) == 0
    t.values[(0, 0, 0, 0)] = np.array([2.0, 2.5])
    assert t.greedy((0, 0, 0, 0)) == 1


def test_exploration_decays_and_the_agent_is_seeded():
    cfg = QLearning()
    assert cfg.epsilon(0) == 1.0 and cfg.epsilon(10**6) == pytest.approx(0.05)
    assert cfg.epsilon(1000) == pytest.approx(0.05 + 0.95 / np.e)

    def actions(seed):
        agent = QLearningAgent(cfg, 2, np.random.default_rng(seed))
        out = []
        for k in range(200):
            a = agent.act((0, 0, 0, 0, 0, 0))
            agent.learn((0, 0, 0, 0, 0, 0), a, float(k % 3), (0, 0, 0, 0, 0, 0))
            out.append(a)
        return out

    assert actions(4) == actions(4) and actions(4) != actions(5)


def test_controller_decides_greedily_from_the_observation(tmp_path):
    sc = scenario("50av")
    table = QTable({information_state((9, 0, 9, 0), (Pair.P13, Pair.P24), EDGES):
                    np.array([0.0, 1.0])})
    save_policy(tmp_path / "p.json", table, sc, {"seed": 1}, "SUMO 1.28.0")
    ctl = QLearningController(load_policy(tmp_path / "p.json"))
    obs = Observation(0, 0.0, (9, 0, 9, 0), (0, 0, 0, 0), (Pair.P13, Pair.P24), None)
    assert ctl.decide(obs) is Pair.P24
    assert ctl.decide(Observation(0, 0.0, (0, 0, 0, 0), (0,) * 4, (Pair.P13, Pair.P24), None)
                      ) is Pair.P13


def test_policy_round_trip_and_clear_errors(tmp_path):
    sc = scenario("50av")
    table = QTable({(1, 2, 3, 4, 0, 1): np.array([0.25, -1.5])})
    path = tmp_path / "policy.json"
    save_policy(path, table, sc, {"seed": 3}, "SUMO 1.28.0")
    p = load_policy(path)
    assert p.table.values.keys() == table.values.keys() and p.scenario == sc
    assert p.table.get((1, 2, 3, 4, 0, 1)).tolist() == [0.25, -1.5]

    text = path.read_text()
    (tmp_path / "cut.json").write_text(text[: len(text) // 2])
    with pytest.raises(ConfigError, match="must be a complete JSON policy file"):
        load_policy(tmp_path / "cut.json")
    (tmp_path / "other.json").write_text(json.dumps({"hello": 1}))
    with pytest.raises(ConfigError, match="must be an avsignal policy"):
        load_policy(tmp_path / "other.json")
    bad = json.loads(text)
    bad["q"] = [[[1, 2, 3, 9, 0, 1], 0.0, 0.0]]  # bin 9 does not exist
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ConfigError, match="does not fit its discretisation"):
        load_policy(tmp_path / "bad.json")
    with pytest.raises(ConfigError, match="trained for timing.delay_blocks=2, not 3"):
        p.check_compatible(Scenario(timing=Timing(delay_blocks=3)), "--policy")
    with pytest.raises(ConfigError, match="count_edges"):
        p.check_compatible(Scenario(qlearning=QLearning(count_edges=(0, 5))), "--policy")
