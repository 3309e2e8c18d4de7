"""Solver options: IPOPT takes numbers of any numeric type, `tol`/`max_iter` come only
from the arguments, bad options are named, and Ctrl-C ends IPOPT with a Solution."""

import signal

import numpy as np
import pytest

import rusttraj as rt
from rusttraj import ipopt


@pytest.fixture(scope="module")
def reference():
    sol = rt.solve(rt.tasks.ballbot("goto"), nodes=15)
    assert sol.success
    return sol


@pytest.mark.parametrize(
    "options",
    [
        {"max_cpu_time": 20},  # an int for a real option
        {"max_cpu_time": np.float32(20.0)},
        {"max_wall_time": np.int64(30)},
        {"max_soc": np.int64(4)},  # an integer option as numpy int
        {"max_soc": 4.0},  # ... and as an integral float
        {"bound_mult_init_val": np.float64(1.0), "mu_strategy": "monotone"},
    ],
)
def test_ipopt_options_take_any_numeric_type(reference, options):
    sol = rt.solve(rt.tasks.ballbot("goto"), nodes=15, options=options)
    assert sol.success
    assert sol.objective == pytest.approx(reference.objective, rel=1e-7)


@pytest.mark.parametrize(
    "options, words",
    [
        ({"no_such_option": 1}, ["no_such_option", "not a valid option"]),
        ({"max_soc": 2.5}, ["max_soc", "Integer"]),
        ({"bound_push": -1.0}, ["bound_push", "not a valid setting"]),
        ({"mu_strategy": True}, ["mu_strategy", "'yes' or 'no'"]),
        ({"mu_strategy": [1]}, ["mu_strategy", "list"]),
    ],
)
def test_bad_ipopt_options_name_the_option_and_the_reason(options, words):
    with pytest.raises(ValueError) as info:
        rt.solve(rt.tasks.ballbot("goto"), nodes=10, options=options)
    for w in words:
        assert w in str(info.value)
    with pytest.raises(ValueError):
        ipopt.check_options(options)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
@pytest.mark.parametrize("key, value", [("tol", 1e-3), ("max_iter", 5)])
def test_tol_and_max_iter_only_as_arguments(solver, key, value):
    with pytest.raises(ValueError) as info:
        rt.solve(rt.tasks.ballbot("goto"), nodes=10, solver=solver, options={key: value})
    assert f"options['{key}']" in str(info.value) and f"{key}=" in str(info.value)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
@pytest.mark.parametrize("max_iter", [0, 2**31, 10**20, 2.0, True])
def test_max_iter_out_of_range_is_a_value_error(solver, max_iter):
    with pytest.raises(ValueError, match="max_iter"):
        rt.solve(rt.tasks.ballbot("goto"), nodes=10, solver=solver, max_iter=max_iter)


def test_ipopt_ctrl_c_returns_an_interrupted_solution(ctrl_c_inside):
    # two_obstacles_bounds from the zero guess takes IPOPT hundreds of iterations.
    ctrl_c_inside("solve_ipopt")
    before = signal.getsignal(signal.SIGINT)
    sol = rt.solve(rt.tasks.ballbot("two_obstacles_bounds"), nodes=100, init="zero")
    assert sol.status == "interrupted" and not sol.success
    # Stopped at the end of an iteration; the iterate is usable.
    assert 0 < sol.iterations < 3000
    assert sol.y.shape == (sol.transcription.n,) and np.all(np.isfinite(sol.y))
    assert signal.getsignal(signal.SIGINT) is before
