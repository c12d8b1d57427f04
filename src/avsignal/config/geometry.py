"""The ``[geometry]`` section: the intersection's zones and speed limit."""

from __future__ import annotations

from dataclasses import dataclass

from avsignal.config.base import _validate, bounded


@dataclass(frozen=True)
class Geometry:
    """The intersection of Section II-A: one lane per arm, straight through only."""

    # [m] L_C: CZ length, lane entry to stop line. [20, 2000]: at least a few queued cars
    # (7 m each) beside the planner's stop offset; at most 2 km, twice the ~1 km range of
    # V2I radio (the broadcast is heard in the CZ) and > 2.5 min of driving at 13 m/s
    control_zone: float = bounded(400.0, 20.0, 2000.0, "m")
    # [m] L_M: side of the square merging zone (the junction box). [6.4, 100]: the two
    # crossing lanes of a pair (3.2 m each) must fit; 100 m is twice a large urban junction
    box: float = bounded(30.0, 6.4, 100.0, "m")
    # [m] L_E: EZ length after the box. [10, 2000]: room to leave the box at v_max; as L_C
    exit_zone: float = bounded(400.0, 10.0, 2000.0, "m")
    # [m/s] speed limit, also the free-flow speed v_free. [1, 50]: 50 m/s = 180 km/h, above
    # any road's limit; below 1 m/s nothing crosses the zone within a block
    v_max: float = bounded(13.0, 1.0, 50.0, "m/s")

    def __post_init__(self) -> None:
        _validate(self, "geometry")

    @property
    def free_flow_to_box_exit(self) -> float:
        """[s] (L_C + L_M) / v_free: entry to box exit at free flow (Eq. 2)."""
        return (self.control_zone + self.box) / self.v_max
