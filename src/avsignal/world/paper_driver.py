"""The paper's human driver (Section II-B), vectorised over the vehicles of one step.

Pure numpy, no SUMO: the loop reads every vehicle's speed, its bumper gap to the vehicle
ahead and its distance to the stop line, calls :meth:`PaperWorld.speeds` (the IDM of
:class:`PaperIDM`, the amber and box rules, the fleet's commands), and commands the result
in SUMO (speed mode 0, so SUMO's own car-following never intervenes).

The model (Eqs. 1, 3 and 4 of the paper):

    a = u_max * (1 - (v / v_bar)^delta - s*^2 / (s^2 + eps^2))
    s* = s0 + T v + v * Delta v / (2 sqrt(u_max u_min))

- The leader is sensed only within ``d_follow``: with a bumper gap s > d_follow the
  interaction term is dropped (s = infinity).
- A red light is a standing vehicle at the stop line (Delta v from v_TL = 0), sensed only
  when the line is within ``d_follow``.
- The light a vehicle sees is its signal link's: the state character of the link its
  route takes next (on the built-in net link j - 1 serves arm j).
- Amber (:class:`AmberRule`): a vehicle within ``d_follow`` of the line when its link's
  amber comes on goes on; every other vehicle treats that amber as red.
- Not in the paper (``driver.box_yield``): a vehicle of a foe link inside the junction is
  a standing obstacle at the line (:func:`foe_in_box`), and so, on a minor green 'g', is
  one about to enter on a major green 'G' (:func:`minor_yield`; the built-in net shows
  no 'g').
- When both the leader and a red line are sensed, the nearer obstacle governs: the larger
  of the two interaction terms (the paper describes one at a time; in its world they
  coincide only when a leader stands at the line).
- Delta v: the paper prints Delta v = v_leader - v_i with a plus sign in s*, the opposite
  of Treiber's IDM (``DeltaV``). The paper's is the default here: it is the paper's world.
  The dynamic part of s* is clipped at 0 as in Treiber's IDM; with the paper's
  T = 5 s it never binds below 2 T sqrt(u_max u_min) = 34 m/s.

Speeds are integrated as SUMO moves a commanded vehicle: v' = max(0, v + a dt), and the
vehicle advances by v' (semi-implicit Euler, SUMO's default step method). Within d_follow
the gap term is large: a vehicle at 13 m/s that first senses a standing leader 5 m ahead
decelerates at about 170 m/s^2 and stops within one 0.1 s step. That is the paper's
model, physically impossible, and counted as such (``summary.json``: ``plausibility``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from avsignal.config import DeltaV, Driver


class Traffic(Protocol):
    """What the paper's world reads of one step's traffic, arrays aligned with ``ids``:
    the built-in net's :class:`~avsignal.world.frame.Frame` and a user's net's
    :class:`~avsignal.world.net_traffic.NetTraffic`."""

    # read-only members, so that frozen dataclasses (Frame, NetTraffic) satisfy it
    @property
    def ids(self) -> list[str]: ...

    @property
    def speed(self) -> np.ndarray:
        """[m/s]"""

    @property
    def gap(self) -> np.ndarray:
        """[m] bumper gap to the vehicle ahead (inf: none sensed)"""

    @property
    def v_leader(self) -> np.ndarray:
        """[m/s] the speed of the vehicle ahead"""

    @property
    def to_line(self) -> np.ndarray:
        """[m] front bumper to the stop line of ``link`` (inf: none)"""

    @property
    def link(self) -> np.ndarray:
        """the signal link its route takes next (-1: none ahead, or past it)"""

    @property
    def inside(self) -> np.ndarray:
        """the link whose internal lane it is on (-1: not in a junction)"""

    @property
    def v_max(self) -> np.ndarray | None:
        """[m/s] its desired speed (None: the world's v_max)"""

    def __len__(self) -> int: ...

    @property
    def index(self) -> dict[str, int]: ...


@dataclass(frozen=True)
class PaperIDM:
    """The paper's IDM with limited sensing; physical fields as in :class:`Driver`."""

    u_max: float  # [m/s^2] maximum acceleration
    u_min: float  # [m/s^2] comfortable deceleration (the paper's "maximum deceleration")
    v_bar: float  # [m/s] desired speed (v_max)
    s0: float  # [m] jam distance
    tau: float  # [s] safety time gap T
    delta: float  # [-] acceleration exponent
    epsilon: float  # [m] regularisation of s^2
    d_follow: float  # [m] sensing range of the leader and of a red line
    treiber: bool = False  # Delta v = v_i - v_leader (Treiber) instead of the paper's sign

    @classmethod
    def from_driver(cls, driver: Driver, v_max: float) -> PaperIDM:
        return cls(u_max=driver.accel, u_min=driver.decel, v_bar=v_max, s0=driver.min_gap,
                   tau=driver.tau, delta=driver.delta, epsilon=driver.epsilon,
                   d_follow=driver.d_follow, treiber=driver.delta_v is DeltaV.TREIBER)

    def _interaction(self, v: np.ndarray, s: np.ndarray, v_obstacle: np.ndarray) -> np.ndarray:
        """s*^2 / (s^2 + eps^2) (Eq. 1's last term) for an obstacle at bumper distance ``s``
        moving at ``v_obstacle``."""
        dv = (v - v_obstacle) if self.treiber else (v_obstacle - v)
        dynamic = np.maximum(0.0, self.tau * v + v * dv / (2.0 * math.sqrt(self.u_max
                                                                         * self.u_min)))
        s_star = self.s0 + dynamic
        return s_star * s_star / (s * s + self.epsilon ** 2)

    def accelerations(self, v, gap, v_leader, to_line, stop, v_bar=None) -> np.ndarray:
        """[m/s^2] each vehicle's acceleration.

        ``v`` speed [m/s]; ``gap`` bumper gap to the vehicle ahead [m] (inf: none);
        ``v_leader`` its speed [m/s]; ``to_line`` distance from the front bumper to the stop
        line [m] (inf: past it or not approaching one); ``stop``: the light is red for this
        vehicle (red, or an amber it treats as red); ``v_bar`` [m/s] each vehicle's
        desired speed (None: :attr:`v_bar`).
        """
        v = np.asarray(v, dtype=float)
        gap = np.asarray(gap, dtype=float)
        to_line = np.asarray(to_line, dtype=float)
        free = 1.0 - (v / (self.v_bar if v_bar is None else v_bar)) ** self.delta
        # Who senses a leader, who a red line (a standing obstacle), both within d_follow:
        # the terms of the few that do are computed together, for the leaders and then
        # the lines; where both are sensed the nearer obstacle, the larger term, governs.
        lead = (gap <= self.d_follow).nonzero()[0]
        line = (np.asarray(stop, dtype=bool) & (to_line <= self.d_follow)).nonzero()[0]
        interaction = np.zeros(v.shape)
        if len(lead) or len(line):
            term = self._interaction(
                v[np.concatenate((lead, line))], np.concatenate((gap[lead], to_line[line])),
                np.concatenate((np.asarray(v_leader, dtype=float)[lead], np.zeros(len(line)))))
            interaction[lead] = term[:len(lead)]
            interaction[line] = np.maximum(interaction[line], term[len(lead):])
        return self.u_max * (free - interaction)

    def speeds(self, v, gap, v_leader, to_line, stop, dt: float, v_bar=None) -> np.ndarray:
        """[m/s] the speeds to command for the next step of ``dt`` [s]: v + a dt, >= 0."""
        a = self.accelerations(v, gap, v_leader, to_line, stop, v_bar)
        return np.maximum(0.0, np.asarray(v, dtype=float) + a * dt)


def foe_in_box(link, inside, foes) -> np.ndarray:
    """Per vehicle: a vehicle of a foe of the link it takes next (``link``, -1: none) is
    inside the junction on that foe's internal lane(s) (``inside``: per vehicle the link
    whose internal lane it is on, -1: none). ``foes``: the conflict matrix of the links
    (:class:`~avsignal.world.links.SignalLinks`). On the built-in net a link's foes are
    the crossing pair's two: the box holds the other pair.

    Not in the paper, whose point vehicles clear the box within the amber: in SUMO a
    vehicle that the amber rule lets go from a standstill at the line needs ~5 s to clear
    the 30 m box (from rest at u_max = 2.6 m/s^2), longer than the 3 s amber, and one that
    enters the conflicting green at speed hits it (measured: 1 collision in 25 paper-world
    hours of Q-learning without this rule)."""
    link, inside = np.asarray(link), np.asarray(inside)
    busy = np.zeros(len(foes), dtype=bool)
    busy[inside[inside >= 0]] = True
    held = np.asarray(np.asarray(foes)[:, busy].any(axis=1), dtype=bool)  # per link:
    # a foe's vehicle is inside
    return (link >= 0) & held[np.maximum(link, 0)]


def minor_yield(link, to_line, state: str, foes, d_follow: float) -> np.ndarray:
    """Per vehicle: its link shows a minor green ('g': SUMO's "green, yield") and a
    vehicle on a foe link showing a major green ('G') is within ``d_follow`` of that
    link's line, about to enter. Not in the paper, whose greens never conflict: on a
    user's net a permissive turn and the straight ahead it crosses start together at a
    green's onset, and with the box rule alone both would enter at once."""
    link, to_line = np.asarray(link), np.asarray(to_line, dtype=float)
    code = np.frombuffer(state.encode("ascii"), dtype=np.uint8)
    on = link >= 0
    shown = np.where(on, code[np.maximum(link, 0)] if len(code) else 0, 0)
    minor = shown == ord("g")
    if not minor.any():
        return minor
    busy = np.zeros(len(foes), dtype=bool)
    busy[link[(shown == ord("G")) & (to_line <= d_follow)]] = True
    held = np.asarray(np.asarray(foes)[:, busy].any(axis=1), dtype=bool)
    return minor & held[np.maximum(link, 0)]


# SUMO's light characters as the paper's driver reads them: 'r' and 'u' (red-yellow, the
# end of a red) are red, 'y' / 'Y' amber, every other ('G', 'g', 's', 'o', 'O') lets go
GO, AMBER, RED = 0, 1, 2
_LIGHT = np.zeros(256, dtype=np.int8)
_LIGHT[[ord("r"), ord("u")]] = RED
_LIGHT[[ord("y"), ord("Y")]] = AMBER


class AmberRule:
    """Which vehicles may go through an amber: those within ``d_follow`` of the line at
    its onset, latched per link. Every other vehicle treats the amber as red (Section
    II-B, last paragraph).
    """

    def __init__(self, d_follow: float) -> None:
        self.d_follow = d_follow
        self._previous = ""  # the last call's light, a character per link
        self._was = np.zeros(0, dtype=np.int8)  # its GO / AMBER / RED per link
        self._go: dict[int, frozenset[str]] = {}
        self._last: tuple = (None, None, None)  # the last call's vehicles, links and mask

    def stop_mask(self, state: str, vehicles, links, to_line) -> np.ndarray:
        """For each vehicle (ids, the link it takes next, -1: none, and its distance to
        that link's stop line): True if its light is red to it now. ``state``: a
        character per link (SUMO's). Called again with the same light and the very same
        ``vehicles`` and ``links`` objects (no light changed, no vehicle came or left),
        the mask is the last one: no amber starts, and who goes through one is latched."""
        last_vehicles, last_links, last_stop = self._last
        if state == self._previous and vehicles is last_vehicles and links is last_links:
            return last_stop.copy()
        given = links
        links = np.asarray(links, dtype=np.int64)
        to_line = np.asarray(to_line, dtype=float)
        light = _LIGHT[np.frombuffer(state.encode("ascii"), dtype=np.uint8)]
        was = np.zeros(len(light), dtype=np.int8)
        was[:min(len(was), len(self._was))] = self._was[:len(was)]
        for k in np.flatnonzero((light == AMBER) & (was != AMBER)).tolist():
            # amber onset: latch who goes
            near = (links == k) & (to_line <= self.d_follow)
            self._go[k] = frozenset(v for v, n in zip(vehicles, near) if n)
        for k in [k for k in self._go if k >= len(light) or light[k] != AMBER]:
            del self._go[k]
        self._previous, self._was = state, light
        stop = np.zeros(len(vehicles), dtype=bool)
        if len(light):
            on = links >= 0
            seen = np.where(on, light[np.maximum(links, 0)], GO)
            stop = seen == RED
            for i in np.flatnonzero(seen == AMBER).tolist():
                if vehicles[i] not in self._go.get(int(links[i]), frozenset()):
                    stop[i] = True
        self._last = (vehicles, given, stop.copy())
        return stop


class PaperWorld:
    """The paper's world for one run: every vehicle's speed for the coming step from the
    paper's IDM (Section II-B), unless the fleet drives it (an AV on its plan). Fed the
    loop's traffic of the last step (:class:`Traffic`); it counts the vehicle-steps the
    box rule held."""

    def __init__(self, driver: Driver, v_max: float, step: float,
                 protect_planned: bool, foes: np.ndarray) -> None:
        """``v_max`` [m/s]: the desired speed where the traffic gives none per vehicle;
        ``foes``: the links' conflict matrix (the box rule). ``protect_planned``: a planned
        AV's speed is capped by the paper's IDM (every AV planning, where SUMO's safe
        speed is off); else only a box yield caps it."""
        self.driver, self.step, self.protect_planned = driver, step, protect_planned
        self.foes = np.asarray(foes, dtype=bool)
        self._idm = PaperIDM.from_driver(driver, v_max)
        self._amber = AmberRule(driver.d_follow)
        self.box_yields = 0  # vehicle-steps held at the line by a foe's vehicle in the box

    def speeds(self, traffic: Traffic, state: str, commands: dict[str, float]
               ) -> np.ndarray | None:
        """Per vehicle of ``traffic`` its speed [m/s] for the coming step under the light
        ``state`` (a character per link); None for no vehicle."""
        f = traffic
        if not len(f):
            return None
        stop = self._amber.stop_mask(state, f.ids, f.link, f.to_line)
        yielding = None
        d = self.driver.d_follow
        if self.driver.box_yield and ((f.inside >= 0).any() or "g" in state):
            # a foe's vehicle still in the box is a standing obstacle at the line; so is,
            # on a minor green, one about to enter on its major green
            held = foe_in_box(f.link, f.inside, self.foes)
            if "g" in state:
                held |= minor_yield(f.link, f.to_line, state, self.foes, d)
            yielding = held & (f.to_line <= d) & ~stop
            if yielding.any():
                stop = stop | yielding
            else:
                yielding = None
        v = self._idm.speeds(f.speed, f.gap, f.v_leader, f.to_line, stop, self.step,
                             v_bar=f.v_max)
        if yielding is not None:
            self.box_yields += int(yielding.sum())
        if commands:
            row = f.index
            for vid, cmd in commands.items():
                if cmd >= 0.0 and vid in row:
                    i = row[vid]
                    # a planned AV yields to a foe's vehicle in the box as well; with
                    # every AV planning the paper's IDM is its safe speed (SUMO's is off)
                    v[i] = (min(cmd, v[i]) if self.protect_planned or (
                        yielding is not None and yielding[i]) else cmd)
        return v
