"""`rusttraj bench peers`: the same NLP solved by CasADi + IPOPT (exact Hessian, MUMPS)
and by rusttraj's IPOPT and SQP, timed in the same process: the ballbot tasks from the
linear guess and the quadrotor from the zero guess.

Fairness: CasADi's dynamics must match rusttraj's to 1e-12 (the ballbot also at the
spec's test points, docs/ballbot.md 5.1), and its objective and constraint rows must match
rusttraj's at two points, before anything is timed; both use the same variable layout,
bounds and initial guess, and the same IPOPT options (tol = constr_viol_tol = 1e-6,
acceptable_iter = 0, max_iter = 3000). Setup (CasADi: symbolic construction + `nlpsol`;
rusttraj: building the transcription) is reported apart from the solve (median of
`repeats` after a warm-up, the solvers interleaved round by round).
"""

from __future__ import annotations

import importlib.util
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..models import Model
from ..problem import Problem
from ..solve import solve
from ..tasks import by_name

INSTALL_HINT = (
    "`rusttraj bench peers` needs CasADi: install the optional extra with "
    "pip install 'rusttraj[peers]' (or pip install casadi)"
)
TOL = 1e-6
MAX_ITER = 3000
SAME_OBJECTIVE_RTOL = 1e-8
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


def _worst(fc: np.ndarray, other: np.ndarray) -> float:
    return float(np.max(np.abs(fc - other) / np.maximum(1.0, np.abs(other))))


# Spec values of `f` at test points, by model name: (x, u, f).
REFERENCE_VALUES = {"ballbot": TEST_POINTS}


def verify_dynamics(f: Any, model: Model) -> float:
    """Largest `|f_casadi - f| / max(1, |f|)` against rusttraj's `f` (and the spec's values
    where the model has them, `REFERENCE_VALUES`) at the rest point and random points;
    raises if over 1e-12."""
    worst = 0.0
    references = REFERENCE_VALUES.get(model.name, ())
    for x, u, ref in references:
        worst = max(worst, _worst(np.asarray(f(x, u)).ravel(), np.asarray(ref)))
    rng = np.random.default_rng(0)
    rest = np.asarray(model.facts.rest_input)
    points = [(np.asarray(x, float), np.asarray(u, float)) for x, u, _ in references]
    points += [(np.zeros(model.nx), rest)] + [
        (rng.uniform(-1.0, 1.0, model.nx), rest + rng.uniform(-1.0, 1.0, model.nu))
        for _ in range(4)
    ]
    for x, u in points:
        worst = max(worst, _worst(np.asarray(f(x, u)).ravel(), model.f(x, u)))
    if worst > 1e-12:
        raise RuntimeError(f"CasADi dynamics differ from rusttraj's by {worst:.2e} (> 1e-12)")
    return worst


def _casadi_dynamics(problem: Problem) -> Any:
    from .casadi_nlp import DYNAMICS

    model = problem.model
    if model.name not in DYNAMICS:
        raise ValueError(
            f"task: the peer benchmark has CasADi versions of {', '.join(DYNAMICS)} only, "
            f"not of {model.name!r}"
        )
    f = DYNAMICS[model.name](model.params)
    verify_dynamics(f, model)
    return f


def _casadi(problem: Problem, scheme: str, nodes: int, init: str) -> Callable[[], dict[str, Any]]:
    """Builds the CasADi NLP and solver (checked against rusttraj's) and returns one timed
    solve as a function; its result has the setup time."""
    import casadi as ca

    from .casadi_nlp import check_transcription, transcribe

    t0 = time.perf_counter()
    f = _casadi_dynamics(problem)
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
    y0 = np.asarray(tr.initial_guess(init))
    lbx, ubx = tr.variable_bounds()
    lbg, ubg = tr.constraint_bounds()
    probe = y0 + np.random.default_rng(0).normal(scale=0.1, size=y0.shape)
    mismatch = check_transcription(nlp, tr, [y0, probe])
    if mismatch > 1e-12:
        raise RuntimeError(f"CasADi NLP differs from rusttraj's by {mismatch:.2e}")
    args = {"x0": y0, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}

    def run() -> dict[str, Any]:
        t1 = time.perf_counter()
        res = solver(**args)
        elapsed = time.perf_counter() - t1
        stats = solver.stats()
        # As rusttraj reports it: at the point projected onto the variable bounds (IPOPT
        # relaxes them by 1e-8), by the same quadrature.
        x = np.clip(np.asarray(res["x"]).ravel(), lbx, ubx)
        return {
            "setup": setup,
            "solve": elapsed,
            "objective": float(tr.objective(x)),
            "success": bool(stats["success"]),
            "status": stats["return_status"],
            "iterations": int(stats["iter_count"]),
            "callbacks": float("nan"),
            "overhead": float("nan"),
        }

    return run


def _rusttraj(
    problem: Problem,
    scheme: str,
    nodes: int,
    init: str,
    solver: str,
    options: dict[str, Any] | None = None,
) -> Callable[[], dict[str, Any]]:
    """One timed rusttraj solve (with `options` for the solver) as a function."""

    def run() -> dict[str, Any]:
        sol = solve(
            problem, scheme=scheme, nodes=nodes, solver=solver, init=init, tol=TOL, options=options
        )
        share = {"callbacks": float("nan"), "overhead": float("nan")}
        if solver == "ipopt":
            t = dict(sol.timings)
            overhead = t.pop("ipopt_callback_overhead", float("nan"))
            t.pop("ipopt_internal")
            share = {
                "callbacks": sum(t.values()) / sol.solve_time,
                "overhead": overhead / sol.solve_time,
            }
        return {
            "setup": sol.setup_time,
            "solve": sol.solve_time,
            "objective": sol.objective,
            "success": sol.success,
            "status": sol.status,
            "iterations": sol.iterations,
            **share,
        }

    return run


