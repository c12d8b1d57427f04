"""The traffic lights of any SUMO net, read into plain data (no SUMO process).

Per signal the controller's action is which green phase of the signal's own program runs
next; this module says what those green phases are, which links and incoming lanes the
signal controls, and which phases to run between two greens. A phase is green (the
sumo-rl convention) when it shows at least one green ('G' major, 'g' minor) and no yellow
('y'/'Y'); an all-red ('r'/'s') phase or a yellow one is a transition, not a choice.

The program read is the one SUMO runs when the net is loaded: the last ``<tlLogic>`` of the
traffic light in the file (SUMO activates every program it loads in turn, so the last one
stays; sumolib's ``withLatestPrograms`` documents the same). sumolib keeps the programs in
file order, which :func:`read_signals` relies on. netconvert writes them sorted by
program id, so for a net it built that is the greatest id.

Which links conflict comes from the net's own right of way, the ``<request>`` rows of the
junctions (their ``foes`` and ``response`` bits, by the junction's request index, mapped to
the signal's link indices through each connection): see :attr:`SignalSpec.foes`.
"""

from __future__ import annotations

import math
import numbers
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import sumolib

from avsignal.config import ConfigError, short

GREEN_CHARS = frozenset("Gg")  # 'G' green with priority, 'g' green that has to yield
YELLOW_CHARS = frozenset("yY")
DEFAULT_YELLOW = 3.0  # [s] synthesized yellow between greens the program does not link


def is_green_state(state: str) -> bool:
    """Whether a signal state is a green phase: some link green, none yellow."""
    return any(c in GREEN_CHARS for c in state) and not any(c in YELLOW_CHARS for c in state)


def yellow_state(a: str, b: str) -> str:
    """The clearance state from state ``a`` to state ``b``, link by link: a link green in
    ``a`` and not in ``b`` shows yellow, a link green in both keeps ``a``'s light (it never
    stops), every other link is red (nothing starts before the clearance is over)."""
    if len(a) != len(b):
        raise ConfigError(f"yellow_state: a={short(a)} and b={short(b)} must have the same "
                          f"length (one light per link), got {len(a)} and {len(b)}")
    out = []
    for ca, cb in zip(a, b):
        if ca in GREEN_CHARS:
            out.append(ca if cb in GREEN_CHARS else "y")
        else:
            out.append("r")
    return "".join(out)


@dataclass(frozen=True)
class GreenPhase:
    """A green phase of a signal's program: one of the signal's actions."""

    index: int  # position of the phase in the program (0-based)
    state: str  # one light per link index ('G', 'g', 'r', ...)
    duration: float  # [s] its duration in the program (what a fixed-time run would give)


@dataclass(frozen=True)
class ProgramPhase:
    """A phase of the program as SUMO holds it (greens and transitions alike)."""

    state: str
    duration: float  # [s]
    next: tuple[int, ...] = ()  # successor phase indices if the program names them, else ()


@dataclass(frozen=True)
class Link:
    """A controlled connection: its light is character ``index`` of the state."""

    index: int  # link index into the state string
    from_lane: str  # incoming lane id (on the approach, before the stop line)
    to_lane: str  # outgoing lane id (after the junction)


