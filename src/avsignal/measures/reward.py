"""The block reward g_k of every kind, on any net: one pure function over per-lane arrays.

Both loops call :func:`block_reward`: the built-in intersection's (:mod:`avsignal.kernel.loop`,
its four arms' lanes) and a user's net's (:mod:`avsignal.kernel.netloop`, per signal over its
incoming lanes). Lane j of every array is the same incoming lane; the kinds are
:class:`~avsignal.config.RewardKind`'s, with W_j the lane's weight:

- ``paper`` (Eq. 12): sum_j W_j X_j(t_k) - sum_j W_j X_j(t_{k+1}), X the CZ counts;
- ``waiting``: sum_j W_j (A_j(t_k) - A_j(t_{k+1})), A the CZ vehicles' accumulated waiting;
- ``pressure``: -|sum_j W_j (X_j - E_j)| at t_{k+1}, E_j the vehicles downstream of lane j;
- ``queue``: -sum_j W_j H_j at t_{k+1}, H the halting CZ vehicles;
- ``count``: -sum_j W_j (X_j + B_j) at t_{k+1}, B_j the arrivals due on lane j not inserted.

What SUMO cannot attribute to one lane is shared equally among the lanes it belongs to
(:func:`shares`): a user's outgoing lane among the incoming lanes whose links lead to it
(E), an edge's insertion backlog among its lanes (B). On the built-in net every incoming
lane feeds its own exit lane and is its edge's only lane, so nothing is shared and the
numbers are the built-in ones to the bit. No SUMO here: unit-tested on plain numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from avsignal.config import RewardKind


@dataclass(frozen=True)
class LaneReadings:
    """What the rewards read at a block boundary, per incoming lane j (one signal)."""

    counts: Sequence[int]  # [veh] X_j: vehicles in lane j's control zone
    halting: Sequence[int]  # [veh] H_j: of those, slower than 0.1 m/s
    downstream: Sequence[float]  # [veh] E_j: on the lanes lane j's links lead to (shared)
    backlog: Sequence[float]  # [veh] B_j: due on lane j (its edge), not inserted (shared)
    waiting: Sequence[float] | None = None  # [s] A_j (None: not measured)


def block_reward(kind: RewardKind, weights: Sequence[float], before: LaneReadings,
                 after: LaneReadings) -> float:
    """g_k of the block from ``before`` (t_k) to ``after`` (t_{k+1}), W = ``weights``
    (one per lane, >= 0); see the module's docstring for each kind."""
    w = weights
    if kind is RewardKind.PAPER:
        # Eq. 12: g = ||W X_k||_1 - ||W X_{k+1}||_1 (counts are >= 0, W diagonal >= 0).
        return float(np.dot(w, before.counts) - np.dot(w, after.counts))
    if kind is RewardKind.WAITING:
        assert before.waiting is not None and after.waiting is not None, \
            "the waiting reward needs A(t_k) and A(t_{k+1})"
        return float(np.dot(w, before.waiting) - np.dot(w, after.waiting))
    if kind is RewardKind.PRESSURE:  # (0.0 - x: no -0.0 in blocks.csv)
        return 0.0 - abs(float(np.dot(w, np.subtract(after.counts, after.downstream))))
    if kind is RewardKind.QUEUE:
        return 0.0 - float(np.dot(w, after.halting))
    if kind is RewardKind.COUNT:
        return 0.0 - float(np.dot(w, np.add(after.counts, after.backlog)))
    raise AssertionError(f"unhandled reward kind {kind!r}")


def shares(owners: Sequence[Sequence[int]], n_lanes: int) -> np.ndarray:
    """The (n_lanes x len(owners)) matrix S that shares quantity i equally among the lanes
    ``owners[i]`` (indices 0..n_lanes-1), so (S @ q)_j is lane j's part of q: on the
    built-in net, where each quantity has one lane of its own, S is the identity."""
    s = np.zeros((n_lanes, len(owners)))
    for i, lanes in enumerate(owners):
        for j in set(lanes):
            s[j, i] = 1.0 / len(set(lanes))
    return s
