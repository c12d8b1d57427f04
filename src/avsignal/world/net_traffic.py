"""One step's traffic on a user's net as the paper's drivers sense it (pure, numpy).

The user's net counterpart of :mod:`avsignal.world.frame`: routes there turn, merge and
cross several junctions, so nothing is per arm. From a
:class:`~avsignal.kernel.sumo.Snapshot` of every lane of the net (lane by lane, each from
the back to the front) each vehicle's leader on its own lane is the next row on the same
lane; the front vehicle of a lane near its end has its leader on the next lane of its
route from SUMO (``Sumo.leaders``, asked only for those: a leader farther than
``d_follow`` is not sensed). A vehicle on a signal's incoming lane is ``length - pos``
short of the stop line (the lane's end); the link it takes there is the lane's one link,
or, where the lane has several, SUMO's (``Sumo.next_links``), asked only within
``d_follow`` of the line: beyond it the light is not sensed (nor latched by the amber
rule). A vehicle on the internal lane of a signal's link is inside that link (the box
rule's "in the box").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import sumolib

from avsignal.world.links import SignalLinks

NO_LINK, SEVERAL = -1, -2  # a lane's link: none ahead of it; several (ask SUMO)


@dataclass(frozen=True, eq=False)
class NetLanes:
    """Per lane of the net (``lanes``: every lane vehicles drive on, internal ones too) what
    the paper's world reads of it."""

    lanes: tuple[str, ...]
    length: np.ndarray = field(repr=False)  # [m]
    speed: np.ndarray = field(repr=False)  # [m/s] the speed limit
    link: np.ndarray = field(repr=False)  # the link leaving it (NO_LINK, SEVERAL)
    line: np.ndarray = field(repr=False)  # bool: a signal's incoming lane (ends at a line)
    inside: np.ndarray = field(repr=False)  # the link whose internal lane it is (-1: none)
    # [lanes, most successors] the rows of the lanes it leads to (the internal lane of each
    # connection, else its lane; -1 pads)
    successors: np.ndarray = field(repr=False)

    @classmethod
    def from_net(cls, net: sumolib.net.Net, links: SignalLinks) -> NetLanes:
        """The lanes of ``net`` (read with its internal lanes) and its lights' ``links``."""
        lanes = [lane for edge in net.getEdges(withInternal=True)
                 if edge.getFunction() not in ("walkingarea", "crossing")
                 for lane in edge.getLanes()]
        ids = tuple(lane.getID() for lane in lanes)
        link = [NO_LINK if ln not in links.incoming else
                links.incoming[ln][0] if len(links.incoming[ln]) == 1 else SEVERAL
                for ln in ids]
        row = {ln: k for k, ln in enumerate(ids)}
        nxt = [sorted({row[c.getViaLaneID() or c.getToLane().getID()]
                       for c in lane.getOutgoing()
                       if (c.getViaLaneID() or c.getToLane().getID()) in row})
               for lane in lanes]
        successors = np.full((len(ids), max([1, *map(len, nxt)])), -1, dtype=np.int64)
        for k, rows in enumerate(nxt):
            successors[k, :len(rows)] = rows
        return cls(ids, np.array([lane.getLength() for lane in lanes], dtype=float),
                   np.array([lane.getSpeed() for lane in lanes], dtype=float),
                   np.array(link, dtype=np.int64),
                   np.array([ln in links.incoming for ln in ids], dtype=bool),
                   np.array([links.internal.get(ln, NO_LINK) for ln in ids], dtype=np.int64),
                   successors)


@dataclass(frozen=True, eq=False)
class NetTraffic:
    """Arrays aligned with ``ids`` (:class:`~avsignal.world.paper_driver.Traffic`)."""

    ids: list[str]
    speed: np.ndarray  # [m/s]
    gap: np.ndarray  # [m] bumper gap to the vehicle ahead (inf: none within reach)
    v_leader: np.ndarray  # [m/s] its speed (0 where none)
    to_line: np.ndarray  # [m] to the stop line of its lane's end (inf: not a signal's lane)
    link: np.ndarray  # the link it takes there (-1: none, or not asked beyond d_follow)
    inside: np.ndarray  # the link whose internal lane it is on (-1: none)
    v_max: np.ndarray  # [m/s] its desired speed: its lane's limit, capped by its maxSpeed

    def __len__(self) -> int:
        return len(self.ids)

    @cached_property
    def index(self) -> dict[str, int]:
        """Vehicle -> its row."""
        return {vid: i for i, vid in enumerate(self.ids)}


