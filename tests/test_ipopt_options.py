"""`rusttraj bench ipopt-options` on one small case: every option set, in its own
environment subprocess, finds the defaults' minimum, and the summary compares like with like."""

import pytest

import rusttraj as rt
from rusttraj import cli
from rusttraj.benchmark import ipopt_options as m
from rusttraj.ipopt_library import default_library

# Both builds where CasADi is installed, else cyipopt-wheels' alone.
LIBRARIES = sorted({"cyipopt", default_library()})

CASE = m.Case("ballbot", "one_obstacle", "trapezoidal", 15, "linear")


def test_option_sets_find_the_same_minimum_as_a_direct_solve():
    sets = [s for s in m.OPTION_SETS if s.name in ("defaults", "mumps_scaling=0")]
    sets.append(m.OPTION_SETS[-1])  # OPENBLAS_NUM_THREADS=1: a second environment
    rows = m.measure([CASE], LIBRARIES, sets)
    assert len(rows) == len(LIBRARIES) * len(sets)
    direct = rt.solve(rt.tasks.ballbot("one_obstacle"), scheme="trapezoidal", nodes=15)
    assert direct.success
    for r in rows:
        assert r["success"], r
        assert r["objective"] == pytest.approx(direct.objective, rel=1e-6)
        assert r["passes"] == m.passes(direct)
    table = m.summary(rows)
    assert {(s["library"], s["set"]) for s in table} == {
        (library, s.name) for library in LIBRARIES for s in sets
    }
    for s in table:
        assert s["cases"] == 1 and s["failed"] == 0 and s["other_minima"] == []
        assert s["ratio"] == 1.0 if s["set"] == "defaults" else s["ratio"] > 0


def test_same_minimum_tells_other_sides_and_objectives_apart():
    ref = {"success": True, "objective": 10.0, "passes": "R"}
    assert m.same_minimum(dict(ref, objective=10.0 + 5e-6), ref)
    assert not m.same_minimum(dict(ref, objective=10.001), ref)
    assert not m.same_minimum(dict(ref, passes="L"), ref)
    assert not m.same_minimum(dict(ref, success=False), ref)


def test_preset_cases_cover_the_paper_ipopt_runs():
    full, strided = m.preset_cases(1), m.preset_cases(8)
    assert len(full) == 132  # 117 of the N sweep and 15 others, each once
    sweep = {c.nodes for c in strided if c.init == "zero" and c.task == "one_obstacle"}
    assert sweep == {10, 50, 90, 130, 170}
    assert set(strided) <= set(full)


def test_cli_rejects_an_unknown_option_set(capsys):
    assert cli.main(["bench", "ipopt-options", "--sets", "bogus"]) != 0
    assert "--sets" in capsys.readouterr().err
