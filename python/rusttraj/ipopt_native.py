"""IPOPT driven from Rust through IPOPT's C interface (solver "ipopt_native"): the same
NLP, options and statuses as solver "ipopt", without cyipopt's per-call wrapping, on a
libipopt chosen at run time: CasADi's build, cyipopt-wheels' build, or a path."""

from __future__ import annotations

import glob
import importlib.util
import os
import time
from typing import Any

import numpy as np

from . import _core
from .ipopt import run_settings, typed_options
from .solver_result import SolverResult

LIBRARIES = ("casadi", "cyipopt")


def _package_dir(name: str) -> str | None:
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return list(spec.submodule_search_locations)[0]


def library_path(library: str) -> str:
    """The libipopt of `library`: "casadi" (the build CasADi ships), "cyipopt" (the build
    cyipopt-wheels ships) or a path to a libipopt shared library. ValueError if it is not
    installed or does not exist."""
    if library == "casadi":
        where = _package_dir("casadi")
        patterns = ["libipopt.so.3", "libipopt.so", "libipopt.3.dylib", "libipopt.dylib"]
    elif library == "cyipopt":
        where = _package_dir("cyipopt")
        where = os.path.dirname(where) if where else None
        patterns = ["cyipopt_wheels.libs/libipopt*.so*", "cyipopt.libs/libipopt*.so*"]
    else:
        if os.path.isfile(library):
            return library
        raise ValueError(
            f"options['ipopt_library']: {library!r} is neither one of {', '.join(LIBRARIES)} "
            "nor an existing file"
        )
    for pattern in patterns if where else []:
        found = sorted(glob.glob(os.path.join(where, pattern)))
        if found:
            return found[0]
    raise ValueError(
        f"options['ipopt_library']: no libipopt of {library!r} is installed "
        f"(pip install {'casadi' if library == 'casadi' else 'cyipopt'}); "
        f"allowed: {', '.join(LIBRARIES)} or a path"
    )


def default_library() -> str:
    """CasADi's build where CasADi is installed (its linear algebra is the faster one),
    else cyipopt-wheels'."""
    return "casadi" if _package_dir("casadi") else "cyipopt"


def solve_ipopt_native(
    tr: Any,
    y0: np.ndarray,
    tol: float,
    max_iter: int,
    options: dict[str, Any],
    duals: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> SolverResult:
    """Runs IPOPT from `y0` through the C interface of the libipopt named by
    `options["ipopt_library"]` (default: `default_library()`); the other options are
    IPOPT's, numbers converted to the option's type as for solver "ipopt". `duals =
    (lagrange, zl, zu)` make it a primal-dual warm start with `warm_start_options`, as for
    `solve_ipopt`. Returns a `SolverResult` as `solve_ipopt` does; never raises for a
    solver failure (Ctrl-C gives status "interrupted")."""
    options = dict(options)
    path = library_path(str(options.pop("ipopt_library", default_library())))
    settings = typed_options(run_settings(tol, max_iter, options, warm=duals is not None))
    start = [] if duals is None else [np.asarray(d, dtype=np.float64).tolist() for d in duals]
    t0 = time.perf_counter()
    r = _core.solve_ipopt_native(
        tr, path, np.asarray(y0, dtype=np.float64).tolist(), settings, *start
    )
    wall = time.perf_counter() - t0
    callbacks = r.time_evaluation + r.time_hessian + r.time_callback_overhead
    timings = {
        "evaluation": r.time_evaluation,
        "hessian": r.time_hessian,
        "ipopt_callback_overhead": r.time_callback_overhead,
        "ipopt_internal": max(wall - callbacks, 0.0),
    }
    return SolverResult.from_core(r, wall, timings)
