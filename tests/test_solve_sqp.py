"""The Rust SQP on the paper's NLPs through `rt.solve(..., solver="sqp")`."""

import numpy as np
import pytest
from kkt_check import kkt_residual

import rusttraj as rt
from rusttraj.benchmark.metrics import passes
from rusttraj.benchmark.sqp_ratios import (
    Case,
    compare,
    format_globalizations,
    format_table,
    problem,
    start,
)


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
    # One QP per iteration at least; after the first, the warm start solves nearly all.
    assert sqp.stats["qp_solves"] >= sqp.iterations
    assert sqp.stats["qp_warm_solves"] >= sqp.stats["qp_solves"] - 2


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
        (
            {"globalization": "sl1qp"},
            ["globalization", "funnel", "merit", "filter", "trust_region"],
        ),
        ({"tol": [1, 2]}, ["tol"]),
    ],
)
def test_bad_sqp_options_name_the_option(options, words):
    with pytest.raises(ValueError) as info:
        rt.solve(rt.tasks.ballbot("goto"), nodes=10, solver="sqp", options=options)
    for w in words:
        assert w in str(info.value)


def test_ctrl_c_stops_the_solve_with_status_interrupted(ctrl_c_inside):
    # With the merit globalisation, one_obstacle from the zero guess runs for hundreds of
    # iterations without converging (the failure the funnel default removes).
    ctrl_c_inside("solve_sqp")
    sol = rt.solve(
        rt.tasks.ballbot("one_obstacle"),
        scheme="hermite_simpson",
        nodes=100,
        solver="sqp",
        init="zero",
        options={"globalization": "merit", "max_wall_time": 60.0},
    )
    assert sol.status == "interrupted" and not sol.success


def _pair(task, scheme, init):
    """SQP and IPOPT from the same start, as `rusttraj bench sqp` sets it up (an
    incremental start is IPOPT's solution of the previous task)."""
    case = Case("ballbot", task, scheme, 100, init)
    prob, guess = problem(case), start(case)
    sqp = rt.solve(prob, scheme=scheme, nodes=100, solver="sqp", init=guess)
    ipopt = rt.solve(prob, scheme=scheme, nodes=100, solver="ipopt", init=guess)
    return sqp, ipopt


def _solved_by_both(prob, sqp_options=None, **kw):
    """The SQP's and IPOPT's solutions of `prob` (keywords as for `rt.solve`), both
    asserted successful."""
    sqp = rt.solve(prob, solver="sqp", options=sqp_options, **kw)
    ipopt = rt.solve(prob, solver="ipopt", **kw)
    assert sqp.success, sqp.status
    assert ipopt.success, ipopt.status
    return sqp, ipopt


@pytest.mark.parametrize(
    "task, scheme, init",
    [
        ("one_obstacle", "hermite_simpson", "linear"),
        ("one_obstacle", "hermite_simpson", "incremental"),
        ("two_obstacles", "hermite_simpson", "linear"),
        ("two_obstacles", "hermite_simpson", "incremental"),
        ("two_obstacles_bounds", "hermite_simpson", "incremental"),
        ("one_obstacle", "trapezoidal", "linear"),
        ("two_obstacles", "trapezoidal", "linear"),
    ],
)
def test_sqp_reaches_the_ipopt_minimum_and_satisfies_kkt(task, scheme, init):
    sqp, ipopt = _pair(task, scheme, init)
    assert sqp.success, sqp.status
    assert passes(sqp) == passes(ipopt)
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-5)
    assert sqp.stats["primal_infeasibility"] <= 1e-6
    assert sqp.stats["dual_infeasibility"] <= 1e-6
    assert sqp.max_violation <= 1e-6
    assert kkt_residual(sqp) <= 1e-5
    # Most QPs are solved on the predicted active set, without Clarabel. The restoration
    # QPs go to Clarabel: two_obstacles_bounds incremental needs a few of them.
    share = 0.5 if task == "two_obstacles_bounds" else 0.6
    assert sqp.stats["qp_warm_solves"] >= share * sqp.stats["qp_solves"]


