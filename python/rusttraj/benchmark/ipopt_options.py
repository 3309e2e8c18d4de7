"""`rusttraj bench ipopt-options`: IPOPT option sets on the IPOPT configurations of the
paper preset, on each libipopt build (CasADi's, cyipopt-wheels'), as total-time ratios
against rusttraj's defaults, with the cases where an option set finds another minimum
(objective or sides of obstacles).

An option set is IPOPT options plus environment variables; the environment must be set
before libipopt and its BLAS load, so each (case, environment) is solved in its own
subprocess, and the option sets sharing an environment are solved there one after the
other, case by case, so that all sets see the same machine load."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from ..ipopt_library import LIBRARIES
from .metrics import passes
from .presets import paper
from .sqp_ratios import Case, solve_case, start

# Objectives closer than this (relative), passing every obstacle on the same side, are
# the same local minimum.
SAME_MINIMUM_RTOL = 1e-6
# Wall-time limit of every solve [s] (IPOPT's max_wall_time), as the preset's N sweep.
TIME_LIMIT = 60.0


@dataclass(frozen=True)
class OptionSet:
    """IPOPT options and environment variables, named."""

    name: str
    options: dict[str, Any] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)


OPTION_SETS = (
    OptionSet("defaults"),
    OptionSet("pivot_order=0 (AMD)", {"mumps_pivot_order": 0}),
    OptionSet("pivot_order=2 (AMF)", {"mumps_pivot_order": 2}),
    OptionSet("pivot_order=5 (METIS)", {"mumps_pivot_order": 5}),
    OptionSet("pivot_order=6 (QAMD)", {"mumps_pivot_order": 6}),
    OptionSet("permuting_scaling=0", {"mumps_permuting_scaling": 0}),
    OptionSet("mumps_scaling=0", {"mumps_scaling": 0}),
    OptionSet("mumps_scaling=8", {"mumps_scaling": 8}),
    OptionSet("nlp_scaling=none", {"nlp_scaling_method": "none"}),
    OptionSet("fixed_variables=relax_bounds", {"fixed_variable_treatment": "relax_bounds"}),
    OptionSet("fixed_variables=make_constraint", {"fixed_variable_treatment": "make_constraint"}),
    OptionSet("OPENBLAS_NUM_THREADS=1", env={"OPENBLAS_NUM_THREADS": "1"}),
)
SET_NAMES = tuple(s.name for s in OPTION_SETS)


def preset_cases(stride: int = 1) -> list[Case]:
    """The distinct IPOPT configurations of the paper preset; the N sweep keeps every
    `stride`-th N (from N = 10)."""
    seen: dict[tuple[str, str, int, str], Case] = {}
    for e in paper().experiments:
        nodes = e.nodes[::stride] if e.name == "nodes_sweep" else e.nodes
        for r in e.runs():
            if r.solver != "ipopt" or r.nodes not in nodes:
                continue
            robot, task = r.task.split("/")
            seen.setdefault(
                (r.task, r.scheme, r.nodes, r.init), Case(robot, task, r.scheme, r.nodes, r.init)
            )
    return list(seen.values())


def _solve(case: Case, library: str, init: Any, s: OptionSet) -> Any:
    options = {"max_wall_time": TIME_LIMIT, "ipopt_library": library, **s.options}
    return solve_case(case, "ipopt", init, options)


def solve_sets(
    case: Case, libraries: Iterable[str], sets: Iterable[OptionSet]
) -> list[dict[str, Any]]:
    """In this process: `case` on each libipopt and with each option set (after one warm-up
    solve with the first set), one row each: status, iterations, objective, solve time,
    sides of obstacles. Every solve stops after TIME_LIMIT s."""
    init = start(case)
    sets = list(sets)
    rows = []
    for library in libraries:
        _solve(case, library, init, sets[0])  # warm-up: library loading out of the timing
        for s in sets:
            sol = _solve(case, library, init, s)
            rows.append(
                asdict(case)
                | {
                    "library": library,
                    "set": s.name,
                    "status": sol.status,
                    "success": sol.success,
                    "iterations": sol.iterations,
                    "objective": sol.objective,
                    "solve_time": sol.solve_time,
                    "passes": passes(sol),
                }
            )
    return rows


def _subprocess(case: Case, libraries: list[str], sets: list[OptionSet]) -> list[dict[str, Any]]:
    env = dict(os.environ) | sets[0].env
    code = (
        "import json, sys; from rusttraj.benchmark import ipopt_options as m; "
        "a = json.loads(sys.stdin.read()); "
        "print(json.dumps(m.solve_sets(m.Case(**a['case']), a['libraries'], "
        "[m.OptionSet(**s) for s in a['sets']])))"
    )
    payload = json.dumps(
        {"case": asdict(case), "libraries": libraries, "sets": [asdict(s) for s in sets]}
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        input=payload,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(
    cases: Iterable[Case],
    libraries: Iterable[str] = LIBRARIES,
    sets: Iterable[OptionSet] = OPTION_SETS,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every case on every libipopt with every option set, interleaved case by case: per
    case one subprocess per distinct environment. One row per (case, library, set)."""
    sets, libraries = list(sets), list(libraries)
    groups: dict[str, list[OptionSet]] = {}
    for s in sets:
        groups.setdefault(json.dumps(s.env, sort_keys=True), []).append(s)
    rows = []
    for i, case in enumerate(cases):
        if progress:
            progress(f"{case.label} {case.scheme} N={case.nodes} {case.init}")
        order = list(groups.values())
        for group in order[i % len(order) :] + order[: i % len(order)]:
            rows += _subprocess(case, libraries, group)
    return rows


