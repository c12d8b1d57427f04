"""The ``[planner]`` section: the AVs' P1 / P2 planner, its penalty weights and QP solver."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from avsignal.config.base import _validate, bounded


class QPSolver(enum.Enum):
    """CasADi conic plugins the planner can use."""

    DAQP = "daqp"
    QPOASES = "qpoases"
    OSQP = "osqp"


_K = 1e8  # the largest penalty weight: 1e4 x the defaults, still 1e8 from float overflow


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings; the scenario's geometry and timing are given to :class:`Planner`.

    Penalty weights (the paper's K; not given there, choice). Feasible instances are solved
    with the constraints hard, which is what any exact penalty returns, so the weights only
    shape the fallbacks; they are also large enough that a relaxed feasible instance would
    not trade a violation for energy. Over 3000 random feasible P1 instances of the paper's
    scenario the energy's sensitivity to the crossing time was at most 0.41 m^2/s^4 at the
    window start (dJ*/dT; 0 once the AV stops and waits) and 0.16 at the window end
    (-dJ*/dT), so K1 = 2 and K2 = 10 are never worth trading. Lateness is priced higher:
    it runs into the next block, possibly red for the lane, and K2 = 10 keeps a late plan's
    acceleration near 2-4 m/s^2 (K2 = 100 gave ~12 m/s^2 to cross 1.3 s earlier). K1 only
    matters when the AV cannot stop before the line anyway. A P2 stop after t_stop is
    harmless (the AV still stops), hence k_tstop = 1. Speeding by s [m/s] over a horizon T
    buys about s T / v_max seconds; at K_vmax = 1e4 that is ~300x dearer than K2, so the
    fallbacks respect v_max, and K_vmin = 1e4 likewise keeps v >= 0. Every weight is in
    (0, 1e8]: positive (an exact penalty needs one) and small enough for the QP's scaling.
    """

    # [m] delta_a: P2 stops this far before the stop line. [0, 100], and < geometry.control_zone
    stop_offset: float = bounded(12.0, 0.0, 100.0, "m")
    # [-] N: piecewise-constant acceleration intervals per horizon. [2, 1000]: a QP of N
    # variables is solved per plan (~50-100 us at 50)
    n_intervals: int = bounded(50, 2, 1000)
    k_vmax: float = bounded(1e4, 0.0, _K, "m/s^2", lo_open=True)  # K_vmax: per m/s over v_max
    k_vmin: float = bounded(1e4, 0.0, _K, "m/s^2", lo_open=True)  # K_vmin: per m/s below 0
    # [m^2/s^4] K1: cost per s of crossing before the window
    k1_tcross: float = bounded(2.0, 0.0, _K, "m^2/s^4", lo_open=True)
    # [m^2/s^4] K2: cost per s of crossing after the window (P1)
    k2_tcross: float = bounded(10.0, 0.0, _K, "m^2/s^4", lo_open=True)
    # [m^2/s^4] cost per s of stopping after t_stop (P2; not in paper)
    k_tstop: float = bounded(1.0, 0.0, _K, "m^2/s^4", lo_open=True)
    # [s] shortest horizon planned; a shorter one is PASSED. (0, 60]: below a block
    min_horizon: float = bounded(0.5, 0.0, 60.0, "s", lo_open=True)
    # [s] golden-section tolerance on the fallback terminal time. [1e-6, 10]: the search
    # takes log(T_RL / tol) / 0.48 QP solves
    time_tol: float = bounded(0.01, 1e-6, 10.0, "s")
    # [m/s] slack above which a relaxed plan counts as RELAXED. [1e-12, 1]: above the QP
    # solver's precision, below a speed that matters
    violation_tol: float = bounded(1e-6, 1e-12, 1.0, "m/s")
    solver: QPSolver = QPSolver.DAQP  # casadi conic plugin: daqp (fastest), qpoases, osqp

    def __post_init__(self) -> None:
        _validate(self, "planner")