@dataclass(frozen=True)
class SignalSpec:
    """One traffic light of a net: its program, its green phases and what it controls."""

    tl_id: str
    program_id: str
    states_len: int  # number of links: the length of every state
    greens: tuple[GreenPhase, ...]  # in program order; the actions are indices into this
    links: tuple[Link, ...]  # by link index (file order within one index)
    incoming: tuple[str, ...]  # controlled incoming lanes, first appearance in ``links``
    lane_lengths: tuple[float, ...]  # [m] length of each lane of ``incoming``
    # the whole program, greens and transitions (empty: transition() synthesizes all)
    phases: tuple[ProgramPhase, ...] = ()
    lane_speeds: tuple[float, ...] = ()  # [m/s] speed limit of each lane of ``incoming``
    # per link index, the links whose paths cross or merge with its own at the junction
    # (the junction's <request foes>; links of different junctions are never foes), and
    # of those the ones it must let pass first when its light says yield ('g': <request
    # response>). Empty: not known (a hand-made spec), no conflict can be checked
    foes: tuple[frozenset[int], ...] = ()
    yields: tuple[frozenset[int], ...] = ()

    def transition(self, a: int, b: int,
                   yellow: float = DEFAULT_YELLOW) -> tuple[tuple[str, float], ...]:
        """The (state, duration [s]) phases to run between green ``a`` and green ``b``
        (indices into :attr:`greens`).

        If the program leads from a's phase to b's phase through non-green phases only (its
        yellow, maybe an all-red), exactly those, so the signal clears as its program does.
        Otherwise one synthesized yellow of ``yellow`` seconds (:func:`yellow_state`). A
        program that jumps from a straight to b with no phase between is followed only if no
        link loses its green that way. ``a == b``: nothing to run.
        """
        for name, value in (("a", a), ("b", b)):
            if (not isinstance(value, numbers.Integral) or isinstance(value, bool)
                    or not 0 <= value < len(self.greens)):
                raise ConfigError(f"transition {name}={short(value)}: must be a green phase "
                                  f"index of signal {self.tl_id!r}, 0..{len(self.greens) - 1}")
        if (not isinstance(yellow, numbers.Real) or isinstance(yellow, bool)
                or not math.isfinite(yellow) or yellow <= 0):
            raise ConfigError(f"transition yellow={short(yellow)}: must be a finite number "
                              "> 0 [s]")
        if a == b:
            return ()
        ga, gb = self.greens[a], self.greens[b]
        clearance = yellow_state(ga.state, gb.state)
        path = self._program_path(ga.index, gb.index)
        if path is not None and (path or "y" not in clearance):
            return tuple((self.phases[i].state, self.phases[i].duration) for i in path)
        return ((clearance, float(yellow)),)

    def successors(self, i: int) -> tuple[int, ...]:
        """The phases the program may run after phase ``i`` (its ``next``, else i + 1)."""
        nxt = self.phases[i].next
        return nxt if nxt else ((i + 1) % len(self.phases),)

    def _program_path(self, start: int, goal: int) -> tuple[int, ...] | None:
        """The shortest run of non-green phases by which the program goes from phase
        ``start`` to phase ``goal`` (their indices, in order; () if it goes straight), or
        None when every way passes another green first."""
        if not self.phases:
            return None
        before: dict[int, int] = {}
        todo = deque([start])
        while todo:
            i = todo.popleft()
            for j in self.successors(i):
                if not 0 <= j < len(self.phases):
                    continue
                if j == goal:
                    path = []
                    while i != start:
                        path.append(i)
                        i = before[i]
                    return tuple(reversed(path))
                if j in before or j == start or is_green_state(self.phases[j].state):
                    continue
                before[j] = i
                todo.append(j)
        return None


def _tls_of(net: sumolib.net.Net) -> dict[str, sumolib.net.TLS]:
    return {tls.getID(): tls for tls in net.getTrafficLights()}


def _right_of_way(conns: list, states_len: int
                  ) -> tuple[tuple[frozenset[int], ...], tuple[frozenset[int], ...]]:
    """Per link index its foes and the foes it yields to (:attr:`SignalSpec.foes`), from
    the junctions' request rows. A row is by the junction's request index, not by the
    signal's link index (they differ even on one junction, and a signal may control
    several): each connection maps one to the other. Link i yields to link j only if
    every pair of their connections that are foes has i's responding to j's."""
    by_junction: dict[str, list] = {}
    for conn in conns:
        by_junction.setdefault(conn.getJunction().getID(), []).append(conn)
    foes: list[set[int]] = [set() for _ in range(states_len)]
    not_yielding: list[set[int]] = [set() for _ in range(states_len)]
    for group in by_junction.values():
        node = group[0].getJunction()
        index = [c.getJunctionIndex() for c in group]
        for ci, ri in zip(group, index):
            for cj, rj in zip(group, index):
                li, lj = ci.getTLLinkIndex(), cj.getTLLinkIndex()
                if ri < 0 or rj < 0 or li == lj or not node.areFoes(ri, rj):
                    continue
                foes[li].add(lj)
                if not node.forbids(cj, ci):  # ci's response does not name cj
                    not_yielding[li].add(lj)
    return (tuple(frozenset(f) for f in foes),
            tuple(frozenset(f - n) for f, n in zip(foes, not_yielding)))


