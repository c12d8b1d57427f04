"""One tabular learner per signal on a user's net, trained and evaluated in the real SUMO
against the net's own program on held-out seeds."""

from __future__ import annotations

import itertools
import json
import tomllib

import pandas as pd
import pytest

from avsignal.cli import main
from avsignal.config import ConfigError, scenario, scenario_from_dict
from avsignal.kernel.netloop import SignalObservation
from avsignal.learning.netlearning import (
    ADVANCE,
    EVALUATION_SEEDS,
    HELD_CAP,
    HOLD,
    green_of_move,
    move_state,
    net_state,
)
from avsignal.runs.netrun import setup_of, simulate_net
from nets import corridor, four_arm_protected_left, t_junction


def _obs(counts, pending, last, held, previous=None):
    return SignalObservation("C", 3, 45.0, counts, (0,) * len(counts), (), pending, previous,
                             last, held, (0,) * len(counts), None)


def test_the_schema_2_state_bins_each_lane_and_keeps_the_pending_greens():
    assert net_state((0, 3, 9, 41), (2, 0), (0, 3, 8, 15, 25, 40)) == (0, 1, 2, 5, 2, 0)


def test_the_state_bins_each_greens_lanes_and_tells_the_latest_green_and_its_run():
    served = ((0, 2), (1,), (3,))  # three greens over four lanes
    edges = (0, 3, 10)
    o = _obs((2, 3, 9, 41), (0, 2), last=2, held=7)
    assert move_state(o, edges, served) == (2, 1, 2, 2, HELD_CAP)  # 11 -> bin 2; run capped
    assert move_state(_obs((0, 0, 0, 0), (1, 1), 1, 2), edges, served) == (0, 0, 0, 1, 2)
    # a move starts from the latest green, in the program's order, wrapping around
    assert [green_of_move(o, m, 3) for m in (ADVANCE, HOLD)] == [0, 2]
    o1 = _obs((0,) * 4, (0,), last=0, held=1)
    assert [green_of_move(o1, m, 3) for m in (ADVANCE, HOLD)] == [1, 0]
    # d_a = 0 at block 0: nothing decided yet, so advancing starts the first green
    o0 = _obs((0,) * 4, (), last=None, held=0)
    assert move_state(o0, edges, served) == (0, 0, 0, 2, 0)
    assert green_of_move(o0, ADVANCE, 3) == 0


def _beats_the_program(tmp_path, built, hours: float, seeds=EVALUATION_SEEDS[:2],
                       duration: float = 1800.0, config: str = ""
                       ) -> list[tuple[float, float]]:
    """Train ``hours`` (``config``: a TOML's text; default: the paper's reward), then
    (learned, program) total delays."""
    sc = scenario_from_dict(tomllib.loads(config), base=scenario("50av"))
    setup = setup_of(sc, built.net, built.routes)
    out = tmp_path / "train"
    blocks = round(hours * 240)
    options = []
    if config:
        (tmp_path / "config.toml").write_text(config)
        options = ["--config", str(tmp_path / "config.toml")]
    assert main(["train", "--net", str(built.net), "--routes", str(built.routes), "--blocks",
                 str(blocks), "--out", str(out), *options]) == 0
    pairs = []
    for s in seeds:
        q = simulate_net(setup, "qlearning", s, duration, tmp_path / f"q{s}",
                         policy=out / "policy.json")
        f = simulate_net(setup, "program", s, duration, tmp_path / f"f{s}")
        pairs.append((q["total_delay_s"], f["total_delay_s"]))
    return pairs


def test_a_training_on_the_t_junction_beats_its_program_on_held_out_seeds(tmp_path):
    # measured (4 h, 30 min runs, seeds 1001-1003; policy schema 3): 45.2 / 49.1 / 54.1 s
    # against 125.7 / 125.8 / 117.7 s for the net's 42 s greens; the untrained table (its
    # ties advance: greens of one block in turn) 73.3 / 51.3 / 53.0 s; schema 2 (a green as
    # the action) 65.7 / 70.6 / 58.2 s
    pairs = _beats_the_program(tmp_path, t_junction(tmp_path / "net"), hours=4.0)
    assert all(q < f for q, f in pairs), pairs


@pytest.mark.slow
def test_a_training_on_the_corridor_beats_its_programs(tmp_path):
    # measured (4 h, seeds 1001-1003; schema 3): 459.7 / 447.5 / 412.1 s against the
    # programs' 608.5 / 707.2 / 528.1 s; the untrained tables 702.8 / 552.7 / 545.6 s (per
    # lane, schema 1, it did not beat them: 592 / 599 / 588 s); all with N_max 10000 (up
    # to 327 vehicles run at once: the default 100 would hold them back)
    pairs = _beats_the_program(tmp_path, corridor(tmp_path / "net"), hours=4.0,
                               seeds=EVALUATION_SEEDS[:3], config="[demand]\nn_max = 10000\n")
    assert all(q < f for q, f in pairs), pairs


