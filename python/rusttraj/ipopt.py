"""IPOPT (through cyipopt) on the Rust NLP: each callback is one Rust call filling a
preallocated numpy array."""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import cyipopt
import numpy as np

from . import _core
from .solver_result import SolverResult


def default_settings(tol: float, max_iter: int) -> dict[str, Any]:
    """rusttraj's IPOPT options before the user's: exact Hessian, MUMPS, `tol` for both the
    overall and the constraint tolerance, no acceptable-level termination, quiet."""
    return {
        "tol": tol,
        "constr_viol_tol": tol,
        "acceptable_iter": 0,
        "max_iter": max_iter,
        "hessian_approximation": "exact",
        "linear_solver": "mumps",
        "print_level": 0,
        "sb": "yes",
    }


class _Callbacks:
    """The cyipopt problem object. At each new point one Rust call fills the objective,
    its gradient, the constraints and the Jacobian, which the other callbacks at that point
    return as they are; every Rust call is timed."""

    def __init__(self, tr: Any) -> None:
        self.tr = tr
        self.point = np.full(tr.n, np.nan)
        self.f = 0.0
        self.grad = np.zeros(tr.n)
        self.g = np.zeros(tr.m)
        self.jac_rows, self.jac_cols = tr.jacobian_structure()
        self.hess_rows, self.hess_cols = tr.hessian_structure()
        self.jac = np.zeros(len(self.jac_rows))
        self.hess = np.zeros(len(self.hess_rows))
        self.times = {"evaluation": 0.0, "hessian": 0.0}
        self.iterations = 0
        self.interrupted = False

    def _at(self, y: np.ndarray) -> None:
        if not np.array_equal(y, self.point):
            t0 = time.perf_counter()
            self.f = self.tr.evaluate(y, self.grad, self.g, self.jac)
            self.point[:] = y
            self.times["evaluation"] += time.perf_counter() - t0

    def objective(self, y: np.ndarray) -> float:
        self._at(y)
        return self.f

    def gradient(self, y: np.ndarray) -> np.ndarray:
        self._at(y)
        return self.grad

    def constraints(self, y: np.ndarray) -> np.ndarray:
        self._at(y)
        return self.g

    def jacobianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.jac_rows, self.jac_cols

    def jacobian(self, y: np.ndarray) -> np.ndarray:
        self._at(y)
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
        return not self.interrupted


_FUNCTION_EVALUATIONS = re.compile(r"^Function Evaluations\.*:.*wall:\s*([0-9.eE+-]+)", re.M)


def _function_evaluation_wall(path: str) -> float | None:
    """IPOPT's own wall time in the NLP callbacks, from its timing statistics in `path`."""
    try:
        with open(path) as fh:
            found = _FUNCTION_EVALUATIONS.search(fh.read())
    except OSError:
        return None
    return float(found.group(1)) if found else None


@contextlib.contextmanager
def _captured_stdout() -> Iterator[Callable[[], str]]:
    """Redirects file descriptor 1 into a temporary file and yields `read()`, which returns
    what was written since the previous call. IPOPT explains a rejected option only there.
    Without a file descriptor 1 there is nothing to capture, and `read()` returns ""."""
    if sys.stdout is not None:
        sys.stdout.flush()
    libc = ctypes.CDLL(None)
    with tempfile.TemporaryFile() as tmp:
        try:
            saved = os.dup(1)
        except OSError:
            yield lambda: ""
            return
        os.dup2(tmp.fileno(), 1)
        pos = 0

        def read() -> str:
            nonlocal pos
            libc.fflush(None)
            tmp.seek(pos)
            data = tmp.read()
            pos += len(data)
            return data.decode("utf-8", "replace")

        try:
            yield read
        finally:
            libc.fflush(None)
            os.dup2(saved, 1)
            os.close(saved)


