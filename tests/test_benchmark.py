"""Benchmark studies: the quick preset end to end, resuming, spec errors, report errors,
the Dask scheduler and the CasADi peer comparison."""

import re
import sqlite3
import textwrap
import tomllib

import pytest

import rusttraj as rt
from rusttraj import cli
from rusttraj.benchmark import SpecError, Store, load_spec, presets, run_study
from rusttraj.benchmark.findings import ipopt_faster
from rusttraj.benchmark.spec import parse_spec

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
QUICK_FIGURES = [
    "goto_x_solution.png",
    "goto_u_solution.png",
    "goto_K_solution.png",
    "time_lin_init.png",
    "time_homo_init.png",
    "nodes_sweep_cpu_time.png",
    "nodes_sweep_integration_accuracy.png",
    "nodes_sweep_objective_function.png",
    "slalom_xy.png",
    "quadrotor_path.png",
]
TINY_SPEC = """\
repeats = 1

[[experiment]]
name = "lin"
tasks = ["ballbot/goto"]
schemes = ["trapezoidal"]
nodes = [10]
inits = ["linear"]
solvers = ["ipopt"]

[[experiment]]
name = "inc"
tasks = ["ballbot/one_obstacle"]
schemes = ["trapezoidal"]
nodes = [10]
inits = ["incremental"]
init_from = "lin"
solvers = ["ipopt"]
"""


def _stored(directory):
    with sqlite3.connect(directory / "results.sqlite") as con:
        return con.execute("SELECT key, finished_at, status FROM runs ORDER BY key").fetchall()


@pytest.fixture(scope="module")
def quick_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    assert cli.main(["bench", "quick", "--out", str(out), "--jobs", "2"]) == 0
    return out


def test_quick_preset_builds_store_figures_and_report(quick_dir):
    rows = _stored(quick_dir)
    assert len(rows) == len(presets.quick().runs())
    for name in QUICK_FIGURES:
        data = (quick_dir / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 10_000, name
    md = (quick_dir / "report.md").read_text()
    assert "## Findings" in md
    assert "## Missing data points" in md
    assert "## Machine and versions" in md
    for claim in ("IPOPT is faster", "Hermite-Simpson is more accurate", "Incremental"):
        assert claim in md
    page = (quick_dir / "report.html").read_text()
    assert page.count("data:image/png;base64,") == len(QUICK_FIGURES)
    assert (quick_dir / "runs.csv").read_text().count("\n") == len(rows) + 1


def test_quick_preset_records_paper_quantities(quick_dir):
    store = Store.open(quick_dir)
    try:
        (slalom,) = store.runs("slalom_xy")
        sweep = store.runs("nodes_sweep")
        incremental = store.runs("time_homo_init")
    finally:
        store.close()
    assert slalom["success"] and slalom["passes"] == "RL"
    assert slalom["mse"] is not None and slalom["mse"] < 1e-3
    assert slalom["versions"]["rusttraj"] and slalom["machine"]["cpu_count"] >= 1
    assert sum(slalom["timings"].values()) == pytest.approx(slalom["solve_time"], rel=0.05)
    assert any(r["mse"] is not None for r in sweep)
    assert all(r["init_source"] for r in incremental if r["success"])


def test_speed_finding_counts_the_wins_of_both_solvers(quick_dir):
    store = Store.open(quick_dir)
    try:
        finding = ipopt_faster(store)
        sweep = store.runs("nodes_sweep")
    finally:
        store.close()
    times = {(r["scheme"], r["nodes"], r["solver"]): r["solve_time"] for r in sweep if r["success"]}
    both = [(s, n) for (s, n, solver) in times if solver == "ipopt" and (s, n, "sqp") in times]
    sqp_wins = sum(times[(s, n, "sqp")] < times[(s, n, "ipopt")] for s, n in both)
    m = re.search(r"IPOPT faster in (\d+) of (\d+) .*?, the SQP in (\d+)", finding.evidence)
    assert m, finding.evidence
    assert (int(m[1]), int(m[2]), int(m[3])) == (len(both) - sqp_wins, len(both), sqp_wins)
    for scheme in {s for s, _ in both}:
        assert f"{scheme} " in finding.evidence.split("by scheme")[1]


def test_rerun_solves_nothing(quick_dir, capsys):
    before = _stored(quick_dir)
    assert cli.main(["bench", "quick", "--out", str(quick_dir), "--jobs", "1", "--no-report"]) == 0
    assert "0 run now" in capsys.readouterr().out
    assert _stored(quick_dir) == before


def test_report_rebuilds_from_store(quick_dir, capsys):
    (quick_dir / "report.md").unlink()
    assert cli.main(["report", str(quick_dir)]) == 0
    assert (quick_dir / "report.md").stat().st_size > 0
    assert "report" in capsys.readouterr().out


def test_study_resumes_with_only_the_new_runs(tmp_path):
    spec_path = tmp_path / "tiny.toml"
    spec_path.write_text(TINY_SPEC)
    spec = load_spec(spec_path)
    first = parse_spec(tomllib.loads(TINY_SPEC.split('\n\n[[experiment]]\nname = "inc"')[0]))
    done = run_study(first, tmp_path / "out", jobs=1, progress=False)
    assert (done.executed, done.skipped) == (1, 0)
    rest = run_study(spec, tmp_path / "out", jobs=1, progress=False)
    assert (rest.executed, rest.skipped) == (1, 1)
    store = Store.open(tmp_path / "out")
    try:
        (inc,) = store.runs("inc")
        (lin,) = store.runs("lin")
    finally:
        store.close()
    assert inc["success"] and inc["init"] == "incremental" and inc["init_source"] == lin["key"]


@pytest.mark.parametrize(
    ("edit", "key", "line"),
    [
        (("nodes = [10]\ninits", "nodez = [10]\ninits"), "experiment[0].nodez", 7),
        (('solvers = ["ipopt"]\n', 'solvers = ["snopt"]\n'), "experiment[0].solvers", 9),
        (('init_from = "lin"', 'init_from = "nope"'), "experiment[1].init_from", 17),
        (("repeats = 1", "repeats = 0"), "repeats", 1),
    ],
)
def test_bad_spec_names_key_and_line(tmp_path, capsys, edit, key, line):
    path = tmp_path / "bad.toml"
    path.write_text(TINY_SPEC.replace(*edit, 1))
    with pytest.raises(SpecError, match=re.escape(f"line {line}: key '{key}'")):
        load_spec(path)
    assert cli.main(["bench", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"line {line}" in err and key in err
    assert not (tmp_path / "o").exists()


def test_spec_syntax_error_has_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(TINY_SPEC.replace('name = "inc"', 'name = "inc'))
    with pytest.raises(SpecError, match=r"invalid TOML.*line 12"):
        load_spec(path)


def test_report_on_empty_or_foreign_directory(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "results.sqlite" in err and "rusttraj bench" in err
    with sqlite3.connect(tmp_path / "results.sqlite") as con:
        con.execute("CREATE TABLE other (x)")
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "not a rusttraj benchmark store" in capsys.readouterr().err
    (tmp_path / "results.sqlite").write_text("hello")
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "not a rusttraj benchmark store" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path / "missing")]) == 2
    assert "no such directory" in capsys.readouterr().err
    empty = tmp_path / "empty"
    Store.create(empty).close()
    assert cli.main(["report", str(empty)]) == 2
    assert "holds no runs" in capsys.readouterr().err


def test_dry_run_counts_runs(tmp_path, capsys):
    assert cli.main(["bench", "paper", "--out", str(tmp_path), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1].split()[:2] == ["total", str(len(presets.paper().runs()))]
    assert any(line.split()[:2] == ["nodes_sweep", "234"] for line in lines)


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["demo"],
        ["solve"],
        ["bench"],
        ["bench", "paper"],
        ["bench", "quick"],
        ["bench", "run"],
        ["bench", "solvers"],
        ["bench", "peers"],
        ["report"],
    ],  # fmt: skip
)
def test_every_command_has_help(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv + ["--help"])
    assert exc.value.code == 0
    assert "usage: rusttraj" in capsys.readouterr().out