# IPOPT's minima of one_obstacle from the zero guess (solve_succeeded, tol 1e-6).
ZERO_GUESS_MINIMA = {("trapezoidal", 40): 55.116635, ("hermite_simpson", 25): 53.742832}


@pytest.mark.parametrize("scheme, nodes", sorted(ZERO_GUESS_MINIMA))
def test_funnel_sqp_solves_one_obstacle_from_the_zero_guess(scheme, nodes):
    """From the zero guess every node sits at the start with the time step on its bound, so
    the first QPs are infeasible: the restoration phase reduces the violation, then the
    funnel lets the objective decrease without a penalty that has to outgrow the
    multipliers. The SQP reaches IPOPT's minimum, on the same side of the obstacle."""
    prob = rt.tasks.ballbot("one_obstacle")
    kw = dict(scheme=scheme, nodes=nodes, init="zero")
    sqp = rt.solve(prob, solver="sqp", **kw)
    ipopt = rt.solve(prob, solver="ipopt", **kw)
    assert sqp.success, sqp.status
    assert ipopt.objective == pytest.approx(ZERO_GUESS_MINIMA[(scheme, nodes)], rel=1e-6)
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-5)
    assert passes(sqp) == passes(ipopt)
    assert sqp.stats["primal_infeasibility"] <= 1e-6
    assert sqp.stats["dual_infeasibility"] <= 1e-6
    assert kkt_residual(sqp) <= 1e-5


@pytest.mark.parametrize(
    "task, scheme, nodes, init",
    [
        ("goto", "hermite_simpson", 100, "linear"),
        ("one_obstacle", "trapezoidal", 20, "zero"),
        ("one_obstacle", "hermite_simpson", 25, "zero"),
        ("two_obstacles_bounds", "trapezoidal", 100, "incremental"),
    ],
)
def test_trust_region_sqp_reaches_the_funnel_minimum(task, scheme, nodes, init):
    """The trust-region Sl1QP ends at the funnel's minimum (see
    `assert_reaches_the_funnel_minimum`). Where it is slow, e.g. two_obstacles from the
    linear guess, docs/sqp.md says why; these cases it solves in seconds."""
    assert_reaches_the_funnel_minimum(Case("ballbot", task, scheme, nodes, init), "trust_region")


@pytest.mark.parametrize(
    "task, scheme, nodes, init",
    [
        ("one_obstacle", "trapezoidal", 40, "zero"),
        ("one_obstacle", "hermite_simpson", 25, "zero"),
        ("two_obstacles", "hermite_simpson", 100, "linear"),
        ("two_obstacles_bounds", "trapezoidal", 100, "incremental"),
    ],
)
def test_filter_sqp_reaches_the_funnel_minimum(task, scheme, nodes, init):
    """The filter line search (with the same restoration phase) ends at the funnel's
    minimum (see `assert_reaches_the_funnel_minimum`)."""
    assert_reaches_the_funnel_minimum(Case("ballbot", task, scheme, nodes, init), "filter")


def assert_reaches_the_funnel_minimum(case: Case, globalization: str) -> None:
    """The SQP with `globalization` ends at the funnel's minimum: same objective, same sides
    of the obstacles, KKT conditions met. From the zero guess that minimum is IPOPT's
    (pinned above)."""
    prob, guess = problem(case), start(case)
    kw = dict(scheme=case.scheme, nodes=case.nodes, solver="sqp", init=guess)
    funnel = rt.solve(prob, **kw, options={"globalization": "funnel"})
    other = rt.solve(prob, **kw, options={"globalization": globalization})
    assert funnel.success and other.success, (funnel.status, other.status)
    assert other.objective == pytest.approx(funnel.objective, rel=1e-6)
    if case.init == "zero" and (case.scheme, case.nodes) in ZERO_GUESS_MINIMA:
        minimum = ZERO_GUESS_MINIMA[(case.scheme, case.nodes)]
        assert other.objective == pytest.approx(minimum, rel=1e-5)
    assert passes(other) == passes(funnel)
    assert other.stats["primal_infeasibility"] <= 1e-6
    assert other.stats["dual_infeasibility"] <= 1e-6
    assert kkt_residual(other) <= 1e-5


