"""`rusttraj bench replan`: cold against warm re-solves after an obstacle moves.

For each task, number of nodes and solver: one cold solve of the task, then `moves`
re-solves of the task with its first obstacle moved by `distance` in a random direction
(seeded): cold (linear guess), warm from the previous optimum primal only, and, for IPOPT,
warm primal-dual. One process, no store; times are wall times of the solver call.
"""

from __future__ import annotations

import copy
import statistics
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..solution import Solution
from ..solve import solve
from ..tasks import by_name

DEFAULT_TASKS = ("ballbot/one_obstacle", "ballbot/two_obstacles", "quadrotor/cylinder")


def _starts(solver: str) -> tuple[str, ...]:
    return ("cold", "primal", "primal_dual") if solver == "ipopt" else ("cold", "primal")


def replan_table(
    tasks: Iterable[str] = DEFAULT_TASKS,
    nodes: Iterable[int] = (25, 50, 100),
    solvers: Iterable[str] = ("ipopt", "sqp"),
    scheme: str = "hermite_simpson",
    moves: int = 20,
    distance: float = 0.05,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """One row per (task, nodes, solver, start): solves that succeeded, median iterations,
    median / p95 / max solve time, and the median over moves of the time ratio to the cold
    solve of the same move."""
    rng = np.random.default_rng(seed)
    rows = []
    for task in tasks:
        base_problem = by_name(task)
        for n in nodes:
            for solver in solvers:
                base = solve(base_problem, scheme=scheme, nodes=n, solver=solver)
                primal_only = copy.copy(base)
                primal_only.multipliers = None
                runs: dict[str, list[Solution]] = {s: [] for s in _starts(solver)}
                for _ in range(moves):
                    angle = rng.uniform(0.0, 2.0 * np.pi)
                    (cx, cy, rho), *rest = base_problem.obstacles
                    obstacle = (cx + distance * np.cos(angle), cy + distance * np.sin(angle), rho)
                    problem = base_problem.replace(obstacles=[obstacle, *rest])
                    inits: dict[str, Any] = {
                        "cold": "linear",
                        "primal": primal_only,
                        "primal_dual": base,
                    }
                    for start in runs:
                        runs[start].append(
                            solve(problem, scheme=scheme, nodes=n, solver=solver, init=inits[start])
                        )
                cold_times = [s.solve_time for s in runs["cold"]]
                for start, sols in runs.items():
                    times = [s.solve_time for s in sols]
                    rows.append(
                        {
                            "task": task,
                            "nodes": n,
                            "solver": solver,
                            "start": start,
                            "solved": sum(s.success for s in sols),
                            "moves": moves,
                            "iterations": statistics.median(s.iterations for s in sols),
                            "median_ms": 1e3 * statistics.median(times),
                            "p95_ms": 1e3 * float(np.percentile(times, 95)),
                            "max_ms": 1e3 * max(times),
                            "ratio": statistics.median(
                                t / c for t, c in zip(times, cold_times, strict=True)
                            ),
                        }
                    )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    head = (
        "| task | N | solver | start | solved | iter (median) | median ms | p95 ms | max ms "
        "| time / cold (median) |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r['task']} | {r['nodes']} | {r['solver']} | {r['start']} | "
        f"{r['solved']}/{r['moves']} | {r['iterations']:g} | {r['median_ms']:.1f} | "
        f"{r['p95_ms']:.1f} | {r['max_ms']:.1f} | {r['ratio']:.2f} |"
        for r in rows
    ]
    return "\n".join([head, *lines])
