"""Max-pressure (here: max-queue) control with the same action delay as the agent."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from avsignal.config import Pair, Scenario
from avsignal.signals.protocol import Observation


@dataclass(frozen=True)
class MaxPressureController:
    """Decides, at block k for block k + d_a, the pair with the larger CZ vehicle count
    sum. The exit zones never block in this net, so the downstream term of max-pressure
    is zero and the pressure of a pair is its upstream count. Ties keep the pair last
    decided (no needless amber); the first tie goes to (1,3)."""

    name: str = "maxpressure"
    program: ClassVar[None] = None  # decides every block

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> MaxPressureController:
        return cls()

    def decide(self, observation: Observation) -> Pair:
        q = observation.queues
        p13, p24 = (sum(q[j - 1] for j in pair.lanes) for pair in (Pair.P13, Pair.P24))
        if p13 != p24:
            return Pair.P13 if p13 > p24 else Pair.P24
        last = observation.pending[-1] if observation.pending else observation.previous
        return last if last is not None else Pair.P13
