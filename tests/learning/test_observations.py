"""The observation vectors (pure): layouts, caps at N_max, the deep agents' scaling."""

import numpy as np
import pytest

from avsignal.config import ObservationKind, Pair
from avsignal.learning.observations import SWITCH_SCALE, encode, scale, scaled_space, space
from avsignal.signals.protocol import Observation

OBS = Observation(block=3, time=45.0, queues=(5, 120, 0, 7), halting=(2, 100, 0, 1),
                  pending=(Pair.P24, Pair.P13), previous=Pair.P13, time_since_switch=600.0,
                  backlog=(0, 130, 3, 0))


def test_each_kind_lays_out_the_paper_state_first_and_caps_counts():
    assert encode(ObservationKind.PAPER, 100, OBS).tolist() == [5, 100, 0, 7, 1, 0]
    assert encode(ObservationKind.PAPER_BOX, 100, OBS).dtype == np.float32
    ext = encode(ObservationKind.EXTENDED, 100, OBS)
    assert ext.tolist() == [5, 100, 0, 7, 2, 100, 0, 1, 0, 100, 3, 0, 600.0, 1, 0]
    for kind in ObservationKind:
        assert space(kind, 100, 2, 3600.0).contains(encode(kind, 100, OBS))


def test_scaling_divides_by_the_range_and_saturates_the_switch_clock():
    ext = scale(ObservationKind.EXTENDED, 100, 2, encode(ObservationKind.EXTENDED, 100, OBS))
    assert ext.tolist() == pytest.approx([0.05, 1, 0, 0.07, 0.02, 1, 0, 0.01, 0, 1, 0.03, 0,
                                         1, 1, 0])
    assert SWITCH_SCALE < OBS.time_since_switch
    assert scaled_space(ObservationKind.EXTENDED, 2).contains(ext)
    box = scale(ObservationKind.PAPER_BOX, 50, 2, encode(ObservationKind.PAPER_BOX, 50, OBS))
    assert box.tolist() == pytest.approx([0.1, 1, 0, 0.14, 1, 0])
    assert scaled_space(ObservationKind.PAPER_BOX, 2).shape == (6,)