def same_minimum(row: dict[str, Any], ref: dict[str, Any]) -> bool:
    """Both converged to objectives within SAME_MINIMUM_RTOL, on the same sides of the
    obstacles (or both failed)."""
    if not (row["success"] and ref["success"]):
        return row["success"] == ref["success"]
    close = abs(row["objective"] - ref["objective"]) <= SAME_MINIMUM_RTOL * max(
        1.0, abs(ref["objective"])
    )
    return close and row["passes"] == ref["passes"]


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (library, set): total solve time and its ratio to the defaults' over the same
    cases, total iterations, failures, and the cases with another minimum than the defaults'."""
    key = lambda r: (r["robot"], r["task"], r["scheme"], r["nodes"], r["init"], r["library"])  # noqa: E731
    ref = {key(r): r for r in rows if r["set"] == "defaults"}
    out = []
    for library in dict.fromkeys(r["library"] for r in rows):
        for name in dict.fromkeys(r["set"] for r in rows):
            mine = [
                r for r in rows if r["library"] == library and r["set"] == name and key(r) in ref
            ]
            base = [ref[key(r)] for r in mine]
            total, total_ref = (
                sum(r["solve_time"] for r in mine),
                sum(r["solve_time"] for r in base),
            )
            out.append(
                {
                    "library": library,
                    "set": name,
                    "cases": len(mine),
                    "total_s": total,
                    "ratio": total / total_ref if total_ref else float("nan"),
                    "iterations": sum(r["iterations"] for r in mine),
                    "iterations_ref": sum(r["iterations"] for r in base),
                    "failed": sum(not r["success"] for r in mine),
                    "other_minima": [
                        f"{r['task']} {r['scheme']} N={r['nodes']} {r['init']}"
                        for r, b in zip(mine, base, strict=True)
                        if not same_minimum(r, b)
                    ],
                }
            )
    return out


def format_table(summary_rows: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table."""
    lines = [
        "| libipopt | option set | cases | total s | ratio to defaults | iterations (defaults) "
        "| failed | other minima |",
        "|" + "---|" * 8,
    ]
    for s in summary_rows:
        other = "; ".join(s["other_minima"]) or "none"
        lines.append(
            f"| {s['library']} | {s['set']} | {s['cases']} | {s['total_s']:.2f} | {s['ratio']:.3f} "
            f"| {s['iterations']} ({s['iterations_ref']}) | {s['failed']} | {other} |"
        )
    return "\n".join(lines)
