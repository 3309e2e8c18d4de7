"""`rusttraj bench peers`: the same ballbot NLP solved by CasADi + IPOPT (exact Hessian,
MUMPS) and by rusttraj's IPOPT and SQP, timed in the same process.

Fairness: CasADi's dynamics must match rusttraj's at the spec's test points (docs/ballbot.md
5.1) to 1e-12, and its objective and constraint rows must match rusttraj's at two points,
before anything is timed; both use the same variable layout, bounds and initial guess
(linear), and the same IPOPT options (tol = constr_viol_tol = 1e-6, acceptable_iter = 0,
max_iter = 3000). Setup (CasADi: symbolic construction + `nlpsol`; rusttraj: building the
transcription) is reported apart from the solve (median of `repeats` after a warm-up).
"""

from __future__ import annotations

import importlib.util
import statistics
import time
from typing import Any

import numpy as np

from ..models import Ballbot
from ..solve import solve
from ..tasks import ballbot

INSTALL_HINT = (
    "`rusttraj bench peers` needs CasADi: install the optional extra with "
    "pip install 'rusttraj[peers]' (or pip install casadi)"
)
TOL = 1e-6
MAX_ITER = 3000
SAME_OBJECTIVE_RTOL = 1e-5  # docs/ballbot.md 6.9
# docs/ballbot.md 5.1: (x, u, f).
TEST_POINTS = (
    (
        [0.0] * 10,
        [1.0, -0.5, 0.25],
        [0.0, 1.8668582911410236, 0.0, -1.0757564064170946, 0.0, -6.213451161669146]
        + [0.0, 3.9701197852948167, 0.0, 6.881139259962181],
    ),
    (
        [0.1, 0, -0.2, 0, 0.3, 0, 0, 0, 0, 0],
        [0.0, 0.0, 0.0],
        [0.0, 1.8725437691267381, 0.0, -3.627133684985165, 0.0, -0.3713291291849651]
        + [0.0, 3.719801506651781, 0.0, 3.59580289850353],
    ),
    (
        [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0],
        [0.5, -1.0, 2.0],
        [-0.3, 5.6573132994129445, 0.4, -6.005188948656958, 1.1, -13.601904069574221]
        + [3.0, 12.253801083930375, -2.0, 15.472897368151534],
    ),
    (
        [-0.4, 1.5, 0.5, -0.8, -2.5, 0.6, 8.0, -5.0, 24.0, 4.0],
        [-2.0, 1.5, 0.3],
        [1.5, -11.96866033976371, -0.8, 8.080788885682532, 0.6, -3.8219956712885104]
        + [-5.0, -3.7212975861691135, 4.0, 23.128850824041773],
    ),
)


def available() -> bool:
    """Whether CasADi is importable."""
    return importlib.util.find_spec("casadi") is not None


def verify_dynamics(f: Any, model: Ballbot) -> float:
    """Largest `|f_casadi - f| / max(1, |f|)` against the spec's values and rusttraj's `f`
    at the test points; raises if over 1e-12."""
    worst = 0.0
    for x, u, ref in TEST_POINTS:
        fc = np.asarray(f(x, u)).ravel()
        for other in (np.asarray(ref), model.f(np.asarray(x, float), np.asarray(u, float))):
            worst = max(worst, float(np.max(np.abs(fc - other) / np.maximum(1.0, np.abs(other)))))
    if worst > 1e-12:
        raise RuntimeError(f"CasADi dynamics differ from rusttraj's by {worst:.2e} (> 1e-12)")
    return worst


