"""The trip measures of every net, one definition each, from SUMO's tripinfo and the schedule.

Pure (no SUMO running): fed SUMO's tripinfo file and the schedule of departures (the
demand's arrivals on the built-in net; on a user's net, where flows draw their vehicles as
the run goes, SUMO's own records of them). A vehicle is *scheduled* when its departure is
due before the run's end T. SUMO writes a tripinfo for each vehicle that arrived, with
``--tripinfo-output.write-unfinished`` for each still running at T (its times so far) and
with ``--tripinfo-output.write-undeparted`` for each due but never inserted (SUMO 1.28:
``depart="-1"``, ``departDelay`` = T - its scheduled departure, ``waitingTime`` and
``timeLoss`` 0). Per scheduled vehicle [s]:

- ``depart_delay``: SUMO's departDelay, the wait for insertion (T - scheduled departure
  for one never inserted; a vehicle of the schedule with no tripinfo counts so too);
- ``sumo_waiting``: SUMO's waitingTime, the time at <= 0.1 m/s, so far (0: never inserted);
- ``time_loss``: SUMO's timeLoss, the time lost against driving at the desired speed, so
  far (NaN: never inserted);
- ``waiting_from_schedule`` = depart_delay + sumo_waiting;
- ``delay_from_schedule`` = depart_delay + time_loss (time_loss 0 for one never inserted).

The run's summary: ``waiting_all_s`` and ``total_delay_s``, the means of the last two over
every scheduled vehicle (those never inserted included: a controller that starves an
entry cannot hide its queue); ``time_loss_s``, the mean time_loss over the vehicles that
departed (the RL benchmarks' delay). The paper's Eq. 2 waiting is the built-in net's
(:mod:`avsignal.measures.metrics`: ``eq2_*``).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported where used: the sweeps' table reads summaries without them
    import pandas as pd

# tripinfo's attributes read, in the order SUMO writes them (sumolib's parse_fast reads
# them in order)
TRIP_FIELDS = ["id", "depart", "departDelay", "arrival", "routeLength", "waitingTime",
               "timeLoss", "vType"]
COLUMNS = ["vehicle", "scheduled_depart", "depart", "depart_delay", "arrival",
           "sumo_waiting", "time_loss", "waiting_from_schedule", "delay_from_schedule"]
KEYS = ("waiting_all_s", "total_delay_s", "time_loss_s")
DEFINITIONS = {
    "waiting_all_s": "mean over every vehicle scheduled before the run's end (those never "
                     "inserted included) of SUMO's departDelay + waitingTime (time at <= 0.1 "
                     "m/s), so far for those unfinished; never inserted: end - scheduled "
                     "departure [s]",
    "total_delay_s": "the same mean of departDelay + SUMO's timeLoss (delay from the "
                     "scheduled departure) [s]",
    "time_loss_s": "mean SUMO timeLoss over the vehicles that departed, so far for those "
                   "still running [s]",
}


@dataclass(frozen=True)
class Trip:
    """One vehicle's tripinfo record (times [s], fuel and CO2 [g] over the trip so far;
    NaN: not inserted, not arrived, no emissions device)."""

    vehicle: str
    vtype: str
    scheduled: float  # its scheduled departure, from which SUMO counts departDelay
    depart: float
    depart_delay: float
    arrival: float
    route_length: float  # [m]
    waiting: float
    time_loss: float
    fuel: float = math.nan
    co2: float = math.nan


def read_tripinfo(path: Path, end: float) -> dict[str, Trip]:
    """SUMO's tripinfo of a run that ended at ``end`` [s], by vehicle, in SUMO's order.
    A record never inserted (``depart="-1"``) was scheduled at end - departDelay; one
    due at ``end`` itself (departDelay 0) is not scheduled before it and is left out."""
    import sumolib

    # SUMO's emissions device sums mg over the trip; read apart, so that a trip without it
    # is kept
    emitted = {t.id: (float(em.fuel_abs) * 1e-3, float(em.CO2_abs) * 1e-3)
               for t, em in sumolib.xml.parse_fast_nested(
                   str(path), "tripinfo", ["id"], "emissions", ["CO2_abs", "fuel_abs"])}
    nan = math.nan
    out = {}
    for t in sumolib.xml.parse_fast(str(path), "tripinfo", TRIP_FIELDS):
        depart, arrival, delay = float(t.depart), float(t.arrival), float(t.departDelay)
        fuel, co2 = emitted.get(t.id, (nan, nan))
        if depart >= 0:
            out[t.id] = Trip(t.id, t.vType, depart - delay, depart, delay,
                             arrival if arrival >= 0 else nan, float(t.routeLength),
                             float(t.waitingTime), float(t.timeLoss), fuel, co2)
        elif delay > 0:  # never inserted: waiting since its scheduled departure
            out[t.id] = Trip(t.id, t.vType, end - delay, nan, delay, nan, 0.0, 0.0, nan)
    return out


def per_vehicle(trips: Mapping[str, Trip], end: float,
                schedule: Mapping[str, float] | None = None) -> pd.DataFrame:
    """One row (:data:`COLUMNS`) per vehicle scheduled before ``end`` [s]: those of
    ``schedule`` (vehicle -> scheduled departure [s], in its order), then the trips it
    does not name (in SUMO's order). A vehicle of the schedule without a trip was never
    inserted: it has waited end - its scheduled departure."""
    import pandas as pd

    schedule = {} if schedule is None else schedule
    nan = math.nan
    rows = []
    for vid, s in schedule.items():
        if s >= end:
            continue
        t = trips.get(vid)
        rows.append((vid, s, nan, end - s, nan, 0.0, nan) if t is None else
                    (vid, s, t.depart, t.depart_delay, t.arrival, t.waiting, t.time_loss))
    rows += [(vid, t.scheduled, t.depart, t.depart_delay, t.arrival, t.waiting, t.time_loss)
             for vid, t in trips.items() if vid not in schedule]
    frame = pd.DataFrame(rows, columns=COLUMNS[:7])
    frame["waiting_from_schedule"] = frame["depart_delay"] + frame["sumo_waiting"]
    frame["delay_from_schedule"] = frame["depart_delay"] + frame["time_loss"].fillna(0.0)
    return frame


def summary(frame: pd.DataFrame | None) -> dict[str, float | int | None]:
    """The run's counts and :data:`KEYS` from :func:`per_vehicle`'s frame (None: a run
    without SUMO's tripinfo, whose measures are all None)."""
    if frame is None:
        return dict.fromkeys(KEYS)
    inserted = frame["depart"].notna()

    def mean(x: pd.Series) -> float | None:
        return float(x.mean()) if len(x) else None

    return {
        "waiting_all_s": mean(frame["waiting_from_schedule"]),
        "total_delay_s": mean(frame["delay_from_schedule"]),
        "time_loss_s": mean(frame.loc[inserted, "time_loss"]),
    }


# --- summaries written before these names ------------------------------------------------
# a user's net's summary.json (it names its signals) had these measures under other names
_NET_LEGACY = {"waiting_all_s": "mean_waiting_time", "total_delay_s": "mean_total_delay",
               "time_loss_s": "mean_time_loss"}
# the built-in net's: Eq. 2's measures
_BUILTIN_LEGACY = {"eq2_waiting_s": "mean_waiting_time",
                   "eq2_waiting_exited_s": "mean_waiting_time_exited",
                   "eq2_delay_s": "mean_total_delay"}


def current(summary_json: dict) -> dict:
    """A run's summary.json with today's names: one written before them gets each measure
    it had under its old name (the others stay missing; readers give None)."""
    legacy = _NET_LEGACY if "signals" in summary_json else _BUILTIN_LEGACY
    out = dict(summary_json)
    for new, old in legacy.items():
        if new not in out and old in out:
            out[new] = out[old]
    return out


# --- the sweeps' tidy tables -------------------------------------------------------------
# the measures' columns, the same in every net's table
TABLE_COLUMNS: dict[str, Callable[[dict], Any]] = {k: operator.itemgetter(k) for k in KEYS}


def table_row(summary_json: dict, columns: Mapping[str, Callable[[dict], Any]]
              ) -> dict[str, float]:
    """A tidy table's ``columns`` (name -> its value from summary.json) of one run's
    summary, read with today's names (:func:`current`); NaN where it has none."""
    s = current(summary_json)
    out = {}
    for k, f in columns.items():
        try:
            v = f(s)
            out[k] = math.nan if v is None else float(v)
        except (KeyError, TypeError, ValueError, ZeroDivisionError):
            out[k] = math.nan
    return out