def test_dask_scheduler(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    spec_path = tmp_path / "tiny.toml"
    spec_path.write_text(TINY_SPEC)
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        result = run_study(
            load_spec(spec_path),
            tmp_path / "out",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert (result.executed, result.failed) == (2, 0)
    assert len(_stored(tmp_path / "out")) == 2


def test_peers_casadi_matches_rusttraj():
    pytest.importorskip("casadi")
    from rusttraj.benchmark import peers

    rows = peers.compare(
        ["goto", "quadrotor/cylinder"],
        schemes=("trapezoidal",),
        nodes=10,
        quadrotor_nodes=15,
        repeats=1,
        solvers=("ipopt",),
        # an option that leaves IPOPT's path alone: the same objective to the last bit
        ipopt_variants={"quiet": {"print_frequency_iter": 2}},
    )
    assert [(r["task"], r["nodes"], r["init"]) for r in rows] == [
        ("goto", 10, "linear"),
        ("quadrotor/cylinder", 15, "zero"),
    ]
    for row in rows:
        assert row["casadi_success"] and row["ipopt_success"], row
        assert row["casadi_objective"] == pytest.approx(row["ipopt_objective"], rel=1e-6)
        assert 0.0 < row["ipopt_callbacks"] < 1.0
        assert row["solvers"] == ["casadi", "ipopt", "ipopt quiet"]
        assert row["ipopt quiet_objective"] == row["ipopt_objective"]
    assert "CasADi IPOPT" in peers.format_table(rows)
    assert "rusttraj ipopt quiet" in peers.format_table(rows)


def test_peers_casadi_dynamics_match_rusttraj():
    pytest.importorskip("casadi")
    from rusttraj.benchmark import peers
    from rusttraj.benchmark.casadi_nlp import ballbot_dynamics, quadrotor_dynamics

    for make, model in ((ballbot_dynamics, rt.Ballbot()), (quadrotor_dynamics, rt.Quadrotor())):
        assert peers.verify_dynamics(make(model.params), model) < 1e-12
    wrong = dict(rt.Quadrotor().params, m=0.6)
    with pytest.raises(RuntimeError, match="differ"):
        peers.verify_dynamics(quadrotor_dynamics(wrong), rt.Quadrotor())


def test_spec_format_example_parses():
    from rusttraj.benchmark import spec

    example = spec.__doc__.split("):\n\n", 1)[1].split("\n\nA bad spec")[0]
    runs = parse_spec(tomllib.loads(textwrap.dedent(example))).runs()
    assert len(runs) == 20
    assert {r.time_limit for r in runs} == {30.0}


def test_other_optima_are_known_per_task_not_per_model():
    from rusttraj.benchmark.report import _other_optimum

    row = {"task": "quadrotor/cylinder", "nodes": 50, "objective": 60.0}
    assert _other_optimum(row)
    assert not _other_optimum(row | {"objective": 54.06})
    assert not _other_optimum(row | {"nodes": 20})
    assert not _other_optimum(row | {"task": "user_tasks:point_mass"})
