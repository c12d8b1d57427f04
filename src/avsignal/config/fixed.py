"""The ``[fixed]`` section: the fixed-time controllers' period and cyclic pattern."""

from __future__ import annotations

from dataclasses import dataclass

from avsignal.config.base import _fail, _is_integer, _validate, bounded

MAX_PATTERN_BLOCKS = 200  # [blocks] the longest cyclic pattern: 50 min, fixed's longest cycle


@dataclass(frozen=True)
class FixedTime:
    """The fixed-time controllers: ``fixed`` alternates the pair every ``period_blocks``
    blocks; ``cyclic`` repeats ``pattern``, block k green for pattern[k mod its length]."""

    # [blocks] m: blocks each pair stays green. [1, 100]: 100 x 15 s = 25 min of green
    period_blocks: int = bounded(1, 1, 100, "blocks")
    # [pairs] --controller cyclic: the pairs of one cycle, block after block, each 13 or 24.
    # 2-200 blocks (a cycle of at most 50 min, as fixed's longest) with both pairs in it (a
    # pattern that never switches starves a pair). Default (13, 24): strict alternation,
    # fixed with m = 1 (so configs from before the field read back unchanged)
    pattern: tuple[int, ...] = bounded((13, 24), 13, 24, "(13 or 24)",
                                       length=(2, MAX_PATTERN_BLOCKS))

    def __post_init__(self) -> None:
        p = self.pattern
        if (not isinstance(p, (list, tuple)) or not 2 <= len(p) <= MAX_PATTERN_BLOCKS
                or not all(_is_integer(x) and x in (13, 24) for x in p)
                or len({int(x) for x in p}) < 2):
            _fail("fixed.pattern", p, f"a list of 2 to {MAX_PATTERN_BLOCKS} pairs, each 13 "
                  "or 24, with both pairs in it (a pattern that never switches starves a pair)")
        _validate(self, "fixed")
