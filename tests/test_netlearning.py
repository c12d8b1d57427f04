"""One tabular learner per signal on a user's net, trained and evaluated in the real SUMO
against the net's own program on held-out seeds."""

from __future__ import annotations

import json

import pytest

from avsignal.cli import main
from avsignal.config import ConfigError, scenario, scenario_from_dict
from avsignal.netlearning import EVALUATION_SEEDS, net_state
from avsignal.netrun import setup_of, simulate_net
from nets import corridor, four_arm_protected_left, t_junction


def test_the_information_state_bins_each_lane_and_keeps_the_pending_greens():
    assert net_state((0, 3, 9, 41), (2, 0), (0, 3, 8, 15, 25, 40)) == (0, 1, 2, 5, 2, 0)


def _beats_the_program(tmp_path, built, hours: float, seeds=EVALUATION_SEEDS[:2],
                       duration: float = 1800.0) -> list[tuple[float, float]]:
    """Train ``hours`` with the paper's reward, then (learned, program) total delays."""
    sc = scenario("50av")
    setup = setup_of(sc, built.net, built.routes)
    out = tmp_path / "train"
    blocks = round(hours * 240)
    assert main(["train", "--net", str(built.net), "--routes", str(built.routes), "--blocks",
                 str(blocks), "--out", str(out)]) == 0
    pairs = []
    for s in seeds:
        q = simulate_net(setup, "qlearning", s, duration, tmp_path / f"q{s}",
                         policy=out / "policy.json")
        f = simulate_net(setup, "fixed", s, duration, tmp_path / f"f{s}")
        pairs.append((q["mean_total_delay"], f["mean_total_delay"]))
    return pairs


def test_a_training_on_the_t_junction_beats_its_program_on_held_out_seeds(tmp_path):
    # measured (4 h, 30 min runs, seeds 1001-1003; the state per green phase): 65.7 /
    # 70.6 / 58.2 s against 125.7 / 125.8 / 117.7 s for the net's 42 s greens (the state
    # per lane, policy schema 1: 63.3 / 36.9 / 61.9 s; 2 h was too short for it)
    pairs = _beats_the_program(tmp_path, t_junction(tmp_path / "net"), hours=4.0)
    assert all(q < f for q, f in pairs), pairs


@pytest.mark.slow
def test_a_training_on_the_corridor_beats_its_programs(tmp_path):
    # passes with the state per green phase (4 h, seeds 1001-1003; per lane, schema 1, it
    # did not: 592 / 599 / 588 s against the programs' 608 / 707 / 528 s)
    pairs = _beats_the_program(tmp_path, corridor(tmp_path / "net"), hours=4.0,
                               seeds=EVALUATION_SEEDS[:3])
    assert all(q < f for q, f in pairs), pairs


# Not yet: measured (4 h, seeds 1001-1003, 30 min; the state per green phase): four-arm
# 557 / 319 / 228 s against the program's 72 / 70 / 48 s (per lane, schema 1: 580 / 591 /
# 576 s). With reward.kind = count it beats the program on 2 of 3 seeds after 40 h (52 /
# 62 / 143 s) and after 80 h (56 / 66 / 80 s); the shared DQN does worse (README, Bring
# your own net). Strict: a change that makes it pass must drop the mark.
@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the tabular agent does not beat this program in "
                   "4 h (numbers above)")
def test_a_training_on_the_four_arm_net_beats_its_program(tmp_path):
    pairs = _beats_the_program(tmp_path, four_arm_protected_left(tmp_path / "net"),
                               hours=4.0, seeds=EVALUATION_SEEDS[:3])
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
