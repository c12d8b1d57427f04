"""The queue-discharge prediction (pure, no SUMO)."""

import math

import numpy as np
import pytest

from avsignal.avs import predict

D = predict.Discharge(lag=1.7, spacing=7.0, accel=2.6, decel=4.5, v_max=13.89)
LINE = 400.0


def test_free_driving_keeps_speed_or_starts_from_a_queue():
    t = predict.grid(0.0, 10.0, 0.5)
    assert np.allclose(predict.free(t, 100.0, 10.0, D), 100.0 + 10.0 * (t - t[0]))
    x = predict.free(t, 100.0, 0.0, D)
    assert x[2] == pytest.approx(100.0 + 0.5 * 2.6 * 1.0**2)  # accelerating at `accel`
    assert np.all(np.diff(x) <= 13.89 * 0.5 + 1e-9)  # never above v_max


def test_follower_stays_newell_behind_a_standing_leader():
    t = predict.grid(0.0, 30.0, 0.5)
    leader = np.full(len(t), 300.0)
    x = predict.follower(t, 250.0, 10.0, leader, 0.0, None, LINE, D)
    assert x[-1] == pytest.approx(300.0 - D.spacing)
    assert np.all(np.diff(x) >= 0.0)  # never backwards


def test_light_holds_a_vehicle_that_can_stop_and_releases_it_at_green():
    t = predict.grid(0.0, 40.0, 0.1)
    light = predict.Light(((0.0, 20.0),), horizon=math.inf)
    x = predict.follower(t, 390.0, 0.0, None, 0.0, light, LINE, D)
    assert x[t < 20.0].max() == pytest.approx(LINE - D.stop_gap)
    assert predict.crossing_time(t, x, LINE) == pytest.approx(
        20.0 + math.sqrt(2 * D.stop_gap / D.accel), abs=0.1)


def test_a_vehicle_too_close_to_stop_at_amber_goes_through():
    t = predict.grid(0.0, 10.0, 0.1)
    light = predict.Light(((1.0, 30.0),), horizon=math.inf)
    close = predict.follower(t, 390.0, 13.0, None, 0.0, light, LINE, D)  # 10 m at 13 m/s
    assert predict.crossing_time(t, close, LINE) < 1.0
    far = predict.follower(t, 300.0, 13.0, None, 0.0, light, LINE, D)
    assert far.max() <= LINE - D.stop_gap + 1e-9


def test_the_queue_discharges_one_lag_and_spacing_apart():
    t = predict.grid(0.0, 60.0, 0.1)
    light = predict.Light(((0.0, 10.0),), horizon=math.inf)
    xs = [LINE - 1.0 - 7.0 * i for i in range(4)]
    traj = predict.approach(t, xs, [0.0] * 4, [None] * 4, light, LINE, D)
    cross = [predict.crossing_time(t, row, LINE) for row in traj]
    assert np.all(np.diff(cross) > D.lag)  # each one lag later, plus the spacing's travel
    assert np.all(np.diff(cross) < D.lag + 3.0)


def test_lights_from_a_program_merge_closed_phases():
    lights = predict.lights(0.0, [(30, "yyrr"), (120, "rrGG"), (150, "GGrr")], 0.1,
                            (1, 2, 3, 4))
    assert lights[1].red == ((0.0, 15.0),)  # amber then red: one closed interval
    assert lights[3].red == ((0.0, 3.0), (15.0, 30.0))
    assert lights[1].horizon == pytest.approx(30.0)


def test_discharge_rejects_bad_parameters():
    with pytest.raises(ValueError, match="lag"):
        predict.Discharge(lag=0.0, spacing=7.0, accel=2.6, decel=4.5, v_max=13.89)
