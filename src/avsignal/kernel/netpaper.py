"""The paper's driver world on a user's net: every vehicle commanded by the paper's IDM.

The same :class:`~avsignal.world.paper_driver.PaperWorld` as on the built-in net (the
leader and a red line sensed within ``d_follow``, the amber rule per link, the box rule
from the junctions' foes), fed :class:`~avsignal.world.net_traffic.NetTraffic` read once
per step: the lanes' vehicle lists and speeds (:meth:`Sumo.snapshot` on every lane of the
net), SUMO's leader only for the front vehicles of lanes near their end and the link
only for vehicles within ``d_follow`` of a line their lane splits at. Every vehicle is
set to speed mode 0 when it departs, so SUMO's car following, safe speed, right of way
and red lights never intervene; SUMO still inserts, routes, changes lanes and detects
collisions.

The IDM's parameters are ``driver``'s (the vTypes' car-following parameters are not
read). Where the built-in geometry's are: ``v_max`` (the paper's desired speed)
is per vehicle the speed limit of the lane it is on, capped by its vType's maxSpeed (the
vType's speedFactor is not applied: every paper driver wants the limit); ``length`` is
each vehicle's vType's length. Every traffic light of the net is seen, the ones the run
decides and the ones running their own programs alike.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avsignal.config import ConfigError, Driver
from avsignal.kernel.sumo import COMMANDED_SPEED_MODE, Sumo
from avsignal.world import net_traffic
from avsignal.world.links import SignalLinks, links_of, read_net
from avsignal.world.paper_driver import PaperWorld


@dataclass(frozen=True, eq=False)
class PaperNet:
    """What the paper's world reads of a user's net once: its lights' links and lanes."""

    links: SignalLinks
    lanes: net_traffic.NetLanes

    @classmethod
    def of(cls, net: Path, driver: Driver) -> PaperNet:
        """The net read for ``driver`` (a ConfigError if the net cannot carry it)."""
        read = read_net(net)  # once, for both
        links = links_of(read, None, Path(net).name)
        lanes = net_traffic.NetLanes.from_net(read, links)
        short = [ln for ln, length, line in zip(lanes.lanes, lanes.length, lanes.line)
                 if line and length < driver.d_follow]
        if short:
            # a red line is sensed on its own lane only: from the lane before, too late
            raise ConfigError(f"driver.d_follow={driver.d_follow!r}: the paper's world needs "
                              f"every signal's incoming lane at least that long; {short[0]!r} "
                              f"of {Path(net).name} is shorter")
        return cls(links, lanes)


class NetPaperDriver:
    """Commands every vehicle of a user's net with the paper's IDM, step by step."""

    def __init__(self, driver: Driver, net: PaperNet, step: float, sim: Sumo) -> None:
        self.links, self.lanes = net.links, net.lanes
        # every vehicle has its own v_max (the traffic's); with every vehicle commanded the
        # paper's IDM is also a planned AV's safe speed (SUMO's is off), as with every AV
        # planning on the built-in net
        self.world = PaperWorld(driver, v_max=float(self.lanes.speed.max()), step=step,
                                protect_planned=True, foes=self.links.foes)
        self.sim, self.d_follow = sim, driver.d_follow
        self._offset = dict(zip(self.links.lights, self.links.offsets))
        self._constants: dict[str, tuple[float, float, float]] = {}
        self._longest = 0.0  # [m] the longest vehicle seen
        self._layout: net_traffic.NetLayout | None = None
        self._min_gap = np.zeros(0)  # [m] per vehicle of the layout

    @property
    def box_yields(self) -> int:
        return self.world.box_yields

    def departed(self, vids: Iterable[str]) -> None:
        """Vehicles inserted in the last step: commanded from now on."""
        vids = list(vids)
        for vid, c in zip(vids, self.sim.vehicle_constants(vids)):
            self.sim.set_speed_mode(vid, COMMANDED_SPEED_MODE)
            self._constants[vid] = c
            self._longest = max(self._longest, c[0])

    def arrived(self, vids: Iterable[str]) -> None:
        for vid in vids:
            self._constants.pop(vid, None)

    def traffic(self) -> net_traffic.NetTraffic:
        """Every vehicle's reading after the last step."""
        sim = self.sim
        snap = sim.snapshot(self.lanes.lanes)
        ids = snap.ids
        layout = self._layout
        if layout is None or not layout.is_of(snap):  # a vehicle came, left or changed lanes
            c = np.array([self._constants[v] for v in ids], dtype=float).reshape(-1, 3)
            layout = self._layout = net_traffic.NetLayout(snap, self.lanes, c[:, 0], c[:, 2])
            self._min_gap = c[:, 1]
        r = layout.read(snap, self.d_follow, self._longest)
        gap, v_leader = r.gap, r.v_leader  # new arrays: completed in place
        row = None
        fronts = r.fronts.tolist()
        for i, (leader, dist) in zip(fronts, sim.leaders([ids[i] for i in fronts],
                                                         self.d_follow)):
            # SUMO's distance is net of the follower's minGap; the nearer leader governs
            if leader and dist + self._min_gap[i] < gap[i]:
                if row is None:
                    row = {vid: j for j, vid in enumerate(ids)}
                j = row.get(leader)
                gap[i] = dist + self._min_gap[i]
                v_leader[i] = snap.speed[j] if j is not None else sim.speed(leader)
        asked = r.ask_link.tolist()
        if asked:  # the same link array until then: the amber rule reuses its mask
            layout.resolve(asked, [self._offset[nxt[0]] + nxt[1] if nxt else
                                   net_traffic.NO_LINK
                                   for nxt in sim.next_links([ids[i] for i in asked])])
        return net_traffic.NetTraffic(ids, snap.speed, gap, v_leader, r.to_line, layout.link,
                                      layout.inside, layout.v_max)

    def drive(self, commands: Mapping[str, float]) -> None:
        """Command every vehicle's speed for the next step under the lights as the last
        step left them; ``commands``: the planning AVs' speeds (-1: not planned)."""
        sim = self.sim
        state = "".join(sim.tls_state(tl) for tl in self.links.lights)
        assert len(state) == len(self.links), "a character per link of every light"
        f = self.traffic()
        v = self.world.speeds(f, state, dict(commands))
        if v is not None:
            sim.set_speeds(f.ids, v.tolist())
