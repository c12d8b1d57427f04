"""avsignal.kernel.netloop on a real SUMO run: what a signal observes and its rewards."""

from __future__ import annotations

import pytest

from avsignal.config import RewardKind, scenario
from avsignal.kernel.netloop import NetLoop, net_reward
from avsignal.runs.netrun import setup_of
from avsignal.signals.netspec import read_signals
from nets import t_junction


@pytest.fixture(scope="module")
def held_red(tmp_path_factory):
    """The T-junction with its first green held for 30 blocks: the other approach's lane
    fills, then its vehicles wait to be inserted. The observations of each block."""
    t = t_junction(tmp_path_factory.mktemp("t"))
    setup = setup_of(scenario("50av"), t.net, t.routes)
    loop = NetLoop(setup, read_signals(t.net), 1001, 30 * 15.0,
                   tmp_path_factory.mktemp("run"), waiting=True)
    try:
        trace = [loop.reset()["C"]]
        for _ in range(30):
            trace.append(loop.step_block({"C": 0})["C"])
    finally:
        loop.close()
    return trace


def test_a_starved_approach_shows_in_the_backlog_and_the_waiting(held_red):
    assert held_red[0].backlog == 0 and held_red[0].cz_waiting == 0.0
    assert held_red[-1].backlog > 0  # the red lane is full back to its start
    waits = [o.cz_waiting for o in held_red]
    # the red approach (S, lane 1) only queues: the waiting grows block on block by
    # about its queue x 15 s
    red = [o.counts[1] for o in held_red]
    assert red[-1] >= 20 and waits[-1] - waits[-2] > 10.0 * red[-2]

def test_the_count_prices_the_backlog_and_the_waiting_reward_its_drop(held_red):
    a, b = held_red[-2], held_red[-1]
    assert net_reward(RewardKind.COUNT, a, b) == -(sum(b.counts) + b.backlog)
    assert net_reward(RewardKind.WAITING, a, b) == a.cz_waiting - b.cz_waiting < 0
    assert net_reward(RewardKind.PAPER, a, b) == sum(a.counts) - sum(b.counts)
