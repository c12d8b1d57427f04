"""experiments/scale.py: a shrunk sweep measured on 1 and 2 Ray workers."""

import pandas as pd

from experiments import scale


def test_scale_measures_a_shrunk_sweep_per_worker_count_and_projects(ray_local, tmp_path):
    sweep = tmp_path / "mini.toml"
    sweep.write_text('controllers = ["qlearning", "fixed"]\neval_only = ["avs.v2i_loss"]\n'
                     '[scenario]\nbase = "50av"\n[grid]\n"avs.v2i_loss" = [0.0, 0.5]\n')
    out = tmp_path / "scale"
    assert scale.main(["--sweep", str(sweep), "--jobs", "1", "2", "--duration", "60",
                       "--blocks", "8", "--eval-seeds", "1001", "--out", str(out)]) == 0
    frame = pd.read_csv(out / "scale.csv")
    assert list(frame["jobs"]) == [1, 2] and frame["speedup"].iloc[0] == 1.0
    # one shared training (eval_only), 2 cells x 2 controllers x 1 seed
    assert list(frame["trainings"]) == [1, 1] and list(frame["runs"]) == [4, 4]
    assert (frame["train_max_s"] > 0).all() and (frame["wall_s"] > frame["run_max_s"]).all()
    md = (out / "SCALE.md").read_text()
    assert "| 1 | " in md and "| 64 | " in md and not (out / "work").exists()
    assert scale.main(["--sweep", str(sweep), "--jobs", "0", "--out", str(out)]) == 2


def test_the_projection_and_its_lower_bound_on_a_made_up_run():
    row = {"jobs": 2, "wall_s": 70.0, "train_sum_s": 100.0, "train_max_s": 30.0,
           "run_sum_s": 40.0, "run_max_s": 5.0, "learned_run_max_s": 4.0}
    # at 2 workers: 50 + 20 = 70 s, all of the measured wall time: no overhead
    assert scale.projection(row, 2) == 70.0
    assert scale.projection(row, 64) == 30.0 + 5.0  # the longest task of each stage
    assert scale.lower_bound(row, 2) == 70.0 and scale.lower_bound(row, 64) == 34.0
    assert scale.projection(dict(row, wall_s=80.0), 64) == 45.0  # + 10 s measured overhead
