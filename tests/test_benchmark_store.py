"""The benchmark store and specs under stress: damaged files, concurrent coordinators,
run claims, resumed worker errors, specs rejected at load, workers of a killed
coordinator."""

import multiprocessing
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from rusttraj import cli
from rusttraj.benchmark import SpecError, Store, StoreError, load_spec, run_study
from rusttraj.benchmark.spec import parse_spec
from rusttraj.benchmark.store import FILENAME

SPEC = """\
repeats = 1

[[experiment]]
name = "grid"
tasks = ["ballbot/goto"]
schemes = ["trapezoidal", "euler"]
nodes = [10, 12, 14]
inits = ["linear"]
solvers = ["ipopt"]
"""
RUNS = 6
TRIALS = 12  # concurrent creations of a new store (the race showed in ~1 of 20)


def _row(key, status="solve_succeeded", **extra):
    return {
        "key": key,
        "experiment": "grid",
        "task": "ballbot/goto",
        "scheme": "euler",
        "nodes": 10,
        "init": "linear",
        "solver": "ipopt",
        "status": status,
        "success": status == "solve_succeeded",
        "finished_at": "2026-01-01T00:00:00",
        **extra,
    }


def _one_error_line(capsys, *words):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rusttraj: error: "), err
    for w in words:
        assert w in err[0]
    return err[0]


@pytest.mark.parametrize("pages", [(2, 3), (10, 12), (40, 41)])
def test_damaged_store_is_refused_with_one_line(tmp_path, capsys, pages):
    store = Store.create(tmp_path)
    for i in range(300):
        store.insert(_row(f"k{i:04d}", solution="x" * 2000))
    store.close()
    path = tmp_path / FILENAME
    data = bytearray(path.read_bytes())
    page = 4096
    assert len(data) > 20 * page
    # Overwrite b-tree pages of the tables; the header and the schema page stay intact.
    first, last = pages
    data[first * page : last * page] = b"\xa5" * ((last - first) * page)
    path.write_bytes(bytes(data))
    with pytest.raises(StoreError, match="damaged"):
        Store.open(tmp_path)
    assert cli.main(["report", str(tmp_path)]) == 2
    _one_error_line(capsys, str(path), "damaged")
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    assert cli.main(["bench", "run", str(spec), "--out", str(tmp_path), "--no-report"]) == 2
    _one_error_line(capsys, "damaged")


def _create(directory, barrier):
    barrier.wait()
    Store.create(directory).close()


def test_concurrent_creation_of_a_new_store(tmp_path):
    ctx = multiprocessing.get_context("fork")
    for trial in range(TRIALS):
        directory = tmp_path / f"d{trial}"
        barrier = ctx.Barrier(4)
        procs = [ctx.Process(target=_create, args=(directory, barrier)) for _ in range(4)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
        assert [p.exitcode for p in procs] == [0, 0, 0, 0]
        store = Store.open(directory)
        assert store.count() == 0
        store.close()


def test_claims_keep_two_coordinators_apart(tmp_path):
    a, b = Store.create(tmp_path), Store.create(tmp_path)
    b.owner = "another-owner"  # a second coordinator, as seen from the store
    b.con.execute("PRAGMA busy_timeout = 60000")
    assert a.claim("k1") == "claimed"
    assert a.claim("k1") == "claimed"  # our own claim (a crashed worker's retry)
    # b's view: a's process runs, so the run is a's.
    assert b.claim("k1") == "busy"
    a.insert(_row("k1"))
    assert b.claim("k1") == "done"
    # A claim of a process that is gone is taken over.
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        text=True,
        capture_output=True,
        check=True,
    )
    pid = int(dead.stdout)
    a.con.execute(
        "INSERT INTO claims VALUES ('k2', ?, ?, '2026-01-01')",
        (a.owner.rsplit(":", 2)[0] + f":{pid}:1", pid),
    )
    assert b.claim("k2") == "claimed"
    a.release()
    b.release()
    assert a.con.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0
    a.close()
    b.close()


