"""experiments/net_avs.py on the T-junction of nets.py, a short horizon, the real SUMO."""

import pandas as pd

from experiments import net_avs
from nets import t_junction


def test_the_paired_table_of_avs_planning_or_not(tmp_path):
    t = t_junction(tmp_path / "net")
    out = tmp_path / "out"
    assert net_avs.main(["--net", str(t.net), "--routes", str(t.routes), "--av-type", "av",
                         "--delays", "2", "--seeds", "1001", "1002", "--duration", "300",
                         "--out", str(out)]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 4 and set(runs["avs_plan"]) == {True, False}
    assert runs.loc[runs["avs_plan"], "av_plans"].min() > 0
    assert runs.loc[~runs["avs_plan"], "av_plans"].isna().all()
    text = (out / "REPORT.md").read_text()
    assert "| 2 | " in text and "2 seeds" in text
