"""Defects of the hardening review, one test each: absurd sizes and aliased buffers are
clean exceptions (never an abort or a PanicException), metrics do not pass on bad data,
failed plans are not stabilised as if solved, the closed loop saturates, and `import
rusttraj` does not pull in the plotting or scipy stacks."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import rusttraj as rt
from rusttraj.simulate import accuracy, simulate
from rusttraj.tvlqr import tvlqr


def run_python(code: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """`code` in a fresh interpreter (an abort there cannot take the test run down)."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def goto():
    return rt.solve(rt.tasks.ballbot("goto"), scheme="trapezoidal", nodes=30)


# Item 4: aborts and panics.


@pytest.mark.parametrize("nodes", [10**12, 2**62, 2**64 - 1, 2**64, 10**30])
def test_absurd_node_counts_are_value_errors_naming_nodes(nodes):
    with pytest.raises(ValueError, match=r"^nodes: ") as info:
        rt.solve(rt.tasks.ballbot("goto"), nodes=nodes)
    assert str(nodes) in str(info.value)


def test_node_count_message_gives_the_implied_size():
    with pytest.raises(ValueError) as info:
        rt.tasks.ballbot("goto").transcribe("hermite_simpson", 10**12)
    assert "13000000000001 variables" in str(info.value) and "iB" in str(info.value)


