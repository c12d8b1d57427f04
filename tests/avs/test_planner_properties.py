"""Property-based tests of the planner (hypothesis): whatever the AV's position, speed, the
announcement and the time of the (re-)plan, the planner returns a plan with a documented
status, finite numbers, and never a negative speed; plans marked OK keep P1's window and
P2's stop."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avsignal.avs.planner import Plan, PlanKind, Planner, PlanStatus
from avsignal.config import scenario

SC = scenario("50av")
PLANNER = Planner.from_scenario(SC)
L_C, V_MAX = SC.geometry.control_zone, SC.geometry.v_max
T_RL, T_ALERT = SC.timing.block, SC.timing.amber
T_DELAY = SC.timing.delay_blocks * T_RL
CFG = SC.planner
TOL = 1e-6

# modest: the whole file runs in seconds (make test's budget); derandomized, so CI sees the
# same examples every time, and no example database is written into the repository
PROPERTY = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])

t_k = st.floats(0.0, 1e5, allow_nan=False)
# from before the CZ entry to past the box, with the stop line's neighbourhood over-sampled
position = st.one_of(st.floats(-10.0, L_C + 40.0), st.floats(L_C - 5.0, L_C + 0.5))
speed = st.one_of(st.floats(0.0, V_MAX), st.sampled_from([0.0, 1e-9, V_MAX]),
                  st.floats(-1.0, 0.0))  # SUMO never reports < 0; the planner clamps it
replan = st.one_of(st.none(), st.floats(0.0, T_RL))  # t_now - t_k (None: at t_k)


def _check_plan(plan: Plan, kind: PlanKind, t0: float, v0: float) -> None:
    assert isinstance(plan, Plan) and plan.kind is kind and isinstance(plan.status, PlanStatus)
    for name in ("times", "p", "v", "u"):
        arr = getattr(plan, name)
        assert np.all(np.isfinite(arr)), (name, plan)
    for x in (plan.cost, plan.penalty, plan.v_after, plan.solve_time):
        assert math.isfinite(x) and x >= 0.0, plan
    assert plan.t0 == t0 and plan.times[0] == t0 and np.all(np.diff(plan.times) > 0)
    assert len(plan.u) == len(plan.times) - 1 == len(plan.v) - 1 == len(plan.p) - 1
    grid = np.linspace(t0 - 1.0, plan.t_end + 1.0, 401)
    speeds = plan.speed_at(grid)
    assert np.all(np.isfinite(speeds)) and np.all(speeds >= 0.0), plan  # never negative
    assert plan.speed_now(float(grid[200])) == pytest.approx(float(speeds[200]), abs=1e-9)
    # within v_max (or the AV's own speed, if it came in faster), unless RELAXED pays for it
    # (the penalty is K_vmax s_hi + K_vmin s_lo: it bounds the slack s_hi, up to the QP
    # solver's tolerance)
    slack = plan.penalty / CFG.k_vmax + 1e-4 if plan.status is PlanStatus.RELAXED else 0.0
    assert np.all(speeds <= max(V_MAX, v0) + slack + TOL), plan
    assert np.all(np.diff(plan.p) >= -slack * (plan.t_end - t0) - TOL)  # moves forward
    if plan.t_cross is not None:
        assert math.isfinite(plan.t_cross) and plan.t_cross >= t0 - TOL
    if plan.t_stop is not None:
        assert math.isfinite(plan.t_stop) and plan.t_stop >= t0 - TOL


@PROPERTY
@given(t_k, position, speed, replan, st.booleans())
def test_green_always_gives_a_finite_plan_with_a_documented_status(t, p0, v0, dt, amber):
    t_now = None if dt is None else t + dt
    plan = PLANNER.green(t, p0, v0, amber, t_now=t_now)
    t0 = t if t_now is None else t_now
    _check_plan(plan, PlanKind.P1, t0, max(v0, 0.0))
    assert plan.status in {PlanStatus.OK, PlanStatus.LATE, PlanStatus.EARLY,
                           PlanStatus.RELAXED, PlanStatus.PASSED, PlanStatus.SOLVER_FAILED}
    if p0 >= L_C:
        assert plan.status is PlanStatus.PASSED
    if plan.status is PlanStatus.OK:
        # inside the announced window, with the SUMO margins, and on the line at t_cross
        lo = t + T_DELAY + (T_ALERT if amber else 0.0) + SC.avs.green_margin
        hi = t + T_DELAY + T_RL - SC.avs.end_margin
        lo, hi = min(lo, hi), max(hi, min(lo, hi))
        lo = max(lo, t0 + CFG.min_horizon)
        assert lo - 1e-6 <= plan.t_cross <= hi + 1e-6, plan
        assert plan.p[-1] == pytest.approx(L_C, abs=1e-5)
    if plan.status is PlanStatus.LATE:
        assert plan.t_cross > t + T_DELAY + T_RL - SC.avs.end_margin - 1e-6


@PROPERTY
@given(t_k, position, speed, replan)
def test_red_always_gives_a_finite_plan_with_a_documented_status(t, p0, v0, dt):
    t_now = None if dt is None else t + dt
    plan = PLANNER.red(t, p0, v0, t_now=t_now)
    t0 = t if t_now is None else t_now
    _check_plan(plan, PlanKind.P2, t0, max(v0, 0.0))
    assert plan.status in {PlanStatus.OK, PlanStatus.LATE, PlanStatus.STOP_AT_LINE,
                           PlanStatus.PROCEED, PlanStatus.RELAXED, PlanStatus.PASSED,
                           PlanStatus.SOLVER_FAILED}
    if p0 >= L_C:
        assert plan.status is PlanStatus.PASSED
    if plan.status is PlanStatus.OK:  # at rest delta_a before the line at t_stop
        assert plan.t_stop == pytest.approx(t + T_DELAY, abs=1e-6)
        assert plan.v[-1] == 0.0 and plan.v_after == 0.0
        assert plan.p[-1] == pytest.approx(L_C - CFG.stop_offset, abs=1e-5)
    if plan.status is PlanStatus.STOP_AT_LINE:  # at rest, not past the line
        assert plan.v[-1] == 0.0 and plan.p[-1] <= L_C + 1e-5


@PROPERTY
@given(st.sampled_from(list(PlanKind)), position, speed,
       st.floats(1e-3, 3 * T_RL, allow_nan=False))
def test_fixed_horizon_solves_are_finite_and_never_negative(kind, p0, v0, horizon):
    plan = PLANNER.solve_fixed(kind, p0, v0, horizon)
    _check_plan(plan, kind, 0.0, max(v0, 0.0))
    assert plan.status in {PlanStatus.OK, PlanStatus.RELAXED, PlanStatus.SOLVER_FAILED}
    assert plan.t_end == pytest.approx(horizon, rel=1e-12)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_are_a_caller_bug_said_at_once(bad):
    for args in ((bad, 100.0, 10.0), (0.0, bad, 10.0), (0.0, 100.0, bad)):
        with pytest.raises(ValueError, match="planner inputs must be finite"):
            PLANNER.green(*args, True)
        with pytest.raises(ValueError, match="planner inputs must be finite"):
            PLANNER.red(*args)
