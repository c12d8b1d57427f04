"""The SUMO net of the paper's intersection, generated from :class:`~avsignal.config.Geometry`.

Four single-lane arms, straight through only, one signalised junction ``C``. This module
writes SUMO's plain-XML sources, runs ``netconvert`` on them and reads the built net back
with sumolib; it never imports libsumo.

Layout (right-hand traffic, x east, y north, junction centre at the origin). Arm j's
traffic drives along the unit heading ``HEADING[j]``: it enters at the source node
``src{j}``, runs ``control_zone`` metres on edge ``in{j}`` to the stop line on the box
border, crosses the square box (side ``box``) on one internal lane, and leaves on edge
``out{j}``, ``exit_zone`` metres long, to the sink node ``dst{j}`` on the far side.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import sumolib

from avsignal.config import ARMS, ConfigError, Geometry
from avsignal.files import atomic_write

# Unit heading of each arm's traffic, counter-clockwise from the west arm:
# 1 enters from the west heading east, 2 from the south heading north, 3 from the east
# heading west, 4 from the north heading south. So (1, 3) and (2, 4) are opposite.
HEADING: dict[int, tuple[int, int]] = {1: (1, 0), 2: (0, 1), 3: (-1, 0), 4: (0, -1)}

JUNCTION = "C"
TL_ID = "C"
STATIC_PROGRAM_ID = "0"  # the programID of the net's own static program (its tlLogic)
LANE_WIDTH = 3.2  # [m] SUMO's default lane width, written explicitly
# The default static program, linkIndex j - 1 for arm j: the steady state of 15 s blocks
# that alternate the pairs, each changing block opening with 3 s amber for the pair that
# loses green. The controller replaces it at run time. PROGRAM_OFFSET = 3 s aligns it with
# the fixed-time controller from t = 3 s on (0-3 s: ryry; 3-15 s: GrGr; 15-18 s: yryr; ...),
# so `sumo` alone on this program runs the fixed controller's plan (the loop benchmark).
DEFAULT_PHASES: tuple[tuple[float, str], ...] = (
    (12.0, "GrGr"),
    (3.0, "yryr"),
    (12.0, "rGrG"),
    (3.0, "ryry"),
)
PROGRAM_OFFSET = 3.0  # [s]

NODES_FILE = "avsignal.nod.xml"
EDGES_FILE = "avsignal.edg.xml"
CONNECTIONS_FILE = "avsignal.con.xml"
TLLOGIC_FILE = "avsignal.tll.xml"
CONFIG_FILE = "avsignal.netccfg"
NET_FILE = "avsignal.net.xml"

# The committed net, for the default geometry: <repo>/sumo_net (src/avsignal/world/network.py).
DEFAULT_NET_DIR = Path(__file__).resolve().parents[3] / "sumo_net"

# netconvert options beyond the sources. Keep C at the origin (netconvert otherwise shifts
# the net so its lower-left corner is at 0,0) and never build U-turns.
NETCONVERT_OPTIONS: tuple[tuple[str, str, str], ...] = (
    ("processing", "offset.disable-normalization", "true"),
    ("junctions", "no-turnarounds", "true"),
)

_XSI = 'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"'


def in_edge(j: int) -> str:
    """Edge of arm j's control zone, entry to stop line."""
    return f"in{j}"


def out_edge(j: int) -> str:
    """Edge of arm j's exit zone, on the far side of the box."""
    return f"out{j}"


def _num(x: float) -> str:
    """A coordinate or length for the sources: fixed 3 decimals, trailing zeros dropped."""
    s = f"{x:.3f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _pos(x: float, y: float) -> str:
    return f"{_num(x)},{_num(y)}"


def _header(root: str, xsd: str, geometry: Geometry) -> list[str]:
    return [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<!-- written by avsignal.world.network.write_sources from {geometry!r}; do not edit -->",
        f'<{root} version="1.20" {_XSI} '
        f'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/{xsd}">',
    ]


def _nodes(g: Geometry) -> str:
    half = g.box / 2
    # The box: an explicit square, so every stop line sits on its border, box/2 from C.
    square = " ".join(_pos(x, y) for x, y in ((-half, -half), (half, -half), (half, half),
                                             (-half, half)))
    lines = _header("nodes", "nodes_file.xsd", g)
    lines.append(f'    <node id="{JUNCTION}" x="0" y="0" type="traffic_light" tl="{TL_ID}" '
                 f'shape="{square}"/>')
    for j in ARMS:
        dx, dy = HEADING[j]
        # On the arm's axis: the source control_zone before the box border, the sink
        # exit_zone past the opposite border. netconvert lays a one-way edge's lane to the
        # right of the node-to-node line (spreadType "right"), its centre LANE_WIDTH/2
        # off the axis, so the opposite arms' lanes lie side by side, never overlapping,
        # and each lane is clipped exactly at the box border.
        back, ahead = -(half + g.control_zone), half + g.exit_zone
        lines.append(f'    <node id="src{j}" x="{_num(dx * back)}" y="{_num(dy * back)}" '
                     f'type="dead_end"/>')
        lines.append(f'    <node id="dst{j}" x="{_num(dx * ahead)}" y="{_num(dy * ahead)}" '
                     f'type="dead_end"/>')
    lines += ["</nodes>", ""]
    return "\n".join(lines)


