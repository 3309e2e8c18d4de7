"""The Rust SQP (Clarabel QP subproblems) on the Rust NLP, returning what `rt.solve` needs."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from . import _core
from .solver_result import Duals, SolverResult


def reusable_solver(tol: float, max_iter: int, options: dict[str, Any]) -> Any:
    """An SQP solver with these settings that keeps its patterns, symbolic factorisations
    and QP solvers from one solve to the next of NLPs with the same structure."""
    return _core.SqpSolver({"tol": tol, "max_iter": max_iter, **options})


def solve_sqp(
    tr: Any,
    y0: np.ndarray,
    tol: float,
    max_iter: int,
    options: dict[str, Any],
    duals: Duals | None = None,
    solver: Any = None,
) -> SolverResult:
    """Runs the SQP from `y0` and, if given, the multipliers and working set `duals` (its
    first Hessian and first QP are then the previous solve's). `solver` is a
    `_core.SqpSolver` made by `reusable_solver` with the same settings, to reuse across
    solves of one NLP structure (None makes a new one). Never raises for a solver failure;
    raises ValueError for a bad option (naming it and the allowed values)."""
    settings = {"tol": tol, "max_iter": max_iter, **options}
    warm = None
    if duals is not None:
        active = duals.working_set or (None, None)
        warm = _core.SqpWarmStart(
            np.asarray(duals.multipliers, dtype=np.float64).tolist(),
            *(np.asarray(z, dtype=np.float64).tolist() for z in duals.bound_multipliers),
            *(None if a is None else np.asarray(a, dtype=np.int8).tolist() for a in active),
        )
    t0 = time.perf_counter()
    y0_list = np.asarray(y0, dtype=np.float64).tolist()
    if solver is None:
        r = _core.solve_sqp(tr, y0_list, settings, warm)
    else:
        r = solver.solve(tr, y0_list, warm, max_iter)
    wall = time.perf_counter() - t0
    parts = {
        "evaluation": r.time_evaluation,
        "qp": r.time_qp,
        "line_search": r.time_line_search,
        "other": r.time_other,
    }
    timings = {**parts, "python_glue": max(wall - sum(parts.values()), 0.0)}
    stats = {
        "qp_iterations": r.qp_iterations,
        "qp_solves": r.qp_solves,
        "qp_warm_solves": r.qp_warm_solves,
        "qp_factorizations": r.qp_factorizations,
        "qp_back_solves": r.qp_back_solves,
        "qp_schur_updates": r.qp_schur_updates,
        "qp_inertia_corrections": r.qp_inertia_corrections,
        "qp_ipm_iterations": r.qp_ipm_iterations,
        "qp_ipm_fallbacks": r.qp_ipm_fallbacks,
        "qp_active_set_time": r.time_qp_active_set,
        "primal_infeasibility": r.primal_infeasibility,
        "dual_infeasibility": r.dual_infeasibility,
        "complementarity": r.complementarity,
    }
    working_set = (r.active_constraints, r.active_variables)
    return SolverResult.from_core(r, wall, timings, stats, working_set)
