"""Problems named by entry points `module:function` (the fixture module `user_tasks`) in
benchmark specs and `rusttraj solve`, and `Problem.to_dict`/`from_dict` for user models
(written as their tapes)."""

import json
import tomllib

import numpy as np
import pytest

import rusttraj as rt
from rusttraj import cli
from rusttraj.benchmark import SpecError, Store, load_spec, run_study
from rusttraj.benchmark.spec import parse_spec
from rusttraj.entry_point import load_problem

pytest.importorskip("casadi")

SPEC = """\
[[experiment]]
name = "user"
tasks = ["{task}"]
schemes = ["hermite_simpson"]
nodes = [20]
inits = ["linear"]
solvers = ["sqp"]
repeats = 1
accuracy = true
"""


@pytest.fixture(scope="module")
def reference():
    """The fixture problem solved directly, as the benchmark must solve it."""
    import user_tasks

    prob = user_tasks.point_mass()
    return rt.solve(prob, scheme="hermite_simpson", nodes=20, solver="sqp", init="linear")


def test_an_entry_point_is_benchmarked_like_a_built_in_task(tmp_path, reference):
    assert reference.success
    spec = parse_spec(tomllib.loads(SPEC.format(task="user_tasks:point_mass")))
    result = run_study(spec, tmp_path / "out", jobs=1, progress=False)
    assert (result.executed, result.failed) == (1, 0)
    store = Store.open(tmp_path / "out")
    (row,) = store.runs("user")
    assert row["task"] == "user_tasks:point_mass" and row["success"]
    # The worker (another process) solved the same NLP: the SQP is deterministic.
    assert row["objective"] == pytest.approx(reference.objective, rel=1e-10)
    assert row["passes"] == "R"  # the obstacle is above the straight line: passed below
    assert row["mse"] is not None and row["accuracy_status"] == "ok"
    # The stored solution carries its user model (as tapes) and rebuilds it.
    sol = rt.Solution.from_dict(store.solution(row["key"]))
    store.close()
    assert sol.problem.model.name == "point_mass" and sol.problem.name == "point_mass/around"
    assert sol.transcription.objective(sol.y) == pytest.approx(row["objective"], rel=1e-12)


@pytest.mark.parametrize(
    "task, words",
    [
        ("no_such_module_xyz:f", ["cannot import module 'no_such_module_xyz'"]),
        ("user_tasks:missing", ["module 'user_tasks' has no function 'missing'"]),
        ("user_tasks:NOT_A_FUNCTION", ["is a int, not a function"]),
        ("user_tasks:not_a_problem", ["returned a int", "expected an rt.Problem"]),
        ("user_tasks:fails", ["raised RuntimeError: no model today"]),
        ("user_tasks:", ["not an entry point 'module:function'"]),
    ],
)
def test_bad_entry_points_name_the_spec_key_and_line(tmp_path, task, words):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.format(task=task))
    with pytest.raises(SpecError) as err:
        load_spec(path)
    message = str(err.value)
    assert f"{path}, line 3: key 'experiment[0].tasks'" in message, message
    for w in words:
        assert w in message, message


def test_unknown_built_in_task_lists_the_entry_point_form():
    with pytest.raises(SpecError, match="or module:function"):
        parse_spec(tomllib.loads(SPEC.format(task="ballbot/nowhere")))


def test_rusttraj_solve_takes_an_entry_point(tmp_path, capsys, reference):
    out = tmp_path / "sol.json"
    code = cli.main(
        ["solve", "user_tasks:point_mass", "--solver", "sqp", "--nodes", "20", "--json", str(out)]
    )
    assert code == 0, capsys.readouterr()
    d = json.loads(out.read_text())
    assert d["problem"]["user_model"]["name"] == "point_mass"
    sol = rt.Solution.from_dict(d)
    assert sol.objective == pytest.approx(reference.objective, rel=1e-10)
    assert cli.main(["solve", "no_such_module_xyz:f"]) == 2
    assert "cannot import module 'no_such_module_xyz'" in capsys.readouterr().err


def test_a_user_model_problem_round_trips_through_json_bit_for_bit(rng):
    prob = load_problem("user_tasks:point_mass").replace(terminal="bounds")
    d = json.loads(json.dumps(prob.to_dict()))
    assert d["model"] == "point_mass" and d["user_model"]["name"] == "point_mass"
    again = rt.Problem.from_dict(d)
    assert again.to_dict() == d
    a, b = prob.model, again.model
    assert (b.state_names, b.input_names, b.has_position) == (a.state_names, a.input_names, True)
    assert b.facts.state_units == a.facts.state_units == ["m", "m", "m/s", "m/s"]
    x, u, lam = rng.normal(size=(5, 4)), rng.normal(size=(5, 2)), rng.normal(size=(5, 4))
    assert np.array_equal(b.f(x, u), a.f(x, u))
    assert all(
        np.array_equal(p, q) for p, q in zip(b.jacobians(x, u), a.jacobians(x, u), strict=True)
    )
    assert np.array_equal(b.hessian(x, u, lam), a.hessian(x, u, lam))
    tr_a, tr_b = prob.transcribe("trapezoidal", 12), again.transcribe("trapezoidal", 12)
    y = tr_a.initial_guess("linear")
    assert tr_b.objective(y) == tr_a.objective(y)


def test_a_user_model_with_parameters_keeps_them():
    import casadi as ca

    model = rt.Model.from_casadi(
        lambda x, u, p: ca.vertcat(x[1], u[0] / p["m"]), nx=2, nu=1, params={"m": 2.0}
    ).with_params({"m": 3.0})
    prob = rt.Problem(model, [0, 0], [1, 0], [0, 1], [1])
    again = rt.Problem.from_dict(json.loads(json.dumps(prob.to_dict())))
    assert again.model.params == {"m": 3.0}
    assert again.model.f([0, 0], [1.5])[1] == 0.5


def test_built_in_dicts_are_unchanged():
    d = rt.tasks.ballbot("goto").to_dict()
    assert "entry_point" not in d
    assert rt.Problem.from_dict(d).to_dict() == d
