"""`rt.solve`: transcribe a problem and solve it with IPOPT or the SQP."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ._validate import choice
from .problem import Problem
from .solution import Solution
from .solver_result import Duals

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

    `init` is "zero", "linear" or a previous `Solution` of the same model (the paper's
    incremental initialisation). With the same scheme and nodes its whole decision vector
    (dT included) is the starting point; with another scheme or number of nodes it is
    re-gridded through its own interpolant (`Solution.regrid`). IPOPT also starts from its
    multipliers (a primal-dual warm start, see `ipopt.warm_start_options`) when the NLP's
    structure matches: same model, scheme, nodes and constraint rows, solved by IPOPT,
    and from its multipliers re-gridded with the point on other nodes of the same scheme.
    Otherwise the start is primal only, and the result's `warm_start_note` says why.
    `max_iter` defaults to 3000 for IPOPT and 1000 major iterations for the SQP; `options`
    are passed to the solver (numbers are converted to the type IPOPT expects); `tol` and
    `max_iter` are set only by their arguments, and the same keys in `options` raise
    ValueError. A solver failure returns a Solution with `success = False`; Ctrl-C stops
    either solver with status "interrupted".
    """
    if not isinstance(problem, Problem):
        raise TypeError("problem: expected a rusttraj Problem (e.g. rt.tasks.ballbot('goto'))")
    max_iter, options = checked_settings(solver, tol, max_iter, options)
    t0 = time.perf_counter()
    tr = problem.transcribe(scheme, nodes)
    setup_time = time.perf_counter() - t0
    duals: Duals | None = None
    if isinstance(init, Solution):
        y0, duals, note = _warm_start(problem, tr, init, solver)
        init_name = "incremental"
    else:
        choice(init, "init", INITS + ("<a Solution>",))
        y0 = np.asarray(tr.initial_guess(init))
        init_name, note = init, ""
    return solve_transcribed(
        problem, tr, setup_time, solver, y0, duals, init_name, note, tol, max_iter, options
    )