def test_infeasible_time_bounds_end_as_infeasible_at_a_reduced_violation():
    """With T in [0.3, 0.4] s the bounded inputs cannot pass both obstacles (IPOPT reports
    infeasible_problem_detected): the SQP ends with status `infeasible` at a point whose
    violation is below the start's, not at a limit."""
    base = rt.tasks.ballbot("two_obstacles_bounds")
    spec = base.to_dict()
    spec.update(t_bounds=(0.3, 0.4), t_init=None)
    prob = rt.Problem.from_dict(spec)
    kw = dict(scheme="trapezoidal", nodes=50, init="linear")
    sol = rt.solve(prob, solver="sqp", options={"max_wall_time": 60.0}, **kw)
    assert sol.status == "infeasible" and not sol.success
    tr = sol.transcription
    lo, hi = tr.constraint_bounds()

    def l1_violation(y):
        g = np.zeros(tr.m)
        tr.constraints(y, g)
        return float(np.sum(np.maximum(lo - g, 0) + np.maximum(g - hi, 0)))

    assert sol.max_violation > 1e-2
    assert l1_violation(sol.y) < l1_violation(np.asarray(tr.initial_guess("linear")))


@pytest.mark.parametrize("scheme", ["hermite_simpson", "trapezoidal"])
def test_sqp_solves_two_obstacles_bounds_from_the_linear_guess(scheme):
    """The linear guess runs through the obstacle centres and ignores the tilt-rate bounds:
    the first QP is infeasible, and later QPs are feasible with huge multipliers (a nearly
    degenerate linearisation). The restoration phases started by those keep a small weight
    on the objective, so they move toward low J instead of wandering along the feasible
    manifold, and the funnel then reaches IPOPT's minimum."""
    prob = rt.tasks.ballbot("two_obstacles_bounds")
    kw = dict(scheme=scheme, nodes=100, init="linear")
    sqp = rt.solve(prob, solver="sqp", **kw)
    ipopt = rt.solve(prob, solver="ipopt", **kw)
    assert sqp.success, sqp.status
    assert passes(sqp) == passes(ipopt) == "RL"
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-5)
    assert sqp.stats["dual_infeasibility"] <= 1e-6 and kkt_residual(sqp) <= 1e-5
    # Loose bound, not a pinned count: 16-23 iterations measured on both schemes; the
    # restoration without the objective weight took 91 on trapezoidal (IPOPT: about 60).
    assert sqp.iterations <= 60


def test_merit_sqp_solves_two_obstacles_bounds_from_the_linear_guess():
    """The merit globalisation on the same start: its elastic QPs reach the largest penalty,
    and huge multipliers leave a Hessian regularisation (1e19 measured) that shrinks every
    elastic step to nothing, which looks like a stationary point of the violation. The
    restoration phase checks that verdict with proximal-only QPs, restores, and the merit
    line search then reaches IPOPT's minimum instead of ending as infeasible at J = 49."""
    prob = rt.tasks.ballbot("two_obstacles_bounds")
    kw = dict(scheme="hermite_simpson", nodes=100, init="linear")
    sqp = rt.solve(prob, solver="sqp", options={"globalization": "merit"}, **kw)
    ipopt = rt.solve(prob, solver="ipopt", **kw)
    assert sqp.success, sqp.status
    assert passes(sqp) == passes(ipopt) == "RL"
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-5)
    assert sqp.stats["dual_infeasibility"] <= 1e-6 and kkt_residual(sqp) <= 1e-5


def test_warm_started_qps_reach_the_same_minimum_as_interior_point_solves_alone():
    prob = rt.tasks.ballbot("one_obstacle")
    kw = dict(scheme="hermite_simpson", nodes=60, solver="sqp", init="linear")
    warm = rt.solve(prob, **kw)
    cold = rt.solve(prob, **kw, options={"qp_warm_start": False})
    assert warm.success and cold.success
    assert cold.stats["qp_warm_solves"] == 0 and cold.stats["qp_factorizations"] == 0
    assert warm.objective == pytest.approx(cold.objective, rel=1e-7)

    def interior(sol):
        return sol.stats["qp_iterations"] + sol.stats["qp_ipm_iterations"]

    assert interior(warm) < interior(cold) / 3


