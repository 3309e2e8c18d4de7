"""`rusttraj bench sqp`: the SQP against IPOPT on the same NLPs in the same process, as
ratios, with the table of the cases where the SQP fails or finds another minimum."""

from __future__ import annotations

import statistics
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from ..problem import Problem
from ..solution import Solution
from ..solve import solve
from ..tasks import ballbot, by_name
from .metrics import passes

# The paper's incremental initialisation: each ballbot task starts from the solution of
# the previous one (same scheme and nodes).
PREVIOUS_TASK = {
    "one_obstacle": "goto",
    "two_obstacles": "one_obstacle",
    "two_obstacles_bounds": "two_obstacles",
}
BALLBOT_TASKS = ("goto", "one_obstacle", "two_obstacles", "two_obstacles_bounds")
# SNOPT through Drake's Python wheel, zero guess, N = 50, on this machine class (the
# issue's figures) [s], by (task, scheme): measured on the quadrotor task only.
SNOPT_DRAKE_SECONDS = {
    ("quadrotor/cylinder", "hermite_simpson"): 35.0,
    ("quadrotor/cylinder", "trapezoidal"): 6.5,
}
# Objectives closer than this (relative), passing every obstacle on the same side, are
# the same local minimum.
SAME_MINIMUM_RTOL = 1e-5


@dataclass(frozen=True)
class Case:
    """One NLP and starting point: `init` is "zero", "linear" or "incremental"."""

    robot: str
    task: str
    scheme: str
    nodes: int
    init: str

    @property
    def label(self) -> str:
        return f"{self.robot}/{self.task}"


def default_cases(
    nodes: int = 100,
    schemes: Iterable[str] = ("hermite_simpson", "trapezoidal"),
    quadrotor_nodes: Iterable[int] = (50, 75),
) -> list[Case]:
    """The issue's cases: the ballbot tasks with the linear and incremental guesses, and
    the quadrotor with the zero guess."""
    cases = []
    for scheme in schemes:
        for task in BALLBOT_TASKS:
            for init in ("linear", "incremental") if task in PREVIOUS_TASK else ("linear",):
                cases.append(Case("ballbot", task, scheme, nodes, init))
    for scheme in schemes:
        for n in quadrotor_nodes:
            cases.append(Case("quadrotor", "cylinder", scheme, n, "zero"))
    return cases


def problem(case: Case) -> Problem:
    """The case's Problem."""
    return by_name(f"{case.robot}/{case.task}")


def start(case: Case) -> str | Solution:
    """The initial guess; an incremental one is IPOPT's solution of the previous task."""
    if case.init != "incremental":
        return case.init
    previous = ballbot(PREVIOUS_TASK[case.task])
    return solve(previous, scheme=case.scheme, nodes=case.nodes, init="linear")


def solve_case(case: Case, solver: str, init: str | Solution, options: dict[str, Any]) -> Solution:
    """One solve of `case` with `solver` from `init`."""
    return solve(
        problem(case),
        scheme=case.scheme,
        nodes=case.nodes,
        solver=solver,
        init=init,
        options=options,
    )


def _solves(
    case: Case, solver: str, init: str | Solution, count: int, options: dict[str, Any]
) -> list[Solution]:
    return [solve_case(case, solver, init, options) for _ in range(count)]