@pytest.mark.slow
def test_a_training_on_the_four_arm_net_beats_its_program(tmp_path):
    # four greens: coarser bins keep the table small (3^4 x 4 x 5 states), and sumo-rl's
    # diff-waiting-time prices the starved left turns. Measured (20 h, seeds 1001-1003):
    # 35.0 / 36.1 / 33.4 s against the program's 72.1 / 69.8 / 48.5 s (training seeds 2,
    # 3: 39.9 / 43.4 / 39.8, 39.1 / 34.3 / 36.2 s); the paper's reward 41.3 / 44.9 / 46.9
    # s, and training seed 2 lost 1003 (61.3 s). None beats the untrained table's rotation,
    # 30.9 / 29.9 / 29.0 s (README, Bring your own net)
    pairs = _beats_the_program(tmp_path, four_arm_protected_left(tmp_path / "net"),
                               hours=20.0, seeds=EVALUATION_SEEDS[:3],
                               config="[qlearning]\ncount_edges = [0, 3, 10]\n"
                               "[reward]\nkind = \"waiting\"\n")
    assert all(q < f for q, f in pairs), pairs


def test_one_seed_gives_one_policy_and_a_foreign_policy_is_refused(tmp_path):
    t = t_junction(tmp_path / "t")
    args = ["train", "--net", str(t.net), "--routes", str(t.routes), "--blocks", "40"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    a = (tmp_path / "a" / "policy.json").read_bytes()
    assert a == (tmp_path / "b" / "policy.json").read_bytes()
    policy = json.loads(a)
    assert policy["schema"] == "avsignal.net-policy" and len(policy["signals"]) == 1
    assert policy["training"]["episode_seeds"] == [1]
    other = corridor(tmp_path / "c")
    setup = setup_of(scenario("50av"), other.net, other.routes)
    with pytest.raises(ConfigError, match="trained on another net than --net="):
        simulate_net(setup, "qlearning", 1001, 150.0, tmp_path / "x",
                     policy=tmp_path / "a" / "policy.json")
    d1 = setup_of(scenario_from_dict({"timing": {"delay_blocks": 1}}, base=scenario("50av")),
                  t.net, t.routes)
    with pytest.raises(ConfigError, match="trained for timing.delay_blocks=2, not 1"):
        simulate_net(d1, "qlearning", 1001, 150.0, tmp_path / "x",
                     policy=tmp_path / "a" / "policy.json")
    with pytest.raises(ConfigError, match="--seed=1: a training episode of --policy=.* ran on "
                       "it; must be held out"):
        simulate_net(setup_of(scenario("50av"), t.net, t.routes), "qlearning", 1, 150.0,
                     tmp_path / "x", policy=tmp_path / "a" / "policy.json")
    cz = setup_of(scenario_from_dict({"geometry": {"control_zone": 200.0}},
                                     base=scenario("50av")), t.net, t.routes)
    with pytest.raises(ConfigError, match="trained for geometry.control_zone=400.0, not 200.0"):
        simulate_net(cz, "qlearning", 1001, 150.0, tmp_path / "x",
                     policy=tmp_path / "a" / "policy.json")
    with pytest.raises(ConfigError, match="must name the policy.json of avsignal train --net"):
        simulate_net(setup, "qlearning", 1001, 150.0, tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_train_net_takes_every_reward_kind_and_lane_weights(tmp_path, capsys):
    t = t_junction(tmp_path / "net")

    def train(kind: str, weights: str) -> int:
        toml = t.net.parent / f"{kind}.toml"
        toml.write_text(f'base = "50av"\n[reward]\nkind = "{kind}"\n[reward.lane_weights]\n'
                        f'{weights}\n[net]\nfile = "{t.net.name}"\n'
                        f'routes = "{t.routes.name}"\n')
        return main(["train", "--config", str(toml), "--blocks", "8",
                     "--out", str(tmp_path / kind)])

    for kind in ("pressure", "queue"):
        assert train(kind, '"S_C_0" = 0.5') == 0
        assert json.loads((tmp_path / kind / "policy.json").read_text())["reward"] == kind
        rewards = pd.read_csv(tmp_path / kind / "training.csv")["reward"]
        assert len(rewards) == 8 and (rewards <= 0).all()
    capsys.readouterr()
    assert train("count", '"C_S_0" = 2.0') == 2  # an outgoing lane, not an incoming one
    err = capsys.readouterr().err
    assert "reward.lane_weights['C_S_0']=2: must name an incoming lane" in err
    assert err.count("\n") == 1 and not (tmp_path / "count").exists()


def test_a_stopped_net_training_resumes_exactly(tmp_path, capsys):
    """Checkpoints at episode ends: 3 episodes at once, or 2 then --resume to 3, give the
    same policy.json and training.csv; a checkpoint of another configuration is refused."""
    t = t_junction(tmp_path / "net")
    toml = t.net.parent / "short.toml"
    toml.write_text(f'base = "50av"\n[training]\nepisode_blocks = 8\n[net]\n'
                    f'file = "{t.net.name}"\nroutes = "{t.routes.name}"\n')
    train = ["train", "--config", str(toml), "--out"]
    assert main([*train, str(tmp_path / "whole"), "--blocks", "24"]) == 0
    assert main([*train, str(tmp_path / "part"), "--blocks", "16"]) == 0
    assert len(list((tmp_path / "part" / "checkpoints").glob("block*.json"))) == 2
    assert main([*train, str(tmp_path / "part"), "--blocks", "16"]) == 2
    assert "pass --resume to continue it" in capsys.readouterr().err
    assert main([*train, str(tmp_path / "part"), "--blocks", "24", "--resume"]) == 0
    for f in ("policy.json", "training.csv"):
        assert (tmp_path / "whole" / f).read_bytes() == (tmp_path / "part" / f).read_bytes(), f
    for args, message in (
            (["--blocks", "24", "--seed", "2"],
             "was made with another net, configuration or seed"),
            (["--blocks", "12"], "training.blocks=12: must be >= the 24 blocks the run has "
                                 "done"),
    ):
        capsys.readouterr()
        assert main([*train, str(tmp_path / "part"), "--resume", *args]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    # a budget that cut the last episode short: going on would not be the run never stopped
    assert main([*train, str(tmp_path / "cut"), "--blocks", "12"]) == 0
    capsys.readouterr()
    assert main([*train, str(tmp_path / "cut"), "--blocks", "24", "--resume"]) == 2
    assert "the run's last episode ran 4 of its 8 blocks" in capsys.readouterr().err


def test_a_policys_table_is_followed_in_its_schema_and_schema_2_still_loads(tmp_path):
    t = t_junction(tmp_path / "t")
    out = tmp_path / "a"
    assert main(["train", "--net", str(t.net), "--routes", str(t.routes), "--blocks", "40",
                 "--out", str(out)]) == 0
    policy = json.loads((out / "policy.json").read_text())
    assert policy["schema_version"] == 3 and policy["qlearning"]["held_cap"] == HELD_CAP
    bins, greens = range(6), range(2)  # the default count_edges, the T-junction's greens
    setup = setup_of(scenario("50av"), t.net, t.routes)

    def decided(q_rows, version):
        path = tmp_path / f"v{version}.json"
        path.write_text(json.dumps({**policy, "schema_version": version,
                                    "signals": [{**policy["signals"][0], "q": q_rows}]}))
        run = tmp_path / f"r{version}"
        simulate_net(setup, "qlearning", 1001, 300.0, run, overwrite=True, policy=path)
        return set(pd.read_csv(run / "blocks.csv")["decided"])

    # schema 3: hold in every state; the initial pending (0, 1) ends on green 1 (ties
    # would advance: 0, 1, 0, ...)
    hold = [[[*b, g, h], -1.0, 0.0] for b in itertools.product(bins, bins) for g in greens
            for h in range(HELD_CAP + 1)]
    assert decided(hold, 3) == {1}
    # schema 2: a green per action, the pending greens in the state; green 1 everywhere
    green1 = [[[*b, *p], -1.0, 0.0] for b in itertools.product(bins, bins)
              for p in itertools.product(greens, greens)]
    assert decided(green1, 2) == {1}
    # a run of 2 blocks and more is no pending green
    with pytest.raises(ConfigError, match=r"q\[2\]=.*: must be \[state, 2 Q-values\] with a "
                       r"state of 2 bins in \[0, 5\] and one in \[0, 1\], one in \[0, 1\]"):
        decided(hold, 2)
    hold[0][0][-1] = HELD_CAP + 1
    with pytest.raises(ConfigError, match=r"q\[0\]=.*: must be \[state, 2 Q-values\] with a "
                       r"state of 2 bins in \[0, 5\] and one in \[0, 1\], one in \[0, 4\]"):
        decided(hold, 3)
