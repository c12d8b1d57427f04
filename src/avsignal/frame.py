"""One step's traffic as arrays: who is where on which approach, and who follows whom.

Pure (numpy, no SUMO): built from a :class:`~avsignal.sumo.Snapshot` and the lanes of the
net. Every route here is one arm straight through (control zone, box, exit zone), so a
vehicle's position along its route is its lane's offset plus its lane position, and its
leader is the next vehicle ahead on the same arm. The snapshot lists the lanes arm by arm
in route order (``LaneMap.lanes``), each from the back to the front, so a vehicle's leader
is simply the next vehicle of the snapshot when it is on the same arm: no SUMO call per
vehicle, no sort.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CZ, BOX, EZ = 0, 1, 2  # zones: control zone (to the stop line), the box, the exit zone


@dataclass(frozen=True)
class LaneMap:
    """What the frame needs of the net: per lane id its arm, zone and route offset [m]."""

    arm: dict[str, int]
    zone: dict[str, int]
    offset: dict[str, float]  # [m] from the CZ entry to the lane's start
    stop_line: dict[int, float]  # [m] per arm, the stop line's route position (L_C)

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


@dataclass(frozen=True)
class Frame:
    """Arrays aligned with ``ids`` (the snapshot's order)."""

    ids: list[str]
    arm: np.ndarray  # 1..4: the vehicle's approach
    zone: np.ndarray  # CZ, BOX or EZ
    x: np.ndarray  # [m] front bumper along the route, from the CZ entry
    speed: np.ndarray  # [m/s]
    accel: np.ndarray  # [m/s^2] SUMO's, in the last step
    gap: np.ndarray  # [m] bumper-to-bumper gap to the vehicle ahead on its arm (inf: none)
    v_leader: np.ndarray  # [m/s] that vehicle's speed (0 where none)
    to_line: np.ndarray  # [m] front bumper to the stop line, in the CZ (inf elsewhere)

    def __len__(self) -> int:
        return len(self.ids)


def build(snapshot, lanes: LaneMap, length: float) -> Frame:
    """The frame of ``snapshot`` (taken on ``lanes.lanes``); ``length`` [m] is every
    vehicle's length."""
    n = len(snapshot.ids)
    k = snapshot.lane  # the rows of LaneMap.lanes
    arm, zone = lanes._arm[k], lanes._zone[k]
    x = lanes._offset[k] + snapshot.pos
    gap = np.full(n, math.inf)
    v_leader = np.zeros(n)
    if n > 1:
        # ordered by arm, then from the back to the front: the leader is the next one
        same = np.flatnonzero(arm[:-1] == arm[1:])
        gap[same] = x[same + 1] - length - x[same]
        v_leader[same] = snapshot.speed[same + 1]
    to_line = np.where(zone == CZ, lanes._line[arm] - x, math.inf)
    return Frame(list(snapshot.ids), arm, zone, x, snapshot.speed, snapshot.accel, gap,
                 v_leader, to_line)
