"""The generated SUMO net: committed copy up to date, and every number of the paper's layout."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import sumolib

from avsignal.config import ConfigError, Geometry
from avsignal.world import network

COMMITTED = network.DEFAULT_NET_DIR
SOURCE_FILES = ("avsignal.nod.xml", "avsignal.edg.xml", "avsignal.con.xml",
                "avsignal.tll.xml", "avsignal.netccfg")
# Arm j's traffic heading: 1 east, 2 north, 3 west, 4 south.
HEADING = {1: (1.0, 0.0), 2: (0.0, 1.0), 3: (-1.0, 0.0), 4: (0.0, -1.0)}


def _strip_generated_header(text: str) -> str:
    """The net without netconvert's leading "generated on <date>" comment (options + date)."""
    stripped, n = re.subn(r"\A(<\?xml[^>]*\?>\s*)<!-- generated on .*?-->\n", r"\1", text,
                          count=1, flags=re.S)
    assert n == 1, "expected netconvert's generated-on header"
    return stripped


def _direction(shape: list[tuple[float, float]]) -> tuple[float, float]:
    (x0, y0), (x1, y1) = shape[0], shape[-1]
    norm = math.hypot(x1 - x0, y1 - y0)
    return ((x1 - x0) / norm, (y1 - y0) / norm)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return network.build_net(Geometry(), tmp_path_factory.mktemp("net"))


@pytest.fixture(scope="module")
def net(built: Path) -> sumolib.net.Net:
    return sumolib.net.readNet(str(built), withInternal=True, withPrograms=True)


def test_sources_match_committed_byte_for_byte(tmp_path: Path) -> None:
    written = network.write_sources(Geometry(), tmp_path)
    assert sorted(written) == sorted(SOURCE_FILES)
    for name in SOURCE_FILES:
        assert written[name] == tmp_path / name
        assert written[name].read_bytes() == (COMMITTED / name).read_bytes(), name
    again = network.write_sources(Geometry(), tmp_path / "again")
    assert all(again[n].read_bytes() == written[n].read_bytes() for n in SOURCE_FILES)


def test_net_matches_committed_but_for_the_date(built: Path) -> None:
    committed = (COMMITTED / "avsignal.net.xml").read_text(encoding="utf-8")
    rebuilt = built.read_text(encoding="utf-8")
    assert _strip_generated_header(rebuilt) == _strip_generated_header(committed)
    # Nothing but the net and the sources is left behind (no temporary files).
    assert sorted(p.name for p in built.parent.iterdir()) == sorted(
        (*SOURCE_FILES, "avsignal.net.xml"))


def test_junction_is_a_signalised_square_box_at_the_origin(net: sumolib.net.Net) -> None:
    c = net.getNode("C")
    assert c.getType() == "traffic_light"
    assert c.getCoord()[:2] == pytest.approx((0.0, 0.0))
    xs, ys = zip(*(p[:2] for p in c.getShape()), strict=True)
    assert (min(xs), max(xs), min(ys), max(ys)) == pytest.approx((-15, 15, -15, 15))
    assert net.getLocationOffset() == pytest.approx((0.0, 0.0))


def test_lanes_lengths_and_speed(net: sumolib.net.Net) -> None:
    normal = list(net.getEdges(withInternal=False))
    assert sorted(e.getID() for e in normal) == sorted(
        [f"in{j}" for j in range(1, 5)] + [f"out{j}" for j in range(1, 5)])
    for edge in normal:
        assert edge.getLaneNumber() == 1
        lane = edge.getLane(0)
        assert lane.getLength() == pytest.approx(400.0, abs=0.01), lane.getID()
        # The drawn shape agrees with the length SUMO moves vehicles along.
        (x0, y0), (x1, y1) = lane.getShape()[0], lane.getShape()[-1]
        assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(400.0, abs=0.01)
        assert lane.getSpeed() == pytest.approx(13.0)
    # The control zone ends on the box border (the stop line), the exit zone starts there.
    for j, (dx, dy) in HEADING.items():
        end = net.getLane(f"in{j}_0").getShape()[-1]
        start = net.getLane(f"out{j}_0").getShape()[0]
        assert end[0] * dx + end[1] * dy == pytest.approx(-15.0)
        assert start[0] * dx + start[1] * dy == pytest.approx(15.0)


