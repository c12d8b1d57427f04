"""The ``[timing]`` section: SUMO's step, the blocks, amber and the action delay."""

from __future__ import annotations

from dataclasses import dataclass, field

from avsignal.config.base import Pair, _fail, _validate, bounded, whole_steps


@dataclass(frozen=True)
class Timing:
    """Simulation step, traffic-light blocks, amber and the action delay (Sections II-A, III)."""

    # [s] T_S, SUMO step length (choice: SUMO's usual 0.1 s for IDM). [0.001, 1]: SUMO's
    # resolution is 1 ms; beyond 1 s the IDM integrates poorly (the paper world collides
    # at 0.5 s: vehicles step over the 5 m sensing range)
    step: float = bounded(0.1, 0.001, 1.0, "s")
    # [s] T_RL, traffic-light block length. [1, 300]: a block holds its amber and some green;
    # two 300 s blocks make a 10 min cycle, beyond any signal's (30-180 s)
    block: float = bounded(15.0, 1.0, 300.0, "s")
    # [s] T_alert, amber at the start of a block that changes pair. [0, 10]: amber runs 3-6 s
    amber: float = bounded(3.0, 0.0, 10.0, "s")
    # [blocks] d_a: the decision at block k applies at block k + d_a. [0, 10]: the paper's
    # 2; every pending decision doubles the information state's count (2^10 = 1024x)
    delay_blocks: int = bounded(2, 0, 10, "blocks")
    # The d_a decisions pending at k = 0, for blocks 0..d_a-1; empty: alternate from 13.
    initial_pending: tuple[Pair, ...] = field(default=(), metadata={"length": (0, 10)})

    def __post_init__(self) -> None:
        _validate(self, "timing")
        if abs(self.step * 1000 - round(self.step * 1000)) > 1e-9:
            _fail("timing.step", self.step, "a whole number of milliseconds (SUMO's resolution)")
        block_steps = whole_steps("timing.block", self.block, self.step)
        if self.amber > 0:
            amber_steps = whole_steps("timing.amber", self.amber, self.step)
            if amber_steps >= block_steps:
                _fail("timing.amber", self.amber, f"shorter than timing.block ({self.block} s)")
        pending = self.initial_pending
        if pending and len(pending) != self.delay_blocks:
            _fail("timing.initial_pending", [int(p) for p in pending],
                  f"empty or exactly timing.delay_blocks = {self.delay_blocks} pairs")

    @property
    def block_steps(self) -> int:
        """Steps per block, n = T_RL / T_S."""
        return round(self.block / self.step)

    @property
    def amber_steps(self) -> int:
        """Steps of amber, m = T_alert / T_S."""
        return round(self.amber / self.step)

    def pending_at_start(self) -> tuple[Pair, ...]:
        """The decisions for blocks 0..d_a-1 already taken at k = 0."""
        if self.initial_pending:
            return self.initial_pending
        return tuple(Pair.P13 if i % 2 == 0 else Pair.P24 for i in range(self.delay_blocks))