def test_two_bench_runs_on_a_new_directory_share_the_runs(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "rusttraj", "bench", "run", str(spec), "--out", str(out)]
    argv += ["--jobs", "1", "--no-report"]
    procs = [
        subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    executed = []
    for stdout, _ in results:
        summary = next(line for line in stdout.splitlines() if "run now" in line)
        executed.append(int(summary.split(" run now")[0].rsplit(", ", 1)[1]))
    # Every run solved once, by one of the two.
    assert sum(executed) == RUNS
    store = Store.open(out)
    assert store.count() == RUNS and all(r["success"] for r in store.runs())
    store.close()


def test_resume_retries_worker_errors(tmp_path):
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC)
    spec = load_spec(spec_path)
    out = tmp_path / "out"
    assert run_study(spec, out, jobs=1, progress=False).executed == RUNS
    with sqlite3.connect(out / FILENAME) as con:
        (key,) = con.execute("SELECT key FROM runs LIMIT 1").fetchone()
        con.execute(
            "UPDATE runs SET status = 'worker_error', success = 0, iterations = NULL WHERE key = ?",
            (key,),
        )
        (other,) = con.execute("SELECT key FROM runs WHERE key != ? LIMIT 1", (key,)).fetchone()
        con.execute(
            "UPDATE runs SET status = 'maximum_iterations_exceeded' WHERE key = ?", (other,)
        )
    result = run_study(spec, out, jobs=1, progress=False)
    # The worker error is solved again; a solver status is a result and stays.
    assert (result.executed, result.skipped) == (1, RUNS - 1)
    store = Store.open(out)
    rows = {r["key"]: r for r in store.runs()}
    store.close()
    assert rows[key]["status"] == "solve_succeeded" and rows[key]["iterations"] > 0
    assert rows[other]["status"] == "maximum_iterations_exceeded"


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (
            ("nodes = [10, 12, 14]", "nodes = { start = 10, stop = 100000000 }"),
            ["line 7", "nodes", "node counts"],
        ),
        (("nodes = [10, 12, 14]", "nodes = [10, 10000000]"), ["nodes", "100000"]),
        (("repeats = 1", "repeats = 1\ntime_limit = inf"), ["line 2", "time_limit", "finite"]),
        (
            ('solvers = ["ipopt"]', 'solvers = ["sqp"]\ntime_limit = { sqp = nan }'),
            ["time_limit.sqp", "finite"],
        ),
        (
            ('solvers = ["ipopt"]', 'solvers = ["sqp"]\n[experiment.options.sqp]\nhesian = "bfgs"'),
            ["line 11", "options.sqp.hesian", "unknown option", "hessian"],
        ),
        (
            ('solvers = ["ipopt"]', 'solvers = ["sqp"]\n[experiment.options.sqp]\nhessian = "x"'),
            ["options.sqp.hessian", "bfgs"],
        ),
        (
            ('solvers = ["ipopt"]', 'solvers = ["ipopt"]\n[experiment.options.ipopt]\nmu = 1'),
            ["options.ipopt.mu", "not a valid option"],
        ),
        (
            (
                'solvers = ["ipopt"]',
                'solvers = ["ipopt"]\n[experiment.options.ipopt]\nmax_iter = 9',
            ),
            ["options.ipopt.max_iter", "experiment setting"],
        ),
    ],
)
def test_bad_specs_are_refused_at_load(tmp_path, capsys, edit, words):
    path = tmp_path / "bad.toml"
    assert edit[0] in SPEC
    path.write_text(SPEC.replace(*edit, 1))
    start = time.perf_counter()
    with pytest.raises(SpecError) as info:
        load_spec(path)
    for w in words:
        assert w in str(info.value)
    for extra in ([], ["--dry-run"]):
        assert cli.main(["bench", "run", str(path), "--out", str(tmp_path / "o"), *extra]) == 2
        _one_error_line(capsys, *words)
    assert time.perf_counter() - start < 20  # refused before anything is expanded
    assert not (tmp_path / "o").exists()


def test_ipopt_options_in_a_spec_take_any_number(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(
        SPEC.replace(
            'solvers = ["ipopt"]',
            'solvers = ["ipopt"]\n[experiment.options.ipopt]\nmax_cpu_time = 20\nmax_soc = 4.0',
        )
    )
    (exp,) = load_spec(path).experiments
    assert exp.options == {"ipopt": {"max_cpu_time": 20, "max_soc": 4.0}}


def test_non_utf8_spec_is_one_error_line(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(SPEC.replace('"grid"', '"gr\xefd"').encode("latin-1"))
    assert cli.main(["bench", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    _one_error_line(capsys, str(path), "UTF-8")


def _children(pid):
    out = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _running(pid):
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_workers_exit_when_the_coordinator_is_killed(tmp_path):
    spec = tmp_path / "slow.toml"
    spec.write_text(
        textwrap.dedent("""\
        [[experiment]]
        name = "slow"
        tasks = ["quadrotor/cylinder"]
        schemes = ["hermite_simpson", "trapezoidal"]
        nodes = [50, 60]
        inits = ["zero"]
        solvers = ["sqp"]
        """)
    )
    argv = [
        sys.executable,
        "-m",
        "rusttraj",
        "bench",
        "run",
        str(spec),
        "--out",
        str(tmp_path / "out"),
        "--jobs",
        "2",
        "--no-report",
    ]
    coordinator = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers: set[int] = set()
        while len(workers) < 3 and time.monotonic() < deadline:  # 2 workers + resource tracker
            time.sleep(0.2)
            workers = _children(coordinator.pid)
        assert len(workers) >= 3, "the coordinator started no workers"
        time.sleep(1.0)  # let them start solving
    finally:
        os.kill(coordinator.pid, signal.SIGKILL)
        coordinator.wait()
    deadline = time.monotonic() + 20
    while any(_running(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    alive = [w for w in workers if _running(w)]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, "workers outlived their coordinator"


def test_unreachable_scheduler_is_one_error_line(tmp_path, capsys):
    pytest.importorskip("dask.distributed")
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    argv = ["bench", "run", str(spec), "--out", str(tmp_path / "o"), "--scheduler", "nonsense"]
    assert cli.main(argv) == 2
    _one_error_line(capsys, "--scheduler nonsense", "cannot connect")


@pytest.mark.parametrize("entry", [1, None, "x", [1], True])
def test_an_experiment_that_is_not_a_table_is_a_spec_error(entry):
    with pytest.raises(SpecError, match=r"experiment\[0\]"):
        parse_spec({"experiment": [entry]})


def test_the_spec_format_states_its_limits():
    from rusttraj.benchmark import spec

    for limit in (spec.MAX_NODE_COUNTS, spec.MAX_NODES, spec.MAX_RUNS):
        assert str(limit) in spec.__doc__
