"""`rusttraj bench replan`: cold against warm re-solves after the world or the state changed.

Two scenarios, each a sequence of `moves` changes of one task (seeded):
- "obstacle": the first obstacle walks `distance` per change in a random direction;
- "push": the initial state alternates between the task's and the task's with `push`
  added to the state `push_state` (a rate, e.g. the ballbot's roll rate; a random sign
  each time), so that every change is a push of that size against the previous one
  (tasks whose model has no such state skip it).

Every change is solved by each start: "cold" (`rt.solve` from the linear guess),
"at_optimum" (`rt.solve` of the same change from the cold solution and its multipliers:
the solver's fixed cost per solve, a floor for every warm start), "primal"
and "primal_dual" (`rt.solve` from the previous change's solution, without and with its
multipliers), "replanner" (`rt.Replanner.replan` with a receding horizon: the same task,
its transcription re-made with new values and, for the SQP, the solver kept) and, for the
SQP, "rti" (the Replanner's real-time iteration: one SQP step per change, not converged).
Times are wall times of the call (for the Replanner, of `replan`) and the CPU time of this
process over it; on a loaded machine the CPU time is nearer what an idle one would take.

`closed_loop_table` times a replanning simulation: the ballbot task with a push mid-task,
replanning every `replan_every` seconds.
"""

from __future__ import annotations

import copy
import statistics
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from ..problem import Problem
from ..replan import Replanner
from ..simulate import simulate
from ..solution import Solution
from ..solve import solve
from ..tasks import by_name

DEFAULT_TASKS = ("ballbot/one_obstacle",)
FULL_TASKS = ("ballbot/one_obstacle", "ballbot/two_obstacles", "quadrotor/cylinder")
SCENARIOS = ("obstacle", "push")


def _starts(solver: str) -> tuple[str, ...]:
    rti = ("rti",) if solver == "sqp" else ()
    return ("cold", "at_optimum", "primal", "primal_dual", "replanner", *rti)


def _changes(
    base: Problem, scenario: str, moves: int, distance: float, push: float, state: int, seed: int
) -> list[Problem]:
    """The sequence of changed tasks of `scenario`."""
    rng = np.random.default_rng(seed)
    out = []
    (cx, cy, rho), *rest = base.obstacles or [(0.0, 0.0, 0.0)]
    for k in range(moves):
        if scenario == "obstacle":
            angle = rng.uniform(0.0, 2.0 * np.pi)
            cx, cy = cx + distance * np.cos(angle), cy + distance * np.sin(angle)
            out.append(base.replace(obstacles=[(cx, cy, rho), *rest]))
        else:
            x = np.array(base.x_init, dtype=np.float64)
            x[state] += push * rng.choice([-1.0, 1.0]) if k % 2 == 0 else 0.0
            out.append(base.replace(x_init=x))
    return out


def _timed(call: Callable[[], Solution]) -> tuple[Solution, float, float]:
    c0, t0 = time.process_time(), time.perf_counter()
    sol = call()
    return sol, time.perf_counter() - t0, time.process_time() - c0


def _run(
    base: Problem,
    changes: list[Problem],
    scheme: str,
    n: int,
    solver: str,
    options: dict[str, Any] | None = None,
) -> dict[str, list[tuple[Solution, float, float]]]:
    """Every start on every change: (solution, wall time, CPU time); `options` go to every
    solve and replanner."""
    first = solve(base, scheme=scheme, nodes=n, solver=solver, options=options)
    planners = {
        start: Replanner(base, scheme, n, solver, horizon="receding", mode=mode, options=options)
        for start, mode in (("replanner", "converge"), ("rti", "rti"))
        if start in _starts(solver)
    }
    for planner in planners.values():
        planner.replan(0.0, base.x_init)
    runs: dict[str, list[tuple[Solution, float, float]]] = {s: [] for s in _starts(solver)}
    prev = first
    for k, problem in enumerate(changes):
        primal_only = copy.copy(prev)
        primal_only.multipliers = None
        inits: dict[str, Any] = {"cold": "linear", "primal": primal_only, "primal_dual": prev}
        for start, init in inits.items():
            runs[start].append(
                _timed(
                    lambda p=problem, i=init: solve(
                        p, scheme=scheme, nodes=n, solver=solver, init=i, options=options
                    )
                )
            )
        # The same change again from its own cold solution and multipliers: what a solve
        # costs that has nothing left to do (the solver's fixed cost per solve).
        optimum = runs["cold"][-1][0]
        runs["at_optimum"].append(
            _timed(
                lambda p=problem, i=optimum: solve(p, scheme=scheme, nodes=n, solver=solver, init=i)
            )
        )
        for start, planner in planners.items():
            # A receding replan at (almost) the same time: this change's task from its own
            # initial state, warm from the planner's last plan.
            runs[start].append(
                _timed(
                    lambda r=planner, t=1e-9 * (k + 1), p=problem: r.replan(
                        t, p.x_init, p.obstacles
                    )
                )
            )
        if runs["primal_dual"][-1][0].success:
            prev = runs["primal_dual"][-1][0]
    return runs


