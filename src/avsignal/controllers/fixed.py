"""Fixed-time control: each pair stays green for ``period_blocks`` blocks in turn."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from avsignal.config import Pair, Scenario
from avsignal.signals.protocol import Observation


@dataclass(frozen=True)
class FixedTimeController:
    """Green for (1,3) in blocks [0, m), (2,4) in [m, 2m), and so on.

    It decides by the target block k + d_a, so the delay changes nothing but the moment
    of the decision; with m = 1 it continues the default alternating pending decisions.
    """

    delay_blocks: int  # [blocks] d_a
    period_blocks: int = 1  # [blocks] m
    name: str = "fixed"
    program: ClassVar[None] = None  # decides every block

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> FixedTimeController:
        return cls(scenario.timing.delay_blocks, scenario.fixed.period_blocks)

    def decide(self, observation: Observation) -> Pair:
        target = observation.block + self.delay_blocks
        return Pair.P13 if (target // self.period_blocks) % 2 == 0 else Pair.P24
