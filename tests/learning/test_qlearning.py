"""The Q-learning agent and the policy file, without SUMO."""

import json

import numpy as np
import pytest

from avsignal.config import ConfigError, Pair, QLearning, Scenario, Timing, scenario
from avsignal.learning.qlearning import (
    QLearningAgent,
    QLearningController,
    QTable,
    information_state,
    load_policy,
    save_policy,
)
from avsignal.signals.protocol import Observation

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
    with pytest.raises(ConfigError, match=r"q\[0\]=\[\[1, 2, 3, 9, 0, 1\], 0.0, 0.0\]: must be "
                                          r"\[state, q\(13\), q\(24\)\] with a state of 4 bins in "
                                          r"\[0, 5\]"):
        load_policy(tmp_path / "bad.json")
    with pytest.raises(ConfigError, match="trained for timing.delay_blocks=2, not 3"):
        p.check_compatible(Scenario(timing=Timing(delay_blocks=3)), "--policy")
    with pytest.raises(ConfigError, match="count_edges"):
        p.check_compatible(Scenario(qlearning=QLearning(count_edges=(0, 5))), "--policy")


def _policy_text(tmp_path):
    path = tmp_path / "policy.json"
    save_policy(path, QTable({(1, 2, 3, 4, 0, 1): np.array([0.25, -1.5])}), scenario("50av"),
                {"seed": 3, "episode_seeds": [3]}, "SUMO 1.28.0")
    return path.read_text()


def _edited(data, key, value):
    """``data`` with the entry at the dotted ``key`` (list indices as numbers) replaced."""
    *parents, last = key.split(".")
    node = data
    for k in parents:
        node = node[int(k)] if isinstance(node, list) else node[k]
    node[int(last) if isinstance(node, list) else last] = value
    return data


@pytest.mark.parametrize("key,value,message", [
    # a state key or an action given as a float is refused, not truncated
    ("q.0.0", [1.0, 2, 3, 4, 0, 1], r"q\[0\]=.*must be \[state, q\(13\), q\(24\)\]"),
    ("q.0.0", [1, 2, 3, 4, 0, 1.5], r"q\[0\]=.*\(integers\)"),
    ("q.0.0", [True, 2, 3, 4, 0, 1], r"q\[0\]="),
    ("q.0.0", [1, 2, 3, 4, 0], r"q\[0\]="),  # d_a = 2 actions
    ("q.0.1", "0.25", r"q\[0\]=.*Q-values must be finite numbers in \[-1e\+10, 1e\+10\]"),
    ("q.0.1", 1e300, r"Q-values must be finite numbers"),
    ("q.0.1", None, r"Q-values must be finite numbers"),
    ("q", {"a": 1}, r"q=\{'a': 1\}: must be a list of \[state, q\(13\), q\(24\)\] rows"),
    ("schema_version", True, r"schema_version=True: must be 1"),
    ("schema_version", 1.0, r"schema_version=1.0: must be 1"),
    ("delay_blocks", 2.0, r"delay_blocks / count_edges disagree"),
    ("scenario.demand.n_max", 2**40,
     r"scenario.demand.n_max=1099511627776: must be an integer in \[1, 10000\]"),
    ("scenario.name", "..", r"scenario.name='..': must be a name"),
    ("training.seed", 1.5, r"training.seed=1.5: must be an integer in \[0, 2\^32 - 1\]"),
    ("training.seed", -1, r"training.seed=-1: must be"),
    ("training.episode_seeds", [1, "2"], r"training.episode_seeds=\[1, '2'\]: must be a list"),
    ("training.wall", 3, r"training.'wall': must be a known key"),
    ("training", [], r"training=\[\]: must be a table"),
])
def test_policy_files_are_checked_strictly_before_use(tmp_path, key, value, message):
    data = _edited(json.loads(_policy_text(tmp_path)), key, value)
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=message) as exc:
        load_policy(tmp_path / "bad.json")
    assert "\n" not in str(exc.value) and len(str(exc.value)) < 400
    assert str(exc.value).startswith(f"--policy={str(tmp_path / 'bad.json')!r}")


def test_policy_files_of_hostile_size_or_shape_are_refused(tmp_path):
    text = _policy_text(tmp_path)
    cases = {
        "digits.json": (text.replace("0.25", "1" * 5000), r"an integer of 5000 digits"),
        "longfloat.json": (text.replace("0.25", "0." + "1" * 5000), r"a number written with"),
        "nan.json": (text.replace("0.25", "NaN"), r"it holds NaN, not a finite number"),
        "inf.json": (text.replace("0.25", "1e999"), r"beyond the range of a float"),
        "nested.json": (text.replace('"q": [', '"q": [' + "[" * 100_000 + "]" * 100_000 + ",", 1),
                        r"nested deeper than any policy"),
        "twice.json": (text.replace('"q": [', '"q": [[[1, 2, 3, 4, 0, 1], 0.0, 0.0],', 1),
                       r"state \[1, 2, 3, 4, 0, 1\] is listed twice"),
        "latin1.json": (text.replace('"50av"', '"50\xe9v"'), r"must be a complete JSON policy"),
    }
    for name, (body, message) in cases.items():
        assert body != text, name  # the edit took
        path = tmp_path / name
        path.write_bytes(body.encode("latin-1"))
        with pytest.raises(ConfigError, match=message) as exc:
            load_policy(path)
        assert "\n" not in str(exc.value) and len(str(exc.value)) < 400, name
    big = tmp_path / "big.json"
    with open(big, "wb") as f:  # sparse: 65 MiB without writing them
        f.truncate((64 << 20) + 1)
    with pytest.raises(ConfigError, match=r"must be a complete JSON policy file of at most "
                                          r"67108864 bytes \(it has 67108865\)"):
        load_policy(big)
    with pytest.raises(ConfigError, match=r"must be a complete JSON policy file \(it is a "
                                          r"directory\)"):
        load_policy(tmp_path)
    with pytest.raises(ConfigError, match=r"must be a complete JSON policy file \(No such file"):
        load_policy(tmp_path / "none.json")


def test_the_reward_kind_is_recorded_and_never_makes_a_policy_incompatible(tmp_path):
    from dataclasses import replace

    from avsignal.config import Reward, RewardKind

    sc = replace(scenario("50av"), reward=Reward(kind=RewardKind.WAITING))
    table = QTable({(1, 2, 3, 4, 0, 1): np.array([0.25, -1.5])})
    save_policy(tmp_path / "p.json", table, sc, {"seed": 1}, "SUMO 1.28.0")
    assert json.loads((tmp_path / "p.json").read_text())["scenario"]["reward"]["kind"] == (
        "waiting")
    policy = load_policy(tmp_path / "p.json")
    assert policy.scenario.reward.kind is RewardKind.WAITING
    for kind in RewardKind:  # the reward enters the TD target only, not the state
        policy.check_compatible(replace(sc, reward=Reward(kind=kind)), "--policy")
