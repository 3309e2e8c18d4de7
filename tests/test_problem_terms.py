"""General problem terms (running and terminal costs, path constraints, free final states):
exact derivatives against finite differences, quadrature against the diagonal cost, known
optima, KKT conditions of a solve with an active path constraint, and bad input."""

import json
import pickle
import re

import numpy as np
import pytest
from kkt_check import kkt_residual

import rusttraj as rt

ca = pytest.importorskip("casadi")

SCHEMES = ["euler", "trapezoidal", "hermite_simpson"]


def unicycle(x, u):
    return ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), u[1], u[0] - 0.1 * x[3] ** 2)


def car():
    return rt.Model.from_casadi(
        unicycle, nx=4, nu=2, name="car", planar_position=((0, 1.0), (1, 1.0))
    )


def car_problem(**changes):
    """Every kind of term at once, nonlinear and coupled, with a free final heading."""
    fields = dict(
        x_init=[0.0, 0.0, 0.1, 0.5],
        x_goal=[2.0, 1.0, np.nan, 0.0],
        Q=[0.0, 0.0, 0.0, 0.3],
        R=[0.5, 0.5],
        t_bounds=(1.0, 5.0),
        obstacles=[(1.0, 0.4, 0.2)],
        running_cost=lambda x, u: (
            ca.sin(x[0]) * u[0] ** 2 + x[1] * x[2] * x[3] + ca.exp(0.3 * u[1])
        ),
        terminal_cost=lambda x, T: x[2] ** 2 * T + 0.5 * T**2 + ca.cos(x[0] * x[3]),
        path_constraints=[
            (lambda x, u: x[3] * u[1], -1.0, 1.0),
            (lambda x, u: [x[0] ** 2 + u[0], ca.sin(x[2]) * x[3]], [-np.inf, -2.0], [4.0, np.inf]),
        ],
    )
    fields.update(changes)
    return rt.Problem(car(), **fields)


def ballbot_with_terminal_cost():
    """A built-in model with a CasADi terminal cost and a path constraint."""
    base = rt.tasks.ballbot("one_obstacle")
    return base.replace(
        terminal_cost=lambda x, T: 0.1 * T**2 + x[0] ** 2 * x[2] ** 2,
        path_constraints=[(lambda x, u: x[1] ** 2 + u[0] ** 2, 0.0, 4.0)],
    )


def random_point(tr, rng, scale=0.3):
    y = np.asarray(tr.initial_guess("linear"))
    y = np.nan_to_num(y) + rng.uniform(-scale, scale, y.shape)
    lo, hi = tr.variable_bounds()
    y[-1] = 0.5 * (lo[-1] + hi[-1])
    return y


def dense_jacobian(tr, y):
    rows, cols = tr.jacobian_structure()
    vals = np.zeros(len(rows))
    tr.jacobian_values(y, vals)
    jac = np.zeros((tr.m, tr.n))
    np.add.at(jac, (rows, cols), vals)
    return jac


def dense_hessian(tr, y, obj_factor, lam):
    rows, cols = tr.hessian_structure()
    vals = np.zeros(len(rows))
    tr.hessian_values(y, obj_factor, lam, vals)
    hess = np.zeros((tr.n, tr.n))
    np.add.at(hess, (rows, cols), vals)
    off = rows != cols
    np.add.at(hess, (cols[off], rows[off]), vals[off])
    return hess


def gradient(tr, y):
    g = np.zeros(tr.n)
    tr.gradient(y, g)
    return g


