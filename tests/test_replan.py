"""Warm starts from a previous solution (primal-dual when the solver and rows match, primal
otherwise), re-gridding
across nodes and schemes, and the Replanner."""

import copy

import numpy as np
import pytest
from kkt_check import kkt_residual

import rusttraj as rt
from rusttraj.benchmark.metrics import passes

NODES = 50


def moved(problem, dx=0.0, dy=0.0):
    """`problem` with its first obstacle moved by (dx, dy)."""
    (cx, cy, rho), *rest = problem.obstacles
    return problem.replace(obstacles=[(cx + dx, cy + dy, rho), *rest])


@pytest.fixture(scope="module")
def one_obstacle():
    return rt.solve(rt.tasks.ballbot("one_obstacle"), nodes=NODES)


def test_primal_dual_warm_start_beats_primal_only(one_obstacle):
    solver, base = "ipopt", one_obstacle
    assert base.success and base.bound_multipliers is not None
    problem = moved(base.problem, dx=0.05)
    cold = rt.solve(problem, nodes=NODES, solver=solver)
    primal_only = copy.copy(base)
    primal_only.multipliers = None
    primal = rt.solve(problem, nodes=NODES, solver=solver, init=primal_only)
    warm = rt.solve(problem, nodes=NODES, solver=solver, init=base)
    assert (cold.warm_start, primal.warm_start, warm.warm_start) == (
        "none",
        "primal",
        "primal_dual",
    )
    assert "no multipliers" in primal.warm_start_note
    for sol in (cold, primal, warm):
        assert sol.success
        assert sol.objective == pytest.approx(cold.objective, rel=1e-6)
        assert passes(sol) == passes(cold) == "R"
        assert kkt_residual(sol) < 1e-5
    # Loose inequalities, not pinned counts (they vary with CPU, BLAS and MUMPS ordering):
    # after a 5 cm move the previous multipliers are nearly right, which a primal-only
    # start (multipliers from a least-squares estimate, the default barrier) cannot use.
    assert warm.iterations < primal.iterations
    assert warm.iterations <= cold.iterations


def test_structure_mismatch_falls_back_to_primal(one_obstacle):
    # goto has no obstacle rows: same model, scheme and nodes, other constraint layout.
    goto = rt.tasks.ballbot("goto")
    sol = rt.solve(goto, nodes=NODES, init=one_obstacle)
    assert sol.success and sol.warm_start == "primal"
    assert "constraint rows differ" in sol.warm_start_note
    assert kkt_residual(sol) < 1e-5
    # Multipliers pass only between runs of the same solver (IPOPT's are never exactly
    # zero, so they name no working set for the SQP).
    sqp = rt.solve(one_obstacle.problem, nodes=NODES, solver="sqp", init=one_obstacle)
    assert sqp.success and sqp.warm_start == "primal" and "ipopt's" in sqp.warm_start_note
    again = rt.solve(one_obstacle.problem, nodes=NODES, init=sqp)
    assert again.success and again.warm_start == "primal" and "sqp" in again.warm_start_note
    assert again.objective == pytest.approx(one_obstacle.objective, rel=1e-6)


@pytest.fixture(scope="module")
def one_obstacle_sqp():
    return rt.solve(rt.tasks.ballbot("one_obstacle"), nodes=NODES, solver="sqp")


def test_sqp_dual_warm_start_beats_primal_only(one_obstacle_sqp):
    base = one_obstacle_sqp
    assert base.success and base.working_set is not None
    constraints, variables = base.working_set
    assert constraints.shape == (base.transcription.m,)
    assert variables.shape == (base.transcription.n,)
    problem = moved(base.problem, dx=0.05)
    cold = rt.solve(problem, nodes=NODES, solver="sqp")
    primal_only = copy.copy(base)
    primal_only.multipliers = None
    primal = rt.solve(problem, nodes=NODES, solver="sqp", init=primal_only)
    warm = rt.solve(problem, nodes=NODES, solver="sqp", init=base)
    assert (primal.warm_start, warm.warm_start) == ("primal", "primal_dual")
    for sol in (cold, primal, warm):
        assert sol.success
        assert sol.objective == pytest.approx(cold.objective, rel=1e-6)
        assert passes(sol) == passes(cold) == "R"
        assert kkt_residual(sol) < 1e-5
    # Loose inequalities, not pinned counts (they vary with CPU and BLAS): from the
    # previous multipliers the first Hessian is the Lagrangian's and the first QP is
    # solved on the previous working set, while a primal-only start has the objective's
    # Hessian and an interior-point first QP.
    assert warm.iterations < primal.iterations <= cold.iterations
    assert warm.stats["qp_iterations"] <= primal.stats["qp_iterations"]
    # The same NLP from its own solution: optimal at the start, or after one step.
    again = rt.solve(base.problem, nodes=NODES, solver="sqp", init=base)
    assert again.success and again.iterations <= 1
    assert again.objective == pytest.approx(base.objective, rel=1e-9)
    for a, b in zip(again.working_set, base.working_set, strict=True):
        np.testing.assert_array_equal(a, b)