def _spec(tls: sumolib.net.TLS, where: str) -> SignalSpec:
    tl_id = tls.getID()
    programs = tls.getPrograms()
    if not programs:
        raise ConfigError(f"{where}: traffic light {tl_id!r} has no program in the net "
                          "(a program is needed to know its green phases)")
    program_id, program = list(programs.items())[-1]  # the one SUMO runs: the last loaded
    phases = tuple(ProgramPhase(p.state, float(p.duration), tuple(p.next or ()))
                   for p in program.getPhases())
    if not phases:
        raise ConfigError(f"{where}: program {program_id!r} of traffic light {tl_id!r} has "
                          "no phases")
    states_len = len(phases[0].state)
    for i, p in enumerate(phases):
        if len(p.state) != states_len:
            raise ConfigError(f"{where}: phase {i} of traffic light {tl_id!r} has "
                              f"{len(p.state)} lights, phase 0 has {states_len}")
    greens = tuple(GreenPhase(i, p.state, p.duration) for i, p in enumerate(phases)
                   if is_green_state(p.state))
    if len(greens) < 2:
        raise ConfigError(f"{where}: traffic light {tl_id!r} (program {program_id!r}) has "
                          f"{len(greens)} green phase(s): must have >= 2 to choose from")
    # stable sort: connections sharing a link index stay in file order
    conns = sorted(tls.getConnections(), key=lambda c: c[2])
    if not conns:
        raise ConfigError(f"{where}: traffic light {tl_id!r} controls no connection")
    links = tuple(Link(int(n), i.getID(), o.getID()) for i, o, n in conns)
    if any(not 0 <= link.index < states_len for link in links):
        raise ConfigError(f"{where}: traffic light {tl_id!r} has a link index outside "
                          f"0..{states_len - 1} (its states' length)")
    lanes = {i.getID(): i for i, _, _ in conns}
    incoming = tuple(dict.fromkeys(link.from_lane for link in links))  # first appearance
    controlled = [c for lane in lanes.values() for c in lane.getOutgoing()
                  if c.getTLSID() == tl_id]
    foes, yields = _right_of_way(controlled, states_len)
    return SignalSpec(
        tl_id=tl_id, program_id=program_id, states_len=states_len, greens=greens,
        links=links, incoming=incoming,
        lane_lengths=tuple(float(lanes[lane].getLength()) for lane in incoming),
        phases=phases,
        lane_speeds=tuple(float(lanes[lane].getSpeed()) for lane in incoming),
        foes=foes, yields=yields,
    )


def read_signals(net_path: str | Path,
                 tl_ids: Iterable[str] | None = None) -> tuple[SignalSpec, ...]:
    """Every traffic light of the net at ``net_path`` (or those named in ``tl_ids``) as a
    :class:`SignalSpec`, sorted by id. Each must run a program of >= 2 green phases: with
    fewer there is nothing to decide."""
    path = Path(net_path)
    if not path.is_file():
        raise ConfigError(f"net={short(str(path))}: must be an existing SUMO .net.xml file")
    if isinstance(tl_ids, str):
        raise ConfigError(f"tl_ids={short(tl_ids)}: must be a list of traffic light ids, "
                          "not one string")
    net = sumolib.net.readNet(str(path), withPrograms=True)
    by_id = _tls_of(net)
    if tl_ids is None:
        ids = sorted(by_id)
        if not ids:
            raise ConfigError(f"net={short(str(path))}: has no traffic light (must have "
                              ">= 1)")
    else:
        ids = sorted(set(tl_ids))
        if not ids:
            raise ConfigError("tl_ids=[]: must name >= 1 traffic light, or be None for all")
        unknown = [i for i in ids if i not in by_id]
        if unknown:
            raise ConfigError(f"tl_ids: {short(unknown)} not in {path.name}; its traffic "
                              f"lights: {short(sorted(by_id))}")
    return tuple(_spec(by_id[i], path.name) for i in ids)


def control_zone_lengths(spec: SignalSpec, control_zone: float) -> tuple[float, ...]:
    """Per incoming lane of ``spec``, the length [m] of its control zone: the last
    ``control_zone`` metres before the stop line, or the whole lane if it is shorter (the
    information state counts the vehicles within that distance of the stop line)."""
    if (not isinstance(control_zone, numbers.Real) or isinstance(control_zone, bool)
            or not math.isfinite(control_zone) or control_zone <= 0):
        raise ConfigError(f"control_zone={short(control_zone)}: must be a finite number "
                          "> 0 [m]")
    return tuple(min(float(length), float(control_zone)) for length in spec.lane_lengths)