def constraints(tr, y):
    g = np.zeros(tr.m)
    tr.constraints(y, g)
    return g


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("make", [car_problem, ballbot_with_terminal_cost], ids=["car", "ballbot"])
def test_derivatives_match_central_differences(make, scheme):
    problem = make()
    tr = problem.transcribe(scheme, 4)
    rng = np.random.default_rng(7)
    y = random_point(tr, rng)
    lam = rng.uniform(-2, 2, tr.m)
    obj_factor = 0.7
    grad, jac = gradient(tr, y), dense_jacobian(tr, y)
    hess = dense_hessian(tr, y, obj_factor, lam)
    h = 1e-6
    for j in range(tr.n):
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        fd = (tr.objective(yp) - tr.objective(ym)) / (2 * h)
        assert abs(fd - grad[j]) <= 1e-6 * max(1.0, abs(grad[j])), (j, fd, grad[j])
        fd_jac = (constraints(tr, yp) - constraints(tr, ym)) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd_jac, rtol=1e-6, atol=1e-6)
        lag = [obj_factor * gradient(tr, v) + dense_jacobian(tr, v).T @ lam for v in (yp, ym)]
        fd_hess = (lag[0] - lag[1]) / (2 * h)
        np.testing.assert_allclose(hess[:, j], fd_hess, rtol=2e-6, atol=2e-6)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_running_cost_is_quadratured_like_the_diagonal_cost(scheme):
    """x'Qx + u'Ru given as an expression gives the native cost's values, gradient and
    Hessian to rounding: the same quadrature rule, Hermite-Simpson midpoints included."""
    q, r = np.array([0.0, 1.0, 2.0, 0.3]), np.array([0.5, 1.5])
    native = rt.Problem(car(), [0, 0, 0.1, 0.5], [2, 1, 0, 0], Q=q, R=r)
    expr = native.replace(
        Q=None,
        R=None,
        running_cost=lambda x, u: ca.dot(q * x, x) + ca.dot(r * u, u),
    )
    ta, tb = native.transcribe(scheme, 6), expr.transcribe(scheme, 6)
    rng = np.random.default_rng(3)
    y = random_point(ta, rng, 0.5)
    lam = rng.uniform(-1, 1, ta.m)
    np.testing.assert_allclose(tb.objective(y), ta.objective(y), rtol=1e-13)
    np.testing.assert_allclose(gradient(tb, y), gradient(ta, y), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(
        dense_hessian(tb, y, 0.8, lam), dense_hessian(ta, y, 0.8, lam), rtol=1e-12, atol=1e-12
    )


def double_integrator():
    return rt.Model.from_casadi(lambda x, u: ca.vertcat(x[1], u[0]), nx=2, nu=1)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_minimum_energy_double_integrator_reaches_its_known_optimum(solver):
    """min int u^2 dt over T = 1 from rest at 0 to rest at 1: u = 6 - 12 t, J* = 12.
    Hermite-Simpson integrates cubic states and the quadratic cost of a linear input
    exactly, so the discrete optimum is the continuous one."""
    problem = rt.Problem(
        double_integrator(), [0, 0], [1, 0], t_bounds=(1, 1), running_cost=lambda x, u: u[0] ** 2
    )
    sol = rt.solve(problem, scheme="hermite_simpson", nodes=11, solver=solver, tol=1e-10)
    assert sol.success, sol.status
    assert sol.objective == pytest.approx(12.0, rel=1e-8)
    t = np.linspace(0, 1, 11)
    np.testing.assert_allclose(sol.u[:, 0], 6 - 12 * t, atol=1e-6)


def test_path_constraint_solution_satisfies_kkt_and_is_active():
    """Minimum energy with the speed capped at 1.2 (the free optimum peaks at 1.5): the
    cap is active on an arc, every row is satisfied and the KKT residual is small."""
    problem = rt.Problem(
        double_integrator(),
        [0, 0],
        [1, 0],
        t_bounds=(1, 1),
        running_cost=lambda x, u: u[0] ** 2,
        path_constraints=[(lambda x, u: x[1], -np.inf, 1.2)],
    )
    sol = rt.solve(problem, scheme="hermite_simpson", nodes=31, solver="ipopt", tol=1e-9)
    assert sol.success, sol.status
    assert sol.max_violation <= 1e-8
    speed = sol.x[:, 1]
    assert speed.max() <= 1.2 + 1e-8
    assert np.sum(speed > 1.2 - 1e-6) >= 3  # an active arc, not one touching node
    assert sol.objective > 12.0  # the cap costs energy
    assert kkt_residual(sol) <= 1e-6
    rows = [i for i, n in enumerate(sol.transcription.row_names()) if n.startswith("path")]
    assert len(rows) == 31
    # Upper bound active: IPOPT's multiplier is positive there, zero where inactive.
    lam = sol.multipliers[rows]
    assert np.all(lam[speed > 1.2 - 1e-6] > 0)
    assert np.all(np.abs(lam[speed < 1.1]) < 1e-6)
    sqp = rt.solve(problem, scheme="hermite_simpson", nodes=31, solver="sqp", tol=1e-9)
    assert sqp.success, sqp.status
    assert sqp.objective == pytest.approx(sol.objective, rel=1e-7)


def test_free_final_state_is_unconstrained_and_the_linear_guess_holds_it():
    problem = car_problem(running_cost=None, terminal_cost=None, path_constraints=None)
    for terminal in ("constraint", "bounds"):
        tr = problem.replace(terminal=terminal).transcribe("trapezoidal", 5)
        y = np.asarray(tr.initial_guess("linear")).reshape(-1)
        heading = y[2 : 5 * 6 : 6]
        np.testing.assert_array_equal(heading, 0.1)  # x_init's heading, held
        lo, hi = tr.variable_bounds()
        last = 4 * 6
        assert lo[last + 2] == -np.inf and hi[last + 2] == np.inf
        assert lo[last] == hi[last] == 2.0 or terminal == "constraint"
        names = tr.row_names()
        assert not any("terminal state" in n and "x2" in n for n in names)
        assert sum("terminal state" in n for n in names) == (3 if terminal == "constraint" else 0)
    sol = rt.solve(problem, scheme="trapezoidal", nodes=20)
    assert sol.success, sol.status
    assert sol.terminal_error <= 1e-8


def test_problems_with_terms_pickle_and_round_trip_through_json():
    """The traced terms survive pickling and to_dict/from_dict through JSON: the copy
    evaluates bit for bit like the original (free goal components included)."""
    problem = car_problem()
    copy = pickle.loads(pickle.dumps(problem))
    a, b = problem.transcribe("hermite_simpson", 5), copy.transcribe("hermite_simpson", 5)
    y = random_point(a, np.random.default_rng(1))
    assert a.objective(y) == b.objective(y)
    user = rt.Problem.from_dict(json.loads(json.dumps(problem.to_dict())))
    assert user.transcribe("hermite_simpson", 5).objective(y) == a.objective(y)
    built_in = ballbot_with_terminal_cost().replace(x_goal=[np.nan] + [0.0] * 9)
    d = json.loads(json.dumps(built_in.to_dict()))
    assert set(built_in.terms) == {"terminal_cost", "path_constraints"}
    again = rt.Problem.from_dict(d)
    assert again.terms == built_in.terms
    assert np.isnan(again.x_goal[0])
    ta, tb = built_in.transcribe("hermite_simpson", 4), again.transcribe("hermite_simpson", 4)
    y = random_point(ta, np.random.default_rng(2))
    lam = np.random.default_rng(3).uniform(-1, 1, ta.m)
    assert ta.m == tb.m
    assert ta.objective(y) == tb.objective(y)
    np.testing.assert_array_equal(gradient(ta, y), gradient(tb, y))
    np.testing.assert_array_equal(dense_hessian(ta, y, 0.5, lam), dense_hessian(tb, y, 0.5, lam))


def test_nan_while_solving_is_a_status_not_an_exception():
    """log(x) of a state that starts at 0 is -inf / NaN at the first point."""
    problem = rt.Problem(
        double_integrator(),
        [0, 0],
        [1, 0],
        t_bounds=(1, 1),
        running_cost=lambda x, u: ca.log(x[0]) + u[0] ** 2,
    )
    for solver in ("ipopt", "sqp"):
        sol = rt.solve(problem, nodes=5, solver=solver, max_iter=20)
        assert not sol.success, (solver, sol.status)


BAD = [
    (dict(running_cost=3.0), TypeError, "running_cost: expected a callable (x, u)"),
    (dict(terminal_cost="T"), TypeError, "terminal_cost: expected a callable (x, T)"),
    (dict(path_constraints=lambda x, u: x), TypeError, "path_constraints: expected a list"),
    (dict(path_constraints=[(1, 0, 1)]), TypeError, "path_constraints[0]: expected a callable"),
    (dict(path_constraints=[lambda x, u: x]), TypeError, "path_constraints[0]: expected a tuple"),
    (
        dict(running_cost=lambda x, u: x),
        ValueError,
        "running_cost: expected a scalar expression, got shape (2, 1)",
    ),
    (
        dict(terminal_cost=lambda x, T: ca.vertcat(T, T)),
        ValueError,
        "terminal_cost: expected a scalar expression",
    ),
    (
        dict(path_constraints=[(lambda x, u: ca.SX.eye(2) * x[0], 0, 1)]),
        ValueError,
        "path_constraints[0]: expected a scalar or vector expression, got shape (2, 2)",
    ),
    (
        dict(path_constraints=[(lambda x, u: x[0], 0, 1), (lambda x, u: x[:2], [0, 2], [1, 1])]),
        ValueError,
        "path_constraints[1]: lo > hi at entry 1",
    ),
    (
        dict(path_constraints=[(lambda x, u: x[:2], [0, 0, 0], 1)]),
        ValueError,
        "path_constraints[0] (lo): expected a number or 2 numbers",
    ),
    (
        dict(path_constraints=[(lambda x, u: x[0], np.nan, 1)]),
        ValueError,
        "path_constraints[0] (lo): NaN",
    ),
    (
        dict(running_cost=lambda x, u: x[0] * ca.SX.sym("w")),
        ValueError,
        "running_cost: the expression uses symbols it was not given: w (only x, u",
    ),
    (
        dict(terminal_cost=lambda x, T: T * ca.SX.sym("k")),
        ValueError,
        "terminal_cost: the expression uses symbols it was not given: k (only x, T",
    ),
    (
        dict(path_constraints=[(lambda x, u: ca.SX.sym("q") + x[0], 0, 1)]),
        ValueError,
        "path_constraints[0]: the expression uses symbols it was not given: q",
    ),
    (
        dict(running_cost=lambda x, u: x[7]),
        ValueError,
        "running_cost: calling it on CasADi symbols",
    ),
    (dict(x_goal=[1, np.inf]), ValueError, "x_goal: values must be finite, or NaN"),
]


@pytest.mark.parametrize(("changes", "error", "message"), BAD)
def test_bad_terms_are_errors_naming_the_argument(changes, error, message):
    fields = dict(x_init=[0, 0], x_goal=[1, 0])
    fields.update(changes)
    with pytest.raises(error, match=re.escape(message)):
        rt.Problem(double_integrator(), **fields)


def test_a_term_traced_for_another_model_is_rejected_by_size():
    problem = rt.Problem(double_integrator(), [0, 0], [1, 0], running_cost=lambda x, u: u[0] ** 2)
    with pytest.raises(
        ValueError, match=re.escape("running_cost: expected a function of (x, u) (6")
    ):
        problem.replace(model=car(), x_init=[0] * 4, x_goal=[1] * 4, Q=None, R=None)


def test_a_replan_with_the_same_terms_keeps_the_transcription_patterns():
    """Traced again (as Problem.replace does), equal tapes are the same structure: the
    transcription is re-made with new values and evaluates like a fresh one."""
    problem = car_problem()
    tr = problem.transcribe("hermite_simpson", 5)
    moved = problem.replace(x_init=[0.1, -0.1, 0.0, 0.4])
    reused = tr.with_problem(moved._core)
    assert reused is not None
    fresh = moved.transcribe("hermite_simpson", 5)
    y = random_point(fresh, np.random.default_rng(4))
    assert reused.objective(y) == fresh.objective(y)
    np.testing.assert_array_equal(constraints(reused, y), constraints(fresh, y))
    other = problem.replace(terminal_cost=lambda x, T: T)
    assert tr.with_problem(other._core) is None
