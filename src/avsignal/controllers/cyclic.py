"""Cyclic fixed-time control: a pattern of pairs, one per block, repeated for ever."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from avsignal.config import FixedTime, Pair, Scenario
from avsignal.signals.protocol import Observation


@dataclass(frozen=True)
class CyclicController:
    """Block k is green for ``pattern[k mod len(pattern)]``.

    The decision taken at block k is for block k + d_a, so it is the pattern's entry for
    that block: the pattern is indexed by the block it is for, and the delay changes only
    the moment of the decision. The first d_a blocks are the scenario's initial pending
    decisions (``timing.initial_pending``: by default alternation from (1,3)). The pattern
    (13, 24) is strict alternation, block for block the ``fixed`` controller with m = 1.
    """

    delay_blocks: int  # [blocks] d_a
    pattern: tuple[Pair, ...] = (Pair.P13, Pair.P24)
    name: str = "cyclic"
    program: ClassVar[None] = None  # decides every block

    def __post_init__(self) -> None:  # the same rules as the config field fixed.pattern
        p = FixedTime(pattern=self.pattern).pattern
        object.__setattr__(self, "pattern", tuple(Pair(x) for x in p))

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> CyclicController:
        return cls(scenario.timing.delay_blocks, tuple(map(Pair, scenario.fixed.pattern)))

    def decide(self, observation: Observation) -> Pair:
        target = observation.block + self.delay_blocks
        return self.pattern[target % len(self.pattern)]
