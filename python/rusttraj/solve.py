"""`rt.solve`: transcribe a problem and solve it with IPOPT or the SQP."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ._validate import choice
from .problem import Problem
from .solution import Solution

SOLVERS = ("ipopt", "sqp")
INITS = ("zero", "linear")
# The largest iteration limit (IPOPT counts iterations in a 32-bit int).
MAX_ITER_LIMIT = 2**31 - 1


def solve(
    problem: Problem,
    scheme: str = "hermite_simpson",
    nodes: int = 100,
    solver: str = "ipopt",
    init: str | Solution = "linear",
    tol: float = 1e-6,
    max_iter: int | None = None,
    options: dict[str, Any] | None = None,
) -> Solution:
    """Transcribes `problem` with `scheme` on `nodes` nodes and solves it.

    `init` is "zero", "linear" or a previous `Solution` of the same size (the paper's
    incremental initialisation: its whole decision vector, dT included, primal only).
    `max_iter` defaults to 3000 for IPOPT and 1000 major iterations for the SQP; `options`
    are passed to the solver (numbers are converted to the type IPOPT expects); `tol` and
    `max_iter` are set only by their arguments, and the same keys in `options` raise
    ValueError. A solver failure returns a Solution with `success = False`; Ctrl-C stops
    either solver with status "interrupted".
    """
    if not isinstance(problem, Problem):
        raise TypeError("problem: expected a rusttraj Problem (e.g. rt.tasks.ballbot('goto'))")
    choice(solver, "solver", SOLVERS)
    if not (isinstance(tol, (int, float)) and np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: expected a finite positive number, got {tol!r}")
    if max_iter is None:
        max_iter = 3000 if solver == "ipopt" else 1000
    if (
        isinstance(max_iter, bool)
        or not isinstance(max_iter, (int, np.integer))
        or not 1 <= max_iter <= MAX_ITER_LIMIT
    ):
        raise ValueError(
            f"max_iter: expected an integer from 1 to {MAX_ITER_LIMIT}, got {max_iter!r}"
        )
    options = dict(options or {})
    for key in ("tol", "max_iter"):
        if key in options:
            raise ValueError(
                f"options[{key!r}]: pass it as the {key} argument (solve(..., {key}=...)), "
                "not in options"
            )
    t0 = time.perf_counter()
    tr = problem.transcribe(scheme, nodes)
    setup_time = time.perf_counter() - t0
    if isinstance(init, Solution):
        y0 = np.asarray(init.y, dtype=np.float64)
        if y0.shape != (tr.n,):
            raise ValueError(
                f"init: the previous solution has {y0.shape[0]} variables, this NLP needs "
                f"{tr.n} (same model, scheme and nodes required)"
            )
        init_name = "incremental"
    else:
        choice(init, "init", INITS + ("<a Solution>",))
        y0 = np.asarray(tr.initial_guess(init))
        init_name = init
    if not np.all(np.isfinite(y0)):
        raise ValueError("init: the initial guess has NaN or infinite entries")
    if solver == "ipopt":
        from .ipopt import solve_ipopt

        result = solve_ipopt(tr, y0, float(tol), int(max_iter), options)
    else:
        from .sqp import solve_sqp

        result = solve_sqp(tr, y0, float(tol), int(max_iter), options)
    y, objective = _within_bounds(tr, result["y"], result["objective"])
    sol = Solution(
        problem=problem,
        scheme=scheme,
        nodes=int(nodes),
        solver=solver,
        y=y,
        success=result["success"],
        status=result["status"],
        iterations=result["iterations"],
        objective=objective,
        setup_time=setup_time,
        solve_time=result["solve_time"],
        timings=result["timings"],
        multipliers=result.get("multipliers"),
        init=init_name,
        stats=result.get("stats", {}),
    )
    sol._tr = tr
    return sol


def _within_bounds(tr: Any, y: np.ndarray, objective: float) -> tuple[np.ndarray, float]:
    """`y` projected onto the variable bounds, and the objective there. IPOPT relaxes every
    bound by its `bound_relax_factor` (1e-8), so a `dT` at its upper bound can come back
    above it, and `T = (N - 1) dT` up to `(N - 1) 1e-8` s above `t_max`; the projection
    moves no entry by more than that relaxation."""
    lo, hi = tr.variable_bounds()
    y = np.asarray(y, dtype=np.float64)
    clipped = np.clip(y, lo, hi)
    if np.array_equal(clipped, y, equal_nan=True):
        return y, objective
    return clipped, float(tr.objective(clipped))
