"""Persistence: pickle and deepcopy of models, solutions and controllers; a controller
saved as JSON and loaded again; a solution's nodes as CSV and NPZ with named columns."""

import copy
import csv
import json
import pickle

import numpy as np
import pytest

import rusttraj as rt
from rusttraj import _core
from rusttraj.tvlqr import Controller


@pytest.fixture(scope="module")
def plan():
    sol = rt.solve(rt.tasks.ballbot("one_obstacle"), nodes=25)
    assert sol.success
    return sol


def _probe_states(sol, count=5):
    rng = np.random.default_rng(7)
    return [sol.x[i % sol.nodes] + 0.02 * rng.standard_normal(sol.nx) for i in range(count)]


@pytest.mark.parametrize("copier", [lambda o: pickle.loads(pickle.dumps(o)), copy.deepcopy])
@pytest.mark.parametrize(
    "model", [rt.Ballbot(params={"m_t": 5.0, "r_b": 0.13}), rt.Quadrotor(params={"m": 0.6})]
)
def test_models_pickle_and_copy_with_their_parameters(copier, model, rng):
    clone = copier(model)
    assert type(clone) is type(model)
    assert clone.params == model.params
    x, u = rng.standard_normal((4, model.nx)), rng.standard_normal((4, model.nu))
    assert np.array_equal(clone.f(x, u), model.f(x, u))


def test_core_model_pickles():
    core = _core.Model("ballbot", {"m_t": 4.0})
    clone = pickle.loads(pickle.dumps(core))
    assert clone.name == "ballbot" and dict(clone.parameters()) == dict(core.parameters())


@pytest.mark.parametrize("copier", [lambda o: pickle.loads(pickle.dumps(o)), copy.deepcopy])
def test_solution_pickles_and_copies(plan, copier):
    clone = copier(plan)
    assert np.array_equal(clone.y, plan.y)
    assert (clone.status, clone.objective, clone.max_defect) == (
        plan.status,
        plan.objective,
        plan.max_defect,
    )
    assert clone.max_violation == plan.max_violation
    # The NLP is rebuilt on use, and the copy works as input to the next steps.
    assert clone.transcription.n == plan.transcription.n
    assert clone.transcription.objective(clone.y) == pytest.approx(plan.objective, rel=1e-12)
    assert np.array_equal(clone.interpolate([0.1, 1.3])[0], plan.interpolate([0.1, 1.3])[0])


@pytest.mark.parametrize("copier", [lambda o: pickle.loads(pickle.dumps(o)), copy.deepcopy])
def test_controller_pickles_and_copies(plan, copier):
    ctrl = rt.tvlqr(plan)
    clone = copier(ctrl)
    for t, x in zip([0.0, 0.7, 2.1, 9.0], _probe_states(plan, 4), strict=True):
        assert np.array_equal(clone.u(t, x), ctrl.u(t, x))


@pytest.mark.parametrize("affine", [False, True])
def test_controller_saved_as_json_acts_the_same(plan, affine, tmp_path):
    ctrl = rt.tvlqr(plan, affine=affine)
    path = tmp_path / "ctrl.json"
    path.write_text(json.dumps(ctrl.to_dict()))
    loaded = Controller.from_dict(json.loads(path.read_text()))
    assert (loaded.status, loaded.T, loaded.affine) == (ctrl.status, ctrl.T, affine)
    times = [0.0, 0.33, 0.5 * ctrl.T, ctrl.T, ctrl.T + 1.0]
    for t, x in zip(times, _probe_states(plan, len(times)), strict=True):
        assert np.array_equal(loaded.u(t, x), ctrl.u(t, x))
    assert np.array_equal(loaded.K_grid, ctrl.K_grid)
    assert np.array_equal(loaded.S(0.4), ctrl.S(0.4))
    assert np.array_equal(loaded.Qf, ctrl.Qf)


def test_controller_from_dict_rejects_an_unknown_model(plan):
    d = rt.tvlqr(plan).to_dict()
    d["model"]["name"] = "unicycle"
    with pytest.raises(ValueError, match="unicycle.*model="):
        Controller.from_dict(d)
    with pytest.raises(ValueError, match="made for 'unicycle'"):
        Controller.from_dict(d, model=rt.Ballbot())


def test_controller_of_a_user_model_loads_with_its_tapes_or_the_model_given(tmp_path):
    pytest.importorskip("casadi")
    from rusttraj.benchmark.user_model import casadi_ballbot

    sol = rt.solve(rt.tasks.ballbot("goto").replace(model=casadi_ballbot()), nodes=20)
    assert sol.success
    ctrl = rt.tvlqr(sol)
    d = json.loads(json.dumps(ctrl.to_dict()))
    given = Controller.from_dict(d, model=casadi_ballbot())
    stored = Controller.from_dict(d)  # the model from the tapes in the dict
    assert stored.plan.model.name == "ballbot_casadi"
    for t, x in zip([0.0, 1.1, 9.0], _probe_states(sol, 3), strict=True):
        assert np.array_equal(given.u(t, x), ctrl.u(t, x))
        assert np.array_equal(stored.u(t, x), ctrl.u(t, x))


def test_solution_to_csv_has_named_columns_that_read_back_exactly(plan, tmp_path):
    path = tmp_path / "plan.csv"
    plan.to_csv(path)
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    model = plan.problem.model
    assert rows[0] == ["t", *model.state_names, *model.input_names]
    values = np.array(rows[1:], dtype=np.float64)
    assert values.shape == (plan.nodes, 1 + plan.nx + plan.nu)
    assert np.array_equal(values[:, 0], plan.t)
    assert np.array_equal(values[:, 1 : 1 + plan.nx], plan.x)
    assert np.array_equal(values[:, 1 + plan.nx :], plan.u)


def test_solution_to_npz_has_named_columns(plan, tmp_path):
    path = tmp_path / "plan.npz"
    plan.to_npz(path)
    with np.load(path) as data:
        model = plan.problem.model
        assert np.array_equal(data["t"], plan.t)
        for i, name in enumerate(model.state_names):
            assert np.array_equal(data[name], plan.x[:, i])
        for i, name in enumerate(model.input_names):
            assert np.array_equal(data[name], plan.u[:, i])
        assert list(data["state_names"]) == model.state_names
        assert str(data["status"]) == plan.status
        assert float(data["objective"]) == plan.objective


def test_problem_round_trips_and_replace_changes_only_the_named_fields():
    problem = rt.tasks.ballbot("two_obstacles")
    again = rt.Problem.from_dict(json.loads(json.dumps(problem.to_dict())))
    assert again.to_dict() == problem.to_dict()
    moved = problem.replace(obstacles=[(0.5, 0.5, 0.1)], t_init=2.0)
    expected = {**problem.to_dict(), "obstacles": [[0.5, 0.5, 0.1]], "t_init": 2.0}
    assert moved.to_dict() == expected
    with pytest.raises(TypeError, match="replace: unknown field"):
        problem.replace(obstacle=[])
    with pytest.raises(ValueError, match="x_init"):
        problem.replace(x_init=[0.0])
