"""TVLQR: the Riccati sweep against the infinite-horizon LQR, gains along real plans, and
failed sweeps reported (not raised)."""

from types import SimpleNamespace

import numpy as np
import pytest

import rusttraj as rt
from rusttraj.simulate import accuracy, simulate
from rusttraj.tvlqr import PlanTable, default_weights, goal_input, lqr, tvlqr


class FakePlan:
    """A Solution-like plan: `x*(t) = fx(t)` (default 0), constant `u*`."""

    def __init__(self, model, T, nodes, fx=None, u0=None):
        self.problem = SimpleNamespace(model=model, x_goal=np.zeros(model.nx))
        self.T, self.nodes, self.scheme = T, nodes, "hermite_simpson"
        self.fx = fx
        self.u0 = np.zeros(model.nu) if u0 is None else np.asarray(u0, dtype=float)

    def interpolate(self, t):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.T)
        x = np.zeros((t.size, self.problem.model.nx)) if self.fx is None else self.fx(t)
        return x, np.tile(self.u0, (t.size, 1))

    @property
    def x(self):
        return self.interpolate(np.linspace(0.0, self.T, self.nodes))[0]


@pytest.fixture(scope="module")
def goto():
    sol = rt.solve(rt.tasks.ballbot("goto"), scheme="hermite_simpson", nodes=40, init="linear")
    assert sol.success
    return sol


def test_default_weights():
    q, r = default_weights(rt.Ballbot())
    np.testing.assert_array_equal(np.diag(q), [10, 1, 10, 1, 10, 1, 1, 0.1, 1, 0.1])
    np.testing.assert_array_equal(r, np.eye(3))
    q, r = default_weights(rt.Quadrotor())  # docs/quadrotor.md section 7
    np.testing.assert_array_equal(np.diag(q), [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1])
    np.testing.assert_array_equal(r, np.eye(4))


def test_lti_long_horizon_gain_matches_care():
    # Ballbot held upright at rest (x* = 0, u* = 0) for 10 s, S(T) = 0: the sweep must
    # converge to the CARE solution (closed-loop poles ~ -1.7 1/s, so e^-34 after 10 s).
    model = rt.Ballbot()
    ctrl = tvlqr(FakePlan(model, 10.0, 101), Qf=np.zeros((10, 10)))
    assert ctrl.status == "ok" and ctrl.qf_source == "given"
    a, b = model.jacobians(np.zeros(10), np.zeros(3))
    k_inf, s_inf = lqr(a, b, ctrl.Q, ctrl.R)
    assert np.max(np.abs(ctrl.K(0.0) - k_inf)) < 1e-9 * np.max(np.abs(k_inf))
    assert np.max(np.abs(ctrl.S(0.0) - s_inf)) < 1e-9 * np.max(np.abs(s_inf))
    assert np.max(np.abs(ctrl.K(10.0))) < 1e-4  # S(T) = 0
    # u = u* + K (x* - x) with this K stabilises the upright (sign convention)
    assert np.max(np.linalg.eigvals(a - b @ ctrl.K(0.0)).real) < -1.0


def test_lti_default_terminal_weight_is_stationary():
    # With the default S(T) = CARE solution at the goal, S(t) stays there on the whole grid.
    model = rt.Ballbot()
    ctrl = tvlqr(FakePlan(model, 2.0, 21))
    assert ctrl.qf_source == "care"
    a, b = model.jacobians(np.zeros(10), np.zeros(3))
    _, s_inf = lqr(a, b, ctrl.Q, ctrl.R)
    assert np.max(np.abs(ctrl.S_grid - s_inf)) < 1e-7 * np.max(np.abs(s_inf))


def test_quadrotor_hover_terminal_weight():
    model = rt.Quadrotor()
    hover = np.full(4, model.hover_thrust)
    np.testing.assert_allclose(goal_input(model, np.zeros(12), np.ones(4)), hover, atol=1e-12)
    ctrl = tvlqr(FakePlan(model, 1.0, 11, u0=hover))
    a, b = model.jacobians(np.zeros(12), hover)
    k_inf, _ = lqr(a, b, ctrl.Q, ctrl.R)
    assert ctrl.status == "ok" and ctrl.qf_source == "care"
    np.testing.assert_allclose(ctrl.u_goal, hover, atol=1e-12)
    # (the CARE residual of scipy makes S drift by ~1e-7 relative over the horizon)
    assert np.max(np.abs(ctrl.K(0.5) - k_inf)) < 1e-6 * np.max(np.abs(k_inf))