def replan_table(
    tasks: Iterable[str] = DEFAULT_TASKS,
    nodes: Iterable[int] = (50,),
    solvers: Iterable[str] = ("ipopt", "sqp"),
    scheme: str = "hermite_simpson",
    moves: int = 20,
    distance: float = 0.05,
    push: float = 0.2,
    push_state: str = "dphi_r",
    scenarios: Iterable[str] = SCENARIOS,
    seed: int = 0,
    sqp_options: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """One row per (scenario, task, nodes, solver, start): changes solved, median
    iterations, median / p95 / max wall time, median CPU time, and the medians over changes
    of the wall-time and the CPU-time ratio to the cold solve of the same change (on a
    loaded machine the CPU ratio is the steadier one). `sqp_options` go to the
    SQP's solves and replanners."""
    rows = []
    for scenario in scenarios:
        for task in tasks:
            base = by_name(task)
            names = base.model.state_names
            if scenario == "push" and push_state not in names:
                continue
            if scenario == "obstacle" and not base.obstacles:
                continue
            state = names.index(push_state) if push_state in names else 0
            changes = _changes(base, scenario, moves, distance, push, state, seed)
            for n in nodes:
                for solver in solvers:
                    options = sqp_options if solver == "sqp" else None
                    runs = _run(base, changes, scheme, n, solver, options)
                    cold = [wall for _, wall, _ in runs["cold"]]
                    cold_cpu = [cpu for _, _, cpu in runs["cold"]]
                    for start, results in runs.items():
                        walls = [wall for _, wall, _ in results]
                        cpus = [cpu for _, _, cpu in results]
                        rows.append(
                            {
                                "scenario": scenario,
                                "task": task,
                                "nodes": n,
                                "solver": solver,
                                "start": start,
                                "solved": sum(s.success for s, _, _ in results),
                                "moves": moves,
                                "iterations": statistics.median(
                                    s.iterations for s, _, _ in results
                                ),
                                "median_ms": 1e3 * statistics.median(walls),
                                "p95_ms": 1e3 * float(np.percentile(walls, 95)),
                                "max_ms": 1e3 * max(walls),
                                "cpu_ms": 1e3 * statistics.median(cpus),
                                "ratio": statistics.median(
                                    w / c for w, c in zip(walls, cold, strict=True)
                                ),
                                "cpu_ratio": statistics.median(
                                    c / c0 for c, c0 in zip(cpus, cold_cpu, strict=True)
                                ),
                            }
                        )
    return rows


def closed_loop_table(
    solvers: Iterable[str] = ("ipopt", "sqp"),
    task: str = "ballbot/one_obstacle",
    nodes: int = 50,
    replan_every: float = 0.05,
    push: float = 0.2,
    push_state: str = "dphi_r",
    scheme: str = "hermite_simpson",
    sqp_options: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """One row per solver (and the SQP's RTI mode): a replanning simulation of `task` with
    `push` (rad/s, or the state's unit) added to `push_state` over 0.1 s at 1 s; per-replan
    wall time (median, p95, max) and iterations, and the final distance to the goal.
    `sqp_options` go to the SQP's replanners."""
    base = by_name(task)
    names = base.model.state_names
    if push_state not in names:
        raise ValueError(f"push_state: {push_state!r} is not a state of {task} ({names})")
    state = names.index(push_state)

    def kick(t: float) -> np.ndarray:
        d = np.zeros(base.model.nx)
        d[state] = push / 0.1 if 1.0 <= t < 1.1 else 0.0
        return d

    rows = []
    modes = [(s, "converge") for s in solvers] + ([("sqp", "rti")] if "sqp" in solvers else [])
    for solver, mode in modes:
        options = sqp_options if solver == "sqp" else None
        planner = Replanner(base, scheme, nodes, solver, mode=mode, options=options)
        plan = planner.replan(0.0, base.x_init)
        sim = simulate(
            plan, replanner=planner, replan_every=replan_every, disturbance={"state": kick}
        )
        steps = sim.replans
        walls = [r.setup_time + r.solve_time for r in steps]
        rows.append(
            {
                "solver": solver if mode == "converge" else "sqp (rti)",
                "replans": len(steps),
                "succeeded": sum(r.success for r in steps),
                "iterations": statistics.median(r.iterations for r in steps),
                "median_ms": 1e3 * statistics.median(walls),
                "p95_ms": 1e3 * float(np.percentile(walls, 95)),
                "max_ms": 1e3 * max(walls),
                "status": sim.status,
                "final_position_error": float("nan")
                if sim.final_position_error is None
                else sim.final_position_error,
            }
        )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The re-solve rows as a Markdown table."""
    head = (
        "| scenario | task | N | solver | start | solved | iter (median) | median ms | p95 ms "
        "| max ms | CPU median ms | time / cold (median) | CPU / cold (median) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r['scenario']} | {r['task']} | {r['nodes']} | {r['solver']} | {r['start']} | "
        f"{r['solved']}/{r['moves']} | {r['iterations']:g} | {r['median_ms']:.1f} | "
        f"{r['p95_ms']:.1f} | {r['max_ms']:.1f} | {r['cpu_ms']:.1f} | {r['ratio']:.2f} | "
        f"{r['cpu_ratio']:.2f} |"
        for r in rows
    ]
    return "\n".join([head, *lines])


def format_closed_loop(rows: list[dict[str, Any]]) -> str:
    """The closed-loop rows as a Markdown table."""
    head = (
        "| solver | replans | succeeded | iter (median) | median ms | p95 ms | max ms | status "
        "| final position error m |\n|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r['solver']} | {r['replans']} | {r['succeeded']} | {r['iterations']:g} | "
        f"{r['median_ms']:.1f} | {r['p95_ms']:.1f} | {r['max_ms']:.1f} | {r['status']} | "
        f"{r['final_position_error']:.3g} |"
        for r in rows
    ]
    return "\n".join([head, *lines])