def _casadi(task: str, scheme: str, nodes: int, repeats: int) -> dict[str, Any]:
    import casadi as ca

    from .casadi_nlp import ballbot_dynamics, check_transcription, transcribe

    problem = ballbot(task)
    t0 = time.perf_counter()
    f = ballbot_dynamics(problem.model.params)
    nlp = transcribe(problem, scheme, nodes, f)
    opts = {
        "ipopt.tol": TOL,
        "ipopt.constr_viol_tol": TOL,
        "ipopt.acceptable_iter": 0,
        "ipopt.max_iter": MAX_ITER,
        "ipopt.hessian_approximation": "exact",
        "ipopt.linear_solver": "mumps",
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
    }
    solver = ca.nlpsol("solver", "ipopt", nlp, opts)
    setup = time.perf_counter() - t0
    tr = problem.transcribe(scheme, nodes)
    y0 = np.asarray(tr.initial_guess("linear"))
    lbx, ubx = tr.variable_bounds()
    lbg, ubg = tr.constraint_bounds()
    probe = y0 + np.random.default_rng(0).normal(scale=0.1, size=y0.shape)
    mismatch = check_transcription(nlp, tr, [y0, probe])
    if mismatch > 1e-12:
        raise RuntimeError(f"{task}: CasADi NLP differs from rusttraj's by {mismatch:.2e}")
    args = {"x0": y0, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
    times = []
    for i in range(repeats + 1):
        t1 = time.perf_counter()
        res = solver(**args)
        if i:
            times.append(time.perf_counter() - t1)
    stats = solver.stats()
    return {
        "setup": setup,
        "solve": statistics.median(times),
        "objective": float(res["f"]),
        "success": bool(stats["success"]),
        "status": stats["return_status"],
        "iterations": int(stats["iter_count"]),
    }


def _rusttraj(task: str, scheme: str, nodes: int, solver: str, repeats: int) -> dict[str, Any]:
    runs = [
        solve(ballbot(task), scheme=scheme, nodes=nodes, solver=solver, init="linear", tol=TOL)
        for _ in range(repeats + 1)
    ][1:]
    last = runs[-1]
    return {
        "setup": statistics.median(r.setup_time for r in runs),
        "solve": statistics.median(r.solve_time for r in runs),
        "objective": last.objective,
        "success": last.success,
        "status": last.status,
        "iterations": last.iterations,
    }


def compare(
    tasks: list[str], scheme: str = "hermite_simpson", nodes: int = 100, repeats: int = 3
) -> list[dict[str, Any]]:
    """One row per task: setup and solve time, objective and status of CasADi-IPOPT,
    rusttraj-IPOPT and rusttraj-SQP, time ratios, and whether the objectives agree."""
    from .casadi_nlp import ballbot_dynamics

    model = Ballbot()
    error = verify_dynamics(ballbot_dynamics(model.params), model)
    rows = []
    for task in (t.removeprefix("ballbot/") for t in tasks):
        res = {
            "casadi": _casadi(task, scheme, nodes, repeats),
            "ipopt": _rusttraj(task, scheme, nodes, "ipopt", repeats),
            "sqp": _rusttraj(task, scheme, nodes, "sqp", repeats),
        }
        solved = [r["objective"] for r in res.values() if r["success"]]
        ref = res["ipopt"]["objective"]
        same = res["casadi"]["success"] and res["ipopt"]["success"]
        same = same and all(abs(j - ref) <= SAME_OBJECTIVE_RTOL * abs(ref) for j in solved)
        base = res["ipopt"]["solve"]
        rows.append(
            {
                "task": task,
                "scheme": scheme,
                "nodes": nodes,
                "dynamics_error": error,
                **{f"{k}_{f}": v[f] for k, v in res.items() for f in v},
                "casadi_over_ipopt": res["casadi"]["solve"] / base,
                "sqp_over_ipopt": res["sqp"]["solve"] / base,
                "same_objective": same,
            }
        )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The comparison as a Markdown table."""
    head = (
        "| task | solver | status | iter | setup s | solve s | x rusttraj IPOPT | objective |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    names = {"casadi": "CasADi IPOPT", "ipopt": "rusttraj IPOPT", "sqp": "rusttraj SQP"}
    for r in rows:
        for key, name in names.items():
            ratio = r[f"{key}_solve"] / r["ipopt_solve"]
            lines.append(
                f"| {r['task']} | {name} | {r[f'{key}_status']} | {r[f'{key}_iterations']} "
                f"| {r[f'{key}_setup']:.3f} | {r[f'{key}_solve']:.3f} | {ratio:.2f} "
                f"| {r[f'{key}_objective']:.8f} |"
            )
    verdicts = "; ".join(
        f"{r['task']}: {'same objective' if r['same_objective'] else 'OBJECTIVES DIFFER'}"
        for r in rows
    )
    first = rows[0] if rows else {}
    return (
        f"N = {first.get('nodes')}, {first.get('scheme')}, linear init; CasADi "
        f"dynamics match rusttraj's to {first.get('dynamics_error', float('nan')):.1e} at the "
        f"spec's test points.\n\n" + "\n".join(lines) + f"\n\n{verdicts}"
    )
