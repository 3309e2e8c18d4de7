"""The Rust SQP on the paper's NLPs through `rt.solve(..., solver="sqp")`."""

import os
import signal
import threading

import pytest

import rusttraj as rt


@pytest.fixture(scope="module")
def goto_pair():
    prob = rt.tasks.ballbot("goto")
    sqp = rt.solve(prob, scheme="hermite_simpson", nodes=100, solver="sqp", init="linear")
    ipopt = rt.solve(prob, scheme="hermite_simpson", nodes=100, solver="ipopt", init="linear")
    return sqp, ipopt


def test_sqp_solves_goto_to_the_ipopt_minimum(goto_pair):
    sqp, ipopt = goto_pair
    assert sqp.success and sqp.status == "solved"
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-5)
    assert sqp.stats["primal_infeasibility"] <= 1e-6
    assert sqp.stats["dual_infeasibility"] <= 1e-6
    assert sqp.max_defect <= 1e-6 and sqp.terminal_error <= 1e-6
    assert 5 <= sqp.iterations <= 30
    assert sqp.stats["qp_iterations"] >= sqp.iterations


def test_sqp_timings_add_up(goto_pair):
    sqp, _ = goto_pair
    assert set(sqp.timings) == {"evaluation", "qp", "line_search", "other", "python_glue"}
    assert sum(sqp.timings.values()) == pytest.approx(sqp.solve_time, rel=1e-9)


def test_sqp_trapezoidal_one_obstacle_incremental_from_goto():
    prob_a, prob_b = rt.tasks.ballbot("goto"), rt.tasks.ballbot("one_obstacle")
    first = rt.solve(prob_a, scheme="trapezoidal", nodes=40, solver="sqp", init="linear")
    sol = rt.solve(prob_b, scheme="trapezoidal", nodes=40, solver="sqp", init=first)
    ref = rt.solve(prob_b, scheme="trapezoidal", nodes=40, solver="ipopt", init=first)
    assert sol.success and ref.success
    assert sol.objective == pytest.approx(ref.objective, rel=1e-5)


def test_sqp_iteration_limit_is_a_status_not_an_error():
    sol = rt.solve(
        rt.tasks.ballbot("one_obstacle"), scheme="trapezoidal", nodes=30, solver="sqp", max_iter=1
    )
    assert not sol.success and sol.status == "iteration_limit"


@pytest.mark.parametrize(
    "options, words",
    [
        ({"no_such_option": 1}, ["no_such_option", "max_iter"]),
        ({"hessian": "newton"}, ["hessian", "exact", "bfgs"]),
        ({"tol": [1, 2]}, ["tol"]),
    ],
)
def test_bad_sqp_options_name_the_option(options, words):
    with pytest.raises(ValueError) as info:
        rt.solve(rt.tasks.ballbot("goto"), nodes=10, solver="sqp", options=options)
    for w in words:
        assert w in str(info.value)


def test_ctrl_c_stops_the_solve_with_status_interrupted():
    prob = rt.tasks.ballbot("two_obstacles")
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        sol = rt.solve(prob, scheme="hermite_simpson", nodes=100, solver="sqp", init="linear")
    finally:
        timer.cancel()
    assert sol.status == "interrupted" and not sol.success