def test_sqp_structure_mismatch_falls_back_to_primal(one_obstacle_sqp):
    two = moved(one_obstacle_sqp.problem).replace(
        obstacles=[*one_obstacle_sqp.problem.obstacles, (5.0, 5.0, 0.1)]
    )
    sol = rt.solve(two, nodes=NODES, solver="sqp", init=one_obstacle_sqp)
    assert sol.success and sol.warm_start == "primal"
    assert "constraint rows differ" in sol.warm_start_note
    assert kkt_residual(sol) < 1e-5
    back = rt.Solution.from_dict(one_obstacle_sqp.to_dict())
    for a, b in zip(back.working_set, one_obstacle_sqp.working_set, strict=True):
        np.testing.assert_array_equal(a, b)


def test_structure_key_tells_row_layouts_apart():
    one = rt.tasks.ballbot("one_obstacle")
    key = one.transcribe("hermite_simpson", NODES).structure()
    # Re-made transcriptions (new values, same rows) have equal, hashable keys.
    assert one.transcribe("hermite_simpson", NODES).structure() == key
    moved_tr = one.transcribe("hermite_simpson", NODES).with_problem(moved(one, dx=0.05)._core)
    assert moved_tr is not None and moved_tr.structure() == key
    assert len({key, moved_tr.structure()}) == 1
    shifted = one.replace(x_init=np.asarray(one.x_init) + 0.01, t_bounds=(1.0, 9.0))
    assert shifted.transcribe("hermite_simpson", NODES).structure() == key
    # Every change of the row layout changes the key, and each agrees with the row names.
    free_goal = np.array(one.x_goal, dtype=np.float64)
    free_goal[2] = np.nan
    others = [
        one.transcribe("trapezoidal", NODES),
        one.transcribe("hermite_simpson", NODES + 1),
        rt.tasks.ballbot("goto").transcribe("hermite_simpson", NODES),
        rt.tasks.ballbot("two_obstacles").transcribe("hermite_simpson", NODES),
        one.replace(x_goal=free_goal).transcribe("hermite_simpson", NODES),
        rt.tasks.quadrotor().transcribe("hermite_simpson", NODES),
    ]
    names = one.transcribe("hermite_simpson", NODES).row_names()
    for tr in others:
        assert tr.structure() != key
        assert tr.row_names() != names
    assert key != "not a key" and len({key, *(tr.structure() for tr in others)}) == 7


def test_regrid_across_nodes_and_schemes(one_obstacle):
    src = one_obstacle
    for scheme, nodes in (("hermite_simpson", 80), ("trapezoidal", 30)):
        y = src.regrid(nodes)
        t = np.linspace(0.0, src.T, nodes)
        xs, us = src.interpolate(t)
        grid = y[:-1].reshape(nodes, src.nx + src.nu)
        np.testing.assert_allclose(grid[:, : src.nx], xs, rtol=0, atol=1e-14)
        np.testing.assert_allclose(grid[:, src.nx :], us, rtol=0, atol=1e-14)
        assert y[-1] == pytest.approx(src.T / (nodes - 1), rel=1e-14)
        sol = rt.solve(src.problem, scheme=scheme, nodes=nodes, init=src)
        # IPOPT's multipliers are re-gridded with the point within a scheme, not across.
        assert sol.success
        assert sol.warm_start == ("primal_dual" if scheme == src.scheme else "primal")
        assert "re-gridded from hermite_simpson, N = 50" in sol.warm_start_note
        assert passes(sol) == "R" and kkt_residual(sol) < 1e-5
    # the states in between nodes follow the Hermite cubic, not a straight line
    mid = src.regrid(2 * NODES - 1)[:-1].reshape(-1, src.nx + src.nu)[1::2]
    chords = 0.5 * (src.x[:-1] + src.x[1:])
    assert np.max(np.abs(mid[:, : src.nx] - chords)) > 1e-6
    with pytest.raises(ValueError, match="model"):
        rt.solve(rt.tasks.quadrotor(), nodes=NODES, init=src)


