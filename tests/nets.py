"""Small SUMO test nets built with netconvert from plain XML, each with a routes file.

netconvert (the project's: :func:`avsignal.world.network.netconvert_binary`) builds every net in
the given directory and generates the traffic light programs itself; the options below
choose what the program has to show. Each routes file holds two vTypes, ``hdv`` and ``av``,
one route per entry -> exit pair the net connects (straight and turning, no U-turns) and
per route one ``hdv`` flow by ``period`` and one ``av`` flow by ``probability``, from
:data:`BEGIN` to :data:`END`: the same bytes for the same net.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import sumolib

from avsignal.world.network import netconvert_binary

BEGIN = 0.0  # [s] flows start
END = 3600.0  # [s] flows stop inserting
HDV_PER_ENTRY = 300.0  # [veh/h] hdv demand of one entry edge, split over its routes
AV_PER_ENTRY = 100.0  # [veh/h] av demand of one entry edge, split over its routes
SPEED = 13.89  # [m/s] 50 km/h on the main roads
SIDE_SPEED = 11.11  # [m/s] 40 km/h on the corridor's side roads

# Options of every net: keep the coordinates as written (no shift to 0,0), no U-turn
# connections, and a fixed 3 s yellow (netconvert otherwise derives it from the speeds).
COMMON_OPTIONS: tuple[str, ...] = (
    "--offset.disable-normalization", "true",
    "--no-turnarounds", "true",
    "--tls.yellow.time", "3",
)
# Protected left turns. The approaches have a left-only lane each, so netconvert adds a
# left-green phase (--tls.left-green.time, 6 s, its default, written out) after each main
# green. Below SPEED --tls.minor-left.max-speed [m/s] (default 19.44, 70 km/h) forbids
# the left turns a minor green 'g' beside the opposing straight in the main phases: left
# turns then move only in their own phases, with 'G' while the opposing straight is 'r'.
PROTECTED_LEFT_OPTIONS: tuple[str, ...] = (
    "--tls.left-green.time", "6",
    "--tls.minor-left.max-speed", "5",
)
# The corridor's programs clear with a yellow and then a 2 s all-red phase.
ALLRED_OPTIONS: tuple[str, ...] = ("--tls.allred.time", "2")


@dataclass(frozen=True)
class BuiltNet:
    """A built test net: the .net.xml, its routes file and its traffic light ids."""

    net: Path
    routes: Path
    tl_ids: tuple[str, ...]


def _num(x: float) -> str:
    s = f"{x:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _write(path: Path, root: str, rows: Iterable[str]) -> Path:
    path.write_text("\n".join([f"<{root}>", *(f"    {r}" for r in rows), f"</{root}>", ""]),
                    encoding="utf-8")
    return path


def _node(node_id: str, x: float, y: float, kind: str = "priority") -> str:
    return f'<node id="{node_id}" x="{_num(x)}" y="{_num(y)}" type="{kind}"/>'


def _edge(a: str, b: str, lanes: int = 1, speed: float = SPEED) -> str:
    return f'<edge id="{a}_{b}" from="{a}" to="{b}" numLanes="{lanes}" speed="{_num(speed)}"/>'


def netconvert(out_dir: Path, name: str, nodes: Sequence[str], edges: Sequence[str],
               connections: Sequence[str] = (), options: Sequence[str] = ()) -> Path:
    """Write the plain-XML sources ``name``.nod/.edg(/.con).xml into ``out_dir`` and build
    ``name``.net.xml there with netconvert (COMMON_OPTIONS, then ``options``)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    args = ["--node-files", str(_write(out_dir / f"{name}.nod.xml", "nodes", nodes)),
            "--edge-files", str(_write(out_dir / f"{name}.edg.xml", "edges", edges))]
    if connections:
        con = _write(out_dir / f"{name}.con.xml", "connections", connections)
        args += ["--connection-files", str(con)]
    net = out_dir / f"{name}.net.xml"
    binary = netconvert_binary()
    # as avsignal.world.network.build_net: SUMO_HOME for the child, where its schemas are
    env = dict(os.environ, SUMO_HOME=str(Path(binary).resolve().parents[1]))
    proc = subprocess.run([binary, *args, "--output-file", str(net), *COMMON_OPTIONS,
                           *options], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"netconvert failed (exit {proc.returncode}) building {net}:\n"
                           f"{proc.stderr.strip()}")
    return net


def write_routes(net_path: Path, routes_path: Path, entries: Sequence[str],
                 exits: Sequence[str]) -> Path:
    """A routes file for every entry -> exit pair the net connects (not back to where the
    entry starts), in the order given; see the module docstring."""
    net = sumolib.net.readNet(str(net_path))
    routes: list[tuple[str, list[str]]] = []
    for entry in entries:
        start = net.getEdge(entry)
        for exit_ in exits:
            end = net.getEdge(exit_)
            if end.getToNode() is start.getFromNode():
                continue  # a U-turn
            path, _ = net.getShortestPath(start, end)
            if path:
                routes.append((entry, [e.getID() for e in path]))
    per_entry = {e: sum(1 for r, _ in routes if r == e) for e in entries}
    rows = [
        '<vType id="hdv" carFollowModel="IDM" accel="2.6" decel="4.5" length="5" '
        'minGap="2.5" tau="1" speedFactor="1" speedDev="0" color="yellow"/>',
        '<vType id="av" carFollowModel="IDM" accel="2.6" decel="4.5" length="5" '
        'minGap="2.5" tau="1" speedFactor="1" speedDev="0" color="cyan"/>',
    ]
    for k, (_, edges) in enumerate(routes):
        rows.append(f'<route id="r{k}" edges="{" ".join(edges)}"/>')
    common = f'begin="{_num(BEGIN)}" end="{_num(END)}" departLane="best" departSpeed="max"'
    for k, (entry, _) in enumerate(routes):
        period = 3600.0 * per_entry[entry] / HDV_PER_ENTRY  # [s] between hdv departures
        probability = AV_PER_ENTRY / 3600.0 / per_entry[entry]  # av departure per second
        rows.append(f'<flow id="hdv{k}" type="hdv" route="r{k}" {common} '
                    f'period="{_num(period)}"/>')
        rows.append(f'<flow id="av{k}" type="av" route="r{k}" {common} '
                    f'probability="{_num(probability)}"/>')
    return _write(Path(routes_path), "routes", rows)