def _candidates(key: str, value: Any) -> list[Any]:
    """The values to offer IPOPT for `options[key] = value`: numbers as Python int and float
    (IPOPT has separate integer and real options; the right one is accepted), strings as is."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(
            f"options[{key!r}]: expected a number or a string, got {value!r} "
            "(IPOPT's switches take 'yes' or 'no')"
        )
    if isinstance(value, str):
        return [value]
    if isinstance(value, (int, np.integer)):
        return [int(value), float(value)]
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return [v, int(v)] if v.is_integer() and abs(v) < 2**31 else [v]
    raise ValueError(f"options[{key!r}]: expected a number or a string, got {type(value).__name__}")


def _set_options(nlp: Any, settings: dict[str, Any]) -> dict[str, Any]:
    """Sets IPOPT options, converting numpy scalars and int/float to the option's type, and
    returns the values IPOPT accepted. ValueError naming the option and IPOPT's reason if
    IPOPT rejects it."""
    accepted: dict[str, Any] = {}
    with _captured_stdout() as captured:
        for key, value in settings.items():
            if not isinstance(key, str):
                raise ValueError(f"options: keys must be IPOPT option names, got {key!r}")
            reasons = []
            for v in _candidates(key, value):
                try:
                    nlp.add_option(key, v)
                    accepted[key] = v
                    break
                except (TypeError, ValueError, OverflowError) as exc:
                    reasons.append((captured().strip().splitlines() or [str(exc)])[0])
            else:
                # Prefer the reason given for the value in the option's own type.
                reason = next((r for r in reasons if "of type" not in r), reasons[0])
                raise ValueError(
                    f"options[{key!r}]: IPOPT rejected {value!r}: {reason} "
                    "(see IPOPT's options reference)"
                )
            captured()
    return accepted


def check_options(options: dict[str, Any]) -> dict[str, Any]:
    """Checks IPOPT `options` (names, types, ranges) on a one-variable problem, without
    solving, and returns them in the types IPOPT accepted; ValueError as `solve_ipopt`
    would raise."""

    class _Probe:
        def objective(self, y: np.ndarray) -> float:
            return 0.0

        def gradient(self, y: np.ndarray) -> np.ndarray:
            return np.zeros(1)

    nlp = cyipopt.Problem(n=1, m=0, problem_obj=_Probe(), lb=[0.0], ub=[1.0])
    return _set_options(nlp, dict(options))


# The number type (int or float) IPOPT declares for each option name seen so far.
_NUMBER_TYPES: dict[str, type] = {}


def typed_options(options: dict[str, Any]) -> dict[str, Any]:
    """`options` with every number in the type IPOPT declares for its option, for drivers
    that hand options to IPOPT as they are. An option's type is learned once, by
    `check_options`; ValueError as `solve_ipopt` would raise."""
    out: dict[str, Any] = {}
    unseen: dict[str, Any] = {}
    for key, value in options.items():
        number = isinstance(value, (int, float, np.integer, np.floating))
        if isinstance(value, (bool, np.bool_)) or (number and key not in _NUMBER_TYPES):
            unseen[key] = value
        elif number and (_NUMBER_TYPES[key] is float or float(value).is_integer()):
            out[key] = _NUMBER_TYPES[key](value)
        else:
            out[key] = value  # a string, or a fraction for an integer option: IPOPT judges
    for key, value in check_options(unseen).items():
        _NUMBER_TYPES[key] = type(value)
        out[key] = value
    return {key: out[key] for key in options}


@contextlib.contextmanager
def _ctrl_c_stops(cb: _Callbacks) -> Iterator[None]:
    """While IPOPT runs, Ctrl-C (SIGINT) asks it to stop after the current iteration (the
    result then has status "interrupted") instead of raising KeyboardInterrupt through
    the C library. Only in the main thread, and not where SIGINT is ignored (the benchmark
    workers ignore it, their coordinator handles it)."""
    usable = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if usable else None
    if not usable or previous in (signal.SIG_IGN, None):
        yield
        return

    def handler(_signum: int, _frame: Any) -> None:
        cb.interrupted = True

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def warm_start_options(tol: float) -> dict[str, Any]:
    """IPOPT options of a primal-dual warm start: start from the given multipliers, with a
    barrier parameter near the one a solve to `tol` ends with (`tol / 100`; a near-optimal
    point needs little centring) and small pushes of the point, the slacks and the bound
    multipliers away from their bounds (1e-5, where the defaults, 1e-3, would move an
    active obstacle or input constraint well off its optimum). MUMPS skips its permuting
    scaling (MC64), whose symbolic analysis is the largest fixed cost of a solve (3 of the
    7 ms IPOPT spends on a ballbot solve at N = 25 started at its optimum); it pays for
    itself over a cold solve's iterations (without it they are 6-16 % slower), not over a
    warm solve's few."""
    push = 1e-5
    return {
        "warm_start_init_point": "yes",
        "mu_init": 1e-2 * tol,
        "warm_start_bound_push": push,
        "warm_start_bound_frac": push,
        "warm_start_slack_bound_push": push,
        "warm_start_slack_bound_frac": push,
        "warm_start_mult_bound_push": push,
        "mumps_permuting_scaling": 0,
    }


