"""avsignal.signals.netspec: the traffic lights of any SUMO net as plain data, on the test nets of
``nets.py``, the repository's own net and hand-built programs."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from avsignal.config import ConfigError, Geometry
from avsignal.signals.netspec import (
    GreenPhase,
    Link,
    ProgramPhase,
    SignalSpec,
    check_net_files,
    control_zone_lengths,
    is_green_state,
    read_signals,
    yellow_state,
)
from avsignal.world import network
from nets import BuiltNet, corridor, four_arm_protected_left, netconvert, t_junction

BUILTIN_NET = network.DEFAULT_NET_DIR / network.NET_FILE


@pytest.fixture(scope="module")
def t_net(tmp_path_factory: pytest.TempPathFactory) -> BuiltNet:
    return t_junction(tmp_path_factory.mktemp("t"))


@pytest.fixture(scope="module")
def four_net(tmp_path_factory: pytest.TempPathFactory) -> BuiltNet:
    return four_arm_protected_left(tmp_path_factory.mktemp("four"))


@pytest.fixture(scope="module")
def corridor_net(tmp_path_factory: pytest.TempPathFactory) -> BuiltNet:
    return corridor(tmp_path_factory.mktemp("corridor"))


def _link_index(spec: SignalSpec) -> dict[tuple[str, str], int]:
    return {(link.from_lane, link.to_lane): link.index for link in spec.links}


def _spec(*phases: ProgramPhase) -> SignalSpec:
    """A hand-built one-lane-per-link signal of the given program."""
    n = len(phases[0].state)
    greens = tuple(GreenPhase(i, p.state, p.duration) for i, p in enumerate(phases)
                   if is_green_state(p.state))
    links = tuple(Link(i, f"in{i}_0", f"out{i}_0") for i in range(n))
    return SignalSpec("X", "0", n, greens, links, tuple(link.from_lane for link in links),
                      (100.0,) * n, phases)


# --- pure ---------------------------------------------------------------------------------

@pytest.mark.parametrize(("a", "b", "expected"), [
    ("GGrr", "rrGG", "yyrr"),  # the losing pair shows yellow, the gaining one waits at red
    ("GgrrGG", "rrGGGr", "yyrrGy"),  # green in both (link 4) keeps its light, 'g' too
    ("gG", "Gg", "gG"),  # green in both: a's character, minor or major
    ("yrGs", "GGrr", "rryr"),  # a's yellow, red or stop never stays: red
    ("rrrr", "GGGG", "rrrr"),
    ("", "", ""),
])
def test_yellow_state(a: str, b: str, expected: str) -> None:
    assert yellow_state(a, b) == expected


def test_yellow_state_lengths_must_match() -> None:
    with pytest.raises(ConfigError, match=r"a='GGr'.*b='rrGG'") as info:
        yellow_state("GGr", "rrGG")
    assert isinstance(info.value, ValueError) and "\n" not in str(info.value)


@pytest.mark.parametrize(("state", "green"), [
    ("GrGr", True), ("gr", True), ("rrrr", False), ("srsr", False), ("GGyy", False),
    ("GY", False), ("yyyy", False), ("", False),
])
def test_is_green_state(state: str, green: bool) -> None:
    assert is_green_state(state) is green


def test_transition_pure_cases() -> None:
    spec = _spec(ProgramPhase("GGrr", 30.0), ProgramPhase("yyrr", 3.0),
                 ProgramPhase("rrrr", 1.0), ProgramPhase("rrGG", 30.0),
                 ProgramPhase("rryy", 4.0), ProgramPhase("GGGG", 5.0))
    assert [g.index for g in spec.greens] == [0, 3, 5]
    # the program's own yellow and all-red, with their durations
    assert spec.transition(0, 1) == (("yyrr", 3.0), ("rrrr", 1.0))
    assert spec.transition(1, 2) == (("rryy", 4.0),)
    assert spec.transition(0, 0) == ()
    # the program never goes from "GGrr" to "GGGG" without another green first: synthesized
    assert spec.transition(0, 2, yellow=2.5) == (("GGrr", 2.5),)
    # the program wraps round from "GGGG" straight to "GGrr" with no phase between, but
    # links 2, 3 would lose their green without a yellow: not followed, synthesized
    assert spec.transition(2, 0) == (("GGyy", 3.0),)
    # a jump straight to a green where nobody loses green is the program's own: nothing
    jump = _spec(ProgramPhase("GGrr", 30.0), ProgramPhase("GGGG", 5.0),
                 ProgramPhase("yyyy", 3.0))
    assert jump.transition(0, 1) == ()


def test_transition_follows_next() -> None:
    # phase 1's next leads back to phase 0: from green 0 the program never reaches green 1
    # (phase 2) through non-green phases, so the yellow is synthesized; 1 -> 0 is its own
    spec = _spec(ProgramPhase("Gr", 30.0), ProgramPhase("yr", 3.0, (0,)),
                 ProgramPhase("rG", 30.0), ProgramPhase("ry", 3.0))
    assert spec.transition(0, 1, yellow=4.0) == (("yr", 4.0),)
    assert spec.transition(1, 0) == (("ry", 3.0),)
    branching = _spec(ProgramPhase("Grr", 30.0, (1, 2)), ProgramPhase("rGr", 30.0),
                      ProgramPhase("yrr", 3.0, (3,)), ProgramPhase("rrG", 30.0))
    assert branching.transition(0, 2) == (("yrr", 3.0),)


@pytest.mark.parametrize(("args", "match"), [
    ((0, 2), r"transition b=2: must be a green phase index of signal 'X', 0\.\.1"),
    ((-1, 0), r"transition a=-1"),
    ((True, 0), r"transition a=True"),
    ((0, 1, 0.0), r"transition yellow=0\.0: must be a finite number > 0"),
    ((0, 1, math.nan), r"transition yellow=nan"),
])
def test_transition_errors(args: tuple, match: str) -> None:
    spec = _spec(ProgramPhase("Gr", 30.0), ProgramPhase("yr", 3.0),
                 ProgramPhase("rG", 30.0), ProgramPhase("ry", 3.0))
    with pytest.raises(ConfigError, match=match):
        spec.transition(*args)


def test_specs_are_frozen_plain_data() -> None:
    spec = _spec(ProgramPhase("Gr", 30.0), ProgramPhase("rG", 30.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.tl_id = "Y"  # type: ignore[misc]
    assert hash(spec) == hash(dataclasses.replace(spec))


# --- the test nets --------------------------------------------------------------------------

def test_t_junction(t_net: BuiltNet) -> None:
    (spec,) = read_signals(t_net.net)
    assert (spec.tl_id, spec.program_id, spec.states_len) == ("C", "0", 6)
    # netconvert's default for three arms: two greens of a 90 s cycle, each followed by its
    # 3 s yellow, (90 - 2 * 3) / 2 = 42 s each. Links (by netconvert's order): 0 E->W,
    # 1 E->S (left, yields: 'g'), 2 S->E, 3 S->W, 4 W->S (right, green in both), 5 W->E.
    assert spec.greens == (GreenPhase(0, "GgrrGG", 42.0), GreenPhase(2, "rrGGGr", 42.0))
    assert spec.incoming == ("E_C_0", "S_C_0", "W_C_0")
    assert spec.transition(0, 1) == (("yyrrGy", 3.0),)  # link 4 keeps its green
    assert spec.transition(1, 0) == (("rryyGr", 3.0),)
    # the net's right of way: the left turn E->S (1) crosses S->W (3) and the oncoming
    # W->E (5), merges with W->S (4), and yields to the two of W (its 'g' beside their G)
    assert spec.foes[1] == {3, 4, 5} and spec.yields[1] == {4, 5}
    assert spec.foes[0] == {3} and spec.yields[0] == frozenset()  # the main road: priority
    for i, foes in enumerate(spec.foes):
        assert spec.yields[i] <= foes and all(i in spec.foes[j] for j in foes)


def test_four_arm_protected_left(four_net: BuiltNet) -> None:
    (spec,) = read_signals(four_net.net)
    assert spec.states_len == 12  # 4 arms x (right, straight, left)
    # 90 s cycle: per axis a 33 s main green (straight + right) and a 6 s left green
    # (--tls.left-green.time), each with its 3 s yellow: 2 * (33 + 3 + 6 + 3) = 90
    assert [(g.index, g.duration) for g in spec.greens] == [(0, 33.0), (2, 6.0), (4, 33.0),
                                                            (6, 6.0)]
    idx = _link_index(spec)
    # a protected left: the north arm turns left (lane 1) while the south arm's straight
    # (lane 0, opposing) is red, and vice versa
    for left, opposing in ((("N_C_1", "C_E_1"), ("S_C_0", "C_N_0")),
                           (("S_C_1", "C_W_1"), ("N_C_0", "C_S_0")),
                           (("E_C_1", "C_S_1"), ("W_C_0", "C_E_0")),
                           (("W_C_1", "C_N_1"), ("E_C_0", "C_W_0"))):
        assert any(g.state[idx[left]] == "G" and g.state[idx[opposing]] == "r"
                   for g in spec.greens), (left, opposing)
    # no minor-green left beside the opposing straight (--tls.minor-left.max-speed)
    assert not any("g" in g.state for g in spec.greens)
    # the program's own yellow between consecutive greens (main -> left of the same axis
    # and left -> main of the other axis) ...
    assert spec.transition(0, 1) == (("yyrrrryyrrrr", 3.0),)
    assert spec.transition(1, 2) == (("rryrrrrryrrr", 3.0),)
    assert spec.transition(3, 0) == (("rrrrryrrrrry", 3.0),)  # the cycle wraps round
    # ... and a synthesized one between greens the program does not link
    assert spec.transition(0, 2, yellow=4.0) == (("yyrrrryyrrrr", 4.0),)
    assert spec.transition(1, 0, yellow=4.0) == (("rryrrrrryrrr", 4.0),)
    assert spec.transition(2, 0) == (("rrryyrrrryyr", 3.0),)  # the default 3 s


def test_corridor(corridor_net: BuiltNet, tmp_path: Path) -> None:
    specs = read_signals(corridor_net.net)
    assert corridor_net.tl_ids == ("J0", "J1", "J2")
    assert tuple(s.tl_id for s in specs) == corridor_net.tl_ids
    for spec in specs:
        # four single-lane arms: one green per road (no dedicated left lane, so no left
        # phase; lefts yield, 'g'), each cleared by 3 s yellow and a 2 s all-red
        # (--tls.allred.time): (90 - 2 * 5) / 2 = 40 s greens at phases 0 and 3
        assert [(g.index, g.duration) for g in spec.greens] == [(0, 40.0), (3, 40.0)]
        assert spec.states_len == 12
        assert spec.transition(0, 1) == (("rrryyyrrryyy", 3.0), ("r" * 12, 2.0))
        assert spec.transition(1, 0) == (("yyyrrryyyrrr", 3.0), ("r" * 12, 2.0))
    # the first green is the main road's (netconvert starts with the faster road): all the
    # links from its incoming lanes green there, none in the side road's green
    j1 = specs[1]
    main = {i for (f, _), i in _link_index(j1).items() if f in ("J0_J1_0", "J2_J1_0")}
    assert [[g.state[i] in "Gg" for i in sorted(main)] for g in j1.greens] == [
        [True] * 6, [False] * 6]
    two = corridor(tmp_path, n=2)
    assert tuple(s.tl_id for s in read_signals(two.net)) == two.tl_ids == ("J0", "J1")
    with pytest.raises(ValueError, match="n=4"):
        corridor(tmp_path, n=4)


def test_incoming_lanes_are_the_controlled_lanes(four_net: BuiltNet,
                                                 corridor_net: BuiltNet) -> None:
    (spec,) = read_signals(four_net.net)
    assert set(spec.incoming) == {f"{a}_C_{k}" for a in "WSEN" for k in (0, 1)}
    assert spec.incoming == tuple(dict.fromkeys(link.from_lane for link in spec.links))
    assert [link.index for link in spec.links] == list(range(12))
    j1 = read_signals(corridor_net.net, ["J1"])[0]
    assert set(j1.incoming) == {"J0_J1_0", "J2_J1_0", "N1_J1_0", "S1_J1_0"}
    assert len(j1.lane_lengths) == len(j1.incoming)


def test_control_zone_lengths(corridor_net: BuiltNet) -> None:
    j0 = read_signals(corridor_net.net, ["J0"])[0]
    lengths = dict(zip(j0.incoming, j0.lane_lengths))
    # the side roads are 150 m and the main road 300 m node to node, less the junctions
    assert lengths["N0_J0_0"] < 150 and lengths["J1_J0_0"] > 250
    capped = dict(zip(j0.incoming, control_zone_lengths(j0, 200.0)))
    assert capped["N0_J0_0"] == lengths["N0_J0_0"] and capped["J1_J0_0"] == 200.0
    assert control_zone_lengths(j0, 1e6) == j0.lane_lengths
    assert control_zone_lengths(j0, 50.0) == (50.0,) * len(j0.incoming)
    for bad in (0.0, -1.0, math.inf, math.nan, True, "100"):
        with pytest.raises(ConfigError, match="control_zone="):
            control_zone_lengths(j0, bad)  # type: ignore[arg-type]


def test_read_signals_selects_and_sorts(corridor_net: BuiltNet) -> None:
    specs = read_signals(corridor_net.net, ["J2", "J0", "J2"])
    assert tuple(s.tl_id for s in specs) == ("J0", "J2")


@pytest.mark.parametrize(("tl_ids", "match"), [
    (["J0", "nope"], r"tl_ids: \['nope'\] not in corridor3\.net\.xml; its traffic lights: "
                     r"\['J0', 'J1', 'J2'\]"),
    ("J0", r"tl_ids='J0': must be a list"),
    ([], r"tl_ids=\[\]"),
])
def test_read_signals_bad_ids(corridor_net: BuiltNet, tl_ids, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        read_signals(corridor_net.net, tl_ids)


def test_read_signals_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="must be an existing SUMO .net.xml"):
        read_signals(tmp_path / "none.net.xml")


_ARM_XY = {"W": (-200, 0), "E": (200, 0), "S": (0, -200)}


def _signal_net(out_dir: Path, arms: str, tllogic: Path | None = None) -> Path:
    """One traffic light C with single-lane arms: "WE" a one-way road W -> C -> E (a signal
    mid-block), "WES" a T-junction of two-way arms; its program netconvert's or the ones of
    ``tllogic`` (for netconvert's link indices)."""
    nodes = ['<node id="C" x="0" y="0" type="traffic_light"/>']
    nodes += [f'<node id="{a}" x="{_ARM_XY[a][0]}" y="{_ARM_XY[a][1]}"/>' for a in arms]
    pairs = [("W", "C"), ("C", "E")] if arms == "WE" else [
        p for a in arms for p in ((a, "C"), ("C", a))]
    edges = [f'<edge id="{a}_{b}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
             for a, b in pairs]
    options = ["--tllogic-files", str(tllogic)] if tllogic else []
    return netconvert(out_dir, f"signal_{arms}", nodes, edges, options=options)


def test_read_signals_refuses_a_single_green(tmp_path: Path) -> None:
    # a signal on a one-way road: netconvert's program is G (82 s), y (3 s), r (5 s)
    net = _signal_net(tmp_path, "WE")
    with pytest.raises(ConfigError, match=r"traffic light 'C' \(program '0'\) has 1 green "
                                          r"phase\(s\): must have >= 2"):
        read_signals(net)


def test_reads_the_program_sumo_runs(tmp_path: Path) -> None:
    # two programs besides netconvert's "0": netconvert writes them sorted by id and SUMO
    # runs the last, "b" (2 greens; "a" has 3)
    tll = tmp_path / "two.tll.xml"
    tll.write_text(
        '<tlLogics>\n'
        '  <tlLogic id="C" type="static" programID="b" offset="0">\n'
        '    <phase duration="20" state="GgrrGG"/><phase duration="3" state="yyrrGy"/>\n'
        '    <phase duration="20" state="rrGGGr"/><phase duration="3" state="rryyGr"/>\n'
        '  </tlLogic>\n'
        '  <tlLogic id="C" type="static" programID="a" offset="0">\n'
        '    <phase duration="30" state="GgrrGG"/><phase duration="4" state="yyrrGy"/>\n'
        '    <phase duration="30" state="rrGGGr"/><phase duration="4" state="rryyGr"/>\n'
        '    <phase duration="30" state="rrrrGG"/><phase duration="4" state="rrrrGy"/>\n'
        '  </tlLogic>\n'
        '</tlLogics>\n', encoding="utf-8")
    net = _signal_net(tmp_path, "WES", tll)
    (spec,) = read_signals(net)
    assert spec.program_id == "b"
    assert [g.duration for g in spec.greens] == [20.0, 20.0]
    import libsumo

    libsumo.start(["sumo", "--net-file", str(net), "--no-step-log", "true"])
    try:
        assert libsumo.trafficlight.getProgram("C") == spec.program_id
    finally:
        libsumo.close()


# --- SUMO runs the nets and their routes ------------------------------------------------------

@pytest.mark.parametrize("build", [t_junction, four_arm_protected_left, corridor])
def test_routes_load_and_run_in_sumo(build, tmp_path: Path) -> None:
    import libsumo

    built = build(tmp_path)
    text = built.routes.read_text(encoding="utf-8")
    assert 'vType id="av"' in text and 'vType id="hdv"' in text
    assert "period=" in text and "probability=" in text
    assert build(tmp_path / "again").routes.read_bytes() == built.routes.read_bytes()
    specs = read_signals(built.net)
    libsumo.start(["sumo", "--net-file", str(built.net), "--route-files", str(built.routes),
                   "--end", "60", "--seed", "1", "--no-step-log", "true",
                   "--time-to-teleport", "-1"])
    try:
        departed = 0
        while libsumo.simulation.getTime() < 60.0:
            libsumo.simulationStep()
            departed += libsumo.simulation.getDepartedNumber()
        assert departed > 0
        assert tuple(libsumo.trafficlight.getIDList()) == built.tl_ids
        for spec in specs:
            tl = spec.tl_id
            # what SUMO controls and runs is what was read
            assert libsumo.trafficlight.getProgram(tl) == spec.program_id
            controlled = libsumo.trafficlight.getControlledLanes(tl)
            assert tuple(dict.fromkeys(controlled)) == spec.incoming
            for lane, length in zip(spec.incoming, spec.lane_lengths):
                assert libsumo.lane.getLength(lane) == pytest.approx(length)
            (logic,) = [p for p in libsumo.trafficlight.getAllProgramLogics(tl)
                        if p.programID == spec.program_id]
            assert [p.state for p in logic.phases] == [p.state for p in spec.phases]
    finally:
        libsumo.close()


def test_foes_of_a_signal_over_two_junctions_are_by_link_index(tmp_path: Path) -> None:
    # one traffic light J over two crossings A and B: its link indices run over both, each
    # junction's request rows by its own index from 0, so a mix-up would make foes across
    nodes = [f'<node id="{j}" x="{x}" y="0" type="traffic_light" tl="J"/>'
             for j, x in (("A", 0), ("B", 100))]
    arms = {"W": (-200, 0, "A"), "E": (300, 0, "B"), "NA": (0, 150, "A"),
            "SA": (0, -150, "A"), "NB": (100, 150, "B"), "SB": (100, -150, "B")}
    nodes += [f'<node id="{a}" x="{x}" y="{y}" type="priority"/>' for a, (x, y, _) in arms.items()]
    edges = [f'<edge id="{a}_{b}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
             for a, b in (("A", "B"), ("B", "A"), *((a, j) for a, (_, _, j) in arms.items()),
                          *((j, a) for a, (_, _, j) in arms.items()))]
    (spec,) = read_signals(netconvert(tmp_path, "joined", nodes, edges))
    assert spec.tl_id == "J" and spec.states_len > 12
    at = {link.index: ("B" if link.from_lane.endswith("B_0") else "A") for link in spec.links}
    assert set(at.values()) == {"A", "B"}
    for i, foes in enumerate(spec.foes):
        assert foes and all(at[j] == at[i] for j in foes), (i, foes)
        assert spec.yields[i] <= foes
    # at each crossing the straights W->E and N->S cross
    idx = _link_index(spec)
    assert idx["NA_A_0", "A_SA_0"] in spec.foes[idx["W_A_0", "A_B_0"]]
    assert idx["NB_B_0", "B_SB_0"] in spec.foes[idx["A_B_0", "B_E_0"]]


# --- the repository's own net ----------------------------------------------------------------

def test_builtin_net() -> None:
    (spec,) = read_signals(BUILTIN_NET)
    assert (spec.tl_id, spec.program_id, spec.states_len) == ("C", "0", 4)
    # the paper's two pairs: arms 1 and 3 (link j - 1 for arm j), then arms 2 and 4
    assert spec.greens == (GreenPhase(0, "GrGr", 12.0), GreenPhase(2, "rGrG", 12.0))
    assert spec.incoming == ("in1_0", "in2_0", "in3_0", "in4_0")
    assert spec.lane_lengths == (Geometry().control_zone,) * 4
    assert spec.transition(0, 1) == (("yryr", 3.0),)
    assert spec.transition(1, 0) == (("ryry", 3.0),)
    # each arm's straight crosses both arms of the other pair (the junction's request
    # rows are by incoming lane in4..in1, not by link index)
    assert spec.foes == (frozenset({1, 3}), frozenset({0, 2})) * 2
    info = network.read_net(BUILTIN_NET)
    assert [info.cz_lane[j] for j in (1, 2, 3, 4)] == list(spec.incoming)


# what SUMO loads is accepted: vType and route distributions, the default vType, trips, a
# flow by probability (possibly empty, so counted), by number and exp(rate), an interval's
# flows, a time as h:m:s, a departure decided at run time, a person (no vehicle); sorted
# by departure, as SUMO's incremental loading wants
SUMO_LOADS = """<routes>
    <vTypeDistribution id="mix">
        <vType id="car" probability="0.7"/>
        <vType id="av" probability="0.3"/>
    </vTypeDistribution>
    <route id="r0" edges="W_C C_E"/>
    <routeDistribution id="west">
        <route id="r1" edges="W_C C_S" probability="1"/>
        <route refId="r0" probability="1"/>
    </routeDistribution>
    <flow id="p0" type="av" route="r0" begin="0" end="120" probability="0.1"/>
    <vehicle id="v1" depart="triggered" route="r0"/>
    <person id="p" depart="0"><walk from="W_C" to="C_E"/></person>
    <vehicle id="v0" depart="0:00:05" route="west" type="mix"/>
    <trip id="t0" depart="10" from="S_C" to="C_W"/>
    <flow id="n0" route="west" begin="20" number="3" period="exp(0.2)"/>
    <interval begin="30" end="90">
        <flow id="i0" from="E_C" to="C_W" vehsPerHour="120"/>
    </interval>
</routes>
"""


def test_routes_sumo_loads_are_accepted_and_run(t_net: BuiltNet, tmp_path: Path) -> None:
    from avsignal.config import scenario
    from avsignal.runs.netrun import setup_of, simulate_net

    routes = tmp_path / "mine.rou.xml"
    routes.write_text(SUMO_LOADS)
    demand = check_net_files(t_net.net, routes, ("av", "car", "DEFAULT_VEHTYPE"))
    assert demand.vtypes == {"car", "av"} and demand.vehicles == 6
    assert demand.first_depart == 0.0
    with pytest.raises(ConfigError, match=r"av_types='mix': must be a vType of routes=.*"
                                          r"\(its vTypes: av, car\)"):
        check_net_files(t_net.net, routes, ("mix",))  # a distribution is no vehicle's type
    s = simulate_net(setup_of(scenario("50av"), t_net.net, routes, ("av",)), "maxpressure",
                     1001, 150.0, tmp_path / "run")
    assert s["vehicles_inserted"] >= 7 and s["collisions"] == 0  # SUMO loaded every one
    # a flow by probability may insert none: it still counts, from its begin
    only = tmp_path / "prob.rou.xml"
    only.write_text('<routes><flow id="f" from="W_C" to="C_E" begin="45" end="60" '
                    'probability="0.01"/></routes>')
    assert check_net_files(t_net.net, only).first_depart == 45.0
    # a file changed after it was read is read again
    only.write_text('<routes><vehicle id="v" depart="7" from="W_C" to="C_E"/></routes>')
    assert check_net_files(t_net.net, only).first_depart == 7.0
