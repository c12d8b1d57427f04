"""The ``[demand]`` section: seeded Poisson arrivals per lane and their profile over time."""

from __future__ import annotations

from dataclasses import dataclass

from avsignal.config.base import N_ARMS, _fail, _num, _validate, bounded

# [veh/h] the highest Poisson rate of one lane, demand.rate x its lane factor: one arrival
# a second, twice a lane's saturation flow (~1800 veh/h); beyond it nearly every arrival
# would only wait in SUMO's insertion queue
MAX_LANE_RATE = 3600.0


# [knots] the most knots of a demand profile: one a minute over 16 hours
MAX_PROFILE_KNOTS = 1000


@dataclass(frozen=True)
class Demand:
    """Seeded Poisson arrivals, one independent stream per lane (Section IV).

    Lane j's rate [veh/h] at time t is ``rate x lane_factors[j - 1] x p_j(t)``, where p_j
    is piecewise linear through the knots (``profile_times[k]``, ``profile_factors[4k + j -
    1]``) and holds its last value after the last knot. The default, one knot at t = 0 with
    every factor 1, is the paper's constant rate, drawn exactly as before profiles existed.
    A varying lane is sampled as a non-homogeneous Poisson process (avsignal.world.demand).
    """

    # [veh/h] lambda, Poisson arrival rate per lane. [0, MAX_LANE_RATE = 3600]
    rate: float = bounded(450.0, 0.0, MAX_LANE_RATE, "veh/h")
    # [-] probability that an arrival is an AV
    av_share: float = bounded(0.5, 0.0, 1.0)
    # [m/s] entry speed is uniform in [min, max]; both <= geometry.v_max (<= 50)
    entry_speed_min: float = bounded(9.0, 0.0, 50.0, "m/s")
    entry_speed_max: float = bounded(11.0, 0.0, 50.0, "m/s")
    # [veh] N_max: arrivals are held while this many are inside. [1, 10000]: SUMO's
    # --max-num-vehicles is a C int; the default net holds ~470 jammed vehicles (4 x 830 m /
    # 7 m) and the largest geometry allowed ~2400, so a larger cap never binds
    n_max: int = bounded(100, 1, 10_000, "veh")
    # [-] lane j's rate is rate * lane_factors[j - 1] (the paper's: 1 on every lane).
    # [0, 10] each, and rate x factor <= MAX_LANE_RATE
    lane_factors: tuple[float, float, float, float] = bounded((1.0, 1.0, 1.0, 1.0), 0.0, 10.0)
    # --- demand that moves: a piecewise-linear profile of the lanes' rates over time ---
    # [s] the knots' times: 0 first, then increasing; after the last knot the rates hold.
    # [0, 604800] (a run's 7 days), 1 to MAX_PROFILE_KNOTS = 1000 knots. Default: one knot,
    # constant rates
    profile_times: tuple[float, ...] = bounded((0.0,), 0.0, 7 * 86_400.0, "s",
                                               length=(1, MAX_PROFILE_KNOTS))
    # [-] 4 per knot, row-major (knot k's lanes 1..4 are items 4k..4k+3): lane j's rate at
    # profile_times[k] is rate x lane_factors[j - 1] x profile_factors[4k + j - 1], linear
    # in between. [0, 10] each (as lane_factors), and no lane above MAX_LANE_RATE
    profile_factors: tuple[float, ...] = bounded((1.0,) * N_ARMS, 0.0, 10.0,
                                                 length=(N_ARMS, N_ARMS * MAX_PROFILE_KNOTS))

    def __post_init__(self) -> None:
        _validate(self, "demand")
        if self.entry_speed_min > self.entry_speed_max:
            _fail("demand.entry_speed_min", self.entry_speed_min,
                  f"in [0, demand.entry_speed_max = {self.entry_speed_max}]")
        times, factors = self.profile_times, self.profile_factors
        if times[0] != 0 or any(b <= a for a, b in zip(times, times[1:])):
            _fail("demand.profile_times", list(times), "increasing times [s] starting at 0")
        n = N_ARMS
        if len(factors) != n * len(times):
            _fail("demand.profile_factors", list(factors), f"{n} factors (lanes 1-{n}) per "
                  f"knot of demand.profile_times: {n * len(times)} numbers for its "
                  f"{len(times)} knots")
        top = max(self.lane_factors[j] * max(factors[j::n]) for j in range(n))
        if self.rate * top > MAX_LANE_RATE:
            _fail("demand.rate", self.rate, f"at most {_num(MAX_LANE_RATE)} veh/h per lane "
                  f"after demand.lane_factors x demand.profile_factors (here up to {_num(top)} "
                  "x the rate)")

    @property
    def varies(self) -> bool:
        """Some lane's rate changes over time (its profile factors are not all equal)."""
        return any(len(set(self.profile_factors[j::N_ARMS])) > 1 for j in range(N_ARMS))

    def lane_rates(self, lane: int) -> tuple[float, ...]:
        """[veh/h] lane ``lane``'s (1..4) rate at each knot of ``profile_times``."""
        base = self.rate * self.lane_factors[lane - 1]
        return tuple(base * f for f in self.profile_factors[lane - 1::N_ARMS])

    @property
    def total_rate(self) -> float:
        """[veh/h] the arrival rate summed over the four lanes, at its peak over time (the
        profile's largest knot: so rate x duration bounds a run's expected arrivals)."""
        f, lf = self.profile_factors, self.lane_factors
        return max(self.rate * sum(lf[j] * f[N_ARMS * k + j] for j in range(N_ARMS))
                   for k in range(len(self.profile_times)))
