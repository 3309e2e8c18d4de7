"""Versions of the software and facts about the machine a run executed on."""

from __future__ import annotations

import functools
import os
import platform
from importlib import metadata
from typing import Any

PACKAGES = {"numpy": "numpy", "scipy": "scipy", "cyipopt": "cyipopt-wheels", "casadi": "casadi"}


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


@functools.cache
def versions() -> dict[str, str]:
    """rusttraj, numpy, scipy, cyipopt-wheels, CasADi and Python versions, and which of
    the two packages' libipopt IPOPT runs on by default."""
    from .. import __version__
    from ..ipopt_library import default_library

    out = {"rusttraj": __version__}
    out.update({name: _version(dist) for name, dist in PACKAGES.items()})
    out["ipopt_library"] = default_library()
    out["python"] = platform.python_version()
    return out


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


@functools.cache
def machine() -> dict[str, Any]:
    """Platform, CPU model, CPU count and host name."""
    return {
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "host": platform.node(),
    }
