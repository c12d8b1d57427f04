"""AV planner (Section II-C): closed form, P1 / P2 QPs, edge cases, determinism, quiet solvers."""

import dataclasses
import math

import numpy as np
import pytest

from avsignal.avs.planner import (
    Plan,
    PlanKind,
    Planner,
    PlannerConfig,
    PlanStatus,
    closed_form,
)
from avsignal.config import ConfigError, scenario

L_C, V_MAX, T_RL, T_DELAY, T_ALERT, DELTA = 400.0, 13.0, 15.0, 30.0, 3.0, 12.0


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner(PlannerConfig(), L_C, V_MAX, T_RL, T_DELAY, T_ALERT)


@pytest.fixture(scope="module")
def short_delay() -> Planner:
    """d_a = 1: T_delay = 15 s, so an AV at the CZ entry cannot reach the line in time."""
    return Planner(PlannerConfig(), L_C, V_MAX, T_RL, T_RL, T_ALERT)


def window(t_k: float, amber: bool) -> tuple[float, float]:
    return t_k + T_DELAY + (T_ALERT if amber else 0.0), t_k + T_DELAY + T_RL


def assert_speeds_admissible(plan: Plan, tol: float = 1e-6) -> None:
    assert plan.v.min() >= -tol and plan.v.max() <= V_MAX + tol


# ---- closed form ---------------------------------------------------------------------


@pytest.mark.parametrize("vT", [None, 0.0, 4.0])
def test_closed_form_meets_its_boundary_conditions_and_cost(vT):
    cf = closed_form(100.0, 9.0, 400.0, vT, 35.0)
    assert cf.position_at(0.0) == pytest.approx(100.0) and cf.speed_at(0.0) == pytest.approx(9.0)
    assert cf.position_at(35.0) == pytest.approx(400.0)
    if vT is None:
        assert cf.accel_at(35.0) == pytest.approx(0.0, abs=1e-12)  # natural boundary condition
        assert cf.cost == pytest.approx(1.5 * (300.0 - 9.0 * 35.0) ** 2 / 35.0**3)
    else:
        assert cf.speed_at(35.0) == pytest.approx(vT)
    t = np.linspace(0.0, 35.0, 200001)
    u2 = cf.accel_at(t) ** 2
    assert cf.cost == pytest.approx(0.5 * np.sum((u2[1:] + u2[:-1]) / 2 * np.diff(t)), rel=1e-8)


def test_closed_form_rejects_a_non_positive_horizon():
    with pytest.raises(ValueError, match="T=0.0"):
        closed_form(0.0, 1.0, 10.0, None, 0.0)


# ---- P1 / P2 against the closed form where no bound is active --------------------------


