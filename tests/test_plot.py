"""Figures: each returns a Figure and writes a non-empty PNG."""

import numpy as np
import pytest
from matplotlib.figure import Figure

import rusttraj as rt
from rusttraj import plot
from rusttraj.simulate import simulate
from rusttraj.tvlqr import tvlqr

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def ballbot_run():
    sol = rt.solve(
        rt.tasks.ballbot("two_obstacles"), scheme="hermite_simpson", nodes=30, init="linear"
    )
    assert sol.success
    return sol, tvlqr(sol)


def _check_png(fig, path):
    assert isinstance(fig, Figure)
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 10_000


def test_states_controls_gains(ballbot_run, tmp_path):
    sol, ctrl = ballbot_run
    for name, fig_fn, arg in (
        ("states", plot.states, sol),
        ("controls", plot.controls, sol),
        ("gains", plot.gains, ctrl),
    ):
        out = tmp_path / f"{name}.png"
        _check_png(fig_fn(arg, path=out), out)
    fig = plot.gains(ctrl)  # no path: nothing written, figure returned
    assert len(fig.axes) == 3  # one panel per input
    assert [len(ax.lines) for ax in fig.axes] == [10, 10, 10]
    assert "[rad/s]" in plot.states(sol).axes[1].get_ylabel()


def test_path_with_simulations(ballbot_run, tmp_path):
    sol, ctrl = ballbot_run
    x0 = np.zeros(10)
    x0[2] = 0.05
    sims = {"closed loop": simulate(sol, ctrl, x0=x0), "open loop": simulate(sol, x0=x0)}
    out = tmp_path / "path.png"
    fig = plot.path(sol, sims, path=out)
    _check_png(fig, out)
    ax = fig.axes[0]
    assert len(ax.patches) == 2 * len(sol.problem.obstacles)  # discs + clearance rings
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"


def test_quadrotor_path_3d(tmp_path):
    sol = rt.solve(rt.tasks.quadrotor(), scheme="hermite_simpson", nodes=20, init="linear")
    out = tmp_path / "quad.png"
    fig = plot.path(sol, simulate(sol, tvlqr(sol)), path=out)
    _check_png(fig, out)
    assert fig.axes[0].name == "3d"
    out = tmp_path / "quad_states.png"
    _check_png(plot.states(sol, path=out), out)