@pytest.mark.parametrize(
    ("task", "nodes"), [("one_obstacle", (25, 50)), ("two_obstacles", (100, 50))]
)
def test_regridded_multipliers_take_fewer_ipopt_iterations_than_the_point_alone(task, nodes):
    problem = rt.tasks.ballbot(task)
    old, new = nodes
    src = rt.solve(problem, nodes=old)
    with_duals = rt.solve(problem, nodes=new, init=src)
    primal_only = copy.copy(src)
    primal_only.multipliers = None
    alone = rt.solve(problem, nodes=new, init=primal_only)
    assert with_duals.warm_start == "primal_dual" and alone.warm_start == "primal"
    for s in (with_duals, alone):
        assert s.success and passes(s) == passes(src) and kkt_residual(s) < 1e-5
    assert with_duals.objective == pytest.approx(alone.objective, rel=1e-7)
    # Loose, not pinned (counts vary with CPU and MUMPS): measured 4 against 12
    # (one_obstacle, 25 -> 50 nodes) and 7 against 17 (two_obstacles, 100 -> 50).
    assert with_duals.iterations < alone.iterations
    # The SQP re-grids the point only.
    sqp = rt.solve(problem, nodes=old, solver="sqp")
    assert rt.solve(problem, nodes=new, solver="sqp", init=sqp).warm_start == "primal"


