"""stable-baselines3 agents on the real SUMO: the run directory, exact resume, identical
twice, weights-only loading, simulate with --controller dqn | ppo, and SB3's own vector
env recipe (a few PPO iterations on two subprocess envs)."""

import io
import json
import shutil
import zipfile
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402

from avsignal.cli import main  # noqa: E402
from avsignal.config import ConfigError, scenario, scenario_from_dict  # noqa: E402
from avsignal.learning.deep import read_weights, weights_digest  # noqa: E402
from avsignal.learning.deep_controller import load_deep_policy  # noqa: E402
from avsignal.learning.deep_training import train_deep  # noqa: E402
from avsignal.learning.training import COLUMNS  # noqa: E402

TINY = {"training": {"blocks": 12, "episode_blocks": 4, "checkpoint_every": 4},
        "deep": {"dqn_learning_starts": 2, "batch_size": 4, "ppo_n_steps": 4,
                 "net_arch": [16]},
        "reward": {"kind": "count"}}


def tiny(agent: str):
    data = json.loads(json.dumps(TINY))
    data["training"]["agent"] = agent
    return replace(scenario_from_dict(data, base=scenario("50av")), name=f"tiny-{agent}")


@pytest.fixture(scope="module", params=["dqn", "ppo"])
def trained(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param) / "run"
    train_deep(tiny(request.param), 3, out, progress=False)
    return request.param, out


def _weights(path):
    (state,) = read_weights(path, "test")
    return state


def _same_weights(a, b):
    wa, wb = _weights(a), _weights(b)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def test_the_run_directory_is_the_tabular_agents(trained):
    agent, out = trained
    names = {p.name for p in out.iterdir()}
    assert {"policy.json", "model.zip", "training.csv", "summary.json", "fig2_waiting.png",
            "fig2_reward.png", "fig3_queues.png", "checkpoints"} <= names
    assert sorted(p.name for p in (out / "checkpoints").glob("*.json")) == [
        "block0000004.json", "block0000008.json", "block0000012.json"]
    log = pd.read_csv(out / "training.csv")
    assert list(log.columns) == COLUMNS and log["block"].tolist() == list(range(12))
    assert log["episode"].tolist() == [0] * 4 + [1] * 4 + [2] * 4
    # the count reward: minus the CZ vehicles at the block's end
    assert (log["reward"] <= 0).all()
    policy = json.loads((out / "policy.json").read_text())
    assert policy["schema"] == "avsignal.deep-policy" and policy["agent"] == agent
    assert policy["weights_sha256"] == weights_digest(_weights(out / "model.zip"))
    assert policy["training"]["episodes"] == 3
    assert sorted(p.name for p in (out / "checkpoints").glob("*.npz")) == [
        "block0000008.npz", "block0000012.npz"]  # the older one pruned
    if agent == "dqn":  # exploration falls from 1 as the blocks go
        assert log["epsilon"].iloc[0] == 1.0 and log["epsilon"].iloc[-1] < 1.0


def test_the_same_seed_trains_the_same_network(trained, tmp_path):
    agent, out = trained
    again = tmp_path / "again"
    train_deep(tiny(agent), 3, again, progress=False)
    for name in ("training.csv", "policy.json"):
        assert (again / name).read_bytes() == (out / name).read_bytes()
    assert _same_weights(again / "model.zip", out / "model.zip")


def test_resume_from_a_checkpoint_is_exact(trained, tmp_path):
    agent, out = trained
    cut = tmp_path / "cut"
    shutil.copytree(out, cut)
    for p in (cut / "checkpoints").glob("block0000012.*"):
        p.unlink()
    (cut / "model.zip").unlink()
    (cut / "policy.json").unlink()
    train_deep(tiny(agent), 3, cut, resume=True, progress=False)
    for name in ("training.csv", "policy.json"):
        assert (cut / name).read_bytes() == (out / name).read_bytes()
    assert _same_weights(cut / "model.zip", out / "model.zip")


def test_resume_refuses_another_seed_or_configuration(trained):
    agent, out = trained
    with pytest.raises(ConfigError, match=r"another configuration or seed \(seed 3, not 4\)"):
        train_deep(tiny(agent), 4, out, resume=True, progress=False)
    other = replace(tiny(agent), deep=replace(tiny(agent).deep, gamma=0.5))
    with pytest.raises(ConfigError, match=r"configuration or seed \(deep.gamma differs\)"):
        train_deep(other, 3, out, resume=True, progress=False)
    with pytest.raises(ConfigError, match="holds a training run; pass --resume"):
        train_deep(tiny(agent), 3, out, progress=False)
    # another budget and another field: the field is named, not the budget
    both = replace(other, training=replace(other.training, blocks=16))
    with pytest.raises(ConfigError, match=r"configuration or seed \(deep.gamma differs\)"):
        train_deep(both, 3, out, resume=True, progress=False)
    longer = replace(tiny(agent), training=replace(tiny(agent).training, blocks=16))
    if agent == "dqn":  # its exploration spans the budget (12 blocks < the default's)
        with pytest.raises(ConfigError, match=r"training.blocks=16: must be the run's 12 on "
                           r"--resume unless both are >= deep.dqn_exploration_blocks"):
            train_deep(longer, 3, out, resume=True, progress=False)


