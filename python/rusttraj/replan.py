"""Online replanning: re-solve a task from the current time and state, warm from the
previous plan.

    planner = rt.Replanner(rt.tasks.ballbot("one_obstacle"), nodes=50, solver="sqp")
    plan = planner.replan(0.0, x_now)                     # the first plan (cold)
    plan = planner.replan(0.1, x_now, obstacles=moved)    # later: warm re-solves

Each replan builds the task anew (a small Python and Rust object) and re-makes the last
transcription with its values, keeping its sparsity patterns (`setup_time` of each plan
is that cost); it starts from the previous plan shifted to the new time: its own
interpolant sampled over the new horizon, dT included, with node 0 at `x_now`, and from
the previous multipliers (and the SQP's working set), moved to the new nodes in the same
way (`dual_shift`), when the constraint rows keep their layout (the nodes and the number
of obstacles stay the same). The SQP solver lives as
long as the Replanner and keeps its patterns and symbolic factorisations; IPOPT keeps its
problem while the bounds and options stay the same (replans that only move obstacles).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _core
from ._validate import as_float_array, choice, finite, vector
from .dual_shift import GridLayout, grid_layout, shift_duals
from .problem import Problem, _check_within
from .solution import Solution
from .solve import checked_settings, solve_transcribed, warm_duals
from .solver_result import Duals
from .sqp import reusable_solver

HORIZONS = ("shrinking", "receding")
MODES = ("converge", "rti")
# The status of a real-time iteration: one SQP step taken from the shifted plan.
RTI_STEP = "rti_step"
# The shortest horizon a shrinking replan keeps, as a fraction of the task's shortest
# duration (the task's minimum duration shrinks with the elapsed time, but not to zero).
MIN_HORIZON_FRACTION = 0.05


@dataclass
class ReplanStep:
    """One replan: its time, the warm start used, iterations, the transcription time
    (`setup_time`), the solver's wall time and the outcome (`success`: the plan was taken)."""

    t: float
    warm_start: str
    iterations: int
    setup_time: float
    solve_time: float
    status: str
    objective: float
    success: bool


# The SQP options of a replan that starts from the previous multipliers and working set
# (`options=` overrides them). That working set is nearly right, so the QP's Newton step
# on it, convexified only as far as its KKT inertia requires, saves iterations: `bench
# replan` over ballbot one_obstacle and two_obstacles and the quadrotor at N = 25, 50, 100
# was faster in 14 of 15 Replanner rows than with rt.solve's default convexification.
# Replans without duals (the first, or after a change of structure) keep rt.solve's
# defaults, which take fewer iterations there (docs/replanning.md).
REPLAN_SQP_WARM_OPTIONS: dict[str, Any] = {"convexification": "kkt_inertia"}


