"""Simulation of plans on the nonlinear model, the paper's accuracy metric, and the
hardware experiment in simulation."""

import numpy as np
import pytest

import rusttraj as rt
from rusttraj.simulate import accuracy, hardware_experiment, simulate
from rusttraj.tvlqr import tvlqr


@pytest.fixture(scope="module")
def goto():
    sol = rt.solve(rt.tasks.ballbot("goto"), scheme="hermite_simpson", nodes=50, init="linear")
    assert sol.success
    return sol, tvlqr(sol)


def _tilted():
    x0 = np.zeros(10)
    x0[0], x0[2] = -0.02, 0.02  # 1.1 degrees of roll and pitch
    return x0


def test_closed_loop_tracks_open_loop_diverges(goto):
    sol, ctrl = goto
    closed = simulate(sol, ctrl, x0=_tilted())
    assert closed.status == "ok" and closed.t[-1] == pytest.approx(sol.T)
    assert closed.final_position_error < 3e-3  # measured 3.1e-4 m
    assert closed.max_position_deviation < 0.1  # measured 0.031 m
    assert closed.u.shape == (1001, 3) and np.all(np.isfinite(closed.u))
    opened = simulate(sol, x0=_tilted())  # the upright ballbot is unstable
    assert opened.status == "diverged" and not opened.closed_loop
    assert 0.3 < opened.failure_time < 2.0  # measured 1.11 s
    assert opened.final_position_error == np.inf
    assert np.all(np.isnan(opened.x[opened.t > opened.failure_time]))
    # even from the plan's own start the open loop falls before T (HS N = 50)
    assert simulate(sol).status == "diverged"
    nominal = simulate(sol, ctrl)
    assert nominal.ok and nominal.final_position_error < 1e-4  # measured 2.4e-6 m


def test_hold_after_T_and_disturbances(goto):
    sol, ctrl = goto
    held = simulate(sol, ctrl, t_final=sol.T + 1.5)
    assert held.ok and held.final_error < 1e-3  # measured 1.2e-5
    np.testing.assert_allclose(held.u_plan[-1], ctrl.u_goal, atol=1e-12)

    def push(t):
        return np.array([1.0, 0.0, 0.0]) if 1.0 <= t < 1.2 else np.zeros(3)

    def kick(t):
        x = np.zeros(10)
        x[3] = 0.2 if 2.0 <= t < 2.1 else 0.0
        return x

    a = simulate(sol, ctrl, disturbance=push)
    b = simulate(sol, ctrl, disturbance={"input": push, "state": kick})
    for sim in (a, b):
        assert sim.ok and 1e-3 < sim.max_position_deviation < 0.1  # measured 0.018 m
        assert sim.final_position_error < 0.02  # measured 1.7e-3, 3.2e-3 m
    assert np.max(np.abs(a.x - b.x)) > 1e-3
    with pytest.raises(ValueError, match="disturbance"):
        simulate(sol, ctrl, disturbance={"torque": push})


def test_mismatch_and_noise(goto):
    sol, ctrl = goto
    heavy = simulate(sol, ctrl, model=rt.Ballbot(params={"m_t": 20.0}))
    assert heavy.ok and 1e-4 < heavy.final_position_error < 0.05  # measured 7.1e-3 m
    kw = {"noise": 0.002, "t_final": 0.5}
    a = simulate(sol, ctrl, seed=3, **kw)
    b = simulate(sol, ctrl, seed=3, **kw)
    c = simulate(sol, ctrl, seed=4, **kw)
    np.testing.assert_array_equal(a.x, b.x)
    assert np.max(np.abs(a.x - c.x)) > 1e-4
    assert np.max(np.abs(a.u - a.u_plan)) > 0.01  # the controller sees the noise


def test_accuracy_definition(goto):
    sol, ctrl = goto
    acc = accuracy(sol, ctrl)
    sim = acc.simulation
    assert acc.status == "ok" and acc.samples == 1001
    np.testing.assert_allclose(sim.t, np.linspace(0.0, sol.T, 1001), rtol=0, atol=1e-12)
    assert acc.mse == pytest.approx(np.mean((sim.u - sim.u_plan) ** 2), rel=1e-12)
    _, u_star = sol.interpolate(sim.t)
    np.testing.assert_allclose(sim.u_plan, u_star, atol=1e-11)
    assert acc.max_state_deviation == pytest.approx(np.max(np.abs(sim.x - sim.x_plan)))
    default = accuracy(sol)  # builds the default TVLQR
    assert default.mse == pytest.approx(acc.mse, rel=1e-6)