def test_the_own_interior_point_method_reaches_clarabels_minimum():
    """The cold QP solves by the own interior-point method (the default) and by Clarabel
    reach the same minimum from the zero guess, where the restoration phase's elastic QPs
    are solved cold; the own method leaves few of them to Clarabel."""
    prob = rt.tasks.ballbot("one_obstacle")
    kw = dict(scheme="trapezoidal", nodes=40, solver="sqp", init="zero")
    ipm = rt.solve(prob, **kw)
    clarabel = rt.solve(prob, **kw, options={"qp_cold_solver": "clarabel"})
    assert ipm.success and clarabel.success
    assert clarabel.stats["qp_ipm_iterations"] == 0
    assert ipm.stats["qp_ipm_iterations"] > 0
    assert ipm.stats["qp_iterations"] < clarabel.stats["qp_iterations"]
    assert ipm.objective == pytest.approx(clarabel.objective, rel=1e-7)
    assert kkt_residual(ipm) <= 1e-5
    with pytest.raises(ValueError, match="qp_cold_solver.*ipm.*clarabel"):
        rt.solve(prob, **kw, options={"qp_cold_solver": "osqp"})


def test_schur_updates_follow_the_iterates_of_refactorisations():
    """Working-set corrections through the Schur complement of the first factorisation solve
    the same KKT systems as refactorisations, so the solve takes the same path up to
    round-off: the same minimum, with fewer factorisations."""
    prob = rt.tasks.ballbot("one_obstacle")
    kw = dict(scheme="trapezoidal", nodes=40, solver="sqp", init="zero")
    schur = rt.solve(prob, **kw)
    refactor = rt.solve(prob, **kw, options={"qp_schur_max_rows": 0})
    assert schur.success and refactor.success
    assert refactor.stats["qp_schur_updates"] == 0
    assert schur.stats["qp_schur_updates"] > 0
    assert schur.stats["qp_factorizations"] < refactor.stats["qp_factorizations"]
    assert schur.objective == pytest.approx(refactor.objective, rel=1e-9)
    assert kkt_residual(schur) <= 1e-5
    # Round-off may flip a borderline active-set decision; the counts stay close.
    assert abs(schur.iterations - refactor.iterations) <= max(2, refactor.iterations // 5)
    with pytest.raises(ValueError, match="qp_schur_max_rows"):
        rt.solve(prob, **kw, options={"qp_schur_max_rows": -1})


@pytest.mark.parametrize(
    "task, scheme, init",
    [("one_obstacle", "hermite_simpson", "linear"), ("one_obstacle", "trapezoidal", "zero")],
)
def test_kkt_inertia_reaches_the_augmented_minimum(task, scheme, init):
    """Convexification by the inertia of the active-set KKT factorisation (no separate
    factorisation of P) ends at the minimum the augmented convexification finds, on the
    same side of the obstacle, meeting the KKT conditions."""
    prob = rt.tasks.ballbot(task)
    kw = dict(scheme=scheme, nodes=40, solver="sqp", init=init)
    kkt = rt.solve(prob, **kw, options={"convexification": "kkt_inertia"})
    augmented = rt.solve(prob, **kw)
    assert kkt.success and augmented.success
    assert kkt.objective == pytest.approx(augmented.objective, rel=1e-6)
    assert passes(kkt) == passes(augmented)
    assert kkt.stats["dual_infeasibility"] <= 1e-6
    assert kkt_residual(kkt) <= 1e-5
    assert augmented.stats["qp_inertia_corrections"] == 0
    # The transcription Lagrangian is indefinite, but positive definite on the null space
    # of the dynamics: most warm QPs take it unshifted.
    assert kkt.stats["qp_inertia_corrections"] <= kkt.stats["qp_warm_solves"]


def test_plain_and_elastic_qps_have_separate_correction_limits():
    """The plain QPs' correction limit does not depend on the elastic QPs' one: with no
    elastic corrections allowed the plain QPs are still solved on their active sets, and
    with no plain corrections more of them fall back to an interior-point solve. Every
    variant reaches the same minimum."""
    prob = rt.tasks.ballbot("one_obstacle")
    kw = dict(scheme="trapezoidal", nodes=40, solver="sqp", init="zero")
    default = rt.solve(prob, **kw)
    split = rt.solve(
        prob, **kw, options={"qp_active_set_changes": 40, "qp_elastic_active_set_changes": 0}
    )
    no_plain = rt.solve(
        prob, **kw, options={"qp_active_set_changes": 0, "qp_elastic_active_set_changes": 40}
    )
    for sol in (default, split, no_plain):
        assert sol.success, sol.status
        assert sol.objective == pytest.approx(default.objective, rel=1e-9)
        assert kkt_residual(sol) <= 1e-5
    # Measured: 14 of 19 QPs solved warm with 40 plain corrections, 3 with none.
    assert no_plain.stats["qp_warm_solves"] < split.stats["qp_warm_solves"]

    def interior(sol):
        return sol.stats["qp_iterations"] + sol.stats["qp_ipm_iterations"]

    assert interior(no_plain) > interior(split)
    with pytest.raises(ValueError, match="qp_elastic_active_set_changes"):
        rt.solve(prob, **kw, options={"qp_elastic_active_set_changes": -1})


def test_sqp_wall_time_limit_is_a_status():
    # The limit is far below one iteration's cost on any machine: the quadrotor from the
    # zero guess now converges in well under a second, so a limit of a few tenths of a
    # second would be met by a solve on a fast machine, and the test would not test it.
    sol = rt.solve(
        rt.tasks.quadrotor(),
        scheme="hermite_simpson",
        nodes=50,
        solver="sqp",
        init="zero",
        options={"max_wall_time": 1e-4},
    )
    assert sol.status == "time_limit" and not sol.success
    assert sol.solve_time < 3.0


# docs/quadrotor.md 6.1 reference optima per side (x-first: px > py along the path).
QUADROTOR_REF_N75 = {"x-first": 54.190456188480, "y-first": 54.190434907497}


def test_sqp_solves_the_quadrotor_from_zero_to_a_reference_optimum():
    sol = rt.solve(rt.tasks.quadrotor(), scheme="trapezoidal", nodes=75, solver="sqp", init="zero")
    assert sol.success, sol.status
    side = "x-first" if np.mean(sol.x[:, 0] - sol.x[:, 1]) > 0 else "y-first"
    assert sol.objective == pytest.approx(QUADROTOR_REF_N75[side], rel=1e-6)
    assert sol.stats["dual_infeasibility"] <= 1e-6


def test_sqp_solves_the_quadrotor_from_zero_past_a_stationary_point_of_the_violation():
    """From zero the quadrotor's path passes near points where the restoration QP predicts
    almost no reduction of the violation. When restoration phases ended as soon as the
    violation had halved (with an inconsistent linearisation), trapezoidal N = 85 ended as
    `infeasible` after 7 iterations at J 35.6; a phase that goes on until its linearisation
    is consistent (or for two further steps) reaches the minimum."""
    sqp, ipopt = _solved_by_both(rt.tasks.quadrotor(), scheme="trapezoidal", nodes=85, init="zero")
    # The two sides of the cylinder have minima within 1e-5 of each other (relative).
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-4)
    assert sqp.stats["primal_infeasibility"] <= 1e-6
    assert sqp.stats["dual_infeasibility"] <= 1e-6
    assert kkt_residual(sqp) <= 1e-5


