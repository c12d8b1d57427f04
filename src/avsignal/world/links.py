"""The links of a net's traffic lights as the paper's drivers see them (sumolib, no SUMO).

A link is one character of a light's state: the connections of one link index. Every link
of every light gets one number (the lights sorted by id, each one's links in index order,
so light k's link i is ``offsets[k] + i`` and the lights' states joined are the state of
all links). Per link: the incoming lanes it leaves from, the junction's internal lane(s)
it runs on (a turn netconvert splits at an internal junction has two), and its foes, the
links whose conflict it shares: the junction's ``<request foes=...>`` (SUMO's conflict
matrix, indexed by the junction's own link order, which :meth:`Connection.getJunctionIndex`
maps to). On the built-in net link j - 1 serves arm j and its foes are exactly the
crossing pair's two links.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sumolib

from avsignal.config import ConfigError, short


@dataclass(frozen=True, eq=False)
class SignalLinks:
    """Every link of the named traffic lights, numbered as the module docstring says."""

    lights: tuple[str, ...]  # traffic light ids, sorted
    offsets: tuple[int, ...]  # per light, the number of its link 0
    foes: np.ndarray = field(repr=False)  # [n_links, n_links] bool: a and b conflict
    internal: dict[str, int] = field(repr=False)  # internal lane -> the link it serves
    incoming: dict[str, tuple[int, ...]] = field(repr=False)  # lane -> links leaving it
    light_of: dict[str, int] = field(repr=False)  # incoming lane -> index into ``lights``

    def __len__(self) -> int:
        return len(self.foes)


def _are_foes(node, a: int, b: int) -> bool:
    """Junction links ``a`` and ``b`` conflict (a junction without a request for one of
    them, e.g. a walking area's, conflicts with nothing)."""
    try:
        return node.areFoes(a, b)
    except (KeyError, IndexError):
        return False


def read_net(net_path: str | Path) -> sumolib.net.Net:
    """The net with its internal lanes and programs, as :func:`links_of` reads it."""
    path = Path(net_path)
    try:
        return sumolib.net.readNet(str(path), withInternal=True, withPrograms=True)
    except Exception as e:  # sumolib raises whatever its XML parser does
        raise ConfigError(f"net={short(str(path))}: sumolib cannot read it ({e})") from e


def read_links(net_path: str | Path, lights: tuple[str, ...] | None = None) -> SignalLinks:
    """The links of the traffic lights ``lights`` of the net (None: all of them)."""
    return links_of(read_net(net_path), lights, Path(net_path).name)


def links_of(net: sumolib.net.Net, lights: tuple[str, ...] | None = None,
             name: str = "the net") -> SignalLinks:
    """:func:`read_links` of a net :func:`read_net` read (``name``: for the errors)."""
    by_id = {tls.getID(): tls for tls in net.getTrafficLights()}
    ids = tuple(sorted(by_id if lights is None else lights))
    unknown = [i for i in ids if i not in by_id]
    if unknown:
        raise ConfigError(f"lights: {short(unknown)} not in {name}")
    offsets, conns = [], []
    n = 0
    for k, tl in enumerate(ids):
        offsets.append(n)
        programs = by_id[tl].getPrograms()
        width = len(list(programs.values())[-1].getPhases()[0].state) if programs else 0
        mine = [(k, int(index), i, o) for i, o, index in by_id[tl].getConnections()]
        conns += [(k, n + index, i, o) for k, index, i, o in mine]
        n += max([width, *(index + 1 for _, index, _, _ in mine)])
    foes = np.zeros((n, n), dtype=bool)
    internal: dict[str, int] = {}
    incoming: dict[str, tuple[int, ...]] = {}
    light_of: dict[str, int] = {}
    junction_links: dict[str, dict[int, set[int]]] = {}  # junction -> its index -> links
    for k, link, lane_in, lane_out in conns:
        lane = lane_in.getID()
        incoming[lane] = tuple(sorted({*incoming.get(lane, ()), link}))
        light_of[lane] = k
        for c in lane_in.getOutgoing():
            if c.getToLane() is not lane_out:
                continue
            node = c.getJunction()
            junction_links.setdefault(node.getID(), {}).setdefault(
                c.getJunctionIndex(), set()).add(link)
            via = c.getViaLaneID()
            while via:  # the internal lane(s) of this connection, in driving order
                internal[via] = link
                via = next((x.getViaLaneID() for x in net.getLane(via).getOutgoing()
                            if x.getViaLaneID()), "")
    for node_id, by_index in junction_links.items():
        node = net.getNode(node_id)
        for a, links_a in by_index.items():
            for b, links_b in by_index.items():
                if a != b and _are_foes(node, a, b):
                    for x in links_a:
                        foes[x, sorted(links_b)] = True
    return SignalLinks(ids, tuple(offsets), foes, internal, incoming, light_of)