def run_settings(tol: float, max_iter: int, options: dict[str, Any], warm: bool) -> dict[str, Any]:
    """The options one IPOPT run gets: `default_settings`, then `warm_start_options` for a
    primal-dual warm start, then the user's `options`, each overriding the ones before."""
    settings = default_settings(tol, max_iter)
    if warm:
        settings.update(warm_start_options(tol))
    return {**settings, **options}


def solve_ipopt(
    tr: Any,
    y0: np.ndarray,
    tol: float,
    max_iter: int,
    options: dict[str, Any],
    duals: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> SolverResult:
    """Runs IPOPT (exact Hessian, MUMPS) from `y0`. `duals = (lagrange, zl, zu)` (the
    constraint multipliers and the lower and upper bound multipliers of an earlier solve of
    the same NLP structure) make it a primal-dual warm start with `warm_start_options`
    (which `options` may override). Returns a `SolverResult`; never raises for a solver
    failure (Ctrl-C gives status "interrupted"). Raises ValueError for an option IPOPT
    rejects."""
    cb = _Callbacks(tr)
    y_lo, y_hi = tr.variable_bounds()
    g_lo, g_hi = tr.constraint_bounds()
    nlp = cyipopt.Problem(n=tr.n, m=tr.m, problem_obj=cb, lb=y_lo, ub=y_hi, cl=g_lo, cu=g_hi)
    settings = run_settings(tol, max_iter, options, warm=duals is not None)
    # IPOPT's timing statistics give the wall time of its callbacks, cyipopt's wrapping
    # included; the user's own output file, if any, is left alone.
    stats_file = None
    if "output_file" not in options:
        fd, stats_file = tempfile.mkstemp(prefix="rusttraj-ipopt-", suffix=".txt")
        os.close(fd)
        settings.update(output_file=stats_file, file_print_level=3, print_timing_statistics="yes")
    try:
        _set_options(nlp, settings)
        start = np.asarray(y0, dtype=np.float64).copy()
        t0 = time.perf_counter()
        with _ctrl_c_stops(cb):
            if duals is None:
                y, info = nlp.solve(start)
            else:
                lam, zl, zu = (np.asarray(d, dtype=np.float64).copy() for d in duals)
                y, info = nlp.solve(start, lagrange=lam, zl=zl, zu=zu)
        wall = time.perf_counter() - t0
        in_callbacks = _function_evaluation_wall(stats_file) if stats_file else None
    finally:
        if stats_file is not None:
            os.unlink(stats_file)
    status = int(info["status"])
    if status == -12:
        raise ValueError(f"options: IPOPT rejected an option ({info['status_msg']!r})")
    callbacks = sum(cb.times.values())
    # What IPOPT spent in its callbacks beyond our Rust calls is cyipopt's wrapping.
    outside = max(wall - callbacks, 0.0)
    overhead = min(max((in_callbacks or callbacks) - callbacks, 0.0), outside)
    timings = {
        **cb.times,
        "ipopt_callback_overhead": overhead,
        "ipopt_internal": outside - overhead,
    }
    name = _core.ipopt_status_name(status, cb.interrupted)
    return SolverResult(
        y=np.asarray(y),
        status=name,
        success=status == 0,
        iterations=cb.iterations,
        objective=float(info["obj_val"]),
        solve_time=wall,
        timings=timings,
        multipliers=np.asarray(info["mult_g"]),
        bound_multipliers=(np.asarray(info["mult_x_L"]), np.asarray(info["mult_x_U"])),
    )