class Replanner:
    """Re-solves `problem` from the current state at every `replan` call.

    `horizon` is "shrinking" (the task keeps its deadline: its duration bounds `t_bounds`
    shrink by the elapsed time, and the plan's end stays where it was) or "receding" (each
    replan is the whole task again from the current state, with the task's `t_bounds`; the
    previous plan is held at its end state to fill the horizon). `max_wall_time` (seconds,
    per replan) is passed to the solver as its own `max_wall_time` option; a replan that
    runs out of time returns the solver's status ("maximum_walltime_exceeded" for IPOPT,
    "time_limit" for the SQP) and its last iterate. `tol`, `max_iter` and `options` are
    `rt.solve`'s; an SQP replan from the previous multipliers and working set also takes
    `REPLAN_SQP_WARM_OPTIONS` (the convexification from the QP's KKT inertia), which
    `options` overrides.

    `mode` is "converge" (every replan iterates to `tol`) or "rti" (SQP only: a real-time
    iteration as acados' SQP_RTI; the first replan converges, every later one takes one
    SQP step from the shifted plan and its multipliers and returns it with status
    "rti_step", or "solved" if the shifted plan already met `tol`). An RTI plan is not
    optimal, but it moves towards the optimum of the current task at every call, and the
    next call goes on from it.
    """

    def __init__(
        self,
        problem: Problem,
        scheme: str = "hermite_simpson",
        nodes: int = 50,
        solver: str = "sqp",
        horizon: str = "shrinking",
        max_wall_time: float | None = None,
        tol: float = 1e-6,
        max_iter: int | None = None,
        options: dict[str, Any] | None = None,
        mode: str = "converge",
    ) -> None:
        if not isinstance(problem, Problem):
            raise TypeError("problem: expected a rusttraj Problem (e.g. rt.tasks.ballbot('goto'))")
        self.problem = problem
        self.horizon = choice(horizon, "horizon", HORIZONS)
        self.mode = choice(mode, "mode", MODES)
        if self.mode == "rti" and solver != "sqp":
            raise ValueError(
                f"mode: 'rti' takes one SQP iteration; needs solver='sqp', got {solver!r}"
            )
        self.max_iter, self.options = checked_settings(solver, tol, max_iter, options)
        if max_wall_time is not None:
            if not (isinstance(max_wall_time, (int, float)) and max_wall_time > 0):
                raise ValueError(
                    f"max_wall_time: expected a positive number of seconds, got {max_wall_time!r}"
                )
            if "max_wall_time" in self.options:
                raise ValueError(
                    "options['max_wall_time']: pass it as the max_wall_time argument, "
                    "not in options"
                )
            self.options["max_wall_time"] = float(max_wall_time)
        problem.transcribe(scheme, nodes)  # checks scheme and nodes
        self.scheme = scheme
        self.nodes = int(nodes)
        self.solver = solver
        self.tol = float(tol)
        self.solution: Solution | None = None
        self.t_start: float | None = None
        self.t_plan: float | None = None
        self.obstacles: list[tuple[float, float, float]] = list(problem.obstacles)
        self.history: list[ReplanStep] = []
        self._t_last: float | None = None
        self._tr: Any = None
        # The grid layout of the rows and variables, for the current structure key.
        self._layouts: dict[Any, tuple[GridLayout, GridLayout]] = {}
        # The SQP keeps its patterns, factorisations and QP solvers between replans: one
        # solver for replans with duals, one for those without (see _settings).
        self._sqp_solvers: dict[bool, Any] = {}
        # IPOPT keeps its problem while the bounds and options stay (obstacle updates).
        self._ipopt_kept = _core.KeptIpoptProblem() if solver == "ipopt" else None

    def _settings(self, duals: Duals | None) -> tuple[dict[str, Any], Any]:
        """The options and the reusable SQP solver (None for IPOPT) of a replan started
        with these `duals` (None: primal only)."""
        if self.solver != "sqp":
            return self.options, None
        warm = duals is not None
        options = {**REPLAN_SQP_WARM_OPTIONS, **self.options} if warm else self.options
        if warm not in self._sqp_solvers:
            self._sqp_solvers[warm] = reusable_solver(self.tol, self.max_iter, options)
        return options, self._sqp_solvers[warm]

    def replan(
        self,
        t_now: float,
        x_now: Any,
        obstacles: Sequence[Sequence[float]] | None = None,
    ) -> Solution:
        """The plan from state `x_now` at time `t_now` (the plan's `t = 0` is `t_now`).
        A successful plan becomes `self.solution` (made at `self.t_plan`), the start of the
        next replan; a failed one is returned (a status, never an exception) and leaves
        them as they were, so that `continuation` can carry on with the last good plan.
        `self.history` records every replan. `obstacles` replaces the task's obstacles from now on (None keeps
        the current ones). The first call solves cold from the "linear" guess; later calls
        must have a later `t_now` and start warm from the previous plan."""
        t_now = float(finite(as_float_array(t_now, "t_now"), "t_now"))
        x_now = vector(x_now, "x_now", self.problem.model.nx)
        _check_within("x_now", x_now, self.problem.state_bounds, self.problem.model.state_names)
        if obstacles is not None:
            self.obstacles = _obstacles(obstacles)
        prev = self.solution
        if self._t_last is not None and t_now < self._t_last:
            raise ValueError(
                f"t_now: {t_now} is before the previous replan's time {self._t_last}; "
                "replans go forward in time"
            )
        if self.t_start is None:
            self.t_start = t_now
        t0 = time.perf_counter()
        problem = self._problem_at(t_now, x_now)
        tr = self._transcribe(problem)
        setup_time = time.perf_counter() - t0
        if prev is None or self.t_plan is None:
            y0 = np.asarray(tr.initial_guess("linear"))
            duals, init_name, note = None, "linear", ""
        else:
            elapsed = t_now - self.t_plan
            ts = self._shifted_times(prev, elapsed, problem)
            y0 = self._shifted(prev, ts, x_now)
            duals, note = self._duals(prev, tr, ts if elapsed > 0 else None)
            init_name = "replan"
        rti = self.mode == "rti" and prev is not None
        options, sqp = self._settings(duals)
        sol = solve_transcribed(
            problem,
            tr,
            setup_time,
            self.solver,
            y0,
            duals,
            init_name,
            note,
            self.tol,
            1 if rti else self.max_iter,
            options,
            sqp,
            self._ipopt_kept,
        )
        if rti and sol.status == "iteration_limit" and np.all(np.isfinite(sol.y)):
            sol.status, sol.success = RTI_STEP, True
        self._t_last = t_now
        if sol.success or prev is None:
            self.solution, self.t_plan = sol, t_now
        self.history.append(
            ReplanStep(
                t=t_now,
                warm_start=sol.warm_start,
                iterations=sol.iterations,
                setup_time=sol.setup_time,
                solve_time=sol.solve_time,
                status=sol.status,
                objective=sol.objective,
                success=sol.success,
            )
        )
        return sol

    def continuation(self, t_now: float, x_now: Any) -> Solution:
        """The last successful plan shifted to `t_now` and `x_now`, as the next replan would
        start from it, unsolved (status "continued_plan", `success = False`): a reference to
        track when a replan fails."""
        prev, t_plan = self.solution, self.t_plan
        if prev is None or t_plan is None:
            raise ValueError("continuation: no plan yet (call replan first)")
        x_now = vector(x_now, "x_now", self.problem.model.nx)
        problem = self._problem_at(float(t_now), x_now)
        y = self._shifted(prev, self._shifted_times(prev, float(t_now) - t_plan, problem), x_now)
        tr = self._transcribe(problem)
        sol = Solution(
            problem=problem,
            scheme=self.scheme,
            nodes=self.nodes,
            solver=self.solver,
            y=y,
            success=False,
            status="continued_plan",
            iterations=0,
            objective=float(tr.objective(y)),
            setup_time=0.0,
            solve_time=0.0,
            init="replan",
            warm_start="primal",
            warm_start_note="the last successful plan, shifted, not re-solved",
            tr=tr,
        )
        return sol

    def _transcribe(self, problem: Problem) -> Any:
        """The NLP of `problem`: the last replan's transcription with the new values
        (moved obstacles, new initial state and duration bounds) and its patterns kept,
        or, when the structure changed (an obstacle added or removed), a new one."""
        tr = None if self._tr is None else self._tr.with_problem(problem._core)
        if tr is None:
            tr = problem.transcribe(self.scheme, self.nodes)
        self._tr = tr
        return tr

    def _problem_at(self, t_now: float, x_now: np.ndarray) -> Problem:
        """The task from `x_now` at `t_now`, with the current obstacles and, for a shrinking
        horizon, duration bounds shortened by the time since the first replan (built anew:
        the Rust problem takes its fields only at construction)."""
        p = self.problem
        t_bounds, t_init = p.t_bounds, p.t_init
        if self.horizon == "shrinking" and self.t_start is not None:
            elapsed = t_now - self.t_start
            lo, hi = p.t_bounds
            new_lo = max(lo - elapsed, MIN_HORIZON_FRACTION * lo)
            t_bounds = (new_lo, max(hi - elapsed, new_lo))
            t_init = min(max(t_init - elapsed, t_bounds[0]), t_bounds[1])
        return p.replace(x_init=x_now, obstacles=self.obstacles, t_bounds=t_bounds, t_init=t_init)

    def _shifted_times(self, prev: Solution, elapsed: float, problem: Problem) -> np.ndarray:
        """The times of the previous plan at which this replan's nodes lie: from `elapsed`
        over its remaining duration (shrinking) or its whole duration (receding), within
        the new duration bounds."""
        lo, hi = problem.t_bounds
        if self.horizon == "shrinking":
            duration = float(np.clip(prev.T - elapsed, lo, hi))
        else:
            duration = float(np.clip(prev.T, lo, hi))
        return elapsed + np.linspace(0.0, duration, self.nodes)

    def _shifted(self, prev: Solution, ts: np.ndarray, x_now: np.ndarray) -> np.ndarray:
        """The previous plan at the times `ts` through its interpolant (past its end, its
        end state held), as this replan's decision vector: node 0 at `x_now`, dT the new
        node spacing."""
        xs, us = prev.interpolate(ts)
        xs[0] = x_now
        return np.concatenate([np.hstack([xs, us]).ravel(), [(ts[-1] - ts[0]) / (self.nodes - 1)]])

    def _duals(self, prev: Solution, tr: Any, ts: np.ndarray | None) -> tuple[Duals | None, str]:
        """The previous plan's multipliers (and the SQP's working set) if this NLP's rows are
        laid out as the previous one's, else None and why; moved to the new nodes, which
        lie at the previous plan's times `ts` (None: the same nodes), by
        `dual_shift.shift_duals`."""
        duals, note = warm_duals(prev, tr, self.solver)
        if duals is None:
            return None, note
        note = "primal-dual (the previous plan's point and multipliers, shifted)"
        if ts is not None:
            key = tr.structure()
            if key not in self._layouts:
                self._layouts = {
                    key: (
                        grid_layout(tr.row_names(), self.nodes),
                        grid_layout(tr.variable_names(), self.nodes),
                    )
                }
            duals = shift_duals(duals, *self._layouts[key], ts, prev.dt)
        return duals, note


def _obstacles(obstacles: Sequence[Sequence[float]]) -> list[tuple[float, float, float]]:
    obs = finite(as_float_array(list(obstacles), "obstacles"), "obstacles")
    if obs.size and (obs.ndim != 2 or obs.shape[1] != 3 or np.any(obs[:, 2] < 0)):
        raise ValueError("obstacles: expected a list of (cx, cy, rho) with rho >= 0")
    return [(float(a), float(b), float(c)) for a, b, c in obs.reshape(-1, 3)]