def test_bench_sqp_rows_and_table():
    cases = [Case("ballbot", "goto", "trapezoidal", 30, "linear")]
    rows = compare(cases, repeats=1)
    (row,) = rows
    assert row["ipopt_success"] and row["sqp_success"] and row["sqp_status"] == "solved"
    assert row["same_minimum"]
    assert row["ratio"] == pytest.approx(row["sqp_s"] / row["ipopt_s"])
    assert 0 < row["qp_share"] < 1
    table = format_table(rows)
    assert "| ballbot/goto | trapezoidal | 30 | linear |" in table
    assert "none: the SQP reached IPOPT's minimum in every case." in table


def test_bench_sqp_compares_globalizations_side_by_side():
    cases = [Case("ballbot", "goto", "trapezoidal", 30, "linear")]
    rows = {
        g: compare(cases, repeats=1, sqp_options={"globalization": g}) for g in ("funnel", "filter")
    }
    assert all(r[0]["same_minimum"] for r in rows.values())
    table = format_globalizations(rows)
    assert "| case | scheme | N | init | funnel it / ratio | filter it / ratio |" in table
    for g in rows:
        r = rows[g][0]
        assert f"{r['sqp_iterations']} / {r['ratio']:.2f}" in table
    assert table.endswith("| IPOPT's minimum reached | | | | 1/1 | 1/1 |")


