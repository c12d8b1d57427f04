"""Training runs against the real SUMO: identical twice, exact resume, clear refusals."""

import json
import shutil
import subprocess
import sys
from dataclasses import replace

import pandas as pd
import pytest

from avsignal.config import ConfigError, Training, scenario
from avsignal.learning.env import episode_seed
from avsignal.learning.training import COLUMNS, train


def small(episode_blocks=0):
    return replace(scenario("50av"), name="small",
                   training=Training(blocks=40, episode_blocks=episode_blocks,
                                     checkpoint_every=20))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("train") / "a"
    train(small(), 1, out, progress=False)
    return out


def test_training_writes_its_run_directory(trained):
    names = {p.name for p in trained.iterdir()}
    assert {"policy.json", "training.csv", "summary.json", "fig2_waiting.png",
            "fig2_reward.png", "fig3_queues.png", "checkpoints"} <= names
    assert sorted(p.name for p in (trained / "checkpoints").iterdir()) == [
        "block0000020.json", "block0000040.json"]
    log = pd.read_csv(trained / "training.csv")
    assert list(log.columns) == COLUMNS and log["block"].tolist() == list(range(40))
    assert log["cumulative_reward"].iloc[-1] == pytest.approx(log["reward"].sum())
    assert (log["epsilon"].diff().dropna() < 0).all() and log["epsilon"].iloc[0] == 1.0
    policy = json.loads((trained / "policy.json").read_text())
    assert policy["schema_version"] == 1 and policy["delay_blocks"] == 2
    assert policy["training"]["episode_seeds"] == [1] and len(policy["q"]) > 0
    assert policy["versions"]["sumo"].endswith("1.28.0")


def test_two_trainings_with_one_seed_are_identical(trained, tmp_path):
    train(small(), 1, tmp_path / "b", progress=False)
    for name in ("policy.json", "training.csv"):
        assert (tmp_path / "b" / name).read_bytes() == (trained / name).read_bytes()


def test_resume_continues_exactly_from_the_last_checkpoint(trained, tmp_path):
    out = tmp_path / "c"
    train(small(), 1, out, progress=False)
    # an interruption after block 20: the last checkpoint and outputs are gone
    (out / "checkpoints" / "block0000040.json").unlink()
    (out / "policy.json").unlink()
    log = (out / "training.csv").read_text().splitlines(keepends=True)
    (out / "training.csv").write_text("".join(log[:30]))  # rows past the checkpoint too
    # a write the kill interrupted leaves its temp file; resume removes it
    (out / ".training.csv.x1y2.tmp").write_text("half")
    (out / "checkpoints" / ".block0000040.json.a1b2.tmp").write_text("{")
    train(small(), 1, out, resume=True, progress=False)
    assert not list(out.glob(".*.tmp")) and not list((out / "checkpoints").glob(".*.tmp"))
    for name in ("policy.json", "training.csv"):
        assert (out / name).read_bytes() == (trained / name).read_bytes()


def test_episodes_restart_from_an_empty_intersection(tmp_path):
    train(small(episode_blocks=15), 2, tmp_path / "e", progress=False)
    policy = json.loads((tmp_path / "e" / "policy.json").read_text())
    assert policy["training"]["episodes"] == 3
    assert policy["training"]["episode_seeds"] == [episode_seed(2, e) for e in range(3)]
    log = pd.read_csv(tmp_path / "e" / "training.csv")
    starts = log[log["episode"].diff().fillna(1) != 0]
    assert (starts[[f"queue_{j}" for j in (1, 2, 3, 4)]].sum(axis=1) == 0).all()


def test_refuses_to_clobber_or_to_resume_something_else(trained, tmp_path):
    with pytest.raises(ConfigError, match="holds a training run"):
        train(small(), 1, trained, progress=False)
    with pytest.raises(ConfigError, match="another configuration or seed"):
        train(small(), 2, trained, resume=True, progress=False)
    with pytest.raises(ConfigError, match="no checkpoints"):
        train(small(), 1, tmp_path / "none", resume=True, progress=False)


