"""experiments/evaluate.py: every controller on held-out seeds, paired by seed (real SUMO)."""

import pandas as pd

from avsignal.config import scenario
from avsignal.runs.cyclic_search import search
from experiments import evaluate


def test_controllers_are_compared_on_all_vehicles_and_paired_by_seed(tmp_path, capsys):
    # a search of length 2 finds alternation: the cyclic controller is fixed time to the
    # bit, so its paired difference to fixed is exactly 0 on every seed
    search(scenario("asym"), [1, 2], 180.0, tmp_path / "search", max_length=2)
    out = tmp_path / "eval"
    rc = evaluate.main(["--scenario", "asym", "--cyclic-best",
                        str(tmp_path / "search" / "best.json"), "--controllers", "cyclic",
                        "fixed", "maxpressure", "--seeds", "1001", "1002", "--duration",
                        "180", "--out", str(out)])
    assert rc == 0
    runs = pd.read_csv(out / "evaluation.csv")
    assert sorted(runs["controller"].unique()) == ["cyclic", "fixed", "maxpressure"]
    assert len(runs) == 6 and runs["waiting [s]"].notna().all()
    pairs = pd.read_csv(out / "paired.csv").set_index("controller")
    assert set(pairs.index) == {"cyclic", "maxpressure"}
    assert pairs.loc["cyclic", "waiting [s] difference"].startswith("0.0")
    assert pairs.loc["cyclic", "waiting [s] lower on"] == "0 of 2"
    fixed = runs[runs["controller"] == "fixed"].set_index("seed")["waiting [s]"]
    mp = runs[runs["controller"] == "maxpressure"].set_index("seed")["waiting [s]"]
    lower = int(((mp - fixed) < 0).sum())
    assert pairs.loc["maxpressure", "waiting [s] lower on"] == f"{lower} of 2"
    assert "paired by seed against fixed" in capsys.readouterr().out


def test_a_baseline_not_evaluated_is_a_one_line_error(tmp_path, capsys):
    rc = evaluate.main(["--scenario", "asym", "--controllers", "fixed", "--baseline",
                        "maxpressure", "--out", str(tmp_path / "e")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0
    assert "--baseline='maxpressure': must be one of the controllers evaluated (fixed)" in err
    assert not (tmp_path / "e").exists()  # nothing written


def test_a_deep_policy_is_evaluated_under_its_own_name_and_its_seeds_are_refused(
        tmp_path, capsys):
    import pytest

    pytest.importorskip("stable_baselines3")
    from avsignal.config import scenario_from_dict
    from avsignal.learning.deep_training import train_deep

    sc = scenario_from_dict({"name": "tiny", "training": {
        "agent": "dqn", "blocks": 4, "episode_blocks": 4, "checkpoint_every": 4},
        "deep": {"batch_size": 4, "dqn_learning_starts": 2}}, base=scenario("asym"))
    train_deep(sc, 5, tmp_path / "dqn", progress=False)
    policy = str(tmp_path / "dqn" / "policy.json")
    out = tmp_path / "eval"
    assert evaluate.main(["--scenario", "asym", "--policy", policy, "--controllers",
                          "policy", "fixed", "--seeds", "1001", "--duration", "60",
                          "--out", str(out)]) == 0
    runs = pd.read_csv(out / "evaluation.csv")
    assert runs["controller"].tolist() == ["dqn", "fixed"]
    capsys.readouterr()
    assert evaluate.main(["--scenario", "asym", "--policy", policy, "--seeds", "5",
                          "--duration", "60", "--out", str(tmp_path / "e2")]) == 2
    err = capsys.readouterr().err
    assert "--seeds=[5]: must not include the seeds the policy was trained on ([5])" in err
