"""avsignal.signals.schedule: the delayed plan over a program's green phases, without SUMO."""

from __future__ import annotations

import numpy as np
import pytest

from avsignal.config import ConfigError, Pair, Timing
from avsignal.signals.netspec import read_signals
from avsignal.signals.schedule import PhaseSchedule
from avsignal.signals.signal import SignalSchedule, block_states
from avsignal.world import network
from nets import four_arm_protected_left

BUILTIN = read_signals(network.DEFAULT_NET_DIR / network.NET_FILE)[0]
GREEN_OF = {Pair.P13: 0, Pair.P24: 1}  # the built-in program's greens: GrGr, rGrG


@pytest.mark.parametrize("d_a", [0, 1, 2, 4])
def test_on_the_builtin_net_it_is_the_papers_schedule_phase_for_phase(d_a):
    t = Timing(delay_blocks=d_a)
    paper = SignalSchedule(t)
    mine = PhaseSchedule(BUILTIN, t.step, t.block_steps, d_a)
    assert mine.pending == tuple(GREEN_OF[p] for p in paper.pending)
    rng = np.random.default_rng(7)
    for _ in range(30):
        pair = Pair.P13 if rng.random() < 0.5 else Pair.P24
        prev_p, prev_m = paper.previous, mine.previous
        bp, bm = paper.commit(pair), mine.commit(GREEN_OF[pair])
        assert (bm.applied, bm.transition) == (GREEN_OF[bp.applied], bp.amber)
        assert mine.phases(bm, prev_m) == paper.phases(bp, prev_p)
        assert mine.block_states(bm, prev_m) == block_states(bp, prev_p, t)


def test_the_programs_own_transitions_run_between_greens(tmp_path):
    spec = read_signals(four_arm_protected_left(tmp_path).net)[0]
    plan = PhaseSchedule(spec, 0.1, 150, delay_blocks=1)
    assert plan.pending == (0,)
    b0 = plan.commit(2)
    assert (b0.applied, b0.transition, b0.committed) == (0, False, (0, 2))
    phases = plan.phases(b0, None)
    yellow = spec.transition(0, 1)  # main green -> left green: the program's 3 s yellow
    assert phases[0].state == spec.greens[0].state and phases[0].steps == 150
    assert [(p.state, p.steps / 10) for p in phases[1:-1]] == list(yellow)
    assert phases[-1].state == spec.greens[2].state
    assert sum(p.steps for p in phases) == 300
    states = plan.block_states(plan.commit(0), 0)  # block 1 runs green 2, from green 0
    assert len(states) == 150 and states[-1] == spec.greens[2].state
    assert states[0] == spec.transition(0, 2)[0][0]


def test_bad_decisions_and_transitions_longer_than_a_block_are_config_errors(tmp_path):
    plan = PhaseSchedule(BUILTIN, 0.1, 150, 2)
    for bad in (2, -1, True, 0.0):
        with pytest.raises(ConfigError, match=r"decision=.*: must be a green phase index of "
                           r"signal 'C', 0..1"):
            plan.commit(bad)
    with pytest.raises(ConfigError, match=r"initial_pending=\[0\]: must be 2 green phase"):
        PhaseSchedule(BUILTIN, 0.1, 150, 2, initial_pending=[0])
    with pytest.raises(ConfigError, match=r"the transition from green 0 to 1 lasts 3 s: must "
                       r"be shorter than a block \(3 s\)"):
        PhaseSchedule(BUILTIN, 0.1, 30, 2)
    with pytest.raises(ConfigError, match=r"a transition phase of 3 s .* whole positive "
                       r"number of steps of 0.7 s"):
        PhaseSchedule(BUILTIN, 0.7, 30, 2)


@pytest.mark.parametrize("d_a", [0, 1, 2])
def test_the_latest_green_and_its_run_follow_the_decisions(d_a):
    plan = PhaseSchedule(BUILTIN, 0.1, 150, d_a)
    # the initial pending alternate (0, 1, ...): a run of one; with d_a = 0 nothing yet
    assert (plan.last, plan.held) == ((None, 0) if d_a == 0 else ((d_a - 1) % 2, 1))
    runs = []
    for g in (1, 1, 1, 0, 1, 1):
        plan.commit(g)
        runs.append((plan.last, plan.held))
    first = 1 + (d_a > 0 and (d_a - 1) % 2 == 1)  # the pending 1 continues the run
    assert runs == [(1, first), (1, first + 1), (1, first + 2), (0, 1), (1, 1), (1, 2)]
