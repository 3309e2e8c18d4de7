"""Solver "ipopt_native": IPOPT driven from Rust through its C interface, on CasADi's and
on cyipopt-wheels' libipopt, against the cyipopt path on the same NLPs."""

import os

import numpy as np
import pytest
from kkt_check import kkt_residual

import rusttraj as rt
from rusttraj import _core
from rusttraj.benchmark.metrics import passes
from rusttraj.ipopt_native import default_library, library_path

LIBRARIES = ["cyipopt"] + (["casadi"] if default_library() == "casadi" else [])


@pytest.fixture(scope="module")
def cyipopt_one_obstacle():
    return rt.solve(rt.tasks.ballbot("one_obstacle"), scheme="hermite_simpson", nodes=60)


@pytest.mark.parametrize("library", LIBRARIES)
def test_same_minimum_as_the_cyipopt_path(library, cyipopt_one_obstacle):
    ref = cyipopt_one_obstacle
    sol = rt.solve(
        rt.tasks.ballbot("one_obstacle"),
        scheme="hermite_simpson",
        nodes=60,
        solver="ipopt_native",
        options={"ipopt_library": library},
    )
    assert sol.success and sol.status == "solve_succeeded"
    assert sol.objective == pytest.approx(ref.objective, rel=1e-8)
    assert passes(sol) == passes(ref) == "R"
    assert sol.max_defect <= 1e-6 and sol.max_violation <= 1e-6
    assert kkt_residual(sol) < 1e-5
    # loose: MUMPS builds and orderings differ between the libraries
    assert 1 <= sol.iterations <= 2 * ref.iterations
    t = sol.timings
    assert set(t) == {"evaluation", "hessian", "ipopt_callback_overhead", "ipopt_internal"}
    assert sum(t.values()) == pytest.approx(sol.solve_time, rel=1e-9)
    assert 0.0 < t["ipopt_callback_overhead"] < 0.1 * (t["evaluation"] + t["hessian"])


@pytest.mark.parametrize("scheme, ref", [("trapezoidal", 54.3338), ("hermite_simpson", 54.0563)])
def test_quadrotor_from_zero_reaches_the_reference_optimum(scheme, ref):
    sol = rt.solve(
        rt.tasks.quadrotor(), scheme=scheme, nodes=50, init="zero", solver="ipopt_native"
    )
    assert sol.success, sol.status
    assert sol.objective == pytest.approx(ref, rel=2e-5)  # docs/quadrotor.md 6.1, either side


def test_iteration_limit_is_a_status():
    sol = rt.solve(rt.tasks.ballbot("goto"), nodes=30, solver="ipopt_native", max_iter=2)
    assert sol.status == "maximum_iterations_exceeded" and not sol.success
    assert sol.iterations == 2


def test_bad_library_and_options_are_errors_naming_them():
    prob = rt.tasks.ballbot("goto")
    with pytest.raises(ValueError, match=r"ipopt_library.*neither"):
        rt.solve(prob, nodes=10, solver="ipopt_native", options={"ipopt_library": "/no/such"})
    # a shared library without IPOPT's C interface: the compiled rusttraj core itself
    core = rt._core.__file__
    with pytest.raises(ValueError, match=r"has no CreateIpoptProblem"):
        rt.solve(prob, nodes=10, solver="ipopt_native", options={"ipopt_library": core})
    with pytest.raises(ValueError, match=r"options\['no_such_option'\]: IPOPT rejected"):
        rt.solve(prob, nodes=10, solver="ipopt_native", options={"no_such_option": 1})
    with pytest.raises(ValueError, match=r"options\['mu_init'\]: IPOPT rejected"):
        rt.solve(prob, nodes=10, solver="ipopt_native", options={"mu_init": -1.0})
    with pytest.raises(ValueError, match=r"options\['sb'\].*'yes' or 'no'"):
        rt.solve(prob, nodes=10, solver="ipopt_native", options={"sb": True})


def test_library_paths_are_found():
    for library in LIBRARIES:
        assert os.path.isfile(library_path(library))
    assert library_path(library_path("cyipopt")) == library_path("cyipopt")


def test_ctrl_c_stops_the_solve_with_status_interrupted(ctrl_c_inside):
    # two_obstacles_bounds from the zero guess takes IPOPT hundreds of iterations.
    ctrl_c_inside("solve_ipopt_native")
    sol = rt.solve(
        rt.tasks.ballbot("two_obstacles_bounds"), nodes=100, solver="ipopt_native", init="zero"
    )
    assert sol.status == "interrupted" and not sol.success
    assert np.all(np.isfinite(sol.y))


def test_numbers_are_converted_to_the_options_type():
    # max_cpu_time is a real option given as an int; print_frequency_iter an integer
    # option given as a float: both are accepted, as on the cyipopt path.
    prob = rt.tasks.ballbot("goto")
    options = {"max_cpu_time": 20, "print_frequency_iter": np.float64(2.0)}
    sol = rt.solve(prob, nodes=10, solver="ipopt_native", options=options)
    assert sol.success


def test_starting_multipliers_are_checked():
    tr = rt.tasks.ballbot("goto").transcribe("hermite_simpson", 20)
    y0 = tr.initial_guess("linear").tolist()
    path = library_path(default_library())
    with pytest.raises(ValueError, match="give all three or none"):
        _core.solve_ipopt_native(tr, path, y0, {}, [0.0] * tr.m)
    with pytest.raises(ValueError, match=f"z_hi: expected {tr.n} entries, got 3"):
        _core.solve_ipopt_native(tr, path, y0, {}, [0.0] * tr.m, [0.0] * tr.n, [0.0] * 3)
