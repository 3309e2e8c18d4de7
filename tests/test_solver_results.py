"""The typed results `_core.solve_sqp` and `_core.solve_ipopt` return: read-only
pyclasses with numpy vectors, consistent with the NLP they solved."""

import numpy as np
import pytest

import rusttraj as rt
from rusttraj import _core
from rusttraj.ipopt import default_settings
from rusttraj.ipopt_library import default_library, library_path


@pytest.fixture(scope="module")
def goto_nlp():
    tr = rt.tasks.ballbot("goto").transcribe("trapezoidal", 30)
    return tr, tr.initial_guess("linear")


def _check_common(r, tr):
    assert isinstance(r, _core.SolveResult)
    n, m = len(tr.variable_bounds()[0]), len(tr.constraint_bounds()[0])
    for name, size in (("y", n), ("multipliers", m), ("z_lo", n), ("z_hi", n)):
        v = getattr(r, name)
        assert isinstance(v, np.ndarray) and v.dtype == np.float64 and v.shape == (size,)
    assert r.objective == pytest.approx(tr.objective(r.y), rel=1e-12)
    assert np.all(r.z_lo >= 0) and np.all(r.z_hi >= 0)
    # Read-only: attributes cannot be set, and changing a returned array leaves the result.
    with pytest.raises(AttributeError):
        r.status = "solved"
    y = r.y
    y[:] = np.nan
    assert np.all(np.isfinite(r.y))


def test_sqp_result_is_typed_and_matches_its_nlp(goto_nlp):
    tr, y0 = goto_nlp
    r = _core.solve_sqp(tr, y0.tolist(), {"tol": 1e-8, "max_iter": 100})
    assert isinstance(r, _core.SqpResult)
    _check_common(r, tr)
    assert r.status == "solved" and r.success
    assert r.primal_infeasibility <= 1e-8 and r.dual_infeasibility <= 1e-8
    assert r.qp_solves >= r.iterations >= 1
    assert r.qp_warm_solves <= r.qp_solves
    # The working set: every equality row is in it; codes are -1, 0, 1.
    g_lo, g_hi = (np.asarray(b) for b in tr.constraint_bounds())
    rows, cols = r.active_constraints, r.active_variables
    assert rows.dtype == np.int8 and rows.shape == g_lo.shape
    assert cols.dtype == np.int8 and cols.shape == r.y.shape
    assert set(np.unique(rows)) <= {-1, 0, 1} and set(np.unique(cols)) <= {-1, 0, 1}
    assert np.all(rows[g_lo == g_hi] == 1)
    parts = (r.time_evaluation, r.time_qp, r.time_line_search, r.time_other)
    assert all(t >= 0 for t in parts) and sum(parts) > 0


def test_sqp_result_statuses_keep_their_names(goto_nlp):
    tr, y0 = goto_nlp
    r = _core.solve_sqp(tr, y0.tolist(), {"tol": 1e-8, "max_iter": 1})
    assert r.status == "iteration_limit" and not r.success
    assert r.iterations == 1


def test_ipopt_result_is_typed_and_matches_its_nlp(goto_nlp):
    tr, y0 = goto_nlp
    path = library_path(default_library())
    r = _core.solve_ipopt(tr, path, y0.tolist(), default_settings(1e-8, 200))
    assert isinstance(r, _core.IpoptResult)
    _check_common(r, tr)
    assert r.status == "solve_succeeded" and r.success and r.status_code == 0
    assert r.time_total >= r.time_evaluation + r.time_hessian >= 0
    limited = _core.solve_ipopt(tr, path, y0.tolist(), default_settings(1e-8, 1))
    assert limited.status == "maximum_iterations_exceeded" and limited.status_code == -1
    assert not limited.success
