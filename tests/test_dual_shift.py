"""Multipliers and working sets moved onto a replan's shifted nodes."""

import numpy as np
import pytest
from kkt_check import kkt_residual

import rusttraj as rt
from rusttraj.benchmark.metrics import passes
from rusttraj.dual_shift import grid_layout, shift_duals
from rusttraj.solve import solve_transcribed, warm_duals

NODES = 12


@pytest.fixture(scope="module")
def solved():
    sol = rt.solve(rt.tasks.ballbot("one_obstacle"), nodes=NODES, solver="sqp")
    assert sol.success
    tr = sol.transcription
    duals, _ = warm_duals(sol, tr, "sqp")
    rows = grid_layout(tr.row_names(), NODES)
    variables = grid_layout(tr.variable_names(), NODES)
    return sol, tr, duals, rows, variables


def test_layout_places_every_row_and_variable(solved):
    sol, tr, _, rows, variables = solved
    nx, nu = sol.nx, sol.nu
    # Defects per interval, obstacle and terminal rows per node; dT on no node.
    assert np.array_equal(rows.index[: (NODES - 1) * nx], np.repeat(np.arange(NODES - 1), nx))
    assert (
        rows.on_interval[: (NODES - 1) * nx].all()
        and not rows.on_interval[(NODES - 1) * nx :].any()
    )
    assert (rows.index >= 0).all()
    assert np.array_equal(variables.index[:-1], np.repeat(np.arange(NODES), nx + nu))
    assert variables.index[-1] == -1 and variables.lane[-1] == -1
    for layout, count in ((rows, tr.m), (variables, tr.n)):
        placed = layout.table[layout.table >= 0]
        assert np.array_equal(np.sort(placed), np.nonzero(layout.lane >= 0)[0])
        assert placed.size + np.sum(layout.lane < 0) == count


