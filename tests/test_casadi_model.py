"""User models from CasADi expressions, evaluated in Rust: agreement with CasADi itself and
with the native ballbot, derivatives against finite differences, errors, pickling, solves."""

import pickle

import numpy as np
import pytest

import rusttraj as rt

ca = pytest.importorskip("casadi")

from test_models import BALLBOT_POINTS, assert_spec_close  # noqa: E402

from rusttraj.benchmark.user_model import casadi_ballbot  # noqa: E402


def cartpole(x, u, p):
    """Cart-pole: cart position, pole angle (0 hanging down), their rates; force on the cart."""
    _, th, v, w = x[0], x[1], x[2], x[3]
    m_c, m_p, length, g = p["m_c"], p["m_p"], p["l"], p["g"]
    s, c = ca.sin(th), ca.cos(th)
    den = m_c + m_p * s**2
    acc = (u[0] + m_p * s * (length * w**2 + g * c)) / den
    alpha = -(u[0] * c + m_p * length * w**2 * c * s + (m_c + m_p) * g * s) / (length * den)
    return ca.vertcat(v, w, acc, alpha)


CARTPOLE_PARAMS = {"m_c": 1.0, "m_p": 0.3, "l": 0.5, "g": 9.81}


@pytest.fixture(scope="module")
def cart():
    return rt.Model.from_casadi(
        cartpole,
        nx=4,
        nu=1,
        name="cartpole",
        state_names=["p", "th", "v", "w"],
        input_names=["F"],
        params=CARTPOLE_PARAMS,
    )


@pytest.fixture(scope="module")
def ballbot_ca():
    return casadi_ballbot()


def all_ops(x, u):
    """Every operation the tapes evaluate, each on a smooth branch at the test points."""
    a, b, c = x[0], x[1], u[0]
    return ca.vertcat(
        x[2] * x[3]
        + ca.exp(a) * ca.log(2 + b)
        + a**3
        + ca.power(2 + b, c)
        + ca.sqrt(3 + a)
        - 2 * b,
        ca.sin(a) * ca.cos(b) + ca.tan(c) + ca.asin(a / 3) + ca.acos(b / 3) + ca.atan(c),
        ca.sinh(a) + ca.cosh(b) + ca.tanh(c) + ca.asinh(a) + ca.acosh(2 + b**2) + ca.atanh(c / 3),
        ca.atan2(a, 2 + b)
        + ca.hypot(a, c)
        + ca.fabs(a) * b
        + ca.fmin(a, b) * ca.fmax(b, c)
        + ca.if_else(a > b, a * c, b * c)
        + ca.sign(a) * c
        + ca.floor(2.5)
        + ca.ceil(0.5)
        + ca.fmod(7.5, 2.0)
        + ca.log1p(a**2)
        + ca.expm1(b)
        + ca.copysign(c, a)
        + 1 / (3 + a),
    )


