"""Summary statistics, without SUMO."""

import math

import numpy as np
import pandas as pd
import pytest

from avsignal.measures.metrics import continuous_mode, describe


def test_mode_of_a_continuous_sample_is_the_peak_of_its_density():
    rng = np.random.default_rng(5)
    x = 10 ** rng.normal(1.0, 0.2, 20000)  # log-normal: the log10 density peaks at 1
    assert continuous_mode(x) == pytest.approx(10.0, rel=0.1)
    # MATLAB's mode of an all-distinct sample would be its minimum: ours is not
    assert continuous_mode(x) > 2 * x.min()


def test_mode_handles_zeros_and_degenerate_samples():
    assert continuous_mode(np.array([0.0, 0.0, 0.0, 5.0])) == 0.0
    assert continuous_mode(np.array([3.0, 3.0])) == pytest.approx(3.0)
    assert math.isnan(continuous_mode(np.array([])))


def test_describe_reports_sample_statistics():
    d = describe(pd.Series([1.0, 2.0, 3.0, np.nan]))
    assert d["count"] == 3 and d["mean"] == 2.0 and d["median"] == 2.0
    assert d["std"] == pytest.approx(1.0) and (d["min"], d["max"]) == (1.0, 3.0)
    assert describe(pd.Series([], dtype=float))["mean"] is None