def test_no_shift_keeps_the_duals(solved):
    sol, _, duals, rows, variables = solved
    same = shift_duals(duals, rows, variables, sol.t, sol.dt)
    np.testing.assert_array_equal(same.multipliers, duals.multipliers)
    for a, b in zip(same.bound_multipliers, duals.bound_multipliers, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(same.working_set, duals.working_set, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_shift_by_one_node_moves_every_lane_by_one(solved):
    sol, tr, duals, rows, variables = solved
    nx, nz = sol.nx, sol.nx + sol.nu
    moved = shift_duals(duals, rows, variables, sol.t + sol.dt, sol.dt)
    lam, new_lam = duals.multipliers, moved.multipliers
    # Defect rows: interval k takes interval k + 1; the last one is held.
    d = (NODES - 1) * nx
    np.testing.assert_array_equal(new_lam[: d - nx], lam[nx:d])
    np.testing.assert_array_equal(new_lam[d - nx : d], lam[d - nx : d])
    # Node variables: node k takes node k + 1 (the last held), node 0 keeps its own.
    for z, new_z in zip(duals.bound_multipliers, moved.bound_multipliers, strict=True):
        np.testing.assert_array_equal(new_z[:nz], z[:nz])
        np.testing.assert_array_equal(new_z[nz : -1 - nz], z[2 * nz : -1])
        np.testing.assert_array_equal(new_z[-1 - nz : -1], z[-1 - nz : -1])
        assert new_z[-1] == z[-1]  # dT
    on_rows, on_vars = moved.working_set
    np.testing.assert_array_equal(on_rows[: d - nx], duals.working_set[0][nx:d])
    np.testing.assert_array_equal(on_vars[nz : -1 - nz], duals.working_set[1][2 * nz : -1])
    # Half a node: the mean of the two neighbours.
    half = shift_duals(duals, rows, variables, sol.t + 0.5 * sol.dt, sol.dt)
    np.testing.assert_allclose(half.multipliers[: d - nx], 0.5 * (lam[: d - nx] + lam[nx:d]))


def _node_by_node(first, sol, t, x_now, nodes):
    """The replan `sol` again from the same shifted point, with the previous multipliers
    and working set node by node (the warm start before they moved with the plan)."""
    tr = sol.transcription
    ts = t + np.linspace(0.0, first.T - t, nodes)
    xs, us = first.interpolate(ts)
    xs[0] = x_now
    y0 = np.concatenate([np.hstack([xs, us]).ravel(), [(first.T - t) / (nodes - 1)]])
    duals, _ = warm_duals(first, tr, "sqp")
    return solve_transcribed(sol.problem, tr, 0.0, "sqp", y0, duals, "replan", "", 1e-6, 1000, {})


@pytest.mark.parametrize(
    ("t", "push"),
    [
        # Loose, not pinned counts (they vary with CPU and BLAS); measured, moved against
        # node by node: 4 against 7 on the plan 0.25 s on (3.5 node spacings), 4 against 5
        # and 5 against 7 after +0.2 rad/s pushes 0.25 s and 0.5 s on. (After 0.1 s, 1.4
        # spacings, a push replan took 6 against 4: not every shift gains.)
        (0.25, 0.0),
        (0.25, 0.2),
        (0.5, 0.2),
    ],
)
def test_shifted_duals_take_no_more_iterations_than_node_by_node(t, push):
    problem = rt.tasks.ballbot("one_obstacle")
    nodes = 30
    planner = rt.Replanner(problem, nodes=nodes, solver="sqp", horizon="shrinking")
    first = planner.replan(0.0, problem.x_init)
    x_now = first.interpolate(t)[0][0].copy()
    x_now[problem.model.state_names.index("dphi_r")] += push
    sol = planner.replan(t, x_now)
    assert sol.success and sol.warm_start == "primal_dual" and "shifted" in sol.warm_start_note
    unshifted = _node_by_node(first, sol, t, x_now, nodes)
    for s in (sol, unshifted):
        assert s.success and passes(s) == "R" and kkt_residual(s) < 1e-5
    assert sol.objective == pytest.approx(unshifted.objective, rel=1e-8)
    assert sol.iterations <= unshifted.iterations


def test_regridding_keeps_the_multipliers_of_nodes_that_stay(solved):
    from rusttraj.dual_shift import regrid_duals, same_kinds

    sol, tr, duals, rows, variables = solved
    finer = sol.problem.transcribe(sol.scheme, 2 * NODES - 1)
    new_rows = grid_layout(finer.row_names(), 2 * NODES - 1)
    new_vars = grid_layout(finer.variable_names(), 2 * NODES - 1)
    assert same_kinds(rows, new_rows) and same_kinds(variables, new_vars)
    same = regrid_duals(duals, (rows, rows), (variables, variables))
    np.testing.assert_array_equal(same.multipliers, duals.multipliers)
    fine = regrid_duals(duals, (rows, new_rows), (variables, new_vars))
    assert fine.working_set is None
    nz = sol.nx + sol.nu
    for z, new_z in zip(duals.bound_multipliers, fine.bound_multipliers, strict=True):
        # Every other new node is an old one; the ones between take the neighbours' mean.
        grid, new_grid = z[:-1].reshape(NODES, nz), new_z[:-1].reshape(2 * NODES - 1, nz)
        np.testing.assert_array_equal(new_grid[::2], grid)
        np.testing.assert_allclose(new_grid[1::2], 0.5 * (grid[:-1] + grid[1:]), rtol=1e-15)
        assert new_z[-1] == z[-1]  # dT, off the grid
    # The obstacle rows' lane: node k of the finer grid at old node k / 2.
    lane = rows.lane_names.index("obstacle 0, node")
    old_obs = duals.multipliers[rows.table[lane]]
    new_obs = fine.multipliers[new_rows.table[lane]]
    np.testing.assert_array_equal(new_obs[::2], old_obs)
    # Another kind of rows (a second obstacle) cannot be mapped.
    two = sol.problem.replace(obstacles=[*sol.problem.obstacles, (0.0, 0.0, 0.1)])
    other = grid_layout(two.transcribe(sol.scheme, NODES).row_names(), NODES)
    assert not same_kinds(rows, other)
