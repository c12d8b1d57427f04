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
