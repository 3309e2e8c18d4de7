"""IPOPT on the Rust NLP, driven from Rust through IPOPT's C interface (`_core.solve_ipopt`)
on a libipopt chosen at run time (`ipopt_library`): rusttraj's default options, the
user's options checked and typed, and the timing breakdown."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from . import _core
from .ipopt_library import default_library, library_path
from .solver_result import SolverResult

# The status IPOPT returns when it refuses the options as a whole at the start of a solve
# (e.g. a linear_solver the library was built without, an output_file it cannot open).
INVALID_OPTION = -12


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


def warm_start_options(tol: float) -> dict[str, Any]:
    """IPOPT options of a primal-dual warm start: start from the given multipliers, with a
    barrier parameter near the one a solve to `tol` ends with (`tol / 100`; a near-optimal
    point needs little centring) and small pushes of the point, the slacks and the bound
    multipliers away from their bounds (1e-5, where the defaults, 1e-3, would move an
    active obstacle or input constraint well off its optimum).

    The rest make each iteration cheaper without changing the iterates' path on the
    replanning grid (docs/replanning.md): MUMPS skips its permuting scaling (MC64), whose
    symbolic analysis is the largest fixed cost of a solve (3 of the 7 ms IPOPT spends on
    a ballbot solve at N = 25 started at its optimum), and its scaling of the matrix
    (`mumps_scaling` 0: about 7 % of a warm solve's instructions, in its factorisations);
    IPOPT trusts the linear solves instead of checking their residuals
    (`fast_step_computation`, about 8 %). A cold solve keeps IPOPT's defaults: it gains
    nothing from leaving MC64 out (4-6 % slower), and the other two were measured on warm
    starts only, whose KKT matrices are those of a near-optimal point."""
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
        "mumps_scaling": 0,
        "fast_step_computation": "yes",
    }


def run_settings(tol: float, max_iter: int, options: dict[str, Any], warm: bool) -> dict[str, Any]:
    """The options one IPOPT run gets: `default_settings`, then `warm_start_options` for a
    primal-dual warm start, then the user's `options`, each overriding the ones before."""
    settings = default_settings(tol, max_iter)
    if warm:
        settings.update(warm_start_options(tol))
    return {**settings, **options}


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


def _plain(key: Any, value: Any) -> int | float | str:
    """`options[key] = value` as a Python int, float or str (numpy scalars converted);
    ValueError naming the option for anything else, booleans included."""
    if not isinstance(key, str):
        raise ValueError(f"options: keys must be IPOPT option names, got {key!r}")
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(
            f"options[{key!r}]: expected a number or a string, got {value!r} "
            "(IPOPT's switches take 'yes' or 'no')"
        )
    if isinstance(value, str):
        return str(value)
    if isinstance(value, (int, np.integer)):
        # Beyond IPOPT's 32-bit integers only a real option can take it.
        return int(value) if abs(int(value)) < 2**31 else float(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    raise ValueError(f"options[{key!r}]: expected a number or a string, got {type(value).__name__}")


# (library path, option, Python type, value) -> the value in the type IPOPT accepted, for
# every option setting a library has accepted in this process.
_ACCEPTED: dict[tuple[str, str, type, Any], Any] = {}
# (library path, ((option, Python type, value), ...)) -> the checked option set, for the
# latest MAX_ACCEPTED_SETS sets.
_ACCEPTED_SETS: dict[tuple[str, tuple[tuple[str, type, Any], ...]], dict[str, Any]] = {}
MAX_ACCEPTED_SETS = 64


def _rejection(key: str, output: str) -> str:
    """IPOPT's reason for rejecting option `key`, from its console `output`."""
    lines = [
        " ".join(line.split())
        for line in output.splitlines()
        if key in line and line.startswith(("Tried to set", "Setting:"))
    ]
    # Prefer the reason given for the value in the option's own type.
    return next((line for line in lines if "of type" not in line), lines[0] if lines else "")


def checked_options(options: dict[str, Any], library: str) -> dict[str, Any]:
    """`options` checked by the libipopt at path `library` (names, types, ranges) without
    solving, every number in the type IPOPT declares for its option. Each setting is
    checked once per process, and a whole option set is looked up at once when it was
    seen before (a warm re-solve repeats its set). ValueError naming the first option IPOPT
    rejects, with IPOPT's reason."""
    plain = {key: _plain(key, value) for key, value in options.items()}
    set_key = (library, tuple((key, type(value), value) for key, value in plain.items()))
    seen_set = _ACCEPTED_SETS.get(set_key)
    if seen_set is not None:
        return dict(seen_set)
    out: dict[str, Any] = {}
    unseen: dict[str, Any] = {}
    for key, value in plain.items():
        seen = _ACCEPTED.get((library, key, type(value), value))
        if seen is None:
            unseen[key] = value
        else:
            out[key] = seen
    if unseen:
        with _captured_stdout() as captured:
            try:
                typed = _core.check_ipopt_options(library, unseen)
            except ValueError as exc:
                key = next((k for k in unseen if f"options['{k}']" in str(exc)), None)
                if key is None:  # not an option's fault (the library cannot be opened)
                    raise
                reason = _rejection(key, captured())
                raise ValueError(
                    f"{exc}{': ' + reason if reason else ''} (see IPOPT's options reference)"
                ) from None
        for key, value in typed.items():
            _ACCEPTED[(library, key, type(unseen[key]), unseen[key])] = value
            out[key] = value
    checked = {key: out[key] for key in plain}
    if len(_ACCEPTED_SETS) >= MAX_ACCEPTED_SETS:
        _ACCEPTED_SETS.pop(next(iter(_ACCEPTED_SETS)))  # the oldest
    _ACCEPTED_SETS[set_key] = checked
    return dict(checked)


def check_options(options: dict[str, Any]) -> dict[str, Any]:
    """Checks IPOPT `options` (`ipopt_library` included) as `solve_ipopt` would, without
    solving, and returns the IPOPT options in the types IPOPT accepted."""
    options = dict(options)
    path = library_path(str(options.pop("ipopt_library", default_library())))
    return checked_options(options, path)


def solve_ipopt(
    tr: Any,
    y0: np.ndarray,
    tol: float,
    max_iter: int,
    options: dict[str, Any],
    duals: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    kept: _core.KeptIpoptProblem | None = None,
) -> SolverResult:
    """Runs IPOPT from `y0` through the C interface of the libipopt named by
    `options["ipopt_library"]` ("casadi", "cyipopt" or a path; default `default_library()`),
    with `run_settings`; the other options are IPOPT's, numbers converted to the option's
    type. `duals = (lagrange, zl, zu)` (the constraint multipliers and the lower and upper
    bound multipliers of an earlier solve of the same NLP structure) make it a primal-dual
    warm start with `warm_start_options` (which `options` may override). `kept` (a
    `_core.KeptIpoptProblem`) keeps IPOPT's problem for the next solve with the same bounds
    and options, which then skips IPOPT's set-up of a new one. Returns a `SolverResult`;
    never raises for a solver failure (Ctrl-C gives status "interrupted"). Raises
    ValueError for an option IPOPT rejects."""
    options = dict(options)
    path = library_path(str(options.pop("ipopt_library", default_library())))
    settings = checked_options(run_settings(tol, max_iter, options, warm=duals is not None), path)
    start = [] if duals is None else [np.asarray(d, dtype=np.float64).tolist() for d in duals]
    t0 = time.perf_counter()
    y0 = np.asarray(y0, dtype=np.float64).tolist()
    r = _core.solve_ipopt(tr, path, y0, settings, *start, kept=kept)
    wall = time.perf_counter() - t0
    if r.status_code == INVALID_OPTION:
        raise ValueError(
            "options: IPOPT refused the options when the solve started (status invalid_option; "
            "for example a linear_solver this libipopt was built without, or an output_file "
            "that cannot be written); print_level=5 shows IPOPT's reason"
        )
    callbacks = r.time_evaluation + r.time_hessian + r.time_callback_overhead
    timings = {
        "evaluation": r.time_evaluation,
        "hessian": r.time_hessian,
        "ipopt_callback_overhead": r.time_callback_overhead,
        "ipopt_internal": max(wall - callbacks, 0.0),
    }
    return SolverResult.from_core(r, wall, timings)