def t_junction(tmp_path: Path) -> BuiltNet:
    """A T-junction: arms west, east and south, one lane each way, 200 m long; one
    traffic light ``C`` (netconvert's default program: two greens)."""
    arms = {"W": (-200.0, 0.0), "E": (200.0, 0.0), "S": (0.0, -200.0)}
    nodes = [_node("C", 0, 0, "traffic_light")] + [_node(a, x, y) for a, (x, y) in arms.items()]
    edges = [e for a in arms for e in (_edge(a, "C"), _edge("C", a))]
    net = netconvert(tmp_path, "t_junction", nodes, edges)
    routes = write_routes(net, Path(tmp_path) / "t_junction.rou.xml",
                          [f"{a}_C" for a in arms], [f"C_{a}" for a in arms])
    return BuiltNet(net, routes, ("C",))


# Four arms, counter-clockwise; for traffic entering from arm a: where it goes straight,
# turns right and turns left (right-hand traffic, x east, y north).
_FOUR_ARMS = {"W": (-200.0, 0.0), "S": (0.0, -200.0), "E": (200.0, 0.0), "N": (0.0, 200.0)}
STRAIGHT = {"W": "E", "S": "N", "E": "W", "N": "S"}
RIGHT = {"W": "S", "S": "E", "E": "N", "N": "W"}
LEFT = {"W": "N", "S": "W", "E": "S", "N": "E"}


def four_arm_protected_left(tmp_path: Path) -> BuiltNet:
    """A four-arm junction ``C``, two lanes each way on every 200 m arm: lane 0 goes
    straight or right, lane 1 (the left lane) left only; protected left-turn phases
    (PROTECTED_LEFT_OPTIONS)."""
    nodes = [_node("C", 0, 0, "traffic_light")]
    nodes += [_node(a, x, y) for a, (x, y) in _FOUR_ARMS.items()]
    edges = [e for a in _FOUR_ARMS for e in (_edge(a, "C", 2), _edge("C", a, 2))]
    connections = []
    for a in _FOUR_ARMS:
        for to, lane in ((STRAIGHT[a], 0), (RIGHT[a], 0), (LEFT[a], 1)):
            connections.append(f'<connection from="{a}_C" to="C_{to}" fromLane="{lane}" '
                               f'toLane="{lane}"/>')
    net = netconvert(tmp_path, "four_arm", nodes, edges, connections, PROTECTED_LEFT_OPTIONS)
    routes = write_routes(net, Path(tmp_path) / "four_arm.rou.xml",
                          [f"{a}_C" for a in _FOUR_ARMS], [f"C_{a}" for a in _FOUR_ARMS])
    return BuiltNet(net, routes, ("C",))


def corridor(tmp_path: Path, n: int = 3) -> BuiltNet:
    """A main road W -> E with ``n`` (2 or 3) signalised junctions ``J0``.. 300 m apart,
    each crossed by a side road (``N{i}``/``S{i}``, 150 m either side), one lane each way
    everywhere; every program clears with yellow then all-red (ALLRED_OPTIONS)."""
    if n not in (2, 3):
        raise ValueError(f"corridor n={n!r}: must be 2 or 3")
    junctions = [f"J{i}" for i in range(n)]
    main = ["W", *junctions, "E"]
    xs = [-300.0 + 300.0 * k for k in range(n + 2)]
    nodes = [_node(m, x, 0, "traffic_light" if m.startswith("J") else "priority")
             for m, x in zip(main, xs)]
    edges = [e for a, b in zip(main, main[1:]) for e in (_edge(a, b), _edge(b, a))]
    entries, exits = [f"W_{junctions[0]}", f"E_{junctions[-1]}"], [f"{junctions[0]}_W",
                                                                    f"{junctions[-1]}_E"]
    for i, j in enumerate(junctions):
        for side, y in ((f"N{i}", 150.0), (f"S{i}", -150.0)):
            nodes.append(_node(side, xs[i + 1], y))
            edges += [_edge(side, j, speed=SIDE_SPEED), _edge(j, side, speed=SIDE_SPEED)]
            entries.append(f"{side}_{j}")
            exits.append(f"{j}_{side}")
    net = netconvert(tmp_path, f"corridor{n}", nodes, edges, options=ALLRED_OPTIONS)
    routes = write_routes(net, Path(tmp_path) / f"corridor{n}.rou.xml", entries, exits)
    return BuiltNet(net, routes, tuple(junctions))