def test_every_operation_matches_casadi(rng):
    model = rt.Model.from_casadi(all_ops, nx=4, nu=1)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    z, lam = ca.vertcat(x, u), ca.SX.sym("lam", 4)
    expr = all_ops(x, u)
    ref = ca.Function(
        "ref", [x, u, lam], [expr, ca.jacobian(expr, z), ca.hessian(ca.dot(lam, expr), z)[0]]
    )
    for _ in range(5):
        xs, us, ls = rng.uniform(-0.9, 0.9, 4), rng.uniform(-0.9, 0.9, 1), rng.normal(size=4)
        f, jac, hess = (np.asarray(v) for v in ref(xs, us, ls))
        a, b = model.jacobians(xs, us)
        np.testing.assert_allclose(model.f(xs, us), f.ravel(), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(np.hstack([a, b]), jac, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(model.hessian(xs, us, ls), hess, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize(("x", "u", "want"), BALLBOT_POINTS)
def test_casadi_ballbot_reproduces_the_spec_values(ballbot_ca, x, u, want):
    assert_spec_close(ballbot_ca.f(x, u), want)


def test_casadi_ballbot_derivatives_equal_the_native_ones(ballbot_ca, ballbot, rng):
    x = rng.uniform(-1, 1, (20, 10))
    u = rng.uniform(-2, 2, (20, 3))
    lam = rng.normal(size=(20, 10))
    for got, want in zip(ballbot_ca.jacobians(x, u), ballbot.jacobians(x, u), strict=True):
        assert np.all(np.abs(got - want) <= 1e-12 * np.maximum(1.0, np.abs(want)))
    got, want = ballbot_ca.hessian(x, u, lam), ballbot.hessian(x, u, lam)
    assert np.all(np.abs(got - want) <= 1e-11 * np.maximum(1.0, np.abs(want)))
    assert ballbot_ca.state_names == ballbot.state_names
    np.testing.assert_array_equal(ballbot_ca.position(x), ballbot.position(x))


def test_derivatives_match_central_differences(cart, rng):
    h = 1e-6
    for _ in range(5):
        x, u, lam = rng.uniform(-2, 2, 4), rng.uniform(-3, 3, 1), rng.normal(size=4)
        z = np.concatenate([x, u])
        a, b = cart.jacobians(x, u)
        jac = np.hstack([a, b])
        hess = cart.hessian(x, u, lam)
        for j in range(5):
            e = np.zeros(5)
            e[j] = h
            fp, fm = cart.f(*np.split(z + e, [4])), cart.f(*np.split(z - e, [4]))
            np.testing.assert_allclose(jac[:, j], (fp - fm) / (2 * h), rtol=1e-6, atol=1e-6)
            gp = lam @ np.hstack(cart.jacobians(*np.split(z + e, [4])))
            gm = lam @ np.hstack(cart.jacobians(*np.split(z - e, [4])))
            np.testing.assert_allclose(hess[:, j], (gp - gm) / (2 * h), rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(hess, hess.T)


def test_parameters_change_without_tracing_again(cart):
    assert cart.params == CARTPOLE_PARAMS
    heavy = cart.with_params({"m_p": 0.6})
    x, u = [0.0, 0.4, 0.0, 0.0], [0.0]
    assert heavy.params["m_p"] == 0.6 and cart.params["m_p"] == 0.3
    # the hanging pole's restoring acceleration depends on the masses
    assert heavy.f(x, u)[3] != cart.f(x, u)[3]
    with pytest.raises(ValueError, match=r"params: unknown parameter 'mass'; allowed: m_c"):
        cart.with_params({"mass": 1.0})


def test_pickle_round_trip(cart):
    again = pickle.loads(pickle.dumps(cart))
    x, u = [0.1, 0.2, 0.3, 0.4], [0.5]
    np.testing.assert_array_equal(again.f(x, u), cart.f(x, u))
    assert again.name == "cartpole" and again.input_names == ["F"]


@pytest.mark.parametrize(
    ("kwargs", "exc", "words"),
    [
        ({"f": 3}, TypeError, "f: expected a callable"),
        (
            {"f": lambda x, u: ca.vertcat(x, u)},
            ValueError,
            r"f: expected an output of shape \(3,\), got \(4, 1\)",
        ),
        (
            {"f": lambda x, u: ca.vertcat(x[0], x[1] * u, ca.SX.sym("k"))},
            ValueError,
            "f: the expression uses symbols it was not given: k",
        ),
        ({"f": lambda x, u: x[7]}, ValueError, r"f: calling f\(x, u\) on CasADi symbols failed"),
        ({"f": lambda x, u: "xdot"}, TypeError, "f: expected CasADi SX expressions"),
        ({"nx": 0}, ValueError, "nx: expected a positive integer"),
        ({"state_names": ["a", "a", "b"]}, ValueError, "state_names: names must be unique"),
        ({"input_names": ["F", "G"]}, ValueError, "input_names: expected 1 names, got 2"),
        ({"planar_position": ((0, 1.0), (5, 1.0))}, ValueError, "planar_position: state index"),
        ({"params": {"k": "one"}}, TypeError, r"params\['k'\]: expected a number"),
    ],
)
def test_bad_input_names_the_argument(kwargs, exc, words):
    args = {"f": lambda x, u: ca.vertcat(x[1], u[0], x[0]), "nx": 3, "nu": 1}
    args.update(kwargs)
    with pytest.raises(exc, match=words):
        rt.Model.from_casadi(**args)


def test_obstacles_need_a_planar_position(cart):
    with pytest.raises(ValueError, match="obstacles: the model 'cartpole' has no planar position"):
        rt.Problem(cart, [0] * 4, [0, np.pi, 0, 0], [1] * 4, [1], obstacles=[(0, 0, 1)]).transcribe(
            "trapezoidal", 10
        )


def test_ballbot_through_casadi_solves_like_the_native_model(ballbot_ca):
    native = rt.tasks.ballbot("one_obstacle")
    user = native.replace(model=ballbot_ca)
    a = rt.solve(native, scheme="hermite_simpson", nodes=100, init="linear")
    b = rt.solve(user, scheme="hermite_simpson", nodes=100, init="linear")
    assert a.success and b.success
    assert abs(a.objective - b.objective) <= 1e-8 * abs(a.objective)
    # The same NLP up to rounding in f and its derivatives; rounding-level differences can
    # still move MUMPS's pivots and so IPOPT's path (25 and 30 iterations seen), hence a
    # loose bound on the counts and tight ones on the minimum.
    assert max(a.iterations, b.iterations) <= 2 * min(a.iterations, b.iterations)
    np.testing.assert_allclose(b.y, a.y, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_cartpole_swing_up_with_both_solvers(cart, solver):
    problem = rt.Problem(
        cart,
        [0, 0, 0, 0],
        [0, np.pi, 0, 0],
        [0.1, 0.1, 0.1, 0.1],
        [0.1],
        t_bounds=(2.0, 2.0),
        input_bounds=([-20.0], [20.0]),
    )
    sol = rt.solve(problem, scheme="hermite_simpson", nodes=30, init="linear", solver=solver)
    assert sol.success, sol.status
    x_final = sol.x[-1]
    np.testing.assert_allclose(x_final, [0, np.pi, 0, 0], atol=1e-6)
    assert sol.max_violation <= 1e-6


def test_model_facts_are_the_models_own(cart, ballbot, quadrotor):
    facts = ballbot.facts
    assert facts.state_units[:2] == ["rad", "rad/s"] and facts.input_units == ["N m"] * 3
    assert facts.tilt_states == [0, 2] and facts.heading_state == 4 and facts.height is None
    assert facts.clearance == ballbot.params["r_b"]
    q = quadrotor.facts
    np.testing.assert_allclose(q.rest_input, [quadrotor.hover_thrust] * 4)
    assert q.height == (2, 1.0) and q.tilt_states == [3, 4] and q.clearance == 0.25
    # A user model without facts: identity weights, zero rest input, no angles.
    plain = cart.facts
    assert plain.lqr_q == [1.0] * 4 and plain.lqr_r == [1.0] and plain.rest_input == [0.0]
    assert plain.state_units == ["-"] * 4 and plain.tilt_states == [] and plain.clearance == 0.0


def test_casadi_ballbot_carries_the_native_facts(ballbot_ca, ballbot):
    a, b = ballbot_ca.facts, ballbot.facts
    for field in (
        "state_units",
        "input_units",
        "lqr_q",
        "lqr_r",
        "rest_input",
        "wrapped_states",
        "tilt_states",
        "heading_state",
        "clearance",
    ):
        assert getattr(a, field) == getattr(b, field), field
    assert pickle.loads(pickle.dumps(ballbot_ca)).facts.lqr_q == b.lqr_q


@pytest.mark.parametrize(
    ("kwargs", "exc", "words"),
    [
        ({"lqr_weights": ([1, 1], [1])}, ValueError, r"lqr_weights \(Q\): expected 3 numbers"),
        ({"lqr_weights": ([1, 1, 1], [0.0])}, ValueError, r"lqr_weights \(R\): expected finite"),
        ({"rest_input": [0, 0]}, ValueError, "rest_input: expected 1 numbers"),
        ({"tilt_states": [3]}, ValueError, "tilt_states: state indices must be in 0..2"),
        ({"state_units": ["m"]}, ValueError, "state_units: expected 3 names, got 1"),
        ({"clearance": -1.0}, ValueError, "clearance: expected a finite value >= 0"),
    ],
)
def test_bad_facts_name_the_argument(kwargs, exc, words):
    with pytest.raises(exc, match=words):
        rt.Model.from_casadi(lambda x, u: ca.vertcat(x[1], u[0], x[0]), nx=3, nu=1, **kwargs)


def test_user_model_is_tracked_and_simulated(cart):
    problem = rt.Problem(
        cart,
        [0, 0, 0, 0],
        [0, np.pi, 0, 0],
        [0.1] * 4,
        [0.1],
        t_bounds=(2.0, 2.0),
        input_bounds=([-20.0], [20.0]),
    )
    sol = rt.solve(problem, scheme="hermite_simpson", nodes=30)
    ctrl = rt.tvlqr(sol)
    sim = rt.simulate(sol, ctrl, model=cart.with_params({"m_p": 0.33}))
    assert sim.status == "ok" and sim.final_error < 0.2
    assert np.isnan(sim.final_position_error)  # no planar position


def test_presets_come_from_the_registry(cart, ballbot):
    assert ballbot.task_names == ["goto", "one_obstacle", "two_obstacles", "two_obstacles_bounds"]
    assert cart.task_names == []
    assert rt.tasks.by_name("quadrotor").name == "quadrotor/cylinder"
    with pytest.raises(ValueError, match="task: unknown robot 'cartpole'.*ballbot/<task>"):
        rt.tasks.by_name("cartpole/swing_up")
    with pytest.raises(ValueError, match="task: unknown value 'goto'"):
        rt.problem.preset(cart, "goto")
