"""IPOPT (through cyipopt) on the Rust NLP: each callback is one Rust call filling a
preallocated numpy array."""

from __future__ import annotations

import time
from typing import Any

import cyipopt
import numpy as np

# IPOPT's ApplicationReturnStatus codes.
STATUS_NAMES = {
    0: "solve_succeeded",
    1: "solved_to_acceptable_level",
    2: "infeasible_problem_detected",
    3: "search_direction_becomes_too_small",
    4: "diverging_iterates",
    5: "user_requested_stop",
    6: "feasible_point_found",
    -1: "maximum_iterations_exceeded",
    -2: "restoration_failed",
    -3: "error_in_step_computation",
    -4: "maximum_cputime_exceeded",
    -5: "maximum_walltime_exceeded",
    -10: "not_enough_degrees_of_freedom",
    -11: "invalid_problem_definition",
    -12: "invalid_option",
    -13: "invalid_number_detected",
    -100: "unrecoverable_exception",
    -101: "nonipopt_exception_thrown",
    -102: "insufficient_memory",
    -199: "internal_error",
}


class _Callbacks:
    """The cyipopt problem object: forwards to the Rust NLP and times every callback."""

    def __init__(self, tr: Any) -> None:
        self.tr = tr
        self.grad = np.zeros(tr.n)
        self.g = np.zeros(tr.m)
        self.jac_rows, self.jac_cols = tr.jacobian_structure()
        self.hess_rows, self.hess_cols = tr.hessian_structure()
        self.jac = np.zeros(len(self.jac_rows))
        self.hess = np.zeros(len(self.hess_rows))
        self.times = {
            "objective": 0.0,
            "gradient": 0.0,
            "constraints": 0.0,
            "jacobian": 0.0,
            "hessian": 0.0,
        }
        self.iterations = 0

    def objective(self, y: np.ndarray) -> float:
        t0 = time.perf_counter()
        v = self.tr.objective(y)
        self.times["objective"] += time.perf_counter() - t0
        return v

    def gradient(self, y: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        self.tr.gradient(y, self.grad)
        self.times["gradient"] += time.perf_counter() - t0
        return self.grad

    def constraints(self, y: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        self.tr.constraints(y, self.g)
        self.times["constraints"] += time.perf_counter() - t0
        return self.g

    def jacobianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.jac_rows, self.jac_cols

    def jacobian(self, y: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        self.tr.jacobian_values(y, self.jac)
        self.times["jacobian"] += time.perf_counter() - t0
        return self.jac

    def hessianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.hess_rows, self.hess_cols

    def hessian(self, y: np.ndarray, lagrange: np.ndarray, obj_factor: float) -> np.ndarray:
        t0 = time.perf_counter()
        self.tr.hessian_values(y, float(obj_factor), np.ascontiguousarray(lagrange), self.hess)
        self.times["hessian"] += time.perf_counter() - t0
        return self.hess

    def intermediate(self, alg_mod: int, iter_count: int, *args: Any) -> bool:
        self.iterations = iter_count
        return True


def solve_ipopt(
    tr: Any, y0: np.ndarray, tol: float, max_iter: int, options: dict[str, Any]
) -> dict[str, Any]:
    """Runs IPOPT (exact Hessian, MUMPS) from `y0`. Returns a dict of results; never raises
    for a solver failure. Raises ValueError for an option IPOPT rejects."""
    cb = _Callbacks(tr)
    y_lo, y_hi = tr.variable_bounds()
    g_lo, g_hi = tr.constraint_bounds()
    nlp = cyipopt.Problem(n=tr.n, m=tr.m, problem_obj=cb, lb=y_lo, ub=y_hi, cl=g_lo, cu=g_hi)
    settings: dict[str, Any] = {
        "tol": tol,
        "constr_viol_tol": tol,
        "acceptable_iter": 0,
        "max_iter": max_iter,
        "hessian_approximation": "exact",
        "linear_solver": "mumps",
        "print_level": 0,
        "sb": "yes",
    }
    settings.update(options)
    for key, value in settings.items():
        try:
            nlp.add_option(key, value)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"options[{key!r}]: IPOPT rejected {value!r} ({exc}); see IPOPT's options reference"
            ) from None
    t0 = time.perf_counter()
    y, info = nlp.solve(np.asarray(y0, dtype=np.float64).copy())
    wall = time.perf_counter() - t0
    status = int(info["status"])
    if status == -12:
        raise ValueError(f"options: IPOPT rejected an option ({info['status_msg']!r})")
    callbacks = sum(cb.times.values())
    timings = {**cb.times, "ipopt_internal": max(wall - callbacks, 0.0)}
    return {
        "y": np.asarray(y),
        "status": STATUS_NAMES.get(status, f"status_{status}"),
        "success": status == 0,
        "iterations": cb.iterations,
        "objective": float(info["obj_val"]),
        "solve_time": wall,
        "timings": timings,
        "multipliers": np.asarray(info["mult_g"]),
    }
