"""The safety monitor and the light's plain data, without SUMO: the built-in net's foes
(read from sumo_net/ as any net's) and hand-made foe matrices."""

import pytest

from avsignal.config import Pair
from avsignal.signals.netspec import read_signals
from avsignal.signals.signal import Phase, SignalMonitor, merge_phases, state_string
from avsignal.world import network

P13, P24 = Pair.P13, Pair.P24
BUILTIN = read_signals(network.DEFAULT_NET_DIR / network.NET_FILE)[0]


def builtin_monitor(amber_steps: int) -> SignalMonitor:
    """The built-in signal's monitor with T_alert = ``amber_steps`` on every link."""
    runs = frozenset({amber_steps}) if amber_steps else frozenset()
    return SignalMonitor(BUILTIN.foes, BUILTIN.yields, (runs,) * 4)


def test_state_strings_name_links_by_arm():
    assert state_string(green=P13) == "GrGr"
    assert state_string(green=P24) == "rGrG"
    assert state_string(amber=P13) == "yryr"
    assert state_string() == "rrrr"


def test_merge_phases_joins_equal_neighbours():
    assert merge_phases([Phase(1, "a"), Phase(2, "a"), Phase(3, "b")]) == (
        Phase(3, "a"), Phase(3, "b"))


def test_the_builtin_foes_are_the_crossing_pairs():
    # each arm's straight crosses both arms of the other pair, never its opposite
    assert BUILTIN.foes == (frozenset({1, 3}), frozenset({0, 2}),) * 2


def test_monitor_catches_each_violation():
    mon = builtin_monitor(2)
    for s in ["GrGr", "GGGr"]:
        mon.observe(s)
    assert mon.conflict_steps == 1
    mon = builtin_monitor(2)
    for s in ["GrGr", "rrrr"]:  # green straight to red
        mon.observe(s)
    assert mon.amber_violations == 2
    mon = builtin_monitor(2)
    for s in ["GrGr", "yryr", "rrrr"]:  # one step of amber instead of two
        mon.observe(s)
    assert mon.amber_violations == 2
    mon = builtin_monitor(2)
    for s in ["GrGr", "yryr", "yryr", "rGrG"]:
        mon.observe(s, "GrGr")
    assert mon.amber_violations == 0 and mon.mismatch_steps == 3 and not mon.ok
    mon = builtin_monitor(0)  # no amber planned: green to red is the plan, amber a fault
    for s in ["GrGr", "rGrG", "rGyr", "rGrr"]:  # amber from red, of an unplanned length
        mon.observe(s)
    assert mon.amber_violations == 2 and mon.conflict_steps == 1  # rGyr: amber beside G


def test_monitor_counts_held_states_like_changing_ones():
    # a light held for several steps takes the monitor's short path: runs still count
    mon = builtin_monitor(2)
    for s in ["GrGr", "yryr", "yryr", "yryr", "rGrG"]:  # three steps of amber, not two
        mon.observe(s)
    assert mon.amber_violations == 2 and mon.steps == 5
    mon = builtin_monitor(2)
    for s in ["GrGr", "GGGr", "GGGr", "GGGr"]:
        mon.observe(s, "GrGr")
    assert mon.conflict_steps == 3 and mon.mismatch_steps == 3


@pytest.mark.parametrize(("before", "state"), [("GrGr", "yGrr"), ("rGrG", "Gyrr")])
def test_an_amber_beside_a_foe_green_is_a_conflict_on_the_builtin_net(before, state):
    # as the paper's rule: a link of (1,3) and one of (2,4) open together, amber or green
    mon = builtin_monitor(1)
    for s in [before, state]:
        mon.observe(s)
    assert mon.conflict_steps == 1


# A hand-made junction: link 0 a straight, link 1 the oncoming left turn (foe of 0, and
# its response names 0: it yields), link 2 a crossing straight (foe of both, no response).
FOES = (frozenset({1, 2}), frozenset({0, 2}), frozenset({0, 1}))
YIELDS = (frozenset(), frozenset({0}), frozenset())
RUNS = (frozenset({3}),) * 3


def observed(*states: str) -> SignalMonitor:
    mon = SignalMonitor(FOES, YIELDS, RUNS)
    for s in states:
        mon.observe(s)
    return mon


def test_a_permitted_left_yielding_to_its_foe_is_no_conflict():
    assert observed("Ggr", "Ggr").conflict_steps == 0
    # its amber after 'g' still yields; the straight's amber after 'G' keeps its priority
    assert observed("Ggr", "yyr", "yyr", "yyr", "rrr").ok


@pytest.mark.parametrize(("state", "why"), [
    ("GGr", "two priority greens that are foes"),
    ("gGr", "link 0 yields to no one: its response does not name link 1"),
    ("Grg", "a crossing straight whose response names no foe"),
    ("grg", "two minor greens neither of which yields to the other"),
])
def test_foes_open_with_neither_yielding_conflict(state, why):
    assert observed(state).conflict_steps == 1, why


def test_a_green_during_a_foes_amber_after_priority_green_is_a_conflict():
    # link 0 was 'G': its amber still has the right of way it had; link 2 crosses it
    assert observed("Grr", "yrG").conflict_steps == 1
    assert observed("rgr", "ryG").conflict_steps == 1  # the left's amber: 2 is no foe it
    # yields to (its response names only 0)


def test_amber_runs_are_held_to_each_links_plan():
    mon = SignalMonitor(FOES, YIELDS, (frozenset({3}), frozenset({2, 4}), frozenset()))
    for s in ["GGr", "yyr", "yyr", "ryr", "ryr", "rrr"]:  # link 0: 2 steps, link 1: 4
        mon.observe(s)
    assert mon.amber_violations == 1  # link 0's; link 1's 4 steps are planned
    mon = SignalMonitor(FOES, YIELDS, (frozenset({3}), frozenset({2, 4}), frozenset()))
    for s in ["rrG", "rrr"]:  # link 2 is never cleared by amber in its plan
        mon.observe(s)
    assert mon.amber_violations == 0


def test_an_amber_already_on_at_the_first_step_is_not_timed():
    # a program SUMO runs from its own offset may start inside an amber
    assert observed("yrr", "rrr").amber_violations == 0
    assert observed("yrr", "Grr").amber_violations == 1  # amber that does not end in red


def test_monitor_rows_must_match_the_links():
    with pytest.raises(ValueError, match="2 foe rows, 3 yield rows and 3 amber rows"):
        SignalMonitor(FOES[:2], YIELDS, RUNS)
