"""SUMO's own actuated program on the same net: it reacts to its detectors, no delay.

It decides nothing at block starts: the loop installs ``program`` once and lets SUMO run
it (SUMO places the induction loops of an actuated light itself). AVs get no
announcement and drive as IDM. The run-time checks of conflicts and amber still apply.
"""

from __future__ import annotations

from dataclasses import dataclass

from avsignal.config import Pair, Scenario
from avsignal.signals.protocol import Observation, SumoProgram
from avsignal.signals.signal import state_string


@dataclass(frozen=True)
class ActuatedController:
    """Gap-based actuation between the two pairs, 3 s amber between greens (a
    :class:`~avsignal.signals.protocol.ProgramController`)."""

    program: SumoProgram
    name: str = "actuated"

    @classmethod
    def from_scenario(cls, scenario: Scenario, tl_id: str = "C", min_green: float = 5.0,
                      max_green: float = 45.0) -> ActuatedController:
        """Greens between ``min_green`` and ``max_green`` [s] (choice: SUMO's usual 5 s
        minimum; 45 s keeps the cycle near the fixed program's longest), amber T_alert.
        A green gaps out after ``max-gap`` = tau + 1 s without a vehicle at the detector:
        SUMO's 3 s default is shorter than the tau = 5 s IDM's own headway."""
        amber = scenario.timing.amber
        max_gap = scenario.driver.tau + 1.0
        phases = []
        for pair in (Pair.P13, Pair.P24):
            phases.append(f'        <phase duration="{min_green:g}" minDur="{min_green:g}" '
                          f'maxDur="{max_green:g}" state="{state_string(green=pair)}"/>')
            phases.append(f'        <phase duration="{amber:g}" '
                          f'state="{state_string(amber=pair)}"/>')
        xml = (f'    <tlLogic id="{tl_id}" type="actuated" programID="actuated" offset="0">\n'
               f'        <param key="max-gap" value="{max_gap:g}"/>\n'
               + "\n".join(phases) + "\n    </tlLogic>\n")
        return cls(SumoProgram("actuated", xml))

    def decide(self, observation: Observation) -> None:
        return None
