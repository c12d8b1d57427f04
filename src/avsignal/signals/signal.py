"""The block signal plan: delayed-action queue, amber insertion, SUMO phases, invariants.

Pure Python (no SUMO). At the start of block k the controller decides the pair green in
block k + d_a (Section II-A); the pair applied in block k is therefore the one decided at
block k - d_a, or one of the d_a decisions pending at k = 0. A block whose pair differs
from the block before starts with T_alert of amber for the pair that was green while the
other pair stays red; the new pair then gets green for the rest of the block.

The committed plan (block k and the d_a blocks already decided after it) is turned into
SUMO phases with real durations, so that SUMO's own tools see the true switch times.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from avsignal.config import ARMS, N_ARMS, Pair, Timing

N_LINKS = N_ARMS  # link j-1 of the traffic light serves arm j
# the links of each pair's arms (Pair.lanes), for the conflict check
_LINKS = {pair: tuple(j - 1 for j in pair.lanes) for pair in Pair}


def state_string(green: Pair | None = None, amber: Pair | None = None) -> str:
    """SUMO's state over links 1..4: 'G' for the green pair, 'y' for the amber pair, else 'r'."""
    chars = []
    for arm in ARMS:
        if green is not None and arm in green.lanes:
            chars.append("G")
        elif amber is not None and arm in amber.lanes:
            chars.append("y")
        else:
            chars.append("r")
    return "".join(chars)


@dataclass(frozen=True)
class Phase:
    """One SUMO phase: a state held for a whole number of steps."""

    steps: int
    state: str


@dataclass(frozen=True)
class Block:
    """What holds in block ``index``: the pair decided now and the pair applied now."""

    index: int
    decided: Pair  # the pair chosen at this block for block index + d_a
    applied: Pair  # the pair green in this block (decided at index - d_a)
    amber: bool  # this block starts with amber for the pair green before it
    decided_amber: bool  # block index + d_a starts with amber (announced to AVs)
    committed: tuple[Pair, ...]  # applied pairs of blocks index .. index + d_a


def _block_phases(pair: Pair, prev: Pair | None, timing: Timing) -> list[Phase]:
    if prev is not None and prev != pair and timing.amber_steps > 0:
        return [
            Phase(timing.amber_steps, state_string(amber=prev)),
            Phase(timing.block_steps - timing.amber_steps, state_string(green=pair)),
        ]
    return [Phase(timing.block_steps, state_string(green=pair))]


def merge_phases(phases: Iterable[Phase]) -> tuple[Phase, ...]:
    """Consecutive phases with the same state joined, so each switch is a phase boundary."""
    out: list[Phase] = []
    for ph in phases:
        if out and out[-1].state == ph.state:
            out[-1] = Phase(out[-1].steps + ph.steps, ph.state)
        else:
            out.append(ph)
    return tuple(out)


def plan_phases(committed: Sequence[Pair], prev: Pair | None, timing: Timing) -> tuple[Phase, ...]:
    """Phases from the start of the first committed block to the end of the last one."""
    phases: list[Phase] = []
    for pair in committed:
        phases.extend(_block_phases(pair, prev, timing))
        prev = pair
    return merge_phases(phases)


def block_states(block: Block, prev: Pair | None, timing: Timing) -> list[str]:
    """The state at every step of ``block`` (length T_RL / T_S), for run-time checks."""
    states: list[str] = []
    for ph in _block_phases(block.applied, prev, timing):
        states.extend([ph.state] * ph.steps)
    return states


class SignalSchedule:
    """The delayed-action queue and the block clock (a small state machine).

    ``commit(decision)`` is called once at the start of each block, in order.
    """

    def __init__(self, timing: Timing) -> None:
        self._timing = timing
        self._queue: deque[Pair] = deque(timing.pending_at_start())
        self._prev: Pair | None = None  # pair applied in the previous block
        self._next_index = 0

    @property
    def pending(self) -> tuple[Pair, ...]:
        """Decisions already taken for the next d_a blocks (block k .. k + d_a - 1 before
        ``commit`` at block k; block k + 1 .. k + d_a after it)."""
        return tuple(self._queue)

    @property
    def previous(self) -> Pair | None:
        """The pair applied in the last committed block (None before block 0)."""
        return self._prev

    def commit(self, decision: Pair) -> Block:
        """Record the decision for block k + d_a taken at the start of block k; return block k."""
        decision = Pair(decision)
        prev = self._prev
        self._queue.append(decision)
        applied = self._queue.popleft()
        committed = (applied, *self._queue)
        before_decided = committed[-2] if len(committed) > 1 else prev
        block = Block(
            index=self._next_index,
            decided=decision,
            applied=applied,
            amber=self._starts_with_amber(applied, prev),
            decided_amber=self._starts_with_amber(decision, before_decided),
            committed=committed,
        )
        self._prev = applied
        self._next_index += 1
        assert len(self._queue) == self._timing.delay_blocks
        return block

    def _starts_with_amber(self, pair: Pair, before: Pair | None) -> bool:
        return before is not None and before != pair and self._timing.amber_steps > 0

    def phases(self, block: Block, prev: Pair | None) -> tuple[Phase, ...]:
        """The SUMO program for the committed plan, starting at ``block``'s first step."""
        return plan_phases(block.committed, prev, self._timing)


@dataclass
class SignalMonitor:
    """Checks the invariants on the state SUMO shows at every step.

    Conflicting arms never non-red together; every green-to-red passes through exactly
    ``amber_steps`` of amber; and (via ``expected``) SUMO shows the state the plan says.
    """

    amber_steps: int
    steps: int = 0
    conflict_steps: int = 0  # steps with a link of (1,3) and a link of (2,4) not red
    amber_violations: int = 0  # green-to-red without exactly amber_steps of amber
    mismatch_steps: int = 0  # steps where SUMO's state differs from the plan's

    def __post_init__(self) -> None:
        self._last: str | None = None
        self._amber_run = [0] * N_LINKS
        self._conflict = False  # the last state opened conflicting arms
        self._amber_links: list[int] = []  # the links amber in the last state

    def observe(self, state: str, expected: str | None = None) -> None:
        """Feed the state of one step (and the plan's state for that step, if known)."""
        if state == self._last:  # the light held (most steps): no switch to check
            self.steps += 1
            if expected is not None and state != expected:
                self.mismatch_steps += 1
            if self._conflict:
                self.conflict_steps += 1
            for i in self._amber_links:
                self._amber_run[i] += 1
            return
        assert len(state) == N_LINKS, state
        self.steps += 1
        if expected is not None and state != expected:
            self.mismatch_steps += 1
        open13 = any(state[i] != "r" for i in _LINKS[Pair.P13])
        open24 = any(state[i] != "r" for i in _LINKS[Pair.P24])
        self._conflict = open13 and open24
        if self._conflict:
            self.conflict_steps += 1
        self._amber_links = [i for i, c in enumerate(state) if c in "yY"]
        last = self._last
        for i, c in enumerate(state):
            prev = last[i] if last is not None else None
            if c in "yY":
                self._amber_run[i] += 1
                if prev is not None and prev not in "gGyY":
                    self.amber_violations += 1  # amber entered from red
            else:
                if prev is not None and prev in "gG" and c == "r" and self.amber_steps > 0:
                    self.amber_violations += 1  # green straight to red
                if prev is not None and prev in "yY":
                    if c != "r" or self._amber_run[i] != self.amber_steps:
                        self.amber_violations += 1
                self._amber_run[i] = 0
        self._last = state

    @property
    def ok(self) -> bool:
        return self.conflict_steps == 0 and self.amber_violations == 0 and self.mismatch_steps == 0
