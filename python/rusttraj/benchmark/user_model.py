"""The ballbot through the user-model path (CasADi expressions evaluated in Rust) against
the native num-dual model: graph transfer time, per-point derivative cost and the
one_obstacle solve (`rusttraj bench user-model`, needs `rusttraj[casadi]`)."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from ..casadi_model import UserModel, from_casadi
from ..models import Ballbot
from ..solve import solve
from ..tasks import ballbot as ballbot_task


def casadi_ballbot(params: dict[str, float] | None = None) -> UserModel:
    """The ballbot of the spec written as CasADi expressions (`casadi_nlp`), as a user
    model with the native model's names, planar position and facts."""
    from .casadi_nlp import ballbot_dynamics

    native = Ballbot(params=params)
    f = ballbot_dynamics(native.params)
    r_b = native.params["r_b"]
    facts = native.facts
    return from_casadi(
        lambda x, u: f(x, u),
        nx=native.nx,
        nu=native.nu,
        name="ballbot_casadi",
        state_names=native.state_names,
        input_names=native.input_names,
        planar_position=((6, r_b), (8, r_b)),
        state_units=facts.state_units,
        input_units=facts.input_units,
        lqr_weights=(facts.lqr_q, facts.lqr_r),
        rest_input=facts.rest_input,
        wrapped_states=facts.wrapped_states,
        tilt_states=facts.tilt_states,
        heading_state=facts.heading_state,
        clearance=facts.clearance,
    )


def _per_point(fn: Any, args: tuple[Any, ...], points: int, repeats: int) -> float:
    """Median seconds per point of a batched model call."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / points


def derivative_table(points: int = 2000, repeats: int = 7, seed: int = 0) -> list[dict[str, Any]]:
    """Per-point cost of `f`, `f` + Jacobian and the `lam . f` Hessian, native vs tape,
    as batched Rust calls over `points` random states (the same in both)."""
    native, user = Ballbot(), casadi_ballbot()
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (points, native.nx))
    u = rng.uniform(-1, 1, (points, native.nu))
    lam = rng.uniform(-1, 1, (points, native.nx))
    rows = []
    for what, call in (
        ("f", lambda m: (m._core.f, (x, u))),
        ("jacobian", lambda m: (m._core.jacobians, (x, u))),
        ("hessian", lambda m: (m._core.hessian, (x, u, lam))),
    ):
        t_native = _per_point(*call(native), points, repeats)
        t_user = _per_point(*call(user), points, repeats)
        rows.append(
            {
                "quantity": what,
                "native_us": 1e6 * t_native,
                "casadi_us": 1e6 * t_user,
                "ratio": t_user / t_native,
            }
        )
    return rows


def transfer_time(repeats: int = 5) -> float:
    """Median seconds from the CasADi ballbot expressions to a Rust model (tracing, the
    derivative graphs, serialisation and the Rust-side checks)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        casadi_ballbot()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def solve_table(
    task: str = "one_obstacle",
    scheme: str = "hermite_simpson",
    nodes: int = 100,
    init: str = "linear",
    solver: str = "ipopt",
    repeats: int = 3,
) -> list[dict[str, Any]]:
    """The task solved with the native and the CasADi ballbot, alternating, `repeats` times
    each: status, objective, iterations and the median solve time."""
    native = ballbot_task(task)
    problems = {
        "native": native,
        "casadi": native.replace(model=casadi_ballbot(), name=native.name + "/casadi"),
    }
    runs: dict[str, list[Any]] = {k: [] for k in problems}
    for _ in range(repeats):
        for key, prob in problems.items():
            runs[key].append(solve(prob, scheme=scheme, nodes=nodes, init=init, solver=solver))
    rows = []
    for key, sols in runs.items():
        first = sols[0]
        rows.append(
            {
                "model": key,
                "status": first.status,
                "objective": first.objective,
                "iterations": first.iterations,
                "solve_time": statistics.median(s.solve_time for s in sols),
            }
        )
    return rows


def report(repeats: int = 3) -> str:
    """The three measurements as Markdown tables."""
    lines = [
        f"graph transfer (ballbot, median of 5): {transfer_time():.3f} s",
        "",
        "| per point | native [us] | CasADi tape [us] | ratio |",
        "|---|---|---|---|",
    ]
    for r in derivative_table():
        lines.append(
            f"| {r['quantity']} | {r['native_us']:.2f} | {r['casadi_us']:.2f} | {r['ratio']:.2f} |"
        )
    lines += [
        "",
        "| one_obstacle HS N=100 linear | status | objective | iterations | "
        f"median solve time of {repeats} [s] |",
        "|---|---|---|---|---|",
    ]
    rows = solve_table(repeats=repeats)
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['status']} | {r['objective']:.12g} | "
            f"{r['iterations']} | {r['solve_time']:.3f} |"
        )
    lines.append(
        f"\ntime ratio casadi/native: {rows[1]['solve_time'] / rows[0]['solve_time']:.2f}, "
        f"objective difference: {abs(rows[1]['objective'] - rows[0]['objective']):.1e}"
    )
    return "\n".join(lines)
