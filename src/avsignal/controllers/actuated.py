"""SUMO's own actuated logic on any net: it reacts to its detectors, no delay.

It decides nothing at block starts: the loop installs ``program`` once and lets SUMO run
it (SUMO places the induction loops of an actuated light itself). AVs get no
announcement and drive as SUMO's drivers (or the paper's). The run-time checks of
conflicts and amber still apply.

One definition on every net (:func:`actuated_xml`): the signal's phases in program order
with its transitions, each green between ``ACTUATED_MIN_GREEN`` and ``ACTUATED_MAX_GREEN``
and ending once no vehicle has passed its detector for the max-gap of
:func:`actuated_max_gap`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from avsignal.config import ConfigError, Pair, Scenario
from avsignal.signals.netspec import ProgramPhase, is_green_state
from avsignal.signals.protocol import Observation, SumoProgram
from avsignal.signals.signal import state_string

ACTUATED_MIN_GREEN = 5.0  # [s] SUMO's usual minimum (netconvert's --tls.min-dur)
# [s] (netconvert's --tls.max-dur is 50) 45 keeps the built-in cycle near the fixed
# program's longest, and the paper's actuated numbers as they were
ACTUATED_MAX_GREEN = 45.0
SUMO_MAX_GAP = 3.0  # [s] SUMO's documented default max-gap of an actuated light
SUMO_TAU = 1.0  # [s] SUMO's default desired headway, of a vType that sets none
ACTUATED_ID = "avsignal-actuated"  # the programID (beside the net's own programs)


def actuated_max_gap(taus: Iterable[float]) -> float:
    """[s] the gap that ends a green: SUMO's 3 s default, or tau + 1 s where the drivers'
    desired headway tau (the largest of the run's vTypes) would gap out a platoon that
    still discharges (a tau = 5 s IDM follows 5 s apart). Measured (seed 1001, 30 min,
    the T-junction of tests/nets.py, tau = 1 s vTypes): total delay 61.9 / 37.9 / 21.7 /
    17.4 s with a 2 / 2.5 / 3 / 4 s gap: SUMO's 3 s stays the floor."""
    return max(SUMO_MAX_GAP, max(taus, default=SUMO_TAU) + 1.0)


def actuated_xml(tl_id: str, phases: Sequence[ProgramPhase], max_gap: float,
                 min_green: float = ACTUATED_MIN_GREEN,
                 max_green: float = ACTUATED_MAX_GREEN) -> str:
    """The ``<tlLogic>`` of SUMO's actuated logic over ``phases`` (a signal's program: its
    greens extended between ``min_green`` and ``max_green`` [s], its transitions as they
    are), programID ``ACTUATED_ID``."""
    if not 0 < min_green <= max_green or not max_gap > 0:
        raise ConfigError(f"actuated min_green={min_green!r}, max_green={max_green!r}, "
                          f"max_gap={max_gap!r}: must be 0 < min_green <= max_green and "
                          "max_gap > 0 [s]")
    lines = []
    for p in phases:
        nxt = f' next="{" ".join(map(str, p.next))}"' if p.next else ""
        timing = (f'duration="{min_green:g}" minDur="{min_green:g}" maxDur="{max_green:g}"'
                  if is_green_state(p.state) else f'duration="{p.duration:g}"')
        lines.append(f'        <phase {timing} state="{p.state}"{nxt}/>\n')
    return (f'    <tlLogic id={quoteattr(tl_id)} type="actuated" programID="{ACTUATED_ID}" '
            f'offset="0">\n        <param key="max-gap" value="{max_gap:g}"/>\n'
            f'{"".join(lines)}    </tlLogic>\n')


@dataclass(frozen=True)
class ActuatedController:
    """``actuated`` on the built-in net: the pairs in turn, T_alert amber between them (a
    :class:`~avsignal.signals.protocol.ProgramController`)."""

    program: SumoProgram
    name: str = "actuated"

    @classmethod
    def from_scenario(cls, scenario: Scenario, tl_id: str = "C") -> ActuatedController:
        """Both vTypes of the built-in demand follow at the driver's tau."""
        amber = scenario.timing.amber
        phases = [ProgramPhase(state, duration) for pair in (Pair.P13, Pair.P24)
                  for state, duration in ((state_string(green=pair), 0.0),
                                          (state_string(amber=pair), amber))]
        xml = actuated_xml(tl_id, phases, actuated_max_gap((scenario.driver.tau,)))
        return cls(SumoProgram(ACTUATED_ID, xml))

    def decide(self, observation: Observation) -> None:
        return None
