"""Benchmark studies: the paper's experiments and user sweeps, run in parallel into a
resumable SQLite store, and a report (figures, tables, findings) rebuilt from it.

    rusttraj bench quick --out results/quick      # or: paper, run SPEC.toml
    rusttraj report results/quick

    from rusttraj.benchmark import presets, run_study, write_report
    run_study(presets.quick(), "results/quick", jobs=2)
    write_report("results/quick")

Names are imported on first use, so `rusttraj --help` stays fast.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Experiment": "spec",
    "RunConfig": "spec",
    "Spec": "spec",
    "SpecError": "spec",
    "load_spec": "spec",
    "Store": "store",
    "StoreError": "store",
    "StudyResult": "runner",
    "plan": "runner",
    "run_study": "runner",
    "write_report": "report",
}

__all__ = sorted([*_EXPORTS, "presets"])


def __getattr__(name: str) -> Any:
    if name == "presets":
        return importlib.import_module(f"{__name__}.presets")
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