# Cylinder centres within 8 cm of the start-goal diagonal, which the linear guess follows
# through the unmoved cylinder's axis (x = y = 2.5); the last two are moves of
# `rusttraj bench replan`'s obstacle scenario (seed 0). With the former initial funnel
# width (15 times the first violation) these solves ended at a local minimum (J 80.3),
# at the iteration limit (J 138 at a feasible point, regularisation 1e5) and with a false
# infeasibility verdict.
CYLINDERS_NEAR_THE_LINEAR_GUESS = [
    (2.4674, 2.4621),
    (2.467399186820782, 2.4620897509892945),
    (2.5821225529473413, 2.4264102624641084),
]

# The 17th change of the same scenario, solved at N = 100: when the degeneracy screen took
# the own interior-point method's iterate at the cap (40 iterations) as its unfinished
# solve, this solve ran into the time limit after 500 iterations (that iterate's
# multipliers steered the restoration elsewhere). A screened QP the method neither solves
# nor certifies infeasible nor stops at huge multipliers within the cap still goes to
# Clarabel's capped solve.
CYLINDER_AFTER_17_MOVES = (2.7724637382954187, 2.2271363135125153)


def test_sqp_solves_the_quadrotor_at_n_100_after_17_cylinder_moves():
    prob = rt.tasks.quadrotor().replace(obstacles=[(*CYLINDER_AFTER_17_MOVES, 1.0)])
    kw = dict(scheme="hermite_simpson", nodes=100, init="linear")
    sqp, ipopt = _solved_by_both(prob, {"max_wall_time": 30.0}, **kw)
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-6)
    assert kkt_residual(sqp) <= 1e-5


@pytest.mark.parametrize("cx, cy", CYLINDERS_NEAR_THE_LINEAR_GUESS)
def test_sqp_solves_the_quadrotor_with_a_moved_cylinder_from_the_linear_guess(cx, cy):
    """The linear guess crosses the cylinder near its axis, where the keep-out row's
    linearisation is nearly degenerate and the first QPs are infeasible. A wide initial
    funnel let h-type steps raise the violation 60-fold, far from the guess; the funnel of
    1.5 times the first violation keeps them near it, and the SQP reaches IPOPT's minimum
    on the same side of the cylinder."""
    prob = rt.tasks.quadrotor().replace(obstacles=[(cx, cy, 1.0)])
    kw = dict(scheme="hermite_simpson", nodes=25, init="linear")
    sqp, ipopt = _solved_by_both(prob, {"max_wall_time": 30.0}, **kw)
    assert sqp.objective == pytest.approx(ipopt.objective, rel=1e-5)
    assert np.sign(np.mean(sqp.x[:, 0] - sqp.x[:, 1])) == np.sign(
        np.mean(ipopt.x[:, 0] - ipopt.x[:, 1])
    )
    assert sqp.stats["primal_infeasibility"] <= 1e-6
    assert sqp.stats["dual_infeasibility"] <= 1e-6
    assert kkt_residual(sqp) <= 1e-5
