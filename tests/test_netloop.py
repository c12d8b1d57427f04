"""avsignal.netloop on a real SUMO run: what a signal observes and its rewards."""

from __future__ import annotations

import pytest

from avsignal.config import RewardKind, scenario
from avsignal.netloop import NetLoop, net_reward
from avsignal.netrun import safety, setup_of
from avsignal.netspec import read_signals
from avsignal.protocol import SumoProgram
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
    assert loop.monitors["C"].ok and loop.monitors["C"].steps == 30 * 150
    return trace


def _run_program(tmp_path, states: list[tuple[float, str]], blocks: int = 4) -> NetLoop:
    """The T-junction under a program of SUMO's own with ``states`` ((duration [s],
    state) phases), for ``blocks`` blocks; the loop, closed."""
    t = t_junction(tmp_path / "net")
    phases = "".join(f'<phase duration="{d:g}" state="{s}"/>' for d, s in states)
    program = SumoProgram("forced", f'<tlLogic id="C" type="static" programID="forced" '
                                    f'offset="0">{phases}</tlLogic>\n')
    loop = NetLoop(setup_of(scenario("50av"), t.net, t.routes), read_signals(t.net), 1001,
                   blocks * 15.0, tmp_path / "run", program=program)
    try:
        loop.reset()
        while not loop.done:
            loop.step_block(None)
    finally:
        loop.close()
    return loop


def test_the_monitor_counts_foe_links_forced_green_together(tmp_path):
    # every link of the T-junction 'G' at once: the left turn E->S (link 1) then has
    # priority over the oncoming W->E (5) it crosses, and S->W (3) crosses both
    loop = _run_program(tmp_path, [(1000.0, "GGGGGG")])
    s = safety(loop)
    assert s["conflicting_green_steps"] == 4 * 150 and s["plan_mismatch_steps"] == 0
    # its left turn minor ('g'): it yields to 5; S's links still cross the main road's
    loop = _run_program(tmp_path / "b", [(1000.0, "GgrrGG")])
    assert safety(loop)["conflicting_green_steps"] == 0


def test_the_monitor_counts_amber_faults_of_a_program(tmp_path):
    # green straight to red (the net's program clears every link with 3 s of yellow), then
    # a 2 s yellow: both are faults, on each link they change
    loop = _run_program(tmp_path, [(10.0, "GgrrGG"), (5.0, "rrGGGr"), (2.0, "rryyGr"),
                                   (13.0, "GgrrGG")], blocks=2)
    m = loop.monitors["C"]
    assert m.conflict_steps == 0
    # 0->... at 10 s: links 0, 1, 5 green to red (3 faults); at 15 s links 2, 3 turn
    # yellow for 2 s, not 3 (2 faults); the cycle's end at 30 s is the run's end
    assert m.amber_violations == 5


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
