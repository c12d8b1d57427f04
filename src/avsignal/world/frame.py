"""One step's traffic as arrays: who is where on which approach, and who follows whom.

Pure (numpy, no SUMO): built from a :class:`~avsignal.kernel.sumo.Snapshot` and the lanes of the
net. Every route here is one arm straight through (control zone, box, exit zone), so a
vehicle's position along its route is its lane's offset plus its lane position, and its
leader is the next vehicle ahead on the same arm. The snapshot lists the lanes arm by arm
in route order (``LaneMap.lanes``), each from the back to the front, so a vehicle's leader
is simply the next vehicle of the snapshot when it is on the same arm: no SUMO call per
vehicle, no sort. Who is on which lane, and so each vehicle's arm, zone and leader, changes
only when a vehicle enters, leaves or changes lanes (one step in ~6 in the default
scenarios): :class:`Frames` derives that :class:`Layout` again only then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

CZ, BOX, EZ = 0, 1, 2  # zones: control zone (to the stop line), the box, the exit zone


@dataclass(frozen=True)
class LaneMap:
    """What the frame needs of the net: per lane id its arm, zone and route offset [m]."""

    arm: dict[str, int]
    zone: dict[str, int]
    offset: dict[str, float]  # [m] from the CZ entry to the lane's start
    stop_line: dict[int, float]  # [m] per arm, the stop line's route position (L_C)
    if TYPE_CHECKING:  # set in __post_init__, per row of ``lanes`` (not dataclass fields)
        _arm: np.ndarray = field(init=False)
        _zone: np.ndarray = field(init=False)
        _offset: np.ndarray = field(init=False)
        _line: np.ndarray = field(init=False)  # [m] per arm index

    def __post_init__(self) -> None:
        names = self.lanes
        object.__setattr__(self, "_arm", np.array([self.arm[ln] for ln in names], np.int64))
        object.__setattr__(self, "_zone", np.array([self.zone[ln] for ln in names], np.int64))
        object.__setattr__(self, "_offset", np.array([self.offset[ln] for ln in names], float))
        line = np.array([self.stop_line.get(j, math.inf) for j in range(max(self.arm.values(),
                                                                            default=0) + 1)])
        object.__setattr__(self, "_line", line)

    @property
    def lanes(self) -> list[str]:
        """The lanes arm by arm (ascending), each arm's in route order (CZ, box, EZ)."""
        return sorted(self.arm, key=lambda ln: (self.arm[ln], self.zone[ln]))

    @classmethod
    def from_net(cls, net) -> LaneMap:
        arm, zone, offset = {}, {}, {}
        for j, lane in net.cz_lane.items():
            arm[lane], zone[lane], offset[lane] = j, CZ, 0.0
            box = net.box_lane[j]
            arm[box], zone[box], offset[box] = j, BOX, net.cz_length[j]
            ez = net.ez_lane[j]
            arm[ez], zone[ez], offset[ez] = j, EZ, net.cz_length[j] + net.box_length[j]
        return cls(arm, zone, offset, dict(net.cz_length))


