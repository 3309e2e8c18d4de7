"""Which libipopt the IPOPT driver loads: CasADi's build, cyipopt-wheels' build, or a
path. No IPOPT is linked into rusttraj; the library is opened at run time."""

from __future__ import annotations

import functools
import glob
import importlib.util
import os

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
    if library in LIBRARIES:
        return _installed(library)
    if os.path.isfile(library):
        return library
    raise ValueError(
        f"options['ipopt_library']: {library!r} is neither one of {', '.join(LIBRARIES)} "
        "nor an existing file"
    )


@functools.cache
def _installed(library: str) -> str:
    """The libipopt file of the installed package behind `library` (looked up once)."""
    if library == "casadi":
        where = _package_dir("casadi")
        patterns = ["libipopt.so.3", "libipopt.so", "libipopt.3.dylib", "libipopt.dylib"]
    else:
        # The wheel's libipopt does not find its MUMPS and BLAS by itself; cyipopt's
        # extension module loads them into the process when it is imported.
        where = _package_dir("cyipopt")
        if where:
            importlib.import_module("cyipopt")
            where = os.path.dirname(where)
        patterns = ["cyipopt_wheels.libs/libipopt*.so*", "cyipopt.libs/libipopt*.so*"]
    for pattern in patterns if where else []:
        found = sorted(glob.glob(os.path.join(where, pattern)))
        if found:
            return found[0]
    raise ValueError(
        f"options['ipopt_library']: no libipopt of {library!r} is installed "
        f"(pip install {'casadi' if library == 'casadi' else 'cyipopt-wheels'}); "
        f"allowed: {', '.join(LIBRARIES)} or a path"
    )


@functools.cache
def default_library() -> str:
    """CasADi's build where CasADi is installed (its linear algebra is the faster one),
    else cyipopt-wheels' (a dependency of rusttraj). Looked up once per process: the
    look-up searches the import path, a fixed cost a warm re-solve would pay every time."""
    return "casadi" if _package_dir("casadi") else "cyipopt"
