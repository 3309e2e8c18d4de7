"""The transcription + IPOPT path end to end: convergence, KKT, regression pins, errors."""

import json

import numpy as np
import pytest
from kkt_check import kkt_residual

import rusttraj as rt
from rusttraj.benchmark.metrics import passes

# Pinned observations (IPOPT 3.14, MUMPS, cyipopt-wheels' build): (iterations, objective).
# The objective is a property of the local minimum and is pinned tightly. The iteration
# count is not: IPOPT's path depends on the CPU, the BLAS kernel and the MUMPS ordering
# (one_obstacle took 32 iterations on one machine and 25 on another), so the reference
# count only bounds it loosely, at twice the value observed.
PINNED = {
    ("goto", "hermite_simpson"): (10, 51.9772),
    ("one_obstacle", "hermite_simpson"): (32, 54.0061),
    ("two_obstacles", "hermite_simpson"): (24, 63.0362),
}


@pytest.fixture(scope="module")
def solved():
    out = {}
    for task in ("goto", "one_obstacle", "two_obstacles"):
        out[task] = rt.solve(
            rt.tasks.ballbot(task), scheme="hermite_simpson", nodes=100, init="linear"
        )
    return out


@pytest.mark.parametrize("task", ["goto", "one_obstacle", "two_obstacles"])
def test_ballbot_hermite_simpson_converges(solved, task):
    sol = solved[task]
    assert sol.success and sol.status == "solve_succeeded"
    assert sol.max_defect <= 1e-6 and sol.terminal_error <= 1e-6
    assert sol.max_violation <= 1e-6
    iters, objective = PINNED[(task, "hermite_simpson")]
    assert 1 <= sol.iterations <= 2 * iters, "loose bound: counts vary with CPU/BLAS/MUMPS"
    assert sol.objective == pytest.approx(objective, rel=1e-5)
    assert sol.T == pytest.approx(3.5, abs=1e-6), "optima at T_max (docs/ballbot.md 6.3)"
    assert kkt_residual(sol) < 1e-5
    # the objective reported by IPOPT is the scheme's quadrature at the returned point
    assert sol.transcription.objective(sol.y) == pytest.approx(sol.objective, rel=1e-12)


def test_two_obstacles_from_linear_is_the_slalom(solved):
    assert passes(solved["one_obstacle"]) == "R"
    assert passes(solved["two_obstacles"]) == "RL"


def test_timings_add_up(solved):
    sol = solved["goto"]
    assert set(sol.timings) == {
        "evaluation",
        "hessian",
        "ipopt_callback_overhead",
        "ipopt_internal",
    }
    assert sum(sol.timings.values()) == pytest.approx(sol.solve_time, rel=1e-9)
    # the Rust callbacks' own bookkeeping (structures, the Ctrl-C check): not zero, and a
    # small part of the solve. Measured well under 1 ms a solve on a quiet machine; the
    # bound is loose because a preempted callback on a loaded machine charges its wait
    # here, while misfiled IPOPT or derivative time would exceed it.
    t = sol.timings
    assert 0.0 < t["ipopt_callback_overhead"] < 0.5 * sol.solve_time


def test_incremental_init_from_previous_task(solved):
    prev = solved["one_obstacle"]
    sol = rt.solve(
        rt.tasks.ballbot("two_obstacles"), scheme="hermite_simpson", nodes=100, init=prev
    )
    assert sol.init == "incremental" and sol.success
    assert sol.max_defect <= 1e-6


@pytest.mark.parametrize("scheme", ["trapezoidal", "hermite_simpson"])
def test_quadrotor_converges_at_n50(scheme):
    sol = rt.solve(rt.tasks.quadrotor(), scheme=scheme, nodes=50, init="zero")
    assert sol.success, sol.status
    # docs/quadrotor.md 6.1: J ~ 54 family (either mirror side), T ~ 4.19 / 4.18
    ref = {"trapezoidal": 54.3338, "hermite_simpson": 54.0563}[scheme]
    assert sol.objective == pytest.approx(ref, rel=2e-5)
    assert 4.1 < sol.T < 4.3
    assert sol.max_violation <= 1e-5


def test_solution_round_trips_losslessly(solved):
    sol = solved["goto"]
    d = json.loads(json.dumps(sol.to_dict()))
    back = rt.Solution.from_dict(d)
    np.testing.assert_array_equal(back.y, sol.y)
    assert back.objective == sol.objective and back.status == sol.status
    assert back.max_defect == sol.max_defect


def test_interpolant_passes_through_the_nodes(solved):
    sol = solved["two_obstacles"]
    x, u = sol.interpolate(sol.t)
    np.testing.assert_allclose(x, sol.x, atol=1e-12)
    np.testing.assert_allclose(u, sol.u, atol=1e-12)
    # cubic Hermite: the derivative at the nodes is f(x_k, u_k)
    h = 1e-6
    t = sol.t[10]
    xp, _ = sol.interpolate(t + h)
    xm, _ = sol.interpolate(t - h)
    np.testing.assert_allclose(
        (xp - xm)[0] / (2 * h), sol.problem.model.f(sol.x[10], sol.u[10]), atol=1e-5
    )


