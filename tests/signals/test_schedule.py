"""avsignal.signals.schedule: the delayed plan over a program's green phases, without SUMO."""

from __future__ import annotations

import numpy as np
import pytest

from avsignal.config import ConfigError, Pair, Timing
from avsignal.signals.netspec import read_signals
from avsignal.signals.protocol import ACTIONS, action_of
from avsignal.signals.schedule import PhaseSchedule, amber_runs, program_amber_runs
from avsignal.signals.signal import Phase, SignalMonitor
from avsignal.world import network
from nets import four_arm_protected_left

BUILTIN = read_signals(network.DEFAULT_NET_DIR / network.NET_FILE)[0]
G13, G24, Y13, Y24 = "GrGr", "rGrG", "yryr", "ryry"


def paper_schedule(t: Timing) -> PhaseSchedule:
    """The built-in loop's schedule: the net's greens (action order), T_alert of amber."""
    return PhaseSchedule(BUILTIN, t.step, t.block_steps, t.delay_blocks,
                         [action_of(p) for p in t.pending_at_start()],
                         amber_steps=t.amber_steps)


def run_schedule(plan: PhaseSchedule, decisions):
    """Blocks, the installed phases and the per-step states of ``decisions``."""
    blocks, programs, states = [], [], []
    for d in decisions:
        prev = plan.previous
        b = plan.commit(d)
        phases = plan.phases(b, prev)
        # the installed program's first block must equal the block's own states
        program = [ph.state for ph in phases for _ in range(ph.steps)]
        own = plan.block_states(b, prev)
        assert program[: len(own)] == own
        blocks.append(b)
        programs.append(phases)
        states.extend(own)
    return blocks, programs, states


@pytest.mark.parametrize(("d_a", "decisions", "expected"), [
    (0, [0, 0, 1, 0], [
        [(150, G13)], [(150, G13)], [(30, Y13), (120, G24)], [(30, Y24), (120, G13)]]),
    (1, [1, 1, 0], [
        [(150, G13), (30, Y13), (120, G24)], [(30, Y13), (270, G24)],
        [(150, G24), (30, Y24), (120, G13)]]),
    (2, [1, 0], [
        [(150, G13), (30, Y13), (270, G24)],
        [(30, Y13), (270, G24), (30, Y24), (120, G13)]]),
])
def test_the_paper_schedule_on_the_builtin_net(d_a, decisions, expected):
    # pending at k = 0 alternate from (1,3); a change of pair opens with 3 s of amber for
    # the pair that was green while the other stays red
    t = Timing(delay_blocks=d_a)
    _, programs, _ = run_schedule(paper_schedule(t), decisions)
    assert programs == [tuple(Phase(n, s) for n, s in want) for want in expected]
    # the net's own program (3 s yellows between the greens) gives the same at T_alert 3 s
    own = PhaseSchedule(BUILTIN, t.step, t.block_steps, d_a)
    assert run_schedule(own, decisions)[1] == programs


@pytest.mark.parametrize("delay", [0, 1, 2, 3, 5])
def test_applied_green_is_the_one_decided_d_a_blocks_before(delay):
    timing = Timing(delay_blocks=delay)
    decisions = [int(x) for x in np.random.default_rng(7).integers(0, 2, 60)]
    blocks, _, _ = run_schedule(paper_schedule(timing), decisions)
    pending = [action_of(p) for p in timing.pending_at_start()]
    for b in blocks:
        want = decisions[b.index - delay] if b.index >= delay else pending[b.index]
        assert b.applied == want and b.decided == decisions[b.index]
        assert len(b.committed) == delay + 1


def test_initial_pending_is_configurable():
    t = Timing(delay_blocks=2, initial_pending=(24, 24))
    blocks, _, _ = run_schedule(paper_schedule(t), [0, 0, 0])
    assert [ACTIONS[b.applied] for b in blocks] == [Pair.P24, Pair.P24, Pair.P13]
    assert [b.transition for b in blocks] == [False, False, True]


@pytest.mark.parametrize("step,amber", [(0.1, 3.0), (0.5, 3.0), (1.0, 2.0), (0.1, 0.0)])
def test_invariants_hold_on_random_plans(step, amber):
    timing = Timing(step=step, amber=amber)
    plan = paper_schedule(timing)
    decisions = [int(x) for x in np.random.default_rng(3).integers(0, 2, 200)]
    blocks, _, states = run_schedule(plan, decisions)
    mon = SignalMonitor(BUILTIN.foes, BUILTIN.yields, plan.amber_runs)
    for s in states:
        mon.observe(s, s)
    assert mon.ok and mon.steps == 200 * timing.block_steps
    # amber exactly where the applied green changes, and of exactly T_alert
    for prev, b in zip(blocks, blocks[1:]):
        assert b.transition == (b.applied != prev.applied and timing.amber_steps > 0)
    assert sum(s.count("y") for s in states) == 2 * sum(b.transition for b in blocks) * \
        timing.amber_steps
    runs = frozenset({timing.amber_steps}) if amber else frozenset()
    assert plan.amber_runs == (runs,) * 4


def test_decided_transition_announces_the_change_of_the_target_block():
    blocks, _, _ = run_schedule(paper_schedule(Timing(delay_blocks=2)), [0, 0, 1, 1, 0])
    # target blocks 2..6 get 0, 0, 1, 1, 0 after pending (0, 1)
    assert [b.decided_transition for b in blocks] == [True, False, True, False, True]
    by_index = {b.index: b for b in blocks}
    for b in blocks:
        target = by_index.get(b.index + 2)
        if target is not None:
            assert target.transition == b.decided_transition


def test_amber_runs_per_link():
    runs = amber_runs([(Phase(30, "yyr"), Phase(20, "ryr")), (Phase(5, "Grr"),), ()], 3)
    assert runs == (frozenset({30}), frozenset({50}), frozenset())
    # the built-in net's own program: 3 s yellows on every link (SUMO runs it by itself)
    assert program_amber_runs(BUILTIN, 0.1) == (frozenset({30}),) * 4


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
    with pytest.raises(ConfigError, match=r"amber_steps=30: must be 0\.\.29"):
        PhaseSchedule(BUILTIN, 0.1, 30, 2, amber_steps=30)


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