def _edges(g: Geometry) -> str:
    lines = _header("edges", "edges_file.xsd", g)
    common = f'numLanes="1" speed="{_num(g.v_max)}" width="{_num(LANE_WIDTH)}"'
    for j in ARMS:
        lines.append(f'    <edge id="{in_edge(j)}" from="src{j}" to="{JUNCTION}" {common}/>')
        lines.append(f'    <edge id="{out_edge(j)}" from="{JUNCTION}" to="dst{j}" {common}/>')
    lines += ["</edges>", ""]
    return "\n".join(lines)


def _connection(j: int, extra: str = "") -> str:
    return (f'    <connection from="{in_edge(j)}" to="{out_edge(j)}" fromLane="0" toLane="0"'
            f"{extra}/>")


def _connections(g: Geometry) -> str:
    # Only the straight movement of each arm: no turns, no U-turns.
    lines = _header("connections", "connections_file.xsd", g)
    lines += [_connection(j) for j in ARMS]
    lines += ["</connections>", ""]
    return "\n".join(lines)


def _tllogic(g: Geometry) -> str:
    lines = _header("tlLogics", "tllogic_file.xsd", g)
    lines.append(f'    <tlLogic id="{TL_ID}" type="static" programID="{STATIC_PROGRAM_ID}" '
                 f'offset="{_num(PROGRAM_OFFSET)}">')
    for duration, state in DEFAULT_PHASES:
        lines.append(f'        <phase duration="{_num(duration)}" state="{state}"/>')
    lines.append("    </tlLogic>")
    lines += [_connection(j, f' tl="{TL_ID}" linkIndex="{j - 1}"') for j in ARMS]
    lines += ["</tlLogics>", ""]
    return "\n".join(lines)


def _netccfg() -> str:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<!-- avsignal.world.network; build the net with `netconvert -c avsignal.netccfg` -->",
        f"<netconvertConfiguration {_XSI} "
        'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">',
        "    <input>",
        f'        <node-files value="{NODES_FILE}"/>',
        f'        <edge-files value="{EDGES_FILE}"/>',
        f'        <connection-files value="{CONNECTIONS_FILE}"/>',
        f'        <tllogic-files value="{TLLOGIC_FILE}"/>',
        "    </input>",
        "    <output>",
        f'        <output-file value="{NET_FILE}"/>',
        "    </output>",
    ]
    for section in dict.fromkeys(s for s, _, _ in NETCONVERT_OPTIONS):
        lines.append(f"    <{section}>")
        lines += [f'        <{k} value="{v}"/>' for s, k, v in NETCONVERT_OPTIONS if s == section]
        lines.append(f"    </{section}>")
    lines += ["</netconvertConfiguration>", ""]
    return "\n".join(lines)


def sources(geometry: Geometry) -> dict[str, str]:
    """The text of each source file, by file name (deterministic: no dates, fixed order)."""
    if geometry.box < 2 * LANE_WIDTH:
        # The two crossing lanes of a pair lie side by side, LANE_WIDTH/2 either side of
        # the axis; the box must hold both.
        raise ConfigError(f"geometry.box={geometry.box!r}: must be >= {2 * LANE_WIDTH} m "
                          "(two lane widths) for the net")
    return {
        NODES_FILE: _nodes(geometry),
        EDGES_FILE: _edges(geometry),
        CONNECTIONS_FILE: _connections(geometry),
        TLLOGIC_FILE: _tllogic(geometry),
        CONFIG_FILE: _netccfg(),
    }