def test_only_straight_connections_through_30m_box(net: sumolib.net.Net) -> None:
    links = [c for e in net.getEdges(withInternal=False) for c in e.getLane(0).getOutgoing()]
    assert sorted((c.getFrom().getID(), c.getTo().getID()) for c in links) == [
        (f"in{j}", f"out{j}") for j in range(1, 5)]
    for c in links:
        assert c.getDirection() == "s"
        box = net.getLane(c.getViaLaneID())
        assert box.getEdge().getFunction() == "internal"
        assert box.getLength() == pytest.approx(30.0, abs=1.0)
        assert box.getOutgoing()[0].getToLane() is c.getToLane()


def test_one_traffic_light_link_index_per_arm_and_default_program(
        net: sumolib.net.Net) -> None:
    (tls,) = net.getTrafficLights()
    assert tls.getID() == "C"
    controlled = sorted((link, inc.getID(), out.getID()) for inc, out, link in
                        tls.getConnections())
    assert controlled == [(j - 1, f"in{j}_0", f"out{j}_0") for j in range(1, 5)]
    programs = tls.getPrograms()
    assert list(programs) == ["0"]
    assert programs["0"].getType() == "static"
    phases = [(p.duration, p.state) for p in programs["0"].getPhases()]
    assert phases == [(12, "GrGr"), (3, "yryr"), (12, "rGrG"), (3, "ryry")]


def test_arm_directions_opposite_pairs_and_straight_lines(net: sumolib.net.Net) -> None:
    for j, heading in HEADING.items():
        cz, ez = net.getLane(f"in{j}_0"), net.getLane(f"out{j}_0")
        box = net.getLane(cz.getOutgoing()[0].getViaLaneID())
        for lane in (cz, box, ez):
            assert _direction(lane.getShape()) == pytest.approx(heading, abs=1e-9), lane.getID()
        # One straight line entry to exit, right of the axis by half a lane width.
        offsets = {round(x * heading[1] - y * heading[0], 6)
                   for lane in (cz, box, ez) for x, y in lane.getShape()}
        assert offsets == {1.6}
    dirs = {j: _direction(net.getLane(f"in{j}_0").getShape()) for j in HEADING}
    for a, b in ((1, 3), (2, 4)):
        assert dirs[a][0] * dirs[b][0] + dirs[a][1] * dirs[b][1] == pytest.approx(-1.0)
    for a, b in ((1, 2), (2, 3), (3, 4), (4, 1)):
        assert dirs[a][0] * dirs[b][0] + dirs[a][1] * dirs[b][1] == pytest.approx(0.0)
        # Counter-clockwise numbering: arm b's heading is arm a's turned +90 degrees.
        assert dirs[a][0] * dirs[b][1] - dirs[a][1] * dirs[b][0] == pytest.approx(1.0)


def test_read_net_default(built: Path) -> None:
    info = network.read_net(built)
    arms = range(1, 5)
    assert info.tl_id == "C" and info.program_id == "0"
    assert info.cz_lane == {j: f"in{j}_0" for j in arms}
    assert info.ez_lane == {j: f"out{j}_0" for j in arms}
    assert info.box_lane == {1: ":C_3_0", 2: ":C_2_0", 3: ":C_1_0", 4: ":C_0_0"}
    assert info.link_index == {j: j - 1 for j in arms}
    for j in arms:
        assert info.cz_length[j] == pytest.approx(400.0, abs=0.01)
        assert info.ez_length[j] == pytest.approx(400.0, abs=0.01)
        assert info.box_length[j] == pytest.approx(30.0, abs=1.0)
        assert info.speed[j] == pytest.approx(13.0)
    assert info.default_phases == network.DEFAULT_PHASES
    with pytest.raises(AttributeError):
        info.tl_id = "X"  # type: ignore[misc]


def test_non_default_geometry_builds_with_its_lengths(tmp_path: Path) -> None:
    g = Geometry(control_zone=250.0, box=20.0, exit_zone=300.0, v_max=10.0)
    info = network.read_net(network.net_for(g, tmp_path))
    assert info.path == tmp_path / "avsignal.net.xml"
    for j in range(1, 5):
        assert info.cz_length[j] == pytest.approx(250.0, abs=0.01)
        assert info.ez_length[j] == pytest.approx(300.0, abs=0.01)
        assert info.box_length[j] == pytest.approx(20.0, abs=1.0)
        assert info.speed[j] == pytest.approx(10.0)
    assert info.link_index == {j: j - 1 for j in range(1, 5)}


def test_net_for_default_uses_the_committed_net(tmp_path: Path) -> None:
    assert network.net_for(Geometry(), tmp_path) == COMMITTED / "avsignal.net.xml"
    assert not any(tmp_path.iterdir())


def test_box_too_small_for_two_lanes_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="geometry.box"):
        network.build_net(Geometry(box=5.0), tmp_path)