def test_solution_round_trip_keeps_warm_start_fields(one_obstacle):
    sol = rt.solve(one_obstacle.problem, nodes=NODES, init=one_obstacle)
    back = rt.Solution.from_dict(sol.to_dict())
    assert back.warm_start == "primal_dual" and back.warm_start_note == sol.warm_start_note
    for a, b in zip(back.bound_multipliers, sol.bound_multipliers, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_replanner_after_a_push_and_a_moved_obstacle(solver):
    problem = rt.tasks.ballbot("one_obstacle")
    planner = rt.Replanner(problem, nodes=NODES, solver=solver, horizon="shrinking")
    first = planner.replan(0.0, problem.x_init)
    assert first.success and first.warm_start == "none"
    xs, _ = first.interpolate(0.1)
    x_now = xs[0].copy()
    x_now[1] += 0.2  # a 0.2 rad/s push on the roll rate
    cx, cy, rho = problem.obstacles[0]
    sol = planner.replan(0.1, x_now, obstacles=[(cx + 0.05, cy, rho)])
    assert sol.success
    assert sol.warm_start == "primal_dual"
    np.testing.assert_allclose(sol.x[0], x_now, rtol=0, atol=1e-9)
    assert sol.problem.obstacles == [(cx + 0.05, cy, rho)]
    assert sol.T <= first.T - 0.1 + 1e-6, "shrinking: the deadline stays"
    assert sol.max_violation < 1e-6 and passes(sol) == "R"
    assert kkt_residual(sol) < 1e-5
    assert [s.t for s in planner.history] == [0.0, 0.1]
    assert planner.history[1].iterations == sol.iterations


def test_replanner_receding_keeps_the_task_duration_bounds():
    problem = rt.tasks.ballbot("one_obstacle")
    planner = rt.Replanner(problem, nodes=NODES, solver="ipopt", horizon="receding")
    first = planner.replan(0.0, problem.x_init)
    xs, _ = first.interpolate(0.2)
    sol = planner.replan(0.2, xs[0])
    assert sol.success and sol.problem.t_bounds == problem.t_bounds
    assert sol.warm_start == "primal_dual" and kkt_residual(sol) < 1e-5
    ahead = planner.continuation(0.3, xs[0])
    assert ahead.status == "continued_plan" and not ahead.success
    np.testing.assert_allclose(ahead.x[0], xs[0], rtol=0, atol=0)
    np.testing.assert_allclose(ahead.x[1:], sol.interpolate(0.1 + ahead.t[1:])[0], atol=1e-12)


def test_ipopt_replans_that_only_move_obstacles_keep_ipopts_problem():
    problem = rt.tasks.ballbot("one_obstacle")
    cx, cy, rho = problem.obstacles[0]
    moves = [[(cx + 0.05 * k, cy, rho)] for k in (1, 2, 3)]

    def replans(keep):
        planner = rt.Replanner(problem, nodes=NODES, solver="ipopt", horizon="receding")
        if not keep:
            planner._ipopt_kept = None
        planner.replan(0.0, problem.x_init)
        plans = [planner.replan(1e-9 * k, problem.x_init, obs) for k, obs in enumerate(moves, 1)]
        # A push changes the initial state's bounds: IPOPT's problem is made anew.
        x_now = problem.x_init.copy()
        x_now[problem.model.state_names.index("dphi_r")] += 0.2
        plans.append(planner.replan(1.0, x_now))
        return planner, plans

    kept, with_kept = replans(keep=True)
    _, fresh = replans(keep=False)
    # The first replan is cold (other options), the second makes the warm problem, the
    # next two reuse it, the push needs a new one.
    assert kept._ipopt_kept.reuses == 2
    for a, b in zip(with_kept, fresh, strict=True):
        assert a.success and a.warm_start == "primal_dual" and kkt_residual(a) < 1e-5
        # The same IPOPT run on a reused problem: the same iterates, bit for bit.
        assert a.iterations == b.iterations
        np.testing.assert_array_equal(a.y, b.y)
        np.testing.assert_array_equal(a.multipliers, b.multipliers)


def test_replanner_rejects_bad_arguments():
    problem = rt.tasks.ballbot("one_obstacle")
    with pytest.raises(ValueError, match="horizon"):
        rt.Replanner(problem, horizon="sliding")
    with pytest.raises(ValueError, match="max_wall_time"):
        rt.Replanner(problem, max_wall_time=-1.0)
    with pytest.raises(ValueError, match="solver"):
        rt.Replanner(problem, solver="snopt")
    planner = rt.Replanner(problem, nodes=10, solver="sqp", max_wall_time=5.0)
    with pytest.raises(ValueError, match="x_now"):
        planner.replan(0.0, np.zeros(3))
    planner.replan(1.0, problem.x_init)
    with pytest.raises(ValueError, match="t_now"):
        planner.replan(0.5, problem.x_init)
    with pytest.raises(ValueError, match="obstacles"):
        planner.replan(1.5, problem.x_init, obstacles=[(0.0, 1.0)])


def test_bench_replan_prints_the_cold_warm_table(capsys):
    from rusttraj import cli

    argv = ["bench", "replan", "--nodes", "12", "--moves", "2", "--replan-every", "0"]
    assert cli.main([*argv, "--scenarios", "obstacle"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    starts = [line.split("|")[5].strip() for line in lines[2:]]
    assert starts == [
        *("cold", "at_optimum", "primal", "primal_dual", "replanner"),
        *("cold", "at_optimum", "primal", "primal_dual", "replanner", "rti"),
    ]
    for line in lines[2:]:
        assert line.split("|")[6].strip() == "2/2", line
    # A solve from the cold solution has nothing left to do: at most one iteration.
    for line in lines[2:]:
        if line.split("|")[5].strip() == "at_optimum":
            assert float(line.split("|")[7]) <= 1, line


def test_rti_takes_one_sqp_step_per_replan_towards_the_optimum():
    problem = rt.tasks.ballbot("one_obstacle")
    with pytest.raises(ValueError, match="mode"):
        rt.Replanner(problem, solver="ipopt", mode="rti")
    with pytest.raises(ValueError, match="mode"):
        rt.Replanner(problem, mode="sqp_rti")
    rti = rt.Replanner(problem, nodes=20, solver="sqp", mode="rti", horizon="receding")
    first = rti.replan(0.0, problem.x_init)
    assert first.success and first.status == "solved"
    moved_task = moved(problem, dx=0.05)
    optimum = rt.solve(moved_task, nodes=20, solver="sqp")
    errors = []
    for k in range(1, 6):
        step = rti.replan(1e-9 * k, problem.x_init, obstacles=moved_task.obstacles)
        assert step.success and step.status in ("rti_step", "solved")
        assert step.iterations <= 1
        errors.append(np.max(np.abs(step.y - optimum.y)))
    # The same task at every call: successive real-time iterations are SQP iterations
    # from the previous optimum, so the distance to the new optimum falls (Newton-like,
    # not pinned) and ends small.
    assert errors[-1] < 0.1 * errors[0]
    assert errors[-1] < 1e-4
    assert rti.history[-1].success


def test_closed_loop_replans_around_a_moved_obstacle(tmp_path):
    task = rt.tasks.ballbot("one_obstacle")
    cx, cy, rho = task.obstacles[0]
    moved_obstacle = (cx + 0.1, cy, rho)  # 10 cm towards the planned path, seen at t = 1 s
    keep_out = rho + task.clearance
    planner = rt.Replanner(task, nodes=30, solver="ipopt")
    plan = planner.replan(0.0, task.x_init)
    sim = rt.simulate(
        plan,
        replanner=planner,
        replan_every=0.5,
        obstacles=lambda t: [moved_obstacle] if t >= 1.0 else None,
    )
    assert sim.ok and sim.final_position_error < 1e-3
    assert [r.t for r in sim.replans] == pytest.approx([0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    assert np.all(np.diff(sim.t) > 0) and sim.t[-1] == pytest.approx(plan.T)
    after = sim.t >= 1.0

    def clearance(s):
        return np.min(np.hypot(s.position[after, 0] - cx - 0.1, s.position[after, 1] - cy))

    # The plans keep out at the nodes; tracking between them costs a few millimetres.
    assert clearance(sim) > keep_out - 0.01
    # The plan made once, tracked by TVLQR, runs 10 cm into the moved obstacle's margin.
    once = rt.simulate(plan, rt.tvlqr(plan), samples=len(sim.t))
    assert once.ok and clearance(once) < keep_out - 0.05
    assert [t for t, _ in sim.plans] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    assert sim.plans[0][1] is plan
    with pytest.raises(ValueError, match="controller"):
        rt.simulate(plan, rt.tvlqr(plan), replanner=planner)
    fig = rt.plot.replans(sim, path=tmp_path / "replans.png")
    assert (tmp_path / "replans.png").stat().st_size > 0
    assert len(fig.axes[0].lines) == len(sim.plans) + 2  # plans, executed path, goal
    with pytest.raises(ValueError, match="replanner"):
        rt.plot.replans(once)


def test_closed_loop_replans_after_a_push_on_a_mismatched_model():
    task = rt.tasks.ballbot("one_obstacle")
    params = task.model.params
    plant = rt.Ballbot(params={"m_t": 1.05 * params["m_t"], "l": 1.04 * params["l"]})
    roll_rate = task.model.state_names.index("dphi_r")

    def push(t):  # 0.2 rad/s added to the roll rate over 0.1 s
        d = np.zeros(task.model.nx)
        d[roll_rate] = 2.0 if 1.0 <= t < 1.1 else 0.0
        return d

    planner = rt.Replanner(task, nodes=30, solver="sqp")
    plan = planner.replan(0.0, task.x_init)
    sim = rt.simulate(
        plan, replanner=planner, replan_every=0.5, disturbance={"state": push}, model=plant
    )
    once = rt.simulate(plan, rt.tvlqr(plan), disturbance={"state": push}, model=plant)
    assert sim.ok and once.ok and all(r.warm_start == "primal_dual" for r in sim.replans)
    # The plan made once ends off the goal (TVLQR holds the plan's end against the wrong
    # model); replanning from the measured state steers back to the goal.
    assert sim.final_position_error < 0.5 * once.final_position_error


def test_closed_loop_replans_around_an_obstacle_that_appears():
    task = rt.tasks.ballbot("one_obstacle")
    planner = rt.Replanner(task, nodes=30, solver="sqp")
    plan = planner.replan(0.0, task.x_init)
    once = rt.simulate(plan, rt.tvlqr(plan))
    # An obstacle seen from t = 1 s, 5 cm beside where the plan passes at t = 2 s.
    px, py = once.position[np.searchsorted(once.t, 2.0)]
    appeared = (px, py + 0.05, 0.1)
    keep_out = appeared[2] + task.clearance
    sim = rt.simulate(
        plan,
        replanner=planner,
        replan_every=0.25,
        obstacles=lambda t: [*task.obstacles, appeared] if t >= 1.0 else None,
    )
    assert sim.ok and sim.final_position_error < 1e-3

    def clearance(s):
        after = s.t >= 1.0
        return np.min(np.hypot(*(s.position[after] - appeared[:2]).T)) - keep_out

    # The new obstacle adds rows: that replan starts primal only, later ones primal-dual.
    warm = [r.warm_start for r in sim.replans if r.t >= 1.0]
    assert warm[0] == "primal" and "primal_dual" in warm[1:]
    # Replanning keeps out (to the tracking error between nodes, millimetres); the plan
    # made once runs through the obstacle's margin by more than its radius.
    assert clearance(sim) > -0.01
    assert clearance(once) < -appeared[2]