@pytest.fixture(scope="module")
def sweep():
    out = {}
    for scheme in ("trapezoidal", "hermite_simpson"):
        for n in (20, 50, 100):
            sol = rt.solve(rt.tasks.ballbot("one_obstacle"), scheme=scheme, nodes=n, init="zero")
            assert sol.success
            out[scheme, n] = accuracy(sol)
    return out


@pytest.mark.parametrize(
    ("nodes", "min_ratio"),
    [(20, 100.0), (50, 5e3), (100, 5e4)],  # measured 920, 3.6e4, 6.3e5
)
def test_hermite_simpson_more_accurate_than_trapezoidal(sweep, nodes, min_ratio):
    trap, hs = sweep["trapezoidal", nodes], sweep["hermite_simpson", nodes]
    assert trap.status == hs.status == "ok"
    assert trap.mse / hs.mse > min_ratio
    assert hs.max_position_deviation < trap.max_position_deviation


def test_accuracy_converges_with_nodes(sweep):
    for scheme, order in (("trapezoidal", 3.0), ("hermite_simpson", 6.0)):
        mse = [sweep[scheme, n].mse for n in (20, 50, 100)]
        assert mse[0] > mse[1] > mse[2]
        # MSE ~ h^(2p): trapezoidal p = 2 (measured slope 3.9), Hermite-Simpson p = 4 (7.9)
        slope = np.log(mse[0] / mse[2]) / np.log(100 / 20)
        assert slope > order
    assert sweep["hermite_simpson", 100].mse < 1e-9  # measured 2.6e-11


def test_quadrotor_peer_values():
    # docs/quadrotor.md 7: Drake's TVLQR (with the affine term) gives 4.2e-5 (trapezoidal N = 50)
    # and 5.9e-9 (Hermite-Simpson N = 50); open-loop final position error 4.7 m vs 0.054 m.
    peers = {"trapezoidal": (4.2e-5, 4.7), "hermite_simpson": (5.9e-9, 0.054)}
    for scheme, (mse_peer, open_peer) in peers.items():
        sol = rt.solve(rt.tasks.quadrotor(), scheme=scheme, nodes=50, init="linear")
        assert sol.success
        acc = accuracy(sol, tvlqr(sol, affine=True))
        assert acc.mse == pytest.approx(mse_peer, rel=0.05)  # measured 4.239e-5, 5.899e-9
        opened = simulate(sol)
        assert opened.final_position_error == pytest.approx(open_peer, rel=0.05)


def test_hardware_experiment():
    hw = hardware_experiment(seed=0)
    sol = hw["solution"]
    assert sol.success and sol.T <= 7.0 + 1e-5
    lo, hi = sol.problem.state_bounds
    assert np.all(sol.x >= lo - 1e-6) and np.all(sol.x <= hi + 1e-6)
    assert np.max(np.abs(sol.u)) <= 3.0 + 1e-6
    nominal, mism = hw["nominal"], hw["mismatch_noise"]
    assert nominal["status"] == mism["status"] == "ok"
    assert nominal["max_xy_deviation"] < 1e-4  # measured 1.1e-6 m
    assert 1e-3 < mism["max_xy_deviation"] < 0.05  # measured 0.010 m
    assert mism["final_position_error"] < 0.05  # measured 9.4e-3 m
    assert hw["open_loop"]["status"] == "diverged"


def test_a_user_model_is_stabilised_saturated_and_scored():
    """TVLQR, simulate and accuracy on a CasADi point mass (tests/user_tasks.py): the facts
    come from the model, the input bounds from the problem."""
    pytest.importorskip("casadi")
    import user_tasks

    sol = rt.solve(user_tasks.point_mass(), scheme="hermite_simpson", nodes=25, solver="sqp")
    assert sol.success
    ctrl = tvlqr(sol)
    assert ctrl.status == "ok"
    tracked = simulate(sol, ctrl)
    assert tracked.status == "ok" and tracked.final_position_error < 1e-2
    x0 = sol.x[0] + np.array([0.0, -0.3, 0.0, -3.0])  # pushed down: the feedback asks > 4
    lo, hi = sol.problem.input_bounds
    clipped = simulate(sol, ctrl, x0=x0)
    free = simulate(sol, ctrl, x0=x0, saturate=False)
    assert np.all(clipped.u >= lo) and np.all(clipped.u <= hi)
    assert np.any(np.isclose(np.abs(clipped.u), 4.0))
    assert np.max(np.abs(free.u)) > 4.0 + 1e-3
    acc = accuracy(sol, ctrl)
    assert acc.status == "ok" and acc.mse < 1e-4  # unperturbed: tracks the plan
