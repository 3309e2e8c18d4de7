"""The scripts in examples/ run as written, and their plans are what they claim."""

import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

import rusttraj as rt

pytest.importorskip("casadi")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load(name):
    """The example module's globals (its `__main__` block not run)."""
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name=f"example_{name}")


@pytest.mark.parametrize("name", ["cartpole_swing_up", "unicycle_parking", "brachistochrone"])
def test_example_runs_as_a_script(name, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [name])
    runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="__main__")
    assert "solve_succeeded" in capsys.readouterr().out


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_cartpole_swings_up_within_the_force_limit(solver):
    sol = load("cartpole_swing_up")["plan"](solver)
    assert sol.success, sol.status
    np.testing.assert_allclose(sol.x[-1], [0, np.pi, 0, 0], atol=1e-6)
    assert np.max(np.abs(sol.u)) <= 20.0 + 1e-6
    assert np.max(np.abs(sol.x[:, 0])) <= 1.0 + 1e-6
    assert sol.max_violation <= 1e-6


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_unicycle_parks_clear_of_the_obstacles(solver):
    ex = load("unicycle_parking")
    sol = ex["plan"](solver)
    assert sol.success, sol.status
    np.testing.assert_allclose(sol.x[-1], ex["GOAL"], atol=1e-6)
    # Every node keeps the clearance (to the solver's tolerance), and the way is blocked:
    # at least one obstacle constraint is active. Which side the car passes the third
    # obstacle on is a local minimum and may differ between solvers.
    edge = [
        np.hypot(sol.x[:, 0] - cx, sol.x[:, 1] - cy) - r - ex["CLEARANCE"]
        for cx, cy, r in ex["OBSTACLES"]
    ]
    assert min(e.min() for e in edge) >= -1e-6
    assert min(e.min() for e in edge) <= 1e-4


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_brachistochrone_reaches_the_known_minimum_time(solver):
    ex = load("brachistochrone")
    sol = ex["plan"](solver, nodes=50)
    assert sol.success, sol.status
    assert abs(sol.T - ex["T_STAR"]) <= 1e-3
    assert sol.objective == pytest.approx(sol.T, abs=1e-9)  # the cost is T itself
    np.testing.assert_allclose(sol.x[-1, :2], ex["GOAL"][:2], atol=1e-8)
    # The final speed is free; without friction it is the energy-conserving one.
    drop = ex["START"][1] - sol.x[-1, 1]
    assert sol.x[-1, 2] == pytest.approx(np.sqrt(2 * ex["G"] * drop), rel=1e-4)


def test_brachistochrone_plan_is_tracked_to_its_free_final_state():
    """TVLQR and the simulation take the free final speed from the plan (not a NaN goal)."""
    sol = load("brachistochrone")["plan"]("ipopt", nodes=50)
    ctrl = rt.tvlqr(sol)
    sim = rt.simulate(sol, ctrl, x0=np.asarray(sol.x[0]) + [0.0, 0.0, 0.01])
    assert sim.ok, sim.status
    assert np.isfinite(sim.final_error) and sim.final_error <= 0.05