def test_simulate_evaluates_a_policy_and_rejects_bad_ones(trained, tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "avsignal.cli", "simulate", *args],
                              capture_output=True, text=True)

    ok = cli("--controller", "qlearning", "--policy", str(trained / "policy.json"),
             "--duration", "60", "--seed", "1001", "--out", str(tmp_path / "eval"))
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "eval" / "summary.json").read_text())["controller"] == \
        "qlearning"
    missing = cli("--controller", "qlearning", "--duration", "60", "--out", str(tmp_path / "x"))
    assert missing.returncode == 2 and "--policy" in missing.stderr
    cut = tmp_path / "cut.json"
    cut.write_text((trained / "policy.json").read_text()[:100])
    bad = cli("--controller", "qlearning", "--policy", str(cut), "--duration", "60",
              "--out", str(tmp_path / "y"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert "complete JSON policy" in bad.stderr
    toml = tmp_path / "d3.toml"
    toml.write_text("[timing]\ndelay_blocks = 3\n")
    other = cli("--config", str(toml), "--controller", "qlearning", "--policy",
                str(trained / "policy.json"), "--duration", "60", "--out", str(tmp_path / "z"))
    assert other.returncode == 2 and "delay_blocks=2, not 3" in other.stderr


@pytest.mark.parametrize("key,value,message", [
    ("episode_actions", "float", "must be a consistent checkpoint"),
    ("episode_actions", "short", "must be a consistent checkpoint"),
    ("block", 20.0, "was made with another configuration or seed"),
    ("block", 10**30, "was made with another configuration or seed"),
    ("seed", True, "was made with another configuration or seed"),
    ("cumulative_reward", "1.5", "must be a consistent checkpoint"),
    ("agent.steps", 21, "must be a consistent checkpoint"),
    ("agent.rng", {"bit_generator": "PCG64", "state": {"state": -1, "inc": 1}},
     "agent.rng must be the state of numpy's PCG64 generator"),
    ("agent.rng", [1, 2], "agent.rng must be the state of numpy's PCG64 generator"),
    ("agent.q", [[[0, 0, 0, 0, 0, 1.0], 1.0, 2.0]], r"q\[0\]=.*\(integers\)"),
    ("agent.q", [[[0, 0, 0, 0, 0, 1], "1.0", 2.0]], r"Q-values must be finite numbers"),
    ("scenario.demand.rate", 1e9, r"scenario.demand.rate=1000000000.0: must be a finite"),
    ("schema_version", 1.0, r"must be an avsignal checkpoint, version 1"),
])
def test_resume_checks_the_checkpoint_before_using_it(trained, tmp_path, key, value, message):
    out = tmp_path / "r"
    shutil.copytree(trained, out)
    (out / "checkpoints" / "block0000040.json").unlink()
    path = out / "checkpoints" / "block0000020.json"
    data = json.loads(path.read_text())
    if value == "float":
        value = [float(a) for a in data["episode_actions"]]
    elif value == "short":
        value = data["episode_actions"][:-1]
    *parents, last = key.split(".")
    node = data
    for k in parents:
        node = node[k]
    node[last] = value
    path.write_text(json.dumps(data))
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(ConfigError, match=message) as exc:
        train(small(), 1, out, resume=True, progress=False)
    assert "\n" not in str(exc.value) and len(str(exc.value)) < 400
    assert str(exc.value).startswith("--resume=")
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_resume_refuses_a_checkpoint_of_hostile_size_or_numbers(trained, tmp_path):
    out = tmp_path / "r"
    shutil.copytree(trained, out)
    last = out / "checkpoints" / "block0000040.json"
    text = last.read_text()
    last.write_text(text.replace('"cumulative_reward": ', '"cumulative_reward": ' + "9" * 5000
                                 + ", \"x\": ", 1))
    with pytest.raises(ConfigError, match=r"must be a complete checkpoint \(it holds an integer "
                                          r"of 5000 digits"):
        train(small(), 1, out, resume=True, progress=False)
    with open(last, "wb") as f:
        f.truncate((64 << 20) + 1)
    with pytest.raises(ConfigError, match=r"must be a complete checkpoint of at most 67108864"):
        train(small(), 1, out, resume=True, progress=False)