def test_plan_table_matches_interpolant_and_jacobians(goto):
    table = PlanTable(goto)
    t = np.random.default_rng(0).uniform(0.0, goto.T, 200)
    x, u, a, b = table(t)
    xi, ui = goto.interpolate(t)
    ai, bi = goto.problem.model.jacobians(xi, ui)
    assert np.max(np.abs(x - xi)) < 1e-11
    assert np.max(np.abs(u - ui)) < 1e-11
    assert np.max(np.abs(a - ai)) < 1e-8 * np.max(np.abs(ai))
    assert np.max(np.abs(b - bi)) < 1e-8 * np.max(np.abs(bi))


def test_gains_along_plan(goto):
    ctrl = tvlqr(goto)
    assert ctrl.ok and ctrl.failure_time is None
    assert ctrl.K_grid.shape == (ctrl.t_grid.size, 3, 10)
    assert ctrl.S_grid.shape == (ctrl.t_grid.size, 10, 10)
    assert np.all(np.isfinite(ctrl.K_grid))
    # S symmetric positive definite along the plan
    assert np.max(np.abs(ctrl.S_grid - np.swapaxes(ctrl.S_grid, 1, 2))) < 1e-9
    assert np.min(np.linalg.eigvalsh(ctrl.S_grid)) > 0
    # K = R^-1 B' S and the control law
    t = 1.234
    _, _, _, b = ctrl.plan(t)
    np.testing.assert_allclose(ctrl.K(t), b.T @ ctrl.S(t), rtol=1e-7, atol=1e-9)
    xs, us = goto.interpolate(t)
    x = xs[0] + 0.01
    np.testing.assert_allclose(ctrl.u(t, x), us[0] - ctrl.K(t) @ np.full(10, 0.01), atol=1e-9)
    # tighter tolerances change the gains by little
    tight = tvlqr(goto, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(tight.K_grid - ctrl.K_grid)) < 1e-6 * np.max(np.abs(ctrl.K_grid))


def test_tiny_threshold_reported_not_raised():
    ctrl = tvlqr(FakePlan(rt.Ballbot(), 2.0, 21), Qf=np.zeros((10, 10)), max_norm=1e-3)
    assert ctrl.status == "riccati_diverged"
    assert 0.0 < ctrl.failure_time <= 2.0
    assert np.all(np.isnan(ctrl.K(0.0)))
    acc = accuracy(FakePlan(rt.Ballbot(), 2.0, 21), ctrl)
    assert acc.mse is None and acc.status == "riccati_diverged"


def test_absurd_weights_reported():
    ctrl = tvlqr(FakePlan(rt.Ballbot(), 2.0, 21), Q=np.full(10, 1e12))
    assert ctrl.status == "riccati_diverged" and ctrl.failure_time is not None
    # negative-definite Q: finite escape of the Riccati solution
    ctrl = tvlqr(FakePlan(rt.Ballbot(), 2.0, 21), Q=-np.eye(10), Qf=np.zeros((10, 10)))
    assert ctrl.status != "ok" and 0.0 < ctrl.failure_time < 2.0


def test_plan_through_pitch_singularity_reported():
    # Pitch held at pi/2 on [0.8, 1.2]: the Jacobians are NaN there (gimbal lock).
    def fx(t):
        x = np.zeros((t.size, 10))
        x[:, 2] = np.minimum(np.pi / 2, np.pi / 2 * (1.0 - (np.abs(t - 1.0) - 0.2)))
        return x

    plan = FakePlan(rt.Ballbot(), 2.0, 21, fx=fx)
    ctrl = tvlqr(plan)
    assert ctrl.status == "non_finite"
    assert 1.1 <= ctrl.failure_time <= 1.3
    assert np.all(np.isfinite(ctrl.K(1.5))) and np.all(np.isnan(ctrl.K(0.5)))
    assert simulate(plan, ctrl).status == "controller_failed"
    acc = accuracy(plan)
    assert acc.mse is None and acc.status == "non_finite"