def test_simulate_runs_the_network_and_refuses_the_other_kind(trained, tmp_path, capsys):
    agent, out = trained
    policy = str(out / "policy.json")
    assert main(["simulate", "--scenario", "50av", "--controller", agent, "--policy",
                 policy, "--duration", "120", "--seed", "1001",
                 "--out", str(tmp_path / "sim")]) == 0
    summary = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert summary["controller"] == agent
    other = "ppo" if agent == "dqn" else "dqn"
    assert main(["simulate", "--controller", other, "--policy", policy, "--duration", "60",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"avsignal: error: --policy={policy!r}: holds a {agent} agent, not "
                   f"{other} (use --controller {agent})")
    assert not (tmp_path / "x").exists()


def test_a_model_of_another_shape_or_file_is_refused(trained, tmp_path):
    agent, out = trained
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    policy = json.loads((out / "policy.json").read_text())
    policy["weights_sha256"] = "0" * 64  # weights other than those it was saved with
    (bad / "policy.json").write_text(json.dumps(policy))
    with pytest.raises(ConfigError, match="must hold the weights its policy.json was saved "
                       "with"):
        load_deep_policy(bad / "policy.json")
    (bad / "model.zip").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="must be a stable-baselines3 model zip"):
        load_deep_policy(bad / "policy.json")


class _Boom:
    def __reduce__(self):
        return (print, ("pickle ran",))


def test_a_zip_carrying_a_pickled_object_is_refused_unrun(tmp_path, capsys):
    buf = io.BytesIO()
    torch.save({"weight": _Boom()}, buf)
    path = tmp_path / "evil.zip"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("policy.pth", buf.getvalue())
    with pytest.raises(ConfigError, match="must be a stable-baselines3 model zip"):
        read_weights(path, "--policy")
    assert "pickle ran" not in capsys.readouterr().out


def test_the_cli_trains_into_the_agents_default_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "tiny.toml"
    cfg.write_text('base = "50av"\n[training]\nblocks = 4\nepisode_blocks = 4\n'
                   'checkpoint_every = 4\n[deep]\nppo_n_steps = 4\nbatch_size = 4\n')
    assert main(["train", "--config", str(cfg), "--agent", "ppo", "--no-progress"]) == 0
    assert (tmp_path / "runs" / "tiny" / "ppo-seed1" / "policy.json").exists()
    with pytest.raises(SystemExit) as exc:  # argparse's own one-line refusal
        main(["train", "--config", str(cfg), "--agent", "ppx"])
    assert exc.value.code == 2


@pytest.mark.parametrize("data,message", [
    ({"training": {"agent": "ppo", "checkpoint_every": 480, "blocks": 500},
      "deep": {"ppo_n_steps": 100}},
     "training.checkpoint_every=480: must be a multiple of deep.ppo_n_steps (100 blocks)"),
    ({"training": {"agent": "dqn", "episode_blocks": 0}},
     "training.episode_blocks=0: must be at least 1 with training.agent = dqn"),
    ({"training": {"agent": "dqn", "checkpoint_every": 100}},
     "training.checkpoint_every=100: must be a multiple of training.episode_blocks (240)"),
    ({"deep": {"net_arch": [0]}}, "deep.net_arch=[0]: must be a list of 1 to 4 integers"),
    ({"deep": {"observation": "pixels"}}, "deep.observation='pixels': must be one of paper"),
])
def test_bad_deep_configuration_is_one_line(data, message):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(data)
    assert str(exc.value).startswith(message) and "\n" not in str(exc.value)


def test_sb3s_subprocess_vector_env_recipe_trains_ppo(tmp_path):
    """The README's line: two envs in SubprocVecEnv workers, a few PPO iterations."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    envs = make_vec_env("avsignal:avsignal/Intersection-v0", n_envs=2, seed=7,
                        vec_env_cls=SubprocVecEnv,
                        # render_mode=None: make_vec_env asks for "rgb_array" by default
                        env_kwargs=dict(scenario="50av", episode_blocks=8, render_mode=None,
                                        observation="extended", reward_fn="count"))
    try:
        model = PPO("MlpPolicy", envs, n_steps=8, batch_size=8, n_epochs=2, seed=7,
                    device="cpu", policy_kwargs={"net_arch": [16]})
        model.learn(32)  # two iterations of 2 x 8 blocks
        assert model.num_timesteps == 32
        obs = envs.reset()
        assert obs.shape == (2, 15) and np.isfinite(obs).all()
    finally:
        envs.close()


def test_ppos_budget_is_whole_rollouts():
    with pytest.raises(ConfigError, match=r"^training.blocks=1000: must be a multiple of "
                       r"deep.ppo_n_steps \(240 blocks\)"):
        scenario_from_dict({"training": {"agent": "ppo", "blocks": 1000}})


def test_a_budget_that_cuts_an_episode_lists_its_seed(tmp_path):
    """6 blocks of 4-block episodes: the second episode, begun, is a training seed too."""
    sc = replace(tiny("dqn"), training=replace(tiny("dqn").training, blocks=6))
    train_deep(sc, 3, tmp_path / "cut", progress=False)
    training = json.loads((tmp_path / "cut" / "policy.json").read_text())["training"]
    assert training["episodes"] == 2 and len(training["episode_seeds"]) == 2
