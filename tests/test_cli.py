"""`rusttraj solve`: bad input is one `rusttraj: error:` line with exit code 2; solver
options, the iteration limit and verbose output from the command line."""

import json

import pytest

from rusttraj import cli


def _one_error_line(capsys, *words):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rusttraj: error: "), err
    for w in words:
        assert w in err[0]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["ballbot/nope"], ["task", "goto"]),
        (["boat/goto"], ["boat"]),
        (["ballbot/goto", "--nodes", "1"], ["nodes", ">= 2"]),
        (["ballbot/goto", "--nodes", "-5"], ["nodes"]),
        (["ballbot/goto", "--nodes", "abc"], ["--nodes", "abc"]),
        (["ballbot/goto", "--nodes", "1000000000000"], ["nodes", "memory"]),
        (["ballbot/goto", "--nodes", str(2**62)], ["nodes"]),
        (["ballbot/goto", "--tol", "nan"], ["tol"]),
        (["ballbot/goto", "--tol", "-1"], ["tol"]),
        (["ballbot/goto", "--tol", "abc"], ["--tol"]),
        (["ballbot/goto", "--scheme", "rk4"], ["--scheme", "rk4"]),
        (["ballbot/goto", "--max-iter", "0"], ["--max-iter"]),
        (["ballbot/goto", "--options", "mu_strategy"], ["--options", "KEY=VALUE"]),
        (["ballbot/goto", "--options", "no_such=1"], ["no_such", "not a valid option"]),
        (["ballbot/goto", "--options", "max_soc=2.5"], ["max_soc"]),
        (["ballbot/goto", "--options", "tol=1e-3"], ["--tol"]),
        (["ballbot/goto", "--solver", "sqp", "--options", "hessian=nope"], ["hessian", "bfgs"]),
        (["ballbot/goto", "--json", "/nonexistent/dir/sol.json"], ["--json", "/nonexistent"]),
        (["ballbot/goto", "--json", "."], ["--json", "directory"]),
    ],
)
def test_bad_solve_input_is_one_error_line(args, words, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(cli.main(["solve", *args]))
    assert exc.value.code == 2
    _one_error_line(capsys, *words)


@pytest.mark.parametrize("command", ["solvers", "sqp", "peers"])
def test_bench_repeats_must_be_positive(command, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", command, "--repeats", "0"])
    assert exc.value.code == 2
    _one_error_line(capsys, "--repeats", "integer >= 1")


def test_unwritable_plot_directory_is_one_error_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["solve", "ballbot/goto", "--nodes", "10", "--plot", str(blocker / "d")]) == 2
    _one_error_line(capsys, str(blocker))


def test_solve_with_options_and_max_iter(tmp_path, capsys):
    out = tmp_path / "sol.json"
    argv = ["solve", "ballbot/goto", "--nodes", "12", "--json", str(out)]
    assert cli.main(argv + ["--options", "mu_strategy=adaptive", "max_soc=4"]) == 0
    assert json.loads(out.read_text())["status"] == "solve_succeeded"
    capsys.readouterr()
    assert cli.main(argv + ["--max-iter", "2"]) == 1
    assert "maximum_iterations_exceeded" in capsys.readouterr().out
    assert json.loads(out.read_text())["iterations"] == 2


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_solve_verbose_prints_the_iterations(solver, capfd):
    argv = ["solve", "ballbot/goto", "--nodes", "10", "--solver", solver]
    assert cli.main(argv + ["--verbose"]) == 0
    captured = capfd.readouterr()
    assert "inf_pr" in captured.out + captured.err  # the iteration table's header
    assert cli.main(argv) == 0
    captured = capfd.readouterr()
    assert "inf_pr" not in captured.out + captured.err


def test_ctrl_c_outside_a_solve_is_one_line(monkeypatch, capsys):
    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("rusttraj.tasks.by_name", interrupted)
    assert cli.main(["solve", "ballbot/goto"]) == 130
    assert capsys.readouterr().err.strip() == "rusttraj: interrupted"