def test_cli_with_absurd_nodes_exits_cleanly():
    proc = subprocess.run(
        [sys.executable, "-m", "rusttraj", "solve", "ballbot/goto", "--nodes", "1000000000000"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode > 0, proc.returncode  # an abort is -6 (SIGABRT)
    assert "nodes: 1000000000000 nodes" in proc.stderr
    assert "memory allocation" not in proc.stderr


def test_huge_jacobian_batch_under_a_memory_limit_is_a_memory_error():
    # 3e6 points: A alone needs 2.2 GiB; under a 3 GiB address-space limit the second
    # result cannot be allocated. Before, Rust aborted the process ("memory allocation
    # failed", exit 134).
    proc = run_python(
        """
        import resource
        import numpy as np
        import rusttraj as rt
        m = rt.Ballbot()
        x, u = np.zeros((3 * 10**6, 10)), np.zeros((3 * 10**6, 3))
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, resource.RLIM_INFINITY))
        try:
            m.jacobians(x, u)
        except MemoryError as exc:
            print("MemoryError:", exc)
        else:
            print("allocated")
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("MemoryError"), proc.stdout
    assert "K = 3000000" in proc.stdout or "Unable to allocate" in proc.stdout


def test_aliased_in_and_out_arrays_are_value_errors(goto):
    tr = goto.transcription
    y = goto.y.copy()
    hess = np.zeros(len(tr.hessian_structure()[0]))
    lam = np.zeros(tr.m)
    calls = [
        lambda: tr.gradient(y, y),
        lambda: tr.constraints(y, y[: tr.m]),
        lambda: tr.jacobian_values(y, y[:1]),
        lambda: tr.hessian_values(y, 1.0, lam, lam[:0]),
        lambda: tr.hessian_values(hess[: tr.n], 1.0, lam, hess),
    ]
    for call in calls:
        try:
            call()
        except Exception as exc:  # a PanicException is a BaseException and escapes this
            assert isinstance(exc, ValueError) and "out:" in str(exc), repr(exc)
        else:
            pytest.fail("aliased buffers were accepted")
    read_only = np.zeros(tr.n)
    read_only.flags.writeable = False
    with pytest.raises(ValueError, match="out: expected a writable"):
        tr.gradient(y, read_only)
    out = np.zeros(tr.n)
    tr.gradient(y, out)  # separate buffers still work
    assert np.all(np.isfinite(out)) and np.any(out != 0)


def test_dense_bfgs_sqp_at_1000_nodes_is_a_value_error():
    with pytest.raises(ValueError, match=r"bfgs.*13001 x 13001.*exact"):
        rt.solve(rt.tasks.ballbot("goto"), nodes=1000, solver="sqp", options={"hessian": "bfgs"})


# Item 5: checks that pass on bad data.


def _with_y(sol, y, success=True):
    return rt.Solution(
        problem=sol.problem,
        scheme=sol.scheme,
        nodes=sol.nodes,
        solver=sol.solver,
        y=y,
        success=success,
        status=sol.status,
        iterations=sol.iterations,
        objective=sol.objective,
        setup_time=0.0,
        solve_time=0.0,
    )


def test_nan_in_y_propagates_to_every_metric(goto):
    y = goto.y.copy()
    y[13 * 7 + 3] = np.nan
    bad = _with_y(goto, y)
    assert np.isnan(bad.max_defect) and np.isnan(bad.max_violation)
    assert not bad.success
    name, value = bad.violations(top=1)[0]
    assert np.isnan(value) and "interval" in name
    y = goto.y.copy()
    y[-2] = np.nan  # the last input: no defect sees it under this scheme's last node
    assert np.isnan(_with_y(goto, y).max_violation)


def test_goal_outside_the_state_bounds_is_rejected_at_build():
    p = rt.tasks.ballbot("goto")
    with pytest.raises(ValueError) as info:
        rt.Problem(p.model, p.x_init, p.x_goal, p.Q, p.R, state_bounds=(-np.ones(10), np.ones(10)))
    for word in ["x_goal", "th_x", "= 8", "state_bounds", "[-1, 1]"]:
        assert word in str(info.value)
    lo = -np.ones(10)
    lo[0] = 0.5
    with pytest.raises(ValueError, match=r"x_init: component 0 \(phi_r\)"):
        rt.Problem(p.model, p.x_init, p.x_goal, p.Q, p.R, state_bounds=(lo, np.full(10, 30.0)))


def test_max_violation_includes_the_variable_bounds(goto):
    y = goto.y.copy()
    y[-1] *= 1.5  # dT beyond its upper bound
    y[13 * 4 + 11] = 1e3  # an input, unbounded in this task: no violation
    bad = _with_y(goto, y)
    dt_hi = goto.transcription.variable_bounds()[1][-1]
    assert bad.max_violation >= y[-1] - dt_hi > 0
    report = dict(bad.violations(top=10**6))
    assert report["bound, dT"] == pytest.approx(y[-1] - dt_hi)
    assert not any(name.endswith("tau2") and "bound" in name for name in report)
    bounded = rt.solve(rt.tasks.ballbot("two_obstacles_bounds"), scheme="trapezoidal", nodes=20)
    y = bounded.y.copy()
    y[13 * 3 + 10] = 3.5  # tau1 at node 3 over its bound of 3 N m
    report = dict(_with_y(bounded, y).violations(top=10**6))
    assert report["bound, node 3, tau1"] == pytest.approx(0.5)


def test_duration_is_reported_within_its_bounds_at_200_nodes():
    # IPOPT relaxes the bound on dT by 1e-8, which (N - 1) = 199 intervals turned into
    # T = t_max + 2e-6 s; the solution is projected back onto the bounds.
    sol = rt.solve(rt.tasks.ballbot("goto"), scheme="trapezoidal", nodes=200)
    lo, hi = sol.transcription.variable_bounds()
    assert sol.success
    assert np.all(sol.y >= lo) and np.all(sol.y <= hi)
    assert sol.T <= sol.problem.t_bounds[1]
    assert sol.T == pytest.approx(3.5, abs=1e-9)
    assert sol.objective == sol.transcription.objective(sol.y)
    assert sol.max_violation <= 1e-6


@pytest.fixture(scope="module")
def failed():
    sol = rt.solve(rt.tasks.ballbot("one_obstacle"), scheme="trapezoidal", nodes=30, max_iter=3)
    assert not sol.success
    return sol


def test_failed_plan_is_not_stabilised_or_scored(failed):
    ctrl = tvlqr(failed)
    assert ctrl.status == "plan_not_solved" and not ctrl.ok
    assert np.all(np.isnan(ctrl.K(0.5)))
    acc = accuracy(failed)
    assert acc.mse is None and acc.status == "plan_not_solved"
    assert simulate(failed, ctrl).status == "controller_failed"
    forced = tvlqr(failed, require_solved=False)
    assert forced.status == "ok"
    assert accuracy(failed, forced).status == "plan_not_solved"


def test_plot_of_a_failed_plan_is_marked(failed, goto):
    title = rt.plot.states(failed).texts[0].get_text()
    assert "NOT SOLVED" in title and failed.status in title
    assert "NOT SOLVED" not in rt.plot.states(goto).texts[0].get_text()


def test_cli_plot_of_a_failed_plan_says_so(tmp_path):
    # Two nodes cannot reach a goal at rest 1 m away with zero rates at both ends: the
    # kinematic defect rows are infeasible whatever the solver does.
    proc = subprocess.run(
        [sys.executable, "-m", "rusttraj", "solve", "ballbot/goto", "--nodes", "2"]
        + ["--scheme", "trapezoidal", "--plot", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr  # not solved
    assert "TVLQR         plan_not_solved" in proc.stdout
    assert "TVLQR         ok" not in proc.stdout
    assert (tmp_path / "path.png").exists()


# Item 9: the closed loop and interpolation.


@pytest.fixture(scope="module")
def bounded_plan():
    sol = rt.solve(rt.tasks.ballbot("two_obstacles_bounds"), scheme="hermite_simpson", nodes=40)
    assert sol.success
    return sol


def test_simulate_saturates_at_the_input_bounds(bounded_plan):
    sol = bounded_plan
    ctrl = tvlqr(sol)
    x0 = sol.x[0].copy()
    x0[2] = 0.15  # pitched: the feedback asks for more than the 3 N m the wheels have
    lo, hi = sol.problem.input_bounds
    clipped = simulate(sol, ctrl, x0=x0)
    free = simulate(sol, ctrl, x0=x0, saturate=False)
    reached = np.all(np.isfinite(clipped.u), axis=1)
    assert np.all(clipped.u[reached] >= lo) and np.all(clipped.u[reached] <= hi)
    assert np.any(np.isclose(np.abs(clipped.u[reached]), 3.0))
    assert np.nanmax(np.abs(free.u)) > 3.0 + 1e-3
    # a plan without input bounds is not clipped
    goto = rt.solve(rt.tasks.ballbot("goto"), scheme="hermite_simpson", nodes=30)
    a = simulate(goto, tvlqr(goto))
    b = simulate(goto, tvlqr(goto), saturate=False)
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("name, value", [("m_t", 1e308), ("m_t", 1e-300), ("g", 1e12)])
def test_parameters_that_overflow_f_are_rejected_with_their_range(name, value):
    with pytest.raises(ValueError, match=rf"'{name}' = .* outside its plausible range \["):
        rt.Ballbot(params={name: value})


def test_parameters_at_the_edge_of_their_range_keep_f_finite():
    x = np.array([0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0])
    for name, default in rt.Ballbot().params.items():
        for factor in (1e-3, 1e3):
            f = rt.Ballbot(params={name: default * factor}).f(x, [0.5, -1.0, 2.0])
            assert np.all(np.isfinite(f)), (name, factor)


@pytest.mark.parametrize("t", [np.nan, [0.1, np.nan]])
def test_interpolate_nan_is_a_value_error(goto, t):
    with pytest.raises(ValueError, match="t: times must not be NaN"):
        goto.interpolate(t)


def test_interpolate_rejects_2d_times(goto):
    with pytest.raises(ValueError, match="1-D"):
        goto.interpolate(np.zeros((2, 2)))


# Item 10: start-up.


def test_import_and_help_do_not_load_matplotlib_scipy_or_casadi():
    probe = "import sys; print(sorted(m for m in ('matplotlib', 'scipy', 'casadi') if m in sys.modules))"
    proc = run_python(f"import rusttraj\n{probe}")
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", proc.stdout + proc.stderr
    proc = run_python(
        f"""
        import sys
        from rusttraj import cli
        try:
            cli.main(["--help"])
        except SystemExit:
            pass
        {probe}
        """
    )
    assert proc.returncode == 0 and proc.stdout.strip().endswith("[]"), proc.stdout + proc.stderr
