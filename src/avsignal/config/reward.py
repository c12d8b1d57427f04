"""The ``[reward]`` section: the block reward's kind and lane weights."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from avsignal.config.base import Bounds, _validate, bounded


class RewardKind(enum.Enum):
    """The reward of block k, g_k, computed by the loop at its start t_k and its end
    t_{k+1} (``avsignal.measures.reward.block_reward``, on every net: per signal over its incoming
    lanes j). W_j weighs lane j: ``reward.weights`` on the built-in net, ``reward.
    lane_weights`` on a user's net."""

    # the paper's Eq. 12 [veh]: ||W X_k||_1 - ||W X_{k+1}||_1, X the CZ counts
    PAPER = "paper"
    # sumo-rl's diff-waiting-time [s] (unscaled; sumo-rl divides by 100): sum_j W_j
    # (A_j(t_k) - A_j(t_{k+1})), A_j(t) the total time the vehicles in lane j's CZ at t
    # have spent at speed <= 0.1 m/s since their insertion (SUMO's accumulated waiting
    # time, its memory set to the run's duration)
    WAITING = "waiting"
    # minus the intersection's pressure at the block end [veh] (PressLight's, sumo-rl's
    # with the sign of its in-minus-out): -|sum_j W_j (X_j - E_j)| at t_{k+1}, E_j the
    # vehicles on the exit zone lane j's movement feeds (out{j}: straight through; on a
    # user's net the lanes lane j's links lead to, each shared among the lanes feeding it)
    PRESSURE = "pressure"
    # minus the halting vehicles at the block end [veh] (sumo-rl's queue): -||W H_{k+1}||_1,
    # H_j the CZ vehicles of lane j slower than 0.1 m/s
    QUEUE = "queue"
    # minus the vehicles in the control zones and in SUMO's insertion queues at the block
    # end [veh]: -||W (X_{k+1} + B_{k+1})||_1, B_j the arrivals due on lane j not yet
    # inserted (on a user's net: due on lane j's edge, shared among its lanes). Summed
    # over an episode it is minus the vehicle-time from the scheduled arrival to the CZ's
    # end over T_RL (Little's law): the total delay plus a constant, the starved lane's
    # included (the paper's difference telescopes to the last count; X alone saturates
    # at the CZ's jam capacity while the lane's backlog grows)
    COUNT = "count"


@dataclass(frozen=True)
class Reward:
    """The block reward: ``kind`` (:class:`RewardKind`), default the paper's
    g = ||W X_k||_1 - ||W X_{k+1}||_1 (Eq. 12), W diagonal."""

    # [-] per lane 1..4. [0, 100] each: relative lane priorities (the scale only scales the
    # reward), bounded so that |g| <= 4 x 100 x N_max keeps Q-values far from overflow
    weights: tuple[float, float, float, float] = bounded((1.0, 1.0, 1.0, 1.0), 0.0, 100.0)
    kind: RewardKind = RewardKind.PAPER  # paper | waiting | pressure | queue | count
    # [-] a user's net: W_j by incoming lane id (a table, ``[reward.lane_weights]``), 1 for
    # a lane not named; [0, 100] each, as ``weights``. Read only on a user's net, where
    # every id must be a signal's incoming lane (avsignal.kernel.netloop.NetSetup checks)
    lane_weights: tuple[tuple[str, float], ...] = field(
        default=(), metadata={"keyed": True, "bounds": Bounds(0.0, 100.0)})

    def __post_init__(self) -> None:
        _validate(self, "reward")
