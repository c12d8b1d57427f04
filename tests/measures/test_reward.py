"""avsignal.measures.reward: every kind over plain per-lane numbers, its weights, and the shares."""

from __future__ import annotations

import numpy as np
import pytest

from avsignal.config import ConfigError, Reward, RewardKind, scenario_from_dict
from avsignal.measures.reward import LaneReadings, block_reward, shares

W = (1.0, 2.0, 0.5, 0.0)  # the last lane weighs nothing
BEFORE = LaneReadings(counts=(4, 3, 2, 1), halting=(2, 1, 1, 0), downstream=(1, 1, 0, 5),
                      backlog=(0, 0, 0, 0), waiting=(10.0, 1.0, 4.0, 7.0))
AFTER = LaneReadings(counts=(1, 2, 6, 9), halting=(1, 2, 3, 4), downstream=(2, 0, 1, 3),
                     backlog=(0, 1, 0, 7), waiting=(2.0, 3.0, 0.0, 1.0))


def test_each_kind_by_its_definition_weighted_lane_by_lane():
    def g(kind):
        return block_reward(kind, W, BEFORE, AFTER)

    # Eq. 12: the drop of the weighted CZ count
    assert g(RewardKind.PAPER) == (4 + 6 + 1) - (1 + 4 + 3)
    # the drop of the weighted accumulated CZ waiting
    assert g(RewardKind.WAITING) == (10 + 2 + 2) - (2 + 6 + 0)
    # minus |weighted in - out| at the block's end
    assert g(RewardKind.PRESSURE) == -abs((1 - 2) + 2 * (2 - 0) + 0.5 * (6 - 1))
    # minus the weighted halting at the block's end
    assert g(RewardKind.QUEUE) == -(1 + 4 + 1.5)
    # minus the weighted CZ count and insertion backlog at the block's end
    assert g(RewardKind.COUNT) == -(1 + 2 * (2 + 1) + 0.5 * 6)
    # the levels read only the block's end; no kind gives -0.0 (blocks.csv would say it)
    calm = LaneReadings((0,) * 4, (0,) * 4, (0,) * 4, (0,) * 4, (0.0,) * 4)
    for kind in RewardKind:
        assert str(block_reward(kind, W, calm, calm)) == "0.0"


def test_a_weight_of_zero_removes_a_lane_and_the_weights_scale():
    busy = LaneReadings((0, 0, 0, 50), (0, 0, 0, 50), (0, 0, 0, 9), (0, 0, 0, 30),
                        (0.0, 0.0, 0.0, 900.0))
    for kind in RewardKind:
        assert block_reward(kind, W, BEFORE, AFTER) == block_reward(
            kind, W, BEFORE, _plus(AFTER, busy)), kind
        if kind is not RewardKind.PRESSURE:  # (an absolute value: not linear in W)
            assert block_reward(kind, tuple(3 * w for w in W), BEFORE, AFTER) == \
                3 * block_reward(kind, W, BEFORE, AFTER)


def _plus(a: LaneReadings, b: LaneReadings) -> LaneReadings:
    return LaneReadings(*(tuple(np.add(x, y).tolist()) for x, y in
                          zip((a.counts, a.halting, a.downstream, a.backlog, a.waiting),
                              (b.counts, b.halting, b.downstream, b.backlog, b.waiting))))


def test_the_waiting_reward_needs_the_waiting_measured():
    with pytest.raises(AssertionError, match="needs A"):
        block_reward(RewardKind.WAITING, W, BEFORE, LaneReadings((0,) * 4, (0,) * 4,
                                                                  (0,) * 4, (0,) * 4))


def test_shares_split_what_has_several_lanes_equally_and_are_the_identity_on_the_builtin():
    # the built-in net: exit lane j fed by lane j alone, edge j holding lane j alone
    assert (shares([[0], [1], [2], [3]], 4) == np.eye(4)).all()
    # a T-junction's three outgoing lanes, fed by two incoming lanes each
    s = shares([[1, 2], [0, 2], [0, 1]], 3)
    assert s.sum(axis=0).tolist() == [1.0, 1.0, 1.0]  # each lane's vehicles counted once
    assert (s @ [4, 2, 6]).tolist() == [4.0, 5.0, 3.0]
    # an edge of two lanes: its backlog half on each (a lane named twice counts once)
    assert (shares([[0, 1, 1], [2]], 3) @ [6, 5]).tolist() == [3.0, 3.0, 5.0]


def test_lane_weights_are_a_table_of_lane_ids_checked_and_kept_sorted():
    sc = scenario_from_dict({"reward": {"kind": "queue",
                                        "lane_weights": {"b_0": 2, "-a#1_0": 0.0}}})
    assert sc.reward.lane_weights == (("-a#1_0", 0.0), ("b_0", 2.0))
    # config.json's form reads back to the same scenario
    assert scenario_from_dict(sc.to_dict(), base=sc).reward == sc.reward
    for bad, msg in (({"b_0": 101}, r"reward.lane_weights\['b_0'\]=101: must be a finite "
                      r"number in \[0, 100\]"),
                     ({"": 1.0}, r"must be a table of ids \(non-empty strings\)"),
                     ([["a", 1], ["a", 2]], "each id once \\('a' twice\\)"),
                     (3, "must be a table of ids")):
        with pytest.raises(ConfigError, match=msg):
            Reward(lane_weights=bad)
