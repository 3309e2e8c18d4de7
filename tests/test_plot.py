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


def test_quadrotor_3d_path_follows_the_position_facts():
    sol = rt.solve(rt.tasks.quadrotor(), scheme="hermite_simpson", nodes=20, init="linear")
    model = sol.problem.model
    index, scale = model.facts.height
    fig = plot.path(sol)
    xs, ys, zs = fig.axes[0].lines[-1].get_data_3d()  # the plan is drawn after the obstacles
    t = np.linspace(0.0, sol.T, 10 * (sol.nodes - 1) + 1)
    x, _ = sol.interpolate(t)
    np.testing.assert_allclose(np.column_stack([xs, ys]), model.position(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(zs, scale * x[:, index], rtol=0, atol=1e-12)


def _user_plan(planar: bool):
    import casadi as ca

    model = rt.Model.from_casadi(
        lambda x, u: ca.vertcat(x[2], x[3], u[0], u[1] - 9.81),
        nx=4,
        nu=2,
        name="thrusted_mass",
        state_names=["px", "pz", "vx", "vz"],
        input_names=["ax", "az"],
        planar_position=((0, 1.0), (1, 1.0)) if planar else None,
        state_units=["m", "m", "m/s", "m/s"],
        input_units=["m/s^2", "N/kg"],
        rest_input=[0.0, 9.81],
    )
    prob = rt.Problem(model, [0, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [1, 1], t_bounds=(2, 2))
    sol = rt.solve(prob, scheme="hermite_simpson", nodes=15)
    assert sol.success
    return sol


def test_user_model_panels_have_the_model_units():
    sol = _user_plan(planar=False)
    states = plot.states(sol)
    assert [ax.get_ylabel() for ax in states.axes[:4]] == [
        "px [m]",
        "pz [m]",
        "vx [m/s]",
        "vz [m/s]",
    ]
    controls = plot.controls(sol)  # two units: one panel each
    assert [ax.get_ylabel() for ax in controls.axes] == ["ax [m/s^2]", "az [N/kg]"]
    with pytest.raises(ValueError, match="sol: the model 'thrusted_mass' has no planar position"):
        plot.path(sol)
    planar = plot.path(_user_plan(planar=True))
    assert planar.axes[0].name != "3d" and planar.axes[0].get_xlabel() == "x [m]"


def test_inputs_of_one_unit_share_a_panel(ballbot_run):
    sol, _ = ballbot_run
    (ax,) = plot.controls(sol).axes
    assert ax.get_ylabel() == "input [N m]" and len(ax.get_lines()) == 6  # 3 lines + 3 dots