def checked_settings(
    solver: str, tol: float, max_iter: int | None, options: dict[str, Any] | None
) -> tuple[int, dict[str, Any]]:
    """`solve`'s checks of `solver`, `tol`, `max_iter` and `options`; returns the iteration
    limit (the solver's default for None) and a copy of the options."""
    choice(solver, "solver", SOLVERS)
    if not (isinstance(tol, (int, float)) and np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: expected a finite positive number, got {tol!r}")
    if max_iter is None:
        max_iter = 1000 if solver == "sqp" else 3000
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
    return int(max_iter), options


def solve_transcribed(
    problem: Problem,
    tr: Any,
    setup_time: float,
    solver: str,
    y0: np.ndarray,
    duals: Duals | None,
    init_name: str,
    note: str,
    tol: float,
    max_iter: int,
    options: dict[str, Any],
    sqp_solver: Any = None,
    ipopt_kept: Any = None,
) -> Solution:
    """Solves the transcription `tr` of `problem` from `y0` (and the multipliers `duals`;
    the SQP also takes their working set). `sqp_solver` is an SQP solver to reuse (see
    `sqp.reusable_solver`), `ipopt_kept` an IPOPT problem kept between solves (see
    `ipopt.solve_ipopt`). `init_name` is "zero" or "linear" for a generated guess, else it names the
    warm start ("incremental", "replan"); the Solution records it and the warm-start `note`.
    Arguments as checked by `checked_settings`."""
    if not np.all(np.isfinite(y0)):
        raise ValueError("init: the initial guess has NaN or infinite entries")
    ipopt_duals = None if duals is None else (duals.multipliers, *duals.bound_multipliers)
    if solver == "ipopt":
        from .ipopt import solve_ipopt

        result = solve_ipopt(tr, y0, float(tol), int(max_iter), options, ipopt_duals, ipopt_kept)
    else:
        from .sqp import solve_sqp

        result = solve_sqp(tr, y0, float(tol), int(max_iter), options, duals, sqp_solver)
    y, objective = _within_bounds(tr, result.y, result.objective)
    if init_name in INITS:
        warm = "none"
    else:
        warm = "primal_dual" if duals is not None else "primal"
    sol = Solution(
        problem=problem,
        scheme=tr.scheme,
        nodes=int(tr.nodes),
        solver=solver,
        y=y,
        success=result.success,
        status=result.status,
        iterations=result.iterations,
        objective=objective,
        setup_time=setup_time,
        solve_time=result.solve_time,
        timings=result.timings,
        multipliers=result.multipliers,
        init=init_name,
        stats=result.stats,
        bound_multipliers=result.bound_multipliers,
        warm_start=warm,
        warm_start_note=note,
        working_set=result.working_set,
        tr=tr,
    )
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


def warm_duals(prev: Solution, tr: Any, solver: str) -> tuple[Duals | None, str]:
    """The multipliers (and, for the SQP, the working set) of `prev` for `solver` on the
    transcription `tr`, if its rows are laid out as `prev`'s (equal structure keys) and
    `prev` came from the same solver; else None and why."""
    if prev.solver != solver:
        return None, f"primal only (the multipliers are {prev.solver}'s, not {solver}'s)"
    if prev.multipliers is None or prev.bound_multipliers is None:
        return None, "primal only (the previous solution has no multipliers)"
    if prev.transcription.structure() != tr.structure():
        return None, "primal only (the constraint rows differ from the previous NLP's)"
    duals = Duals(prev.multipliers, prev.bound_multipliers, prev.working_set)
    arrays = [duals.multipliers, *duals.bound_multipliers]
    if any(d.shape != (n,) for d, n in zip(arrays, (tr.m, tr.n, tr.n), strict=True)) or not all(
        np.all(np.isfinite(d)) for d in arrays
    ):
        return None, "primal only (the previous multipliers are not finite or mis-sized)"
    return duals, "primal-dual (the previous point and multipliers)"


def _warm_start(
    problem: Problem, tr: Any, init: Solution, solver: str
) -> tuple[np.ndarray, Duals | None, str]:
    """The starting point from a previous solution, the multipliers to start from (None
    for a primal-only start) and a note on what was (not) reused."""
    prev = init.problem.model
    model = problem.model
    if (prev.name, prev.nx, prev.nu) != (model.name, model.nx, model.nu):
        raise ValueError(
            f"init: the previous solution is of model {prev.name} (nx = {prev.nx}, "
            f"nu = {prev.nu}), this problem's is {model.name} (nx = {model.nx}, nu = {model.nu})"
        )
    if (init.scheme, init.nodes) != (tr.scheme, tr.nodes):
        y0 = init.regrid(tr.nodes)
        duals, why = _regridded_duals(init, tr, solver)
        where = f"re-gridded from {init.scheme}, N = {init.nodes} through its interpolant"
        return y0, duals, f"{where}; {why}"
    y0 = np.asarray(init.y, dtype=np.float64)
    duals, note = warm_duals(init, tr, solver)
    return y0, duals, note


def _regridded_duals(init: Solution, tr: Any, solver: str) -> tuple[Duals | None, str]:
    """IPOPT's multipliers of `init` (same scheme, another number of nodes) moved onto the
    nodes of `tr` by `dual_shift.regrid_duals`, or None and why not. An IPOPT solve takes
    2 to 4 times fewer iterations from them than from the re-gridded point alone
    (docs/replanning.md); the SQP does not re-grid them: from its point alone it needs
    3 iterations, and fewer again than from interpolated multipliers and their working set."""
    from .dual_shift import grid_layout, regrid_duals, same_kinds

    if solver != "ipopt" or init.solver != "ipopt":
        return None, "primal only (only IPOPT's multipliers are re-gridded)"
    if init.scheme != tr.scheme:
        return None, "primal only (the multipliers belong to another scheme's rows)"
    old = init.transcription
    duals, note = warm_duals(init, old, solver)
    if duals is None:
        return None, note
    rows = (grid_layout(old.row_names(), init.nodes), grid_layout(tr.row_names(), tr.nodes))
    variables = (
        grid_layout(old.variable_names(), init.nodes),
        grid_layout(tr.variable_names(), tr.nodes),
    )
    if not (same_kinds(*rows) and same_kinds(*variables)):
        return None, "primal only (the constraint rows differ in kind from the previous NLP's)"
    return regrid_duals(duals, rows, variables), "point and multipliers"
