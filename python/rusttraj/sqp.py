"""The Rust SQP (Clarabel QP subproblems) on the Rust NLP, returning what `rt.solve` needs."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from . import _core
from .solver_result import SolverResult


def solve_sqp(
    tr: Any, y0: np.ndarray, tol: float, max_iter: int, options: dict[str, Any]
) -> SolverResult:
    """Runs the SQP from `y0`. Never raises for a solver failure; raises ValueError for a bad
    option (naming it and the allowed values)."""
    settings = {"tol": tol, "max_iter": max_iter, **options}
    t0 = time.perf_counter()
    r = _core.solve_sqp(tr, np.asarray(y0, dtype=np.float64).tolist(), settings)
    wall = time.perf_counter() - t0
    parts = {
        "evaluation": r["time_evaluation"],
        "qp": r["time_qp"],
        "line_search": r["time_line_search"],
        "other": r["time_other"],
    }
    timings = {**parts, "python_glue": max(wall - sum(parts.values()), 0.0)}
    return SolverResult(
        y=np.asarray(r["y"]),
        status=r["status"],
        success=r["status"] == "solved",
        iterations=int(r["iterations"]),
        objective=float(r["objective"]),
        solve_time=wall,
        timings=timings,
        multipliers=np.asarray(r["lambda"]),
        bound_multipliers=(np.asarray(r["z_lo"]), np.asarray(r["z_hi"])),
        stats={
            "qp_iterations": int(r["qp_iterations"]),
            "qp_solves": int(r["qp_solves"]),
            "qp_warm_solves": int(r["qp_warm_solves"]),
            "qp_factorizations": int(r["qp_factorizations"]),
            "primal_infeasibility": float(r["primal_infeasibility"]),
            "dual_infeasibility": float(r["dual_infeasibility"]),
            "complementarity": float(r["complementarity"]),
        },
    )