class Layout:
    """What a snapshot's vehicle list fixes: each vehicle's arm, zone, route offset and stop
    line, and who follows whom. Keeps the list and lane array it was made from."""

    def __init__(self, snapshot, lanes: LaneMap) -> None:
        self.ids, self.lane = snapshot.ids, snapshot.lane
        n = len(self.ids)
        k = snapshot.lane  # the rows of LaneMap.lanes
        self.arm, self.zone, self.offset = lanes._arm[k], lanes._zone[k], lanes._offset[k]
        # [m] the stop line's route position while in the CZ; inf past it (and so to_line)
        self.line = np.where(self.zone == CZ, lanes._line[self.arm], math.inf)
        # ordered by arm, then from the back to the front: the leader is the next one
        led = np.zeros(n, dtype=bool)
        led[:-1] = self.arm[:-1] == self.arm[1:]
        self.follower = np.flatnonzero(led)
        self.alone = np.flatnonzero(~led)  # no leader on its arm
        self.ahead = np.minimum(np.arange(1, n + 1), max(n - 1, 0))  # the next row

    def is_of(self, snapshot) -> bool:
        """``snapshot`` lists the very vehicle list and lanes this layout was made from."""
        return snapshot.ids is self.ids and snapshot.lane is self.lane

    @cached_property
    def index(self) -> dict[str, int]:
        """Vehicle -> its row."""
        return {vid: i for i, vid in enumerate(self.ids)}

    @cached_property
    def link(self) -> np.ndarray:
        """The signal link each vehicle takes next: link j - 1 serves arm j (the net's
        linkIndex, :mod:`avsignal.world.network`), in the CZ; -1 past the line."""
        return np.where(self.zone == CZ, self.arm - 1, -1)

    @cached_property
    def inside(self) -> np.ndarray:
        """The link whose internal lane (the box) each vehicle is on; -1 elsewhere."""
        return np.where(self.zone == BOX, self.arm - 1, -1)

    def frame(self, snapshot, length: float) -> Frame:
        """The frame of ``snapshot`` (of this layout's vehicles); ``length`` [m] as in
        :func:`build`."""
        x = self.offset + snapshot.pos
        gap = x[self.ahead]
        gap -= length
        gap -= x
        gap[self.alone] = math.inf
        return Frame(self.ids, self.arm, self.zone, x, snapshot.speed, snapshot.accel, gap,
                     self)


@dataclass(frozen=True)
class Frame:
    """Arrays aligned with ``ids`` (the snapshot's order); none is ever modified.
    ``v_leader`` and ``to_line`` are derived when first asked for (the paper's IDM reads
    them, SUMO's world does not)."""

    ids: list[str]
    arm: np.ndarray  # 1..4: the vehicle's approach
    zone: np.ndarray  # CZ, BOX or EZ
    x: np.ndarray  # [m] front bumper along the route, from the CZ entry
    speed: np.ndarray  # [m/s]
    accel: np.ndarray  # [m/s^2] SUMO's, in the last step
    gap: np.ndarray  # [m] bumper-to-bumper gap to the vehicle ahead on its arm (inf: none)
    layout: Layout = field(repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.ids)

    @cached_property
    def v_leader(self) -> np.ndarray:
        """[m/s] the speed of the vehicle ahead on its arm (0 where none)."""
        f = self.layout.follower
        v = np.zeros(len(self.ids))
        v[f] = self.speed[f + 1]
        return v

    @cached_property
    def to_line(self) -> np.ndarray:
        """[m] front bumper to the stop line, in the CZ (inf elsewhere)."""
        return self.layout.line - self.x

    @property
    def index(self) -> dict[str, int]:
        """Vehicle -> its row (made once per layout)."""
        return self.layout.index

    # what the paper's world reads (:class:`~avsignal.world.paper_driver.Traffic`): the
    # links of the layout, made once per layout; every vehicle wants the geometry's v_max
    v_max = None

    @property
    def link(self) -> np.ndarray:
        return self.layout.link

    @property
    def inside(self) -> np.ndarray:
        return self.layout.inside


def build(snapshot, lanes: LaneMap, length: float) -> Frame:
    """The frame of ``snapshot`` (taken on ``lanes.lanes``); ``length`` [m] is every
    vehicle's length."""
    return Layout(snapshot, lanes).frame(snapshot, length)


class Frames:
    """:func:`build` step after step, deriving the layout again only when the snapshot's
    vehicle list is a new one (:meth:`~avsignal.kernel.sumo.Sumo.snapshot` hands out the same list
    while the lanes hold the same vehicles in the same order)."""

    def __init__(self, lanes: LaneMap, length: float) -> None:
        self.lanes, self.length = lanes, length
        self._layout: Layout | None = None

    def build(self, snapshot) -> Frame:
        layout = self._layout
        if layout is None or not layout.is_of(snapshot):
            layout = self._layout = Layout(snapshot, self.lanes)
        return layout.frame(snapshot, self.length)
