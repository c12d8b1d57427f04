"""The delayed block plan of any signal: which green phase of its program runs when.

Pure Python (no SUMO), the generalisation of :mod:`avsignal.signals.signal` from the paper's two
pairs to the green phases of a signal's own program (:class:`~avsignal.signals.netspec.SignalSpec`).
At the start of block k the controller decides the green phase of block k + d_a (Section
II-A); the green applied in block k is the one decided at k - d_a, or one of the d_a
decisions pending at k = 0. A block whose green differs from the block before starts with
the transition the program runs between the two (its yellow, maybe an all-red; else a
synthesized yellow of ``yellow`` seconds), then shows its green for the rest of the block.
On the built-in net (greens 'GrGr' and 'rGrG', 3 s yellows) this is the paper's schedule,
phase for phase (tested against :class:`avsignal.signals.signal.SignalSchedule`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from avsignal.config import ConfigError, short
from avsignal.signals.netspec import DEFAULT_YELLOW, SignalSpec
from avsignal.signals.signal import Phase, merge_phases


@dataclass(frozen=True)
class PhaseBlock:
    """What holds in block ``index`` of one signal (green phases as indices of its greens)."""

    index: int
    decided: int  # the green chosen at this block for block index + d_a
    applied: int  # the green of this block (decided at index - d_a)
    transition: bool  # this block starts with the transition from the green before it
    committed: tuple[int, ...]  # applied greens of blocks index .. index + d_a


class PhaseSchedule:
    """The delayed-action queue of one signal and the SUMO phases of its committed plan.

    ``commit(decision)`` is called once at the start of each block, in order. Every
    transition of the program must be a whole number of steps shorter than a block (else a
    ConfigError naming the signal, the two greens and the durations).
    """

    def __init__(self, spec: SignalSpec, step: float, block_steps: int, delay_blocks: int,
                 initial_pending: Sequence[int] | None = None,
                 yellow: float = DEFAULT_YELLOW) -> None:
        """``step`` [s] T_S; ``block_steps`` T_RL / T_S; ``delay_blocks`` d_a;
        ``initial_pending`` the greens of blocks 0..d_a-1 (default: the greens in program
        order, cyclically, as the paper's alternation); ``yellow`` [s] a synthesized one."""
        self.spec = spec
        self.block_steps = block_steps
        n = len(spec.greens)
        if initial_pending is None:
            initial_pending = [i % n for i in range(delay_blocks)]
        if len(initial_pending) != delay_blocks or any(
                not isinstance(g, int) or isinstance(g, bool) or not 0 <= g < n
                for g in initial_pending):
            raise ConfigError(f"initial_pending={short(list(initial_pending))}: must be "
                              f"{delay_blocks} green phase indices of signal "
                              f"{spec.tl_id!r}, each 0..{n - 1}")
        self._queue: deque[int] = deque(initial_pending)
        self._prev: int | None = None
        # the last green decided (or initially pending) and its run of blocks in a row
        self._last: int | None = None
        self._held = 0
        for g in initial_pending:
            self._note(g)
        self._next_index = 0
        self._transitions: dict[tuple[int, int], tuple[Phase, ...]] = {}
        for a in range(n):
            for b in range(n):
                if a != b:
                    self._transitions[a, b] = self._steps_of(a, b, step, yellow)

    def _steps_of(self, a: int, b: int, step: float, yellow: float) -> tuple[Phase, ...]:
        phases = []
        for state, duration in self.spec.transition(a, b, yellow):
            steps = round(duration / step)
            if steps < 1 or not math.isclose(steps * step, duration, abs_tol=1e-9):
                raise ConfigError(f"signal {self.spec.tl_id!r}: a transition phase of "
                                  f"{duration:g} s (green {a} to {b}) must be a whole "
                                  f"positive number of steps of {step:g} s")
            phases.append(Phase(steps, state))
        total = sum(p.steps for p in phases)
        if total >= self.block_steps:
            raise ConfigError(f"signal {self.spec.tl_id!r}: the transition from green {a} to "
                              f"{b} lasts {total * step:g} s: must be shorter than a block "
                              f"({self.block_steps * step:g} s)")
        return tuple(phases)

    @property
    def pending(self) -> tuple[int, ...]:
        """Decisions already taken for the next d_a blocks."""
        return tuple(self._queue)

    @property
    def previous(self) -> int | None:
        """The green applied in the last committed block (None before block 0)."""
        return self._prev

    def _note(self, green: int) -> None:
        self._held = self._held + 1 if green == self._last else 1
        self._last = green

    @property
    def last(self) -> int | None:
        """The green of the latest block decided, k + d_a - 1 (with d_a = 0 the previous
        block's; None before any)."""
        return self._last

    @property
    def held(self) -> int:
        """How many blocks in a row, up to block k + d_a - 1, run ``last`` (0 before any)."""
        return self._held

    def commit(self, decision: int) -> PhaseBlock:
        """Record the decision for block k + d_a taken at block k; return block k."""
        n = len(self.spec.greens)
        if not isinstance(decision, int) or isinstance(decision, bool) or not 0 <= decision < n:
            raise ConfigError(f"decision={short(decision)}: must be a green phase index of "
                              f"signal {self.spec.tl_id!r}, 0..{n - 1}")
        prev = self._prev
        self._note(decision)
        self._queue.append(decision)
        applied = self._queue.popleft()
        block = PhaseBlock(self._next_index, decision, applied,
                           prev is not None and prev != applied, (applied, *self._queue))
        self._prev = applied
        self._next_index += 1
        return block

    def block_phases(self, green: int, prev: int | None) -> list[Phase]:
        """One block's phases: the transition from ``prev`` (if it differs), then green."""
        head = self._transitions.get((prev, green), ()) if prev is not None else ()
        rest = self.block_steps - sum(p.steps for p in head)
        return [*head, Phase(rest, self.spec.greens[green].state)]

    def phases(self, block: PhaseBlock, prev: int | None) -> tuple[Phase, ...]:
        """The SUMO program for the committed plan, from ``block``'s first step."""
        out: list[Phase] = []
        for green in block.committed:
            out.extend(self.block_phases(green, prev))
            prev = green
        return merge_phases(out)

    def block_states(self, block: PhaseBlock, prev: int | None) -> list[str]:
        """The state at every step of ``block``, for run-time checks."""
        return [p.state for p in self.block_phases(block.applied, prev) for _ in range(p.steps)]
