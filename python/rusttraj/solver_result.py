"""What a solver driver (IPOPT driven from Rust, the SQP) returns to
`rt.solve`, which turns it into a `Solution`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _core


@dataclass(frozen=True)
class SolverResult:
    """One solve's outcome in the solver's own terms. Never made for bad input: a driver
    raises for that, and reports every solver outcome (failures included) as a status."""

    y: np.ndarray
    """The final iterate."""
    status: str
    """The solver's status name (e.g. "solve_succeeded", "solved", "interrupted")."""
    success: bool
    iterations: int
    objective: float
    solve_time: float
    """Wall time of the solve [s]."""
    timings: dict[str, float]
    """Named parts of `solve_time` [s]; they add up to it."""
    multipliers: np.ndarray
    """Constraint multipliers, one per constraint row."""
    bound_multipliers: tuple[np.ndarray, np.ndarray]
    """Multipliers of the lower and upper variable bounds."""
    stats: dict[str, float] = field(default_factory=dict)
    """Solver-specific counters (the SQP's QP counts and final KKT residuals)."""
    working_set: tuple[np.ndarray, np.ndarray] | None = None
    """The SQP's final working set: per constraint row and per variable, -1 (at the lower
    bound), 1 (at the upper bound or an equality) or 0; None for IPOPT."""

    @classmethod
    def from_core(
        cls,
        result: _core.SolveResult,
        solve_time: float,
        timings: dict[str, float],
        stats: dict[str, float] | None = None,
        working_set: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> SolverResult:
        """The outcome of a Rust-driven solve (`_core.SqpResult` or
        `_core.IpoptResult`), with the wall time and its parts measured around it."""
        return cls(
            y=result.y,
            status=result.status,
            success=result.success,
            iterations=result.iterations,
            objective=result.objective,
            solve_time=solve_time,
            timings=timings,
            multipliers=result.multipliers,
            bound_multipliers=(result.z_lo, result.z_hi),
            stats=stats or {},
            working_set=working_set,
        )


@dataclass(frozen=True)
class Duals:
    """The dual part of a warm start, as a previous solve of an NLP with the same rows
    returned it."""

    multipliers: np.ndarray
    bound_multipliers: tuple[np.ndarray, np.ndarray]
    working_set: tuple[np.ndarray, np.ndarray] | None = None
    """The SQP's working set (see `SolverResult.working_set`); None derives it from the
    nonzero multipliers."""
