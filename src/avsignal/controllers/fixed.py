"""Fixed-time control on any net: the signal's greens in program order, each held a fixed
number of blocks, decided d_a blocks ahead and announced like every deciding controller.

Green g is held m x n_g blocks: n_g is its duration in the net's own program rounded to
whole blocks (half up, at least 1) and m is ``fixed.period_blocks`` (default 1: the
program's own green times). The built-in net's program has 12 s greens, one 15 s block
each, so there ``fixed`` is the paper's alternation, each pair green for m blocks in turn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from avsignal.config import ConfigError, Pair, Scenario
from avsignal.signals.protocol import ACTIONS, Observation
from avsignal.signals.signal import state_string
from avsignal.world.network import DEFAULT_PHASES


def green_blocks(duration: float, block: float, period_blocks: int = 1) -> int:
    """[blocks] how long ``fixed`` holds a green of ``duration`` [s] in its program:
    ``period_blocks`` x the duration in blocks of ``block`` [s], rounded half up, >= 1."""
    if not math.isfinite(duration) or duration < 0 or block <= 0 or period_blocks < 1:
        raise ConfigError(f"green duration={duration!r}, block={block!r}, period_blocks="
                          f"{period_blocks!r}: must be >= 0 [s], > 0 [s] and >= 1")
    return period_blocks * max(1, math.floor(duration / block + 0.5))


def fixed_pattern(durations: Sequence[float], block: float,
                  period_blocks: int = 1) -> tuple[int, ...]:
    """One cycle of ``fixed``, block by block: green i (its program ``durations[i]`` [s])
    repeated :func:`green_blocks` times, the greens in program order."""
    return tuple(g for g, d in enumerate(durations)
                 for _ in range(green_blocks(d, block, period_blocks)))


@dataclass(frozen=True)
class GreenCycle:
    """A pattern of green indices repeated for ever: block k runs ``pattern[k mod len]``
    (a controller of one signal on any net: ``decide(obs) -> green index``).

    The decision taken at block k is for block k + d_a, so it is the pattern's entry for
    that block: the delay changes only the moment of the decision (the first d_a blocks
    are the schedule's initial pending greens).
    """

    delay_blocks: int  # [blocks] d_a
    pattern: tuple[int, ...]  # green indices, one per block
    name: str = "fixed"

    def green(self, block: int) -> int:
        """The green decided at ``block`` (for block + d_a)."""
        return self.pattern[(block + self.delay_blocks) % len(self.pattern)]

    def decide(self, obs) -> int:
        """The green decided at the observed block (any observation with a ``block``)."""
        return self.green(obs.block)


def builtin_green_durations() -> tuple[float, ...]:
    """[s] the greens of the built-in net's own program (network.DEFAULT_PHASES), the
    pairs' in ACTIONS order."""
    durations = {state: d for d, state in DEFAULT_PHASES}
    return tuple(durations[state_string(green=pair)] for pair in ACTIONS)


@dataclass(frozen=True)
class FixedTimeController:
    """``fixed`` on the built-in net: (1,3) then (2,4), each m blocks (its program's 12 s
    greens are one 15 s block), decided by the target block k + d_a; with m = 1 it
    continues the default alternating pending decisions."""

    cycle: GreenCycle  # over ACTIONS' indices
    name: str = "fixed"
    program: ClassVar[None] = None  # decides every block

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> FixedTimeController:
        t = scenario.timing
        return cls(GreenCycle(t.delay_blocks, fixed_pattern(
            builtin_green_durations(), t.block, scenario.fixed.period_blocks)))

    def decide(self, observation: Observation) -> Pair:
        return ACTIONS[self.cycle.green(observation.block)]
