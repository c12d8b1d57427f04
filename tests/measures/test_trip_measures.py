"""The measures of every net, on hand-written tripinfo records (no SUMO)."""

from __future__ import annotations

import math

import pytest

from avsignal.measures import trip_measures

END = 900.0  # [s] the runs' end
def _trip(vid: str, depart: str, delay: str, arrival: str, waiting: str, loss: str,
          vtype: str = "hdv", emissions: tuple[str, str] | None = None) -> str:
    """A tripinfo element as SUMO 1.28 writes it: one line, its attributes in SUMO's order
    (``emissions``: fuel_abs and CO2_abs [mg] of the emissions device)."""
    line = (f'<tripinfo id="{vid}" depart="{depart}" departLane="" departPos="5.10" '
            f'departSpeed="9.00" departDelay="{delay}" arrival="{arrival}" arrivalLane="" '
            f'arrivalPos="-1.00" arrivalSpeed="-1.00" duration="0.00" routeLength="80.00" '
            f'waitingTime="{waiting}" waitingCount="0" stopTime="0.00" timeLoss="{loss}" '
            f'rerouteNo="0" devices="tripinfo_{vid}" vType="{vtype}" speedFactor="1.00" '
            f'vaporized="{"end" if arrival == "-1.00" else ""}"')
    if emissions is None:
        return line + "/>"
    fuel, co2 = emissions
    return (line + f'>\n<emissions CO_abs="0.00" CO2_abs="{co2}" HC_abs="0.00" PMx_abs="0.00"'
            f' NOx_abs="0.00" fuel_abs="{fuel}" electricity_abs="0.00"/>\n</tripinfo>')


# with write-unfinished and write-undeparted: an arrived trip, one still running at the
# end, one never inserted (depart -1, departDelay end - scheduled), one due at the end
# itself (departDelay 0: not scheduled before it), and one without an emissions device
RECORDS = "\n".join([
    "<tripinfos>",
    _trip("a", "10.00", "4.00", "95.00", "12.00", "30.50", emissions=("75882.46", "234070.25")),
    _trip("r", "700.00", "50.00", "-1.00", "150.00", "170.00", "av", ("500.00", "1000.00")),
    _trip("n", "-1", "480.00", "-1.00", "0.00", "0.00", emissions=("0.00", "0.00")),
    _trip("late", "-1", "0.00", "-1.00", "0.00", "0.00", emissions=("0.00", "0.00")),
    _trip("x", "20.00", "0.00", "80.00", "0.00", "2.00"),
    "</tripinfos>", ""])


@pytest.fixture
def trips(tmp_path):
    path = tmp_path / "tripinfo.xml"
    path.write_text(RECORDS)
    return trip_measures.read_tripinfo(path, END)


def test_a_tripinfo_is_read_with_the_never_inserted_and_their_scheduled_departure(trips):
    assert list(trips) == ["a", "r", "n", "x"]  # "late" is due at the end, not before it
    a, r, n, x = (trips[k] for k in ("a", "r", "n", "x"))
    assert (a.scheduled, a.depart, a.arrival, a.waiting, a.time_loss) == (6.0, 10.0, 95.0,
                                                                           12.0, 30.5)
    assert a.fuel == pytest.approx(75.88246) and a.co2 == pytest.approx(234.07025)
    assert r.scheduled == 650.0 and math.isnan(r.arrival) and r.vtype == "av"
    assert n.scheduled == END - 480.0 and math.isnan(n.depart) and math.isnan(n.time_loss)
    assert n.waiting == 0.0 and math.isnan(n.fuel)
    assert math.isnan(x.fuel) and math.isnan(x.co2)  # no device: unknown, not 0


def test_every_scheduled_vehicle_counts_with_its_wait_and_its_delay_from_the_schedule(trips):
    f = trip_measures.per_vehicle(trips, END).set_index("vehicle")
    assert list(f.columns) == trip_measures.COLUMNS[1:]
    assert f.loc["a", "waiting_from_schedule"] == 4.0 + 12.0
    assert f.loc["a", "delay_from_schedule"] == 4.0 + 30.5
    # still running: what it has waited and lost so far
    assert f.loc["r", "waiting_from_schedule"] == 200.0
    assert f.loc["r", "delay_from_schedule"] == 220.0
    # never inserted: its wait for insertion, to the end
    assert f.loc["n", "waiting_from_schedule"] == f.loc["n", "delay_from_schedule"] == 480.0
    s = trip_measures.summary(f)
    assert s["waiting_all_s"] == pytest.approx((16.0 + 200.0 + 480.0 + 0.0) / 4)
    assert s["total_delay_s"] == pytest.approx((34.5 + 220.0 + 480.0 + 2.0) / 4)
    # timeLoss over the vehicles that departed only
    assert s["time_loss_s"] == pytest.approx((30.5 + 170.0 + 2.0) / 3)
    assert set(s) == set(trip_measures.KEYS) == set(trip_measures.DEFINITIONS)


def test_a_schedule_gives_the_order_and_counts_a_vehicle_sumo_wrote_nothing_of(trips):
    schedule = {"x": 20.0, "a": 6.0, "gone": 100.0, "r": 650.0, "n": 420.0, "after": END}
    f = trip_measures.per_vehicle(trips, END, schedule)
    assert list(f["vehicle"]) == ["x", "a", "gone", "r", "n"]  # "after": not before the end
    gone = f.set_index("vehicle").loc["gone"]
    assert math.isnan(gone["depart"]) and gone["depart_delay"] == END - 100.0
    assert gone["waiting_from_schedule"] == gone["delay_from_schedule"] == END - 100.0
    # the trips the schedule does not name follow it (a flow's vehicles)
    extra = trip_measures.per_vehicle(trips, END, {"a": 6.0})
    assert list(extra["vehicle"]) == ["a", "r", "n", "x"]


def test_a_run_without_tripinfo_has_no_measures():
    assert trip_measures.summary(None) == dict.fromkeys(trip_measures.KEYS)


def test_summaries_written_before_these_names_read_with_them():
    net = {"signals": ["C"], "mean_waiting_time": 1.0, "mean_total_delay": 2.0,
           "mean_time_loss": 3.0}
    got = trip_measures.current(net)
    assert (got["waiting_all_s"], got["total_delay_s"], got["time_loss_s"]) == (1.0, 2.0, 3.0)
    builtin = {"scenario": "50av", "mean_waiting_time": {"all": 5.0},
               "mean_waiting_time_exited": {"all": 4.0}, "mean_total_delay": 6.0}
    got = trip_measures.current(builtin)
    assert got["eq2_waiting_s"] == {"all": 5.0} and got["eq2_delay_s"] == 6.0
    assert got["eq2_waiting_exited_s"] == {"all": 4.0} and "waiting_all_s" not in got
    # today's names are kept as they are
    assert trip_measures.current({"waiting_all_s": 7.0, "mean_waiting_time": {"all": 5.0}})[
        "waiting_all_s"] == 7.0
    row = trip_measures.table_row(builtin, trip_measures.TABLE_COLUMNS)
    assert list(row) == list(trip_measures.KEYS) and all(math.isnan(v) for v in row.values())
    assert trip_measures.table_row(net, trip_measures.TABLE_COLUMNS)["total_delay_s"] == 2.0