def compare(
    cases: Iterable[Case],
    repeats: int = 3,
    sqp_time_limit: float = 120.0,
    progress: Callable[[str], None] | None = None,
    sqp_options: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """One row per case: both solvers' status, iterations, objective and median solve time
    over `repeats` solves (the SQP is stopped after `sqp_time_limit` s, and a failed first
    SQP solve is not repeated), the SQP/IPOPT time ratio, whether both found the same minimum,
    and where the SQP's time went. `sqp_options` are further SQP options."""
    rows = []
    for case in cases:
        if progress:
            progress(f"{case.label} {case.scheme} N={case.nodes} {case.init}")
        init = start(case)
        ipopts = _solves(case, "ipopt", init, repeats, {})
        options = {**(sqp_options or {}), "max_wall_time": sqp_time_limit}
        sqps = _solves(case, "sqp", init, 1, options)
        if sqps[0].success:
            sqps += _solves(case, "sqp", init, repeats - 1, options)
        ipopt, sqp = ipopts[-1], sqps[-1]
        t_ipopt = statistics.median(r.solve_time for r in ipopts)
        t_sqp = statistics.median(r.solve_time for r in sqps)
        same = (
            ipopt.success
            and sqp.success
            and passes(ipopt) == passes(sqp)
            and abs(sqp.objective - ipopt.objective) <= SAME_MINIMUM_RTOL * abs(ipopt.objective)
        )
        snopt = SNOPT_DRAKE_SECONDS.get((f"{case.robot}/{case.task}", case.scheme))
        rows.append(
            {
                "case": case,
                "ipopt_success": ipopt.success,
                "sqp_success": sqp.success,
                "ipopt_status": ipopt.status,
                "ipopt_iterations": ipopt.iterations,
                "ipopt_objective": ipopt.objective,
                "ipopt_s": t_ipopt,
                "sqp_status": sqp.status,
                "sqp_iterations": sqp.iterations,
                "sqp_objective": sqp.objective,
                "sqp_s": t_sqp,
                "ratio": t_sqp / t_ipopt,
                "same_minimum": same,
                "ipopt_passes": passes(ipopt),
                "sqp_passes": passes(sqp),
                "qp_share": sqp.timings["qp"] / sqp.solve_time,
                "warm_share": sqp.stats["qp_warm_solves"] / max(sqp.stats["qp_solves"], 1),
                "sqp_primal": sqp.stats["primal_infeasibility"],
                "sqp_dual": sqp.stats["dual_infeasibility"],
                "snopt_drake_s": snopt if case.nodes == 50 else None,
            }
        )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The ratio table and the table of SQP failures and other minima, as Markdown."""
    head = (
        "| case | scheme | N | init | IPOPT status / it | IPOPT s | SQP status / it | SQP s "
        "| SQP/IPOPT | same minimum | QP share | warm QPs |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        c = r["case"]
        lines.append(
            f"| {c.label} | {c.scheme} | {c.nodes} | {c.init} "
            f"| {r['ipopt_status']} / {r['ipopt_iterations']} | {r['ipopt_s']:.3f} "
            f"| {r['sqp_status']} / {r['sqp_iterations']} | {r['sqp_s']:.3f} "
            f"| {r['ratio']:.2f} | {'yes' if r['same_minimum'] else 'no'} "
            f"| {100 * r['qp_share']:.0f} % | {100 * r['warm_share']:.0f} % |"
        )
    snopt = [r for r in rows if r["snopt_drake_s"] and r["sqp_success"]]
    if snopt:
        lines += [
            "",
            "| quadrotor N=50 | SNOPT via Drake s | SQP s | speed-up |",
            "|---|---|---|---|",
        ]
        for r in snopt:
            lines.append(
                f"| {r['case'].scheme} | {r['snopt_drake_s']:.1f} | {r['sqp_s']:.2f} "
                f"| {r['snopt_drake_s'] / r['sqp_s']:.1f}x |"
            )
    odd = [r for r in rows if not r["same_minimum"]]
    lines += ["", "SQP failures and other minima:", ""]
    if not odd:
        lines.append("none: the SQP reached IPOPT's minimum in every case.")
        return "\n".join(lines)
    lines += [
        "| case | scheme | N | init | SQP status | J SQP | J IPOPT | sides SQP / IPOPT |",
        "|" + "---|" * 8,
    ]
    for r in odd:
        c = r["case"]
        lines.append(
            f"| {c.label} | {c.scheme} | {c.nodes} | {c.init} | {r['sqp_status']} "
            f"| {r['sqp_objective']:.6f} | {r['ipopt_objective']:.6f} "
            f"| {r['sqp_passes']} / {r['ipopt_passes']} |"
        )
    return "\n".join(lines)


def format_globalizations(rows_by_name: dict[str, list[dict[str, Any]]]) -> str:
    """Side by side, per case, the SQP's iterations and SQP/IPOPT time ratio under each
    SQP option value of `rows_by_name` (a globalisation or a convexification; each a
    `compare` of the same cases), as Markdown;
    an unsolved case shows its status, and the last line counts the cases solved."""
    names = list(rows_by_name)
    lines = [
        "| case | scheme | N | init | " + " | ".join(f"{n} it / ratio" for n in names) + " |",
        "|" + "---|" * (4 + len(names)),
    ]

    def cell(r: dict[str, Any]) -> str:
        text = f"{r['sqp_iterations']} / {r['ratio']:.2f}"
        if not r["same_minimum"]:
            text += f" ({r['sqp_status'] if not r['sqp_success'] else 'other minimum'})"
        return text

    for rows in zip(*rows_by_name.values(), strict=True):
        c = rows[0]["case"]
        cells = " | ".join(cell(r) for r in rows)
        lines.append(f"| {c.label} | {c.scheme} | {c.nodes} | {c.init} | {cells} |")
    solved = " | ".join(
        f"{sum(r['same_minimum'] for r in rows)}/{len(rows)}" for rows in rows_by_name.values()
    )
    lines.append(f"| IPOPT's minimum reached | | | | {solved} |")
    return "\n".join(lines)