def test_violations_report_names_rows():
    sol = rt.solve(
        rt.tasks.ballbot("two_obstacles"), scheme="trapezoidal", nodes=30, init="linear", max_iter=2
    )
    assert not sol.success and sol.status == "maximum_iterations_exceeded"
    report = sol.violations(top=5)
    assert report and all(v > 0 for _, v in report)
    assert any("defect, interval" in name or "obstacle" in name for name, _ in report)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"scheme": "rk4"}, ["scheme", "hermite_simpson"]),
        ({"nodes": 1}, ["nodes", ">= 2"]),
        ({"init": "random"}, ["init", "zero", "linear"]),
        ({"solver": "snopt"}, ["solver", "ipopt", "sqp"]),
        ({"tol": float("nan")}, ["tol"]),
        ({"options": {"no_such_option": 1}}, ["no_such_option"]),
    ],
)
def test_bad_solve_arguments(kwargs, words):
    with pytest.raises(ValueError) as info:
        rt.solve(rt.tasks.ballbot("goto"), **{"nodes": 10, **kwargs})
    for w in words:
        assert w in str(info.value)


def test_bad_problem_arguments():
    with pytest.raises(ValueError, match="task.*goto"):
        rt.tasks.ballbot("slalom")
    m = rt.Ballbot()
    with pytest.raises(ValueError, match="t_bounds"):
        rt.Problem(m, np.zeros(10), np.zeros(10), np.ones(10), np.ones(3), t_bounds=(3.0, 1.0))
    with pytest.raises(ValueError, match="x_goal"):
        rt.Problem(m, np.zeros(10), [np.inf] * 10, np.ones(10), np.ones(3))  # NaN is a free state
    with pytest.raises(ValueError, match="Q"):
        rt.Problem(m, np.zeros(10), np.zeros(10), np.ones(9), np.ones(3))
    # another N or scheme is re-gridded (tests/test_replan.py); another model is refused
    small = rt.solve(rt.tasks.ballbot("goto"), nodes=10, scheme="trapezoidal")
    with pytest.raises(ValueError, match="init.*model"):
        rt.solve(rt.tasks.quadrotor(), nodes=20, init=small)


def test_custom_problem_matches_the_preset():
    preset = rt.tasks.ballbot("one_obstacle")
    custom = rt.Problem(
        rt.Ballbot(),
        preset.x_init,
        preset.x_goal,
        np.diag(preset.Q),
        preset.R,
        t_bounds=(1.0, 3.5),
        obstacles=[(0.10, 1.00, 0.30)],
        t_init=2.25,
    )
    a = rt.solve(preset, scheme="trapezoidal", nodes=30)
    b = rt.solve(custom, scheme="trapezoidal", nodes=30)
    assert a.objective == b.objective


def test_paper_observation_zero_guess_finds_another_minimum_on_two_obstacles():
    """From the zero guess IPOPT passes both obstacles on the same side (RR), a worse local
    minimum than the slalom (RL, J = 63.36) it finds from the linear guess."""
    sol = rt.solve(rt.tasks.ballbot("two_obstacles"), scheme="trapezoidal", nodes=100, init="zero")
    assert sol.success
    assert passes(sol) == "RR"
    assert sol.objective == pytest.approx(75.112173, rel=1e-5)


def test_paper_observation_two_obstacles_bounds_fails_from_zero():
    sol = rt.solve(
        rt.tasks.ballbot("two_obstacles_bounds"), scheme="trapezoidal", nodes=100, init="zero"
    )
    # The failure is the observation; which failure status IPOPT reports depends on its
    # path (restoration phase, BLAS, MUMPS ordering), so any unsuccessful status passes.
    assert not sol.success
    assert sol.status != "solve_succeeded" and sol.max_violation > 1e-6


# docs/quadrotor.md 6.1 reference optima per side (x-first: px > py along the path).
QUADROTOR_REF = {
    ("trapezoidal", 75): {"x-first": 54.190456188480, "y-first": 54.190434907497},
    ("hermite_simpson", 75): {"x-first": 54.035534313881, "y-first": 54.035076436970},
}


@pytest.mark.parametrize("scheme", ["trapezoidal", "hermite_simpson"])
def test_quadrotor_n75_matches_the_reference_optimum_of_its_side(scheme):
    sol = rt.solve(rt.tasks.quadrotor(), scheme=scheme, nodes=75, init="zero")
    assert sol.success
    side = "x-first" if np.mean(sol.x[:, 0] - sol.x[:, 1]) > 0 else "y-first"
    assert sol.objective == pytest.approx(QUADROTOR_REF[(scheme, 75)][side], rel=1e-6)


@pytest.mark.parametrize("scheme", ["euler", "trapezoidal", "hermite_simpson"])
def test_one_call_evaluation_equals_the_separate_calls(scheme):
    tr = rt.tasks.ballbot("two_obstacles").transcribe(scheme, 60)
    y = np.asarray(tr.initial_guess("linear")) + np.random.default_rng(1).normal(
        scale=0.1, size=tr.n
    )
    grad, g = np.zeros(tr.n), np.zeros(tr.m)
    jac = np.zeros(len(tr.jacobian_structure()[0]))
    f = tr.evaluate(y, grad, g, jac)
    # a fresh transcription, so nothing is reused from the call above
    ref = rt.tasks.ballbot("two_obstacles").transcribe(scheme, 60)
    grad_ref, g_ref, jac_ref = np.zeros_like(grad), np.zeros_like(g), np.zeros_like(jac)
    ref.gradient(y, grad_ref)
    ref.constraints(y, g_ref)
    ref.jacobian_values(y, jac_ref)
    assert f == ref.objective(y)
    np.testing.assert_array_equal(grad, grad_ref)
    np.testing.assert_array_equal(g, g_ref)
    np.testing.assert_array_equal(jac, jac_ref)
    with pytest.raises(ValueError, match=r"jac: expected shape"):
        tr.evaluate(y, grad, g, jac[:-1])
