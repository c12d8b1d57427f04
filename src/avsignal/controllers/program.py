"""``program``: SUMO runs the net's own traffic-light program, nothing is decided.

The baseline of a net as it comes: on the built-in net the static program netconvert
built into sumo_net/avsignal.net.xml (12 s greens, 3 s ambers, offset 3 s), on a user's
net each signal's own program (its fixed times, or its actuated logic where it has one).
AVs hear no announcement, and blocks.csv's ``decided`` is 0 (a
:class:`~avsignal.signals.protocol.ProgramController`).
"""

from __future__ import annotations

from dataclasses import dataclass

from avsignal.config import Scenario
from avsignal.signals.protocol import Observation, SumoProgram
from avsignal.world.network import STATIC_PROGRAM_ID

# the net's own program: nothing is loaded beside the net (no xml), SUMO runs its own
NET_PROGRAM = SumoProgram(program_id=STATIC_PROGRAM_ID, xml="")


@dataclass(frozen=True)
class NetProgramController:
    """Has SUMO run the built-in net's own program ``0``."""

    program: SumoProgram = NET_PROGRAM
    name: str = "program"

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> NetProgramController:
        return cls()

    def decide(self, observation: Observation) -> None:
        return None