def _interleaved(runs: dict[str, Callable[[], dict[str, Any]]], repeats: int) -> dict[str, Any]:
    """Each solver once as a warm-up, then `repeats` rounds of one solve per solver, so a
    change of the machine's load hits every solver alike. Times and shares are medians;
    the rest is the last solve's."""
    samples: dict[str, list[dict[str, Any]]] = {k: [] for k in runs}
    for round_ in range(repeats + 1):
        for key, run in runs.items():
            result = run()
            if round_:
                samples[key].append(result)
    out = {}
    for key, results in samples.items():
        last = dict(results[-1])
        for field in ("setup", "solve", "callbacks", "overhead"):
            last[field] = statistics.median(r[field] for r in results)
        out[key] = last
    return out


def compare(
    tasks: list[str],
    schemes: tuple[str, ...] = ("hermite_simpson",),
    nodes: int = 100,
    quadrotor_nodes: int = 50,
    repeats: int = 3,
    solvers: tuple[str, ...] = ("ipopt", "sqp"),
    ipopt_variants: dict[str, dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """One row per task and scheme: setup and solve time, objective and status of
    CasADi-IPOPT and of rusttraj's `solvers`, time ratios, and whether the objectives agree
    to `SAME_OBJECTIVE_RTOL`. A task is `goto` (the ballbot's) or `robot/task`; ballbot
    tasks run on `nodes` from the linear guess, the quadrotor on `quadrotor_nodes` from
    the zero guess. `ipopt_variants` adds, per name, rusttraj's IPOPT with those options
    (CasADi keeps the common options), interleaved with the others in the same rounds."""
    protocol = {"ballbot": (nodes, "linear"), "quadrotor": (quadrotor_nodes, "zero")}
    rows = []
    for spec in tasks:
        problem = by_name(spec if "/" in spec else f"ballbot/{spec}")
        if problem.model.name not in protocol:
            raise ValueError(f"task: {spec!r} is not a task of {', '.join(protocol)}")
        n, init = protocol[problem.model.name]
        for scheme in schemes:
            runs = {"casadi": _casadi(problem, scheme, n, init)}
            for solver in ("ipopt", *[s for s in solvers if s != "ipopt"]):
                runs[solver] = _rusttraj(problem, scheme, n, init, solver)
            for name, options in (ipopt_variants or {}).items():
                runs[f"ipopt {name}"] = _rusttraj(problem, scheme, n, init, "ipopt", options)
            res = _interleaved(runs, repeats)
            ref = res["casadi"]["objective"]
            diff = abs(res["ipopt"]["objective"] - ref) / abs(ref)
            same = res["casadi"]["success"] and res["ipopt"]["success"]
            rows.append(
                {
                    "task": spec,
                    "scheme": scheme,
                    "nodes": n,
                    "init": init,
                    **{f"{k}_{f}": v[f] for k, v in res.items() for f in v},
                    "solvers": list(res),
                    "casadi_over_ipopt": res["casadi"]["solve"] / res["ipopt"]["solve"],
                    "objective_rel_diff": diff,
                    "same_objective": same and diff <= SAME_OBJECTIVE_RTOL,
                }
            )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """The comparison as a Markdown table: one line per solver and row; the speed-up is
    CasADi's solve time over this solver's."""
    head = (
        "| task | scheme | N | init | solver | status | iter | setup s | solve s "
        "| CasADi / this | callbacks | callback overhead | objective |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    names = {
        "casadi": "CasADi IPOPT",
        "ipopt": "rusttraj IPOPT",
        "sqp": "rusttraj SQP",
    }
    pct = lambda v: "" if v != v else f"{100 * v:.0f} %"  # noqa: E731 (NaN: not measured)
    for r in rows:
        for key in r["solvers"]:
            ratio = r["casadi_solve"] / r[f"{key}_solve"]
            lines.append(
                f"| {r['task']} | {r['scheme']} | {r['nodes']} | {r['init']} "
                f"| {names.get(key, 'rusttraj ' + key)} "
                f"| {r[f'{key}_status']} | {r[f'{key}_iterations']} | {r[f'{key}_setup']:.3f} "
                f"| {r[f'{key}_solve']:.3f} | {ratio:.2f} | {pct(r[f'{key}_callbacks'])} "
                f"| {pct(r[f'{key}_overhead'])} | {r[f'{key}_objective']:.10f} |"
            )
    verdicts = "; ".join(
        f"{r['task']} {r['scheme']}: "
        + ("same objective" if r["same_objective"] else "OBJECTIVES DIFFER")
        + f" ({r['objective_rel_diff']:.1e} rel.)"
        for r in rows
    )
    return (
        "CasADi's dynamics match rusttraj's to 1e-12 and its NLP rows match rusttraj's "
        "before timing.\n\n" + "\n".join(lines) + f"\n\n{verdicts}"
    )
