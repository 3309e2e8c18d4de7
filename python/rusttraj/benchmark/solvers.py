"""`rusttraj bench solvers`: median solve times of the ballbot tasks, one process, no store."""

from __future__ import annotations

import statistics
from collections.abc import Iterable
from typing import Any

from ..solve import solve
from ..tasks import by_name

DEFAULT_CASES = [
    ("ballbot/goto", "hermite_simpson"),
    ("ballbot/one_obstacle", "hermite_simpson"),
    ("ballbot/two_obstacles", "hermite_simpson"),
    ("ballbot/two_obstacles_bounds", "hermite_simpson"),
    ("ballbot/goto", "trapezoidal"),
    ("ballbot/one_obstacle", "trapezoidal"),
]


def solver_table(
    cases: Iterable[tuple[str, str]] = DEFAULT_CASES,
    solvers: Iterable[str] = ("ipopt",),
    nodes: int = 100,
    init: str = "linear",
    repeats: int = 3,
) -> list[dict[str, Any]]:
    """One row per (task, scheme, solver): status, iterations, objective, median setup and
    solve time over `repeats` solves after one warm-up, and the share of the solve spent
    in rusttraj's callbacks (Rust plus Python glue)."""
    rows = []
    for task, scheme in cases:
        for solver in solvers:
            runs = [
                solve(by_name(task), scheme=scheme, nodes=nodes, solver=solver, init=init)
                for _ in range(repeats + 1)
            ][1:]
            last = runs[-1]
            internal = last.timings.get("ipopt_internal", last.timings.get("qp", 0.0))
            rows.append(
                {
                    "task": task,
                    "scheme": scheme,
                    "solver": solver,
                    "status": last.status,
                    "iterations": last.iterations,
                    "objective": last.objective,
                    "setup_ms": 1e3 * statistics.median(r.setup_time for r in runs),
                    "solve_ms": 1e3 * statistics.median(r.solve_time for r in runs),
                    "callback_share": 1.0 - internal / last.solve_time,
                }
            )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    head = (
        "| task | scheme | solver | status | iter | objective | setup ms | solve ms | callbacks |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['scheme']} | {r['solver']} | {r['status']} | {r['iterations']} "
            f"| {r['objective']:.6f} | {r['setup_ms']:.2f} | {r['solve_ms']:.1f} "
            f"| {100 * r['callback_share']:.0f} % |"
        )
    return "\n".join(lines)