def write_sources(geometry: Geometry, out_dir: Path) -> dict[str, Path]:
    """Write the plain-XML sources and the netconvert config into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, text in sources(geometry).items():
        path = out_dir / name
        atomic_write(path, text)
        written[name] = path
    return written


def sumo_binary(name: str) -> str:
    """A SUMO tool of the installed ``eclipse-sumo`` wheel (the pinned version).

    sumolib.checkBinary would prefer $SUMO_HOME or $<NAME>_BINARY, possibly another SUMO
    version than libsumo's; the wheel comes first, then checkBinary's search.
    """
    try:
        import sumo  # the eclipse-sumo wheel (absolute import, not avsignal.kernel.sumo)
    except ImportError:
        sumo = None
    home = getattr(sumo, "SUMO_HOME", None)
    if home and (Path(home) / "bin" / name).exists():
        return str(Path(home) / "bin" / name)
    return sumolib.checkBinary(name)


def netconvert_binary() -> str:
    """netconvert of the installed ``eclipse-sumo`` package."""
    return sumo_binary("netconvert")


def build_net(geometry: Geometry, out_dir: Path) -> Path:
    """Write the sources into ``out_dir`` and build ``avsignal.net.xml`` there with netconvert.

    netconvert runs in a private temporary directory on its own copy of the sources, with
    relative file names, so its header is the same wherever the net is built (only its
    "generated on" date differs); the net then replaces any old one atomically.
    """
    out_dir = Path(out_dir)
    write_sources(geometry, out_dir)
    binary = netconvert_binary()
    env = dict(os.environ)
    # SUMO_HOME for the child only: netconvert finds its XML schemas and type maps there.
    env["SUMO_HOME"] = str(Path(binary).resolve().parents[1])
    tmp_dir = Path(tempfile.mkdtemp(prefix=".netconvert-", dir=out_dir))
    try:
        write_sources(geometry, tmp_dir)
        try:
            subprocess.run([binary, "-c", CONFIG_FILE], cwd=tmp_dir, env=env, check=True,
                           capture_output=True, text=True)
        except subprocess.CalledProcessError as exc:
            raise RuntimeError(f"netconvert failed (exit {exc.returncode}) building "
                               f"{out_dir / NET_FILE}:\n{exc.stderr.strip()}") from exc
        except OSError as exc:
            raise RuntimeError(f"cannot run netconvert ({binary}): {exc}") from exc
        net = out_dir / NET_FILE
        os.replace(tmp_dir / NET_FILE, net)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return net


def net_for(geometry: Geometry, work_dir: Path) -> Path:
    """The committed net for the default geometry, else a net built into ``work_dir``."""
    committed = DEFAULT_NET_DIR / NET_FILE
    if geometry == Geometry() and committed.exists():
        return committed
    return build_net(geometry, work_dir)


@dataclass(frozen=True)
class NetInfo:
    """What the simulation needs to know about a built net, per arm j = 1..4 (read-only)."""

    path: Path
    tl_id: str
    program_id: str
    cz_lane: dict[int, str] = field(hash=False)  # lane of in{j}: entry to stop line
    ez_lane: dict[int, str] = field(hash=False)  # lane of out{j}: box exit onwards
    box_lane: dict[int, str] = field(hash=False)  # internal lane crossing the box
    cz_length: dict[int, float] = field(hash=False)  # [m]
    ez_length: dict[int, float] = field(hash=False)  # [m]
    box_length: dict[int, float] = field(hash=False)  # [m]
    link_index: dict[int, int] = field(hash=False)  # index of arm j in the TL state string
    speed: dict[int, float] = field(hash=False)  # [m/s] speed limit of the control zone
    default_phases: tuple[tuple[float, str], ...]  # (duration [s], state) of program "0"


def read_net(path: Path) -> NetInfo:
    """Read a net built by :func:`build_net`; a ValueError if it is not shaped like one."""
    path = Path(path)
    net = sumolib.net.readNet(str(path), withInternal=True, withPrograms=True)
    cz_lanes, ez_lanes, box_lanes, links = {}, {}, {}, {}
    for j in ARMS:
        if not (net.hasEdge(in_edge(j)) and net.hasEdge(out_edge(j))):
            raise ValueError(f"{path}: no edges {in_edge(j)}/{out_edge(j)} for arm {j}")
        cz, ez = net.getEdge(in_edge(j)), net.getEdge(out_edge(j))
        if cz.getLaneNumber() != 1 or ez.getLaneNumber() != 1:
            raise ValueError(f"{path}: arm {j} must have one lane per edge")
        outgoing = cz.getLane(0).getOutgoing()
        if (len(outgoing) != 1 or outgoing[0].getToLane() is not ez.getLane(0)
                or not outgoing[0].getTLSID() or not outgoing[0].getViaLaneID()):
            raise ValueError(f"{path}: arm {j} needs exactly one signalised link "
                             f"{in_edge(j)} -> {out_edge(j)} through the box")
        cz_lanes[j], ez_lanes[j], links[j] = cz.getLane(0), ez.getLane(0), outgoing[0]
        box_lanes[j] = net.getLane(outgoing[0].getViaLaneID())
    tl_ids = {link.getTLSID() for link in links.values()}
    if len(tl_ids) != 1:
        raise ValueError(f"{path}: the {len(ARMS)} links must share one traffic light, got "
                         f"{sorted(tl_ids)}")
    tl_id = tl_ids.pop()
    programs = net.getTLS(tl_id).getPrograms()
    if STATIC_PROGRAM_ID not in programs:
        raise ValueError(f"{path}: traffic light {tl_id} has no program {STATIC_PROGRAM_ID!r}")
    return NetInfo(
        path=path,
        tl_id=tl_id,
        program_id=STATIC_PROGRAM_ID,
        cz_lane={j: lane.getID() for j, lane in cz_lanes.items()},
        ez_lane={j: lane.getID() for j, lane in ez_lanes.items()},
        box_lane={j: lane.getID() for j, lane in box_lanes.items()},
        cz_length={j: lane.getLength() for j, lane in cz_lanes.items()},
        ez_length={j: lane.getLength() for j, lane in ez_lanes.items()},
        box_length={j: lane.getLength() for j, lane in box_lanes.items()},
        link_index={j: link.getTLLinkIndex() for j, link in links.items()},
        speed={j: lane.getSpeed() for j, lane in cz_lanes.items()},
        default_phases=tuple(
            (float(p.duration), p.state) for p in programs[STATIC_PROGRAM_ID].getPhases()),
    )
