"""What a controller and the control loop exchange (plain data and protocols only).

The loop observes an :class:`Observation` at the start of block k; a :class:`Controller`
answers with the pair green in block k + d_a. A :class:`ProgramController` decides nothing
at block starts: it hands the loop a :class:`SumoProgram` that SUMO runs by itself (the
actuated baseline). ``ACTIONS`` is the agents' action encoding (index -> pair).

Imports nothing of avsignal but config: the loop, the environment, the observation
vectors, the controllers and the tests all stand on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

from avsignal.config import ARMS as ARMS  # re-exported: lane j of the tuples below is arm j
from avsignal.config import N_ARMS, Pair

ACTIONS = (Pair.P13, Pair.P24)  # action index -> pair (gymnasium Discrete(2))


def action_of(pair: Pair) -> int:
    """The action index of ``pair`` (0: (1,3), 1: (2,4))."""
    return ACTIONS.index(Pair(pair))


@dataclass(frozen=True)
class Observation:
    """What a controller sees at the start of block ``block`` (plain data)."""

    block: int
    time: float  # [s] t_k
    queues: tuple[int, ...]  # [veh] X_k: vehicles in each lane's CZ (one per arm)
    halting: tuple[int, ...]  # [veh] of those, halting (speed < 0.1 m/s)
    pending: tuple[Pair, ...]  # decisions already taken for blocks k .. k + d_a - 1
    previous: Pair | None  # pair applied in block k - 1
    # [s] t_k minus the start of the last block whose applied pair differs from the block
    # before it (its amber onset), or minus 0 (the first green); from the blocks applied,
    # not from SUMO: a multiple of T_RL in [0, t_k]
    time_since_switch: float = 0.0
    # [veh] E_k: vehicles on each lane's exit zone (out{j}, where its movement leads)
    outgoing: tuple[int, ...] = (0,) * N_ARMS
    # [veh] B_k: arrivals due on each lane by t_k that SUMO has not inserted yet (its
    # insertion queue: the lane's entry is full, or N_max vehicles run). They wait outside
    # the CZ count X_k, which saturates at the CZ's jam capacity while they pile up
    backlog: tuple[int, ...] = (0,) * N_ARMS


@dataclass(frozen=True)
class SumoProgram:
    """A traffic-light program SUMO runs by itself (loaded from an additional file)."""

    program_id: str
    xml: str  # the <tlLogic> element


class Controller(Protocol):
    """Chooses, at the start of block k, the pair green in block k + d_a."""

    program: ClassVar[None]  # no program of SUMO's own: the loop commits every decision

    @property
    def name(self) -> str: ...

    def decide(self, observation: Observation) -> Pair: ...


class ProgramController(Protocol):
    """Has SUMO run ``program`` (installed once, at the start); decides nothing, so the
    loop commits no decision, AVs get no announcement, and blocks.csv's ``decided`` is 0."""

    @property
    def program(self) -> SumoProgram: ...

    @property
    def name(self) -> str: ...

    def decide(self, observation: Observation) -> None: ...


# what the loop and the run directory take: ``controller.program`` tells which it is
AnyController = Controller | ProgramController