@dataclass(frozen=True)
class Reading:
    """The per-step rows of a snapshot before SUMO is asked about a few of them."""

    gap: np.ndarray  # [m] to the leader on the same lane, or the back of one just ahead
    v_leader: np.ndarray  # [m/s]
    to_line: np.ndarray  # [m]
    fronts: np.ndarray  # rows whose leader may be on the next lane within d_follow
    ask_link: np.ndarray  # rows on a lane of several links, within d_follow of its line,
    # their link not yet known


class NetLayout:
    """What a snapshot's vehicle list fixes (made again only when a vehicle came, left or
    changed lanes, one step in several): each vehicle's lane data, who follows whom on a
    lane, and which vehicles may be just ahead of a lane's front one."""

    def __init__(self, snapshot, lanes: NetLanes, length: np.ndarray,
                 max_speed: np.ndarray) -> None:
        """``length`` [m] and ``max_speed`` [m/s]: each vehicle's (its vType's)."""
        self.ids, self.lane, self.length = snapshot.ids, snapshot.lane, length
        k = snapshot.lane
        n = len(k)
        same = np.zeros(n, dtype=bool)
        same[:-1] = k[:-1] == k[1:]
        self.follower, self.front = np.flatnonzero(same), np.flatnonzero(~same)
        self.lane_length = lanes.length[k]
        self.line = lanes.line[k]
        link = lanes.link[k]
        self.several = np.flatnonzero(link == SEVERAL)  # their link: asked near the line
        self.link = np.where(link == SEVERAL, NO_LINK, link)
        self._known = np.zeros(n, dtype=bool)  # a vehicle of ``several`` whose link is set
        self.inside = lanes.inside[k]
        self.v_max = np.minimum(lanes.speed[k], max_speed)
        # per front vehicle, the last vehicle (back-most) on each lane its lane leads to
        first = np.full(len(lanes.lanes), -1, dtype=np.int64)
        occupied, rows = np.unique(k, return_index=True)
        first[occupied] = rows
        succ = lanes.successors[k[self.front]]
        self.next_last = np.where(succ >= 0, first[np.maximum(succ, 0)], -1)

    def is_of(self, snapshot) -> bool:
        return snapshot.ids is self.ids and snapshot.lane is self.lane

    def resolve(self, rows: list[int], links: list[int]) -> None:
        """The links SUMO gave for ``rows`` (they hold while the layout does: on the same
        lane, the same next link). ``link`` becomes a new array: one who reads it may keep
        what it derived while it is the same object."""
        link = self.link.copy()
        link[rows] = links
        self.link = link
        self._known[rows] = True

    def read(self, snapshot, d_follow: float, longest: float) -> Reading:
        """What ``snapshot`` (of this layout's vehicles) gives without SUMO: gaps on each
        lane and to the back of a vehicle just ahead on the next, distances to the lines,
        and which rows SUMO must complete (their leader farther on their route; their
        link). A leader on the next lane can be within ``d_follow`` only while the lane's
        end is within ``d_follow`` + ``longest`` (the longest vehicle: the leader's back
        may still be on this lane)."""
        pos, speed, length = snapshot.pos, snapshot.speed, self.length
        n, f = len(pos), self.follower
        gap = np.full(n, math.inf)
        gap[f] = pos[f + 1] - length[f + 1] - pos[f]
        v_leader = np.zeros(n)
        v_leader[f] = speed[f + 1]
        ahead = self.lane_length - pos  # [m] to the lane's end
        to_line = np.where(self.line, ahead, math.inf)
        near = ahead[self.front] <= d_follow + longest
        fronts = self.front[near]
        if len(fronts):
            # the front vehicle's leader on its own lane is also the last vehicle on any
            # lane its lane leads to while that one's back is still on it (a vehicle ahead
            # that turned off at the line, whose internal lane is not on this one's route,
            # yet still stands across its line)
            r = self.next_last[near]
            back = np.where(r >= 0, pos[r] - length[r], math.inf)  # [m] its back on its lane
            best = np.argmin(back, axis=1)
            j = r[np.arange(len(fronts)), best]
            has = j >= 0
            gap[fronts[has]] = ahead[fronts[has]] + back[has, best[has]]
            v_leader[fronts[has]] = speed[j[has]]
        several = self.several
        ask = several[(to_line[several] <= d_follow) & ~self._known[several]]
        return Reading(gap, v_leader, to_line, fronts, ask)
