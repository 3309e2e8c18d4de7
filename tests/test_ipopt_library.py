"""IPOPT driven from Rust through its C interface on each libipopt build (CasADi's,
cyipopt-wheels'): the same minimum, the timing breakdown, and errors for a bad library,
bad options or bad starting multipliers."""

import os

import numpy as np
import pytest
from kkt_check import kkt_residual

import rusttraj as rt
from rusttraj import _core
from rusttraj.benchmark.metrics import passes
from rusttraj.ipopt_library import default_library, library_path

LIBRARIES = ["cyipopt"] + (["casadi"] if default_library() == "casadi" else [])


@pytest.fixture(scope="module")
def default_one_obstacle():
    return rt.solve(rt.tasks.ballbot("one_obstacle"), scheme="hermite_simpson", nodes=60)


@pytest.mark.parametrize("library", LIBRARIES)
def test_every_build_finds_the_same_minimum(library, default_one_obstacle):
    ref = default_one_obstacle
    sol = rt.solve(
        rt.tasks.ballbot("one_obstacle"),
        scheme="hermite_simpson",
        nodes=60,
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
    # The callbacks' own bookkeeping is a small part of the solve; bounded by half of it,
    # not by a ratio to the evaluations, which a preempted callback on a loaded machine
    # exceeds (1.9 against 10.5 ms of evaluations at load 7).
    assert 0.0 < t["ipopt_callback_overhead"] < 0.5 * sol.solve_time


def test_iteration_limit_is_a_status():
    sol = rt.solve(rt.tasks.ballbot("goto"), nodes=30, max_iter=2)
    assert sol.status == "maximum_iterations_exceeded" and not sol.success
    assert sol.iterations == 2


@pytest.mark.parametrize(
    "option, status",
    [("max_wall_time", "maximum_walltime_exceeded"), ("max_cpu_time", "maximum_cputime_exceeded")],
)
def test_time_limits_are_statuses(option, status):
    # two_obstacles_bounds from the zero guess takes IPOPT hundreds of iterations.
    prob = rt.tasks.ballbot("two_obstacles_bounds")
    sol = rt.solve(prob, nodes=100, init="zero", options={option: 0.05})
    assert sol.status == status and not sol.success
    assert np.all(np.isfinite(sol.y))


@pytest.mark.parametrize("library", LIBRARIES)
def test_an_infeasible_problem_is_detected(library):
    # Two nodes cannot reach a goal at rest 1 m away with zero rates at both ends.
    sol = rt.solve(
        rt.tasks.ballbot("goto"), nodes=2, scheme="trapezoidal", options={"ipopt_library": library}
    )
    assert sol.status == "infeasible_problem_detected" and not sol.success


def test_an_infinite_gradient_is_a_status():
    ca = pytest.importorskip("casadi")
    model = rt.Model.from_casadi(lambda x, u: ca.vertcat(x[1], u[0]), nx=2, nu=1)
    # d sqrt(x)/dx is infinite at the zero guess's x = 0
    problem = rt.Problem(
        model, [0, 0], [1, 0], t_bounds=(1, 1), running_cost=lambda x, u: ca.sqrt(x[0]) + u[0] ** 2
    )
    sol = rt.solve(problem, nodes=5, init="zero", max_iter=50)
    assert sol.status == "invalid_number_detected" and not sol.success


def test_bad_library_and_options_are_errors_naming_them():
    prob = rt.tasks.ballbot("goto")
    with pytest.raises(ValueError, match=r"ipopt_library.*neither"):
        rt.solve(prob, nodes=10, options={"ipopt_library": "/no/such"})
    # a shared library without IPOPT's C interface: the compiled rusttraj core itself
    core = rt._core.__file__
    with pytest.raises(ValueError, match=r"has no CreateIpoptProblem"):
        rt.solve(prob, nodes=10, options={"ipopt_library": core})
    with pytest.raises(ValueError, match=r"options\['no_such_option'\]: IPOPT rejected"):
        rt.solve(prob, nodes=10, options={"no_such_option": 1})
    with pytest.raises(ValueError, match=r"options\['mu_init'\]: IPOPT rejected -1.0"):
        rt.solve(prob, nodes=10, options={"mu_init": -1.0})
    with pytest.raises(ValueError, match=r"options\['sb'\].*'yes' or 'no'"):
        rt.solve(prob, nodes=10, options={"sb": True})


def test_options_refused_when_the_solve_starts_are_an_error():
    # Accepted one by one, refused by IPOPT's set-up: no HSL library is installed here.
    with pytest.raises(ValueError, match=r"invalid_option.*print_level=5"):
        rt.solve(rt.tasks.ballbot("goto"), nodes=10, options={"linear_solver": "ma27"})
    with pytest.raises(ValueError, match=r"invalid_option"):
        rt.solve(rt.tasks.ballbot("goto"), nodes=10, options={"output_file": "/no/such/dir/x"})


def test_library_paths_are_found():
    for library in LIBRARIES:
        assert os.path.isfile(library_path(library))
    assert library_path(library_path("cyipopt")) == library_path("cyipopt")


def test_check_returns_options_in_ipopts_types():
    path = library_path(default_library())
    typed = _core.check_ipopt_options(path, {"max_cpu_time": 20, "max_soc": 4.0, "sb": "yes"})
    assert typed == {"max_cpu_time": 20.0, "max_soc": 4, "sb": "yes"}
    assert type(typed["max_cpu_time"]) is float and type(typed["max_soc"]) is int


def test_a_repeated_option_set_is_not_checked_again(monkeypatch):
    from rusttraj import ipopt

    # Start from empty caches: other tests check settings in the same process.
    monkeypatch.setattr(ipopt, "_ACCEPTED", {})
    monkeypatch.setattr(ipopt, "_ACCEPTED_SETS", {})
    path = library_path(default_library())
    options = {"max_cpu_time": 20, "max_soc": 4.0, "mu_init": 1e-3, "sb": "yes"}
    first = ipopt.checked_options(options, path)
    checks, check = [], _core.check_ipopt_options
    monkeypatch.setattr(_core, "check_ipopt_options", lambda *a: checks.append(a) or check(*a))
    again = ipopt.checked_options(dict(options), path)
    assert again == first and checks == []
    again["sb"] = "no"  # the caller's copy: the kept set is not changed through it
    assert ipopt.checked_options(options, path)["sb"] == "yes"
    # The same values in the other number type: another set, whose new settings IPOPT
    # checks (and types) once.
    other = ipopt.checked_options({**options, "max_cpu_time": 20.0, "max_soc": 4}, path)
    assert other == first and [c[1] for c in checks] == [{"max_cpu_time": 20.0, "max_soc": 4}]
    assert type(other["max_cpu_time"]) is float and type(other["max_soc"]) is int
    with pytest.raises(ValueError, match=r"options\['mu_init'\]: IPOPT rejected -1.0"):
        ipopt.checked_options({**options, "mu_init": -1.0}, path)
    with pytest.raises(ValueError, match=r"options\['mu_init'\]: IPOPT rejected -1.0"):
        ipopt.checked_options({**options, "mu_init": -1.0}, path)


def test_a_kept_problem_runs_only_the_same_bounds_and_options_again(tmp_path):
    from rusttraj.ipopt import checked_options, default_settings

    problem = rt.tasks.ballbot("one_obstacle")
    path = library_path(default_library())
    settings = checked_options(default_settings(1e-6, 3000), path)
    pushed = problem.x_init.copy()
    pushed[1] += 0.2
    cx, cy, rho = problem.obstacles[0]
    cases = [
        (problem, settings),
        (problem.replace(obstacles=[(cx + 0.05, cy, rho)]), settings),  # same bounds
        (problem.replace(x_init=pushed), settings),  # other bounds: a new problem
        (problem.replace(x_init=pushed), {**settings, "mu_init": 0.01}),  # other options
        (problem.replace(x_init=pushed), {**settings, "mu_init": 0.01}),
        (problem, {**settings, "output_file": str(tmp_path / "ipopt.out")}),  # never kept
        (problem, {**settings, "output_file": str(tmp_path / "ipopt.out")}),
    ]
    kept = _core.KeptIpoptProblem()
    reuses = []
    for p, options in cases:
        tr = p.transcribe("hermite_simpson", 20)
        y0 = tr.initial_guess("linear").tolist()
        again = _core.solve_ipopt(tr, path, y0, options, kept=kept)
        fresh = _core.solve_ipopt(p.transcribe("hermite_simpson", 20), path, y0, options)
        assert again.success and again.iterations == fresh.iterations
        np.testing.assert_array_equal(again.y, fresh.y)
        reuses.append(kept.reuses)
    assert reuses == [0, 1, 1, 1, 2, 2, 2]


def test_starting_multipliers_are_checked():
    tr = rt.tasks.ballbot("goto").transcribe("hermite_simpson", 20)
    y0 = tr.initial_guess("linear").tolist()
    path = library_path(default_library())
    with pytest.raises(ValueError, match="give all three or none"):
        _core.solve_ipopt(tr, path, y0, {}, [0.0] * tr.m)
    with pytest.raises(ValueError, match=f"z_hi: expected {tr.n} entries, got 3"):
        _core.solve_ipopt(tr, path, y0, {}, [0.0] * tr.m, [0.0] * tr.n, [0.0] * 3)
