"""Max-pressure control on any net, with the same action delay as the agent.

Varaiya's max-pressure (what RESCO runs): the pressure of a green is the sum over its
green links of the vehicles in the control zone of the link's incoming lane minus those
on its outgoing lane; the green of greatest pressure is decided at block k for k + d_a.
Ties keep the green last decided (no needless transition); before any, the first green.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from avsignal.config import Pair, Scenario
from avsignal.signals.protocol import ACTIONS, Observation, action_of

Moves = tuple[tuple[tuple[int, int], ...], ...]  # per green: (incoming, outgoing) lane indices


def max_pressure(moves: Moves, incoming: Sequence[int], outgoing: Sequence[int],
                 last: int | None) -> int:
    """The green of greatest pressure: ``moves[g]`` the (incoming, outgoing) lane indices
    of green g's links, ``incoming`` the CZ count per incoming lane, ``outgoing`` the count
    per outgoing lane [veh]. Among tied greens ``last`` (the green last decided) if it is
    one, else the first of them."""
    pressure = [sum(incoming[i] - outgoing[o] for i, o in links) for links in moves]
    best = max(pressure)
    if last is not None and pressure[last] == best:
        return last
    return pressure.index(best)


# the built-in net: link j - 1 leads in{j} to out{j}, each arm's exit zone
BUILTIN_MOVES: Moves = tuple(tuple((j - 1, j - 1) for j in pair.lanes) for pair in ACTIONS)


@dataclass(frozen=True)
class MaxPressureController:
    """:func:`max_pressure` over the two pairs: a pair's CZ counts minus its arms' exit-zone
    counts (which rarely hold a vehicle in this net); ties keep the pair last decided."""

    name: str = "maxpressure"
    program: ClassVar[None] = None  # decides every block

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> MaxPressureController:
        return cls()

    def decide(self, observation: Observation) -> Pair:
        o = observation
        last = o.pending[-1] if o.pending else o.previous
        return ACTIONS[max_pressure(BUILTIN_MOVES, o.queues, o.outgoing,
                                    None if last is None else action_of(last))]
