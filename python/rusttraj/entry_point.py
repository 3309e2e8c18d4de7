"""Problems named by a Python entry point `"module:function"`: a function of no arguments
that returns an `rt.Problem`. Benchmark specs and `rusttraj solve` name a user's own model
and task this way; the module is imported as `import module` would (the current directory
first when run from the command line)."""

from __future__ import annotations

import importlib
import re

from .problem import Problem

_PATTERN = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


def is_entry_point(name: str) -> bool:
    """Whether `name` is meant as an entry point (it has a ':'), not a built-in task."""
    return ":" in name


def load_problem(entry_point: str, argument: str = "task") -> Problem:
    """Imports `module`, calls `function()` and returns its Problem. Every failure is a
    ValueError that names `argument` and says what was missing: the module, the function,
    a callable, or a Problem as the result."""
    if not isinstance(entry_point, str) or not _PATTERN.fullmatch(entry_point):
        raise ValueError(
            f"{argument}: {entry_point!r} is not an entry point 'module:function' "
            "(dotted Python names, e.g. 'mytasks:parking')"
        )
    module_name, _, attr = entry_point.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ValueError(
            f"{argument}: cannot import module {module_name!r} of entry point "
            f"{entry_point!r} ({exc})"
        ) from None
    except Exception as exc:  # the user's module failed while importing
        raise ValueError(
            f"{argument}: importing module {module_name!r} of entry point {entry_point!r} "
            f"raised {type(exc).__name__}: {exc}"
        ) from None
    target: object = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise ValueError(
                f"{argument}: module {module_name!r} has no function {attr!r} "
                f"(entry point {entry_point!r})"
            )
        target = getattr(target, part)
    if not callable(target):
        raise ValueError(
            f"{argument}: {entry_point!r} is a {type(target).__name__}, not a function"
        )
    try:
        problem = target()
    except Exception as exc:
        raise ValueError(
            f"{argument}: {entry_point}() raised {type(exc).__name__}: {exc}"
        ) from None
    if not isinstance(problem, Problem):
        raise ValueError(
            f"{argument}: {entry_point}() returned a {type(problem).__name__}; "
            "expected an rt.Problem"
        )
    return problem
