"""The block signal state machine, without SUMO."""

import numpy as np
import pytest

from avsignal.config import Pair, Timing
from avsignal.signals.signal import (
    Phase,
    SignalMonitor,
    SignalSchedule,
    block_states,
    merge_phases,
    plan_phases,
    state_string,
)

P13, P24 = Pair.P13, Pair.P24


def test_state_strings_name_links_by_arm():
    assert state_string(green=P13) == "GrGr"
    assert state_string(green=P24) == "rGrG"
    assert state_string(amber=P13) == "yryr"
    assert state_string() == "rrrr"


def run_schedule(timing, decisions):
    """Blocks and the per-step states the schedule produces for ``decisions``."""
    sched = SignalSchedule(timing)
    blocks, states = [], []
    for d in decisions:
        prev = sched.previous
        b = sched.commit(d)
        # the installed program's first block must equal the block's own states
        program = [ph.state for ph in sched.phases(b, prev) for _ in range(ph.steps)]
        own = block_states(b, prev, timing)
        assert program[: len(own)] == own
        blocks.append(b)
        states.extend(own)
    return blocks, states


@pytest.mark.parametrize("delay", [0, 1, 2, 3, 5])
def test_applied_pair_is_the_one_decided_d_a_blocks_before(delay):
    timing = Timing(delay_blocks=delay)
    rng = np.random.default_rng(7)
    decisions = [Pair.P13 if x else Pair.P24 for x in rng.integers(0, 2, 60)]
    blocks, _ = run_schedule(timing, decisions)
    pending = list(timing.pending_at_start())
    for b in blocks:
        want = decisions[b.index - delay] if b.index >= delay else pending[b.index]
        assert b.applied == want
        assert b.decided == decisions[b.index]
        assert len(b.committed) == delay + 1


def test_initial_pending_default_alternates_and_is_configurable():
    assert Timing(delay_blocks=3).pending_at_start() == (P13, P24, P13)
    t = Timing(delay_blocks=2, initial_pending=(24, 24))
    blocks, _ = run_schedule(t, [P13, P13, P13])
    assert [b.applied for b in blocks] == [P24, P24, P13]
    assert [b.amber for b in blocks] == [False, False, True]


@pytest.mark.parametrize("step,amber", [(0.1, 3.0), (0.5, 3.0), (1.0, 2.0), (0.1, 0.0)])
def test_invariants_hold_on_random_plans(step, amber):
    timing = Timing(step=step, amber=amber)
    rng = np.random.default_rng(3)
    decisions = [Pair.P13 if x else Pair.P24 for x in rng.integers(0, 2, 200)]
    blocks, states = run_schedule(timing, decisions)
    mon = SignalMonitor(timing.amber_steps)
    for s in states:
        mon.observe(s, s)
    assert mon.ok and mon.steps == 200 * timing.block_steps
    # amber exactly where the applied pair changes, and of exactly T_alert
    for prev, b in zip(blocks, blocks[1:]):
        assert b.amber == (b.applied != prev.applied and timing.amber_steps > 0)
    changes = sum(b.amber for b in blocks)
    assert sum(s.count("y") for s in states) == 2 * changes * timing.amber_steps


def test_decided_amber_announces_the_change_of_the_target_block():
    timing = Timing(delay_blocks=2)
    decisions = [P13, P13, P24, P24, P13]
    blocks, _ = run_schedule(timing, decisions)
    # target blocks 2..6 get P13, P13, P24, P24, P13 after pending (P13, P24)
    assert [b.decided_amber for b in blocks] == [True, False, True, False, True]
    by_index = {b.index: b for b in blocks}
    for b in blocks:
        target = by_index.get(b.index + 2)
        if target is not None:
            assert target.amber == b.decided_amber


def test_phases_are_merged_and_carry_real_durations():
    timing = Timing()  # 150 steps a block, 30 of amber
    phases = plan_phases([P13, P13, P24], None, timing)
    assert phases == (Phase(300, "GrGr"), Phase(30, "yryr"), Phase(120, "rGrG"))
    assert merge_phases([Phase(1, "a"), Phase(2, "a"), Phase(3, "b")]) == (
        Phase(3, "a"), Phase(3, "b"))


def test_monitor_catches_each_violation():
    mon = SignalMonitor(amber_steps=2)
    for s in ["GrGr", "GGGr"]:
        mon.observe(s)
    assert mon.conflict_steps == 1
    mon = SignalMonitor(amber_steps=2)
    for s in ["GrGr", "rrrr"]:  # green straight to red
        mon.observe(s)
    assert mon.amber_violations == 2
    mon = SignalMonitor(amber_steps=2)
    for s in ["GrGr", "yryr", "rrrr"]:  # one step of amber instead of two
        mon.observe(s)
    assert mon.amber_violations == 2
    mon = SignalMonitor(amber_steps=2)
    for s in ["GrGr", "yryr", "yryr", "rGrG"]:
        mon.observe(s, "GrGr")
    assert mon.amber_violations == 0 and mon.mismatch_steps == 3 and not mon.ok


def test_monitor_counts_held_states_like_changing_ones():
    # a light held for several steps takes the monitor's short path: runs still count
    mon = SignalMonitor(amber_steps=2)
    for s in ["GrGr", "yryr", "yryr", "yryr", "rGrG"]:  # three steps of amber, not two
        mon.observe(s)
    assert mon.amber_violations == 2 and mon.steps == 5
    mon = SignalMonitor(amber_steps=2)
    for s in ["GrGr", "GGGr", "GGGr", "GGGr"]:
        mon.observe(s, "GrGr")
    assert mon.conflict_steps == 3 and mon.mismatch_steps == 3