def unconstrained_cases(kind: PlanKind, n: int, seed: int):
    """Random instances whose closed-form optimum stays strictly inside 0 <= v <= v_max."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(100 * n):  # bounded: a collection-time loop must end
        if len(out) == n:
            break
        p0, v0, amber = rng.uniform(0.0, 360.0), rng.uniform(0.5, 12.5), bool(rng.random() < 0.5)
        if kind is PlanKind.P1:
            lo, hi = window(0.0, amber)
            T = min(max((L_C - p0) / v0, lo), hi)
            cf = closed_form(p0, v0, L_C, None, T)
        else:
            T = T_DELAY
            cf = closed_form(p0, v0, L_C - DELTA, 0.0, T)
        v = cf.speed_at(np.linspace(0.0, T, 401))
        floor = v[:-1].min() if kind is PlanKind.P2 else v.min()  # P2 ends at v = 0
        if cf.cost > 1e-3 and floor > (1e-3 if kind is PlanKind.P2 else 0.2) \
                and v.max() < V_MAX - 0.2:
            out.append((p0, v0, amber, cf))
    assert len(out) == n
    return out


@pytest.mark.parametrize("p0,v0,amber,cf", unconstrained_cases(PlanKind.P1, 12, seed=1))
def test_p1_matches_the_closed_form_when_no_bound_is_active(planner, p0, v0, amber, cf):
    plan = planner.green(0.0, p0, v0, amber)
    assert plan.status is PlanStatus.OK and plan.kind is PlanKind.P1
    assert plan.t_cross == pytest.approx(cf.horizon)
    assert plan.cost == pytest.approx(cf.cost, rel=0.01)
    t = plan.times - plan.t0
    scale_v = max(1.0, np.ptp(cf.speed_at(t)))
    assert np.max(np.abs(plan.v - cf.speed_at(t))) <= 0.01 * scale_v
    assert np.max(np.abs(plan.p - cf.position_at(t))) <= 0.01 * (L_C - p0)
    mid = 0.5 * (t[1:] + t[:-1])  # piecewise-constant u against the linear closed form
    assert np.max(np.abs(plan.u - cf.accel_at(mid))) <= 0.01 * max(abs(cf.a0), 1e-3)


@pytest.mark.parametrize("p0,v0,amber,cf", unconstrained_cases(PlanKind.P2, 12, seed=2))
def test_p2_matches_the_closed_form_when_no_bound_is_active(planner, p0, v0, amber, cf):
    plan = planner.red(0.0, p0, v0)
    assert plan.status is PlanStatus.OK and plan.kind is PlanKind.P2
    assert plan.t_stop == pytest.approx(T_DELAY) and plan.t_cross is None
    assert plan.cost == pytest.approx(cf.cost, rel=0.01)
    t = plan.times - plan.t0
    assert np.max(np.abs(plan.v - cf.speed_at(t))) <= 0.01 * max(1.0, np.ptp(cf.speed_at(t)))
    assert np.max(np.abs(plan.p - cf.position_at(t))) <= 0.01 * (L_C - DELTA - p0)


def test_cruising_inside_the_window_costs_nothing(planner):
    plan = planner.green(0.0, 0.0, 10.0, amber=False)  # D / v0 = 40 s is inside [30, 45]
    assert plan.status is PlanStatus.OK and plan.t_cross == pytest.approx(40.0)
    assert plan.cost == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(plan.v, 10.0)


# ---- t_cross choice ------------------------------------------------------------------


@pytest.mark.parametrize("p0,v0,amber", [
    (0.0, 0.0, True),  # v_max active
    (150.0, 12.0, True),  # unconstrained, slows down
    (380.0, 10.0, False),  # v >= 0 active: stops before the line and waits
    (50.0, 4.0, False),  # unconstrained, speeds up
])
def test_t_cross_is_the_best_crossing_time_of_the_window(planner, p0, v0, amber):
    """clip(D / v0, window) against a dense scan of fixed horizons over the window."""
    plan = planner.green(0.0, p0, v0, amber)
    lo, hi = window(0.0, amber)
    scan = [planner.solve_fixed(PlanKind.P1, p0, v0, T) for T in np.linspace(lo, hi, 61)]
    assert all(s.status is PlanStatus.OK for s in scan)
    best = min(s.cost for s in scan)
    assert plan.cost <= best * (1 + 1e-3) + 1e-9


# ---- bound-active cases ----------------------------------------------------------------


def test_p1_random_instances_respect_the_bounds_and_the_window(planner):
    rng = np.random.default_rng(3)
    n_ok = 0
    for _ in range(300):
        t_k = 15.0 * rng.integers(0, 100)
        p0, v0, amber = rng.uniform(0.0, 399.0), rng.uniform(0.0, 13.0), bool(rng.random() < .5)
        plan = planner.green(t_k, p0, v0, amber)
        if plan.status is PlanStatus.EARLY:  # too close to stay behind the line: elsewhere
            continue
        assert plan.status is PlanStatus.OK, (p0, v0, amber, plan.message)
        n_ok += 1
        assert_speeds_admissible(plan)
        lo, hi = window(t_k, amber)
        assert lo - 1e-9 <= plan.t_cross <= hi + 1e-9
        assert abs(plan.position_at(plan.t_cross) - L_C) <= 0.5
        assert np.all(np.diff(plan.p) >= -1e-9)
    assert n_ok > 250


def test_p2_random_instances_stop_at_the_stop_point(planner):
    rng = np.random.default_rng(4)
    n_ok = 0
    for _ in range(300):
        p0, v0 = rng.uniform(0.0, 385.0), rng.uniform(0.0, 13.0)
        plan = planner.red(30.0, p0, v0)
        if plan.status is not PlanStatus.OK:
            assert plan.status in (PlanStatus.LATE, PlanStatus.STOP_AT_LINE)
            continue
        n_ok += 1
        assert_speeds_admissible(plan)
        assert plan.t_stop == pytest.approx(30.0 + T_DELAY)
        assert abs(plan.position_at(plan.t_stop) - (L_C - DELTA)) <= 0.5
        assert plan.speed_at(plan.t_stop) <= 0.1
        assert plan.speed_at(plan.t_stop + 5.0) == 0.0  # holds still after the stop
    assert n_ok > 200


# ---- edge cases: defined status, never an exception --------------------------------------


def test_line_out_of_reach_crosses_late_at_v_max(short_delay):
    plan = short_delay.green(0.0, 0.0, 9.0, amber=False)  # needs 400 m in 30 s: > v_max
    assert plan.status is PlanStatus.LATE
    hi = T_RL + T_RL  # window end: T_delay + T_RL
    assert hi < plan.t_cross <= hi + T_RL + 1.0
    assert_speeds_admissible(plan)
    assert abs(plan.position_at(plan.t_cross) - L_C) <= 0.5
    assert plan.penalty == pytest.approx(PlannerConfig().k2_tcross * (plan.t_cross - hi))
    assert plan.speed_at(plan.t_cross + 1.0) == V_MAX  # the paper's profile after crossing


def test_late_crossing_minimises_the_relaxed_objective(short_delay):
    """Golden-section result against a dense scan of J(T) + K2 (T - T_hi), T >= T_min."""
    plan = short_delay.green(0.0, 0.0, 0.0, amber=True)
    hi, k2 = 2 * T_RL, PlannerConfig().k2_tcross
    t_min = L_C * 50 / (V_MAX * 49.5)  # fastest admissible horizon at N = 50, v0 = 0
    scan = [short_delay.solve_fixed(PlanKind.P1, 0.0, 0.0, T)
            for T in np.linspace(t_min * (1 + 1e-5), t_min + T_RL, 301)]
    best = min(s.cost + k2 * (s.t_end - hi) for s in scan if s.status is PlanStatus.OK)
    assert plan.status is PlanStatus.LATE
    assert plan.cost + plan.penalty <= best + 1e-3


def test_stop_point_out_of_reach_stops_late(planner):
    plan = planner.red(0.0, 0.0, 10.0)  # 388 m in 30 s and a stop: beyond v_max
    assert plan.status is PlanStatus.LATE and plan.t_stop > T_DELAY
    assert_speeds_admissible(plan)
    assert abs(plan.position_at(plan.t_stop) - (L_C - DELTA)) <= 0.5
    assert plan.speed_at(plan.t_stop) <= 0.1


def test_a_weak_speed_penalty_lets_the_relaxed_plan_speed_instead(short_delay):
    weak = Planner(PlannerConfig(k_vmax=1.0), L_C, V_MAX, T_RL, T_RL, T_ALERT)
    plan = weak.green(0.0, 0.0, 9.0, amber=False)
    assert plan.status is PlanStatus.RELAXED and plan.t_cross == pytest.approx(2 * T_RL)
    assert plan.v.max() > V_MAX and plan.penalty > 0.0


@pytest.mark.parametrize("p0,v0", [(390.0, 3.0), (395.0, 10.0), (386.0, 10.0), (390.0, 0.0)])
def test_closer_than_delta_a_at_red_stops_before_the_line(planner, p0, v0):
    plan = planner.red(0.0, p0, v0)
    assert plan.status is PlanStatus.STOP_AT_LINE
    assert_speeds_admissible(plan)
    assert p0 - 1e-9 <= plan.position_at(plan.t_stop) <= L_C + 0.5
    assert plan.speed_at(plan.t_stop) <= 0.1 and plan.t_stop == pytest.approx(T_DELAY)
    if v0 == 0.0:
        assert plan.cost == 0.0 and plan.position_at(plan.t_stop) == pytest.approx(p0)


def test_too_fast_to_stop_before_the_line_at_red_proceeds(planner):
    plan = planner.red(0.0, 399.0, 12.0)
    assert plan.status is PlanStatus.PROCEED and plan.t_stop is None
    assert plan.t_cross == pytest.approx(1.0 / 12.0)
    assert plan.speed_at(0.5) == 12.0 and plan.speed_at(40.0) == 12.0


def test_too_close_to_wait_for_the_window_crosses_early(planner):
    plan = planner.green(0.0, 399.0, 10.0, amber=False)
    assert plan.status is PlanStatus.EARLY
    assert plan.t_cross == pytest.approx(0.1) and plan.cost == 0.0
    assert plan.penalty == pytest.approx(PlannerConfig().k1_tcross * (T_DELAY - 0.1))


@pytest.mark.parametrize("kind", ["green", "red"])
def test_window_over_or_line_passed_keeps_speed(planner, kind):
    call = planner.green if kind == "green" else planner.red
    extra = (True,) if kind == "green" else ()
    late = call(0.0, 100.0, 8.0, *extra, t_now=T_DELAY + T_RL + 1.0)
    past = call(0.0, 405.0, 8.0, *extra)
    for plan in (late, past):
        assert plan.status is PlanStatus.PASSED and plan.cost == 0.0
        assert plan.speed_at(plan.t0 + 3.0) == 8.0 and plan.accel_at(plan.t0 + 1.0) == 0.0


def test_replan_later_in_the_block_uses_the_same_window(planner):
    plan = planner.green(0.0, 200.0, 9.0, amber=False, t_now=5.0)
    assert plan.status is PlanStatus.OK and plan.t0 == 5.0
    lo, hi = window(0.0, False)
    assert lo - 1e-9 <= plan.t_cross <= hi + 1e-9


def test_solver_failure_gives_a_closed_form_plan(monkeypatch):
    p = Planner(PlannerConfig(), L_C, V_MAX, T_RL, T_DELAY, T_ALERT)
    for qp in p._qp.values():
        monkeypatch.setattr(qp, "solve", lambda *a, **k: None)
    plan = p.green(0.0, 200.0, 9.0, amber=False)
    assert plan.status is PlanStatus.SOLVER_FAILED
    cf = closed_form(200.0, 9.0, L_C, None, plan.t_end - plan.t0)
    assert np.allclose(plan.v, cf.speed_at(plan.times - plan.t0))
    assert p.red(0.0, 100.0, 10.0).status is PlanStatus.SOLVER_FAILED


def test_fuzzed_inputs_never_raise(planner, short_delay):
    rng = np.random.default_rng(5)
    for _ in range(150):
        p0, v0 = rng.uniform(-300.0, 420.0), rng.uniform(0.0, 25.0)
        t_k, t_now = 15.0 * rng.integers(0, 10), None
        if rng.random() < 0.3:
            t_now = t_k + rng.uniform(0.0, 60.0)
        for p in (planner, short_delay):
            for plan in (p.green(t_k, p0, v0, bool(rng.random() < .5), t_now=t_now),
                         p.red(t_k, p0, v0, t_now=t_now)):
                assert isinstance(plan.status, PlanStatus)
                assert np.all(np.isfinite(plan.v)) and np.all(np.isfinite(plan.p))
                assert math.isfinite(plan.cost) and plan.solve_time >= 0.0


def test_negative_speed_is_read_as_zero_and_nan_is_a_caller_bug(planner):
    assert planner.green(0.0, 100.0, -0.2, True).v[0] == 0.0
    with pytest.raises(ValueError, match="finite"):
        planner.red(0.0, float("nan"), 3.0)


# ---- plan evaluation, determinism, quiet solvers ---------------------------------------


def test_plan_evaluates_the_piecewise_constant_trajectory_exactly(planner):
    plan = planner.green(10.0, 50.0, 4.0, amber=True)
    assert np.allclose(plan.speed_at(plan.times), plan.v)
    assert np.allclose(plan.position_at(plan.times), plan.p)
    n = len(plan.u)
    t = np.linspace(plan.t0, plan.t_end, 400 * n + 1)  # 400 samples inside each interval
    v = plan.speed_at(t)
    assert np.trapezoid(v, t) == pytest.approx(plan.p[-1] - plan.p[0], rel=1e-7)
    mid = 0.5 * (t[1:] + t[:-1])
    assert np.allclose(np.diff(v) / np.diff(t), plan.accel_at(mid), atol=1e-6)
    assert np.allclose(np.diff(plan.position_at(t)) / np.diff(t), plan.speed_at(mid), atol=1e-6)
    assert plan.speed_at(plan.t0 - 1.0) == 4.0 and plan.position_at(plan.t0 - 1.0) == 50.0
    assert plan.speed_at(plan.t_end + 2.0) == V_MAX
    assert plan.position_at(plan.t_end + 2.0) == pytest.approx(L_C + 2 * V_MAX)
    assert isinstance(plan.speed_at(12.3), float)
    with pytest.raises(ValueError):
        plan.v[0] = 1.0  # read-only arrays
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.cost = 0.0


def test_resolve_is_deterministic(planner):
    first = [planner.green(0.0, 120.0, 7.5, False), planner.red(0.0, 150.0, 11.0)]
    planner.green(0.0, 0.0, 0.0, True)  # other solves in between
    planner.red(0.0, 390.0, 5.0)
    planner.red(0.0, 0.0, 10.0)
    again = [planner.green(0.0, 120.0, 7.5, False), planner.red(0.0, 150.0, 11.0)]
    for a, b in zip(first, again):
        for name in ("times", "p", "v", "u"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
        assert (a.cost, a.t_cross, a.t_stop, a.status) == (b.cost, b.t_cross, b.t_stop, b.status)


@pytest.mark.parametrize("solver", ["daqp", "qpoases"])
def test_solvers_print_nothing_and_agree(capfd, planner, solver):
    capfd.readouterr()
    p = Planner(PlannerConfig(solver=solver), L_C, V_MAX, T_RL, T_DELAY, T_ALERT)
    plans = [p.green(0.0, 0.0, 0.0, True), p.green(0.0, 399.0, 10.0, False),
             p.red(0.0, 100.0, 10.0), p.red(0.0, 0.0, 10.0), p.red(0.0, 395.0, 10.0),
             p.solve_fixed(PlanKind.P1, 0.0, 9.0, 20.0)]  # relaxed QP (infeasible horizon)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    ref = [planner.green(0.0, 0.0, 0.0, True), planner.red(0.0, 100.0, 10.0)]
    assert plans[0].cost == pytest.approx(ref[0].cost, rel=1e-6)
    assert plans[2].cost == pytest.approx(ref[1].cost, rel=1e-6)
    assert plans[5].status is PlanStatus.RELAXED


# ---- configuration ------------------------------------------------------------------


@pytest.mark.parametrize("field,value,message", [
    ("n_intervals", 1, "planner.n_intervals=1: must be an integer in [2, 1000]"),
    ("n_intervals", 50.0, "planner.n_intervals=50.0: must be an integer"),
    ("k_vmax", 0.0, "planner.k_vmax=0.0: must be a finite number in (0, 1e+08] m/s^2"),
    ("k2_tcross", float("inf"), "planner.k2_tcross=inf: must be a finite number in (0, 1e+08]"),
    ("stop_offset", -1.0, "planner.stop_offset=-1.0: must be a finite number in [0, 100] m"),
    ("solver", "ipopt", "planner.solver='ipopt': must be one of daqp, qpoases, osqp"),
])
def test_config_errors_name_field_value_and_rule(field, value, message):
    with pytest.raises(ConfigError) as exc:
        PlannerConfig(**{field: value})
    assert str(exc.value).startswith(message) and "\n" not in str(exc.value)


def test_planner_validates_the_scenario_parameters():
    with pytest.raises(ConfigError, match=r"planner.T_alert=15.0: must be < T_RL"):
        Planner(PlannerConfig(), L_C, V_MAX, T_RL, T_DELAY, 15.0)
    with pytest.raises(ConfigError, match=r"planner.v_max=0: must be a finite number > 0"):
        Planner(PlannerConfig(), L_C, 0, T_RL, T_DELAY, T_ALERT)
    with pytest.raises(ConfigError, match=r"planner.stop_offset=50.0: must be < L_C"):
        Planner(PlannerConfig(stop_offset=50.0), 40.0, V_MAX, T_RL, T_DELAY, T_ALERT)


def test_from_scenario_uses_the_papers_timing():
    p = Planner.from_scenario(scenario("50av"))
    assert (p.L_C, p.v_max, p.T_RL, p.T_delay, p.T_alert) == (400, 13, 15, 30, 3)
    assert p.config.stop_offset == 12.0


def test_speed_now_is_speed_at_for_one_time(planner):
    plan = planner.green(0.0, 100.0, 10.0, True)
    ts = np.linspace(-1.0, plan.t_end + 2.0, 301)
    assert [plan.speed_now(float(t)) for t in ts] == pytest.approx(plan.speed_at(ts), abs=1e-12)
