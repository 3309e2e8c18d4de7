"""The report's figures, rebuilt from the store (no NLP is solved; TVLQR gains and
simulations of stored plans are recomputed). Each builder saves PNGs into the study
directory and returns `(file name, caption)` pairs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .. import plot
from ..simulate import accuracy, simulate
from ..solution import Solution
from ..tvlqr import tvlqr
from .store import Store

SOLVER_NAMES = {"ipopt": "IPOPT", "sqp": "SQP"}
SCHEME_NAMES = {
    "euler": "Euler",
    "trapezoidal": "trapezoidal",
    "hermite_simpson": "Hermite-Simpson",
}
SCHEME_COLORS = {"trapezoidal": "C0", "hermite_simpson": "C3", "euler": "C2"}
SOLVER_STYLES = {"ipopt": ("-", "o"), "sqp": ("--", "s")}
DPI = 110

Built = list[tuple[str, str]]


def _save(fig: Figure, directory: Path, name: str) -> str:
    fig.savefig(directory / name, format="png", dpi=DPI)
    return name


def _short(task: str) -> str:
    """A problem's name without its robot ("one_obstacle" of "ballbot/one_obstacle")."""
    return task.split("/", 1)[-1]


def _pick(runs: list[dict[str, Any]], order: tuple[str, ...]) -> dict[str, Any] | None:
    """The first converged run by solver preference."""
    for solver in order:
        for r in runs:
            if r["solver"] == solver and r["success"]:
                return r
    return None


def _solver_note(runs: list[dict[str, Any]], chosen: dict[str, Any], wanted: str) -> str:
    if chosen["solver"] == wanted:
        return f"solved with {SOLVER_NAMES[wanted]}"
    failed = [r for r in runs if r["solver"] == wanted]
    why = f" ({failed[0]['status']})" if failed else " (not run)"
    return f"solved with {SOLVER_NAMES[chosen['solver']]}: {SOLVER_NAMES[wanted]} failed{why}"


def trajectories(store: Store, exp: dict[str, Any], directory: Path) -> Built:
    """States, inputs and TVLQR gains of the preferred solver's plan (the first solver of
    the experiment, else whichever converged)."""
    runs = store.runs(exp["name"])
    order = tuple(exp["spec"]["solvers"]) + tuple(SOLVER_NAMES)
    chosen = _pick(runs, order)
    if chosen is None:
        return []
    sol = Solution.from_dict(store.solution(chosen["key"]))
    note = _solver_note(runs, chosen, order[0])
    where = (
        f"{_short(sol.problem.name)}, N = {sol.nodes}, {SCHEME_NAMES[sol.scheme]}, {sol.init} init"
    )
    name = exp["name"]
    out = [
        (
            _save(plot.states(sol), directory, f"{name}_x_solution.png"),
            f"State trajectories ({where}; {note}); T = {sol.T:.3f} s, dT = {sol.dt:.5f} s.",
        ),
        (
            _save(plot.controls(sol), directory, f"{name}_u_solution.png"),
            f"Control trajectories ({where}; {note}).",
        ),
    ]
    ctrl = tvlqr(sol)
    out.append(
        (
            _save(plot.gains(ctrl), directory, f"{name}_K_solution.png"),
            f"TVLQR feedback gains grouped by control input ({where}; {note}); "
            f"Riccati sweep: {ctrl.status}.",
        )
    )
    return out


def time_bars(store: Store, exp: dict[str, Any], directory: Path) -> Built:
    """Grouped bars: median solve time per task (groups) and solver (bars); failures are
    marked with their status instead of a bar."""
    runs = store.runs(exp["name"])
    if not runs:
        return []
    tasks = [t for t in exp["spec"]["tasks"] if any(r["task"] == t for r in runs)]
    solvers = [s for s in exp["spec"]["solvers"] if any(r["solver"] == s for r in runs)]
    fig = Figure(figsize=(8.0, 4.6), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / len(solvers)
    ok_times = [r["solve_time"] for r in runs if r["success"]]
    floor = min(ok_times) / 3 if ok_times else 1e-2
    for j, solver in enumerate(solvers):
        xs, hs = [], []
        for i, task in enumerate(tasks):
            r = next((r for r in runs if r["task"] == task and r["solver"] == solver), None)
            x = i + (j - (len(solvers) - 1) / 2) * width
            if r is not None and r["success"]:
                xs.append(x)
                hs.append(r["solve_time"])
                ax.text(
                    x,
                    r["solve_time"],
                    f"{r['solve_time']:.2g}",
                    ha="center",
                    va="bottom",
                    fontsize=8,
                )
            elif r is not None:
                ax.text(
                    x,
                    floor * 1.15,
                    f"failed: {r['status']}",
                    ha="center",
                    va="bottom",
                    fontsize=7,
                    rotation=90,
                )
        ax.bar(xs, hs, width * 0.95, label=SOLVER_NAMES[solver], color=f"C{j}")
    ax.set_yscale("log")
    top = max(ok_times, default=1.0) * 2.0
    ax.set_ylim(floor, max(top, floor * 30))
    ax.set_xticks(range(len(tasks)), [_short(t) for t in tasks])
    ax.set_ylabel("solve time [s] (median, log scale)")
    ax.grid(axis="y", alpha=0.3, which="both")
    ax.legend(loc="upper left")
    first = runs[0]
    inits = sorted({r["init"] for r in runs})
    ax.set_title(
        f"Solve time by task: N = {first['nodes']}, {SCHEME_NAMES[first['scheme']]}, "
        f"{'/'.join(inits)} init"
    )
    caption = (
        f"Median solve time per task and solver ({', '.join(inits)} initialisation, "
        f"N = {first['nodes']}, {SCHEME_NAMES[first['scheme']]}); failed runs carry their status."
    )
    return [(_save(fig, directory, f"{exp['name']}.png"), caption)]


def _vs_nodes_figure(
    runs: list[dict[str, Any]],
    value: Callable[[dict], float | None],
    ylabel: str,
    log: bool,
    title: str,
) -> Figure:
    """Data on top; below, a strip with one row per series marking the N without data."""
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax, strip = fig.subplots(2, 1, sharex=True, height_ratios=[4, 1])
    series = sorted({(r["scheme"], r["solver"]) for r in runs})
    for i, (scheme, solver) in enumerate(series):
        rs = sorted(
            (r for r in runs if (r["scheme"], r["solver"]) == (scheme, solver)),
            key=lambda r: r["nodes"],
        )
        pts = [(r["nodes"], value(r)) for r in rs]
        good = [(n, v) for n, v in pts if v is not None and np.isfinite(v) and (v > 0 or not log)]
        bad = [n for n, v in pts if (n, v) not in good]
        ls, marker = SOLVER_STYLES[solver]
        color = SCHEME_COLORS[scheme]
        if good:
            n, v = zip(*good, strict=True)
            label = f"{SCHEME_NAMES[scheme]}, {SOLVER_NAMES[solver]}"
            ax.plot(n, v, ls=ls, marker=marker, ms=3.5, color=color, label=label)
        strip.plot(bad, [i] * len(bad), marker="x", ls="none", color=color)
    if log:
        ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    strip.set_yticks(
        range(len(series)), [f"{SCHEME_NAMES[s]}, {SOLVER_NAMES[v]}" for s, v in series], fontsize=7
    )
    strip.set_ylim(-0.6, len(series) - 0.4)
    strip.set_ylabel("no data", fontsize=8)
    strip.grid(alpha=0.3, axis="x")
    strip.set_xlabel("number of nodes N")
    return fig


def vs_nodes(store: Store, exp: dict[str, Any], directory: Path) -> Built:
    """Runtime, accuracy MSE and objective against N, one line per scheme and solver;
    missing points (failed solves or stabilisations) as crosses in a strip below."""
    runs = store.runs(exp["name"])
    if not runs:
        return []
    task = _short(runs[0]["task"])
    name = exp["name"]

    def ok(key: str) -> Callable[[dict], float | None]:
        return lambda r: r[key] if r["success"] else None

    figs = [
        ("cpu_time", ok("solve_time"), "solve time [s] (log scale)", True, "Runtime"),
        (
            "integration_accuracy",
            ok("mse"),
            "MSE of u - u* under TVLQR [N² m²] (log scale)",
            True,
            "Accuracy",
        ),
        ("objective_function", ok("objective"), "objective J(y*)", False, "Objective function"),
    ]
    captions = {
        "cpu_time": "Solve time against N per scheme and solver",
        "integration_accuracy": "Accuracy: mean squared difference between the planned and the "
        "applied (TVLQR closed-loop) input against N",
        "objective_function": "Objective value after optimisation against N",
    }
    out = []
    for suffix, fn, ylabel, log, title in figs:
        fig = _vs_nodes_figure(runs, fn, ylabel, log, f"{title}: {task}, {runs[0]['init']} init")
        out.append(
            (
                _save(fig, directory, f"{name}_{suffix}.png"),
                f"{captions[suffix]} ({task}, {runs[0]['init']} init); crosses below: no data (failed).",
            )
        )
    return out


def path(store: Store, exp: dict[str, Any], directory: Path) -> Built:
    """Planned path and its TVLQR closed-loop simulation (top view, or 3D)."""
    runs = store.runs(exp["name"])
    chosen = _pick(runs, tuple(exp["spec"]["solvers"]))
    if chosen is None:
        return []
    sol = Solution.from_dict(store.solution(chosen["key"]))
    if not sol.problem.model.has_position:
        return []  # nothing to draw a path of; the trajectories figures show every model
    acc = accuracy(sol)
    sims = {"closed loop (TVLQR)": acc.simulation} if acc.simulation is not None else {}
    fig = plot.path(sol, sim=sims)
    caption = (
        f"{_short(sol.problem.name)}: planned path ({SCHEME_NAMES[sol.scheme]}, N = {sol.nodes}, "
        f"{SOLVER_NAMES[sol.solver]}, solve time {chosen['solve_time']:.3g} s, passes "
        f"{chosen['passes']}) and the simulated closed loop (status {acc.status}, largest "
        f"deviation {acc.max_position_deviation or float('nan'):.2g} m)."
    )
    return [(_save(fig, directory, f"{exp['name']}.png"), caption)]


def verification(store: Store, exp: dict[str, Any], directory: Path) -> Built:
    """The 3D path of the best converged run (IPOPT, Hermite-Simpson, largest N first)
    with its closed-loop and open-loop simulations."""
    runs = [r for r in store.runs(exp["name"]) if r["success"]]
    if not runs:
        return []
    chosen = min(
        runs, key=lambda r: (r["solver"] != "ipopt", r["scheme"] != "hermite_simpson", -r["nodes"])
    )
    sol = Solution.from_dict(store.solution(chosen["key"]))
    ctrl = tvlqr(sol)
    sims = {"closed loop (TVLQR)": simulate(sol, ctrl), "open loop": simulate(sol)}
    fig = plot.path(sol, sim=sims)
    caption = (
        f"{_short(sol.problem.name)}: planned path ({SCHEME_NAMES[sol.scheme]}, N = {sol.nodes}, "
        f"{SOLVER_NAMES[sol.solver]}, J = {sol.objective:.4f}) with closed- and open-loop simulations."
    )
    return [(_save(fig, directory, f"{exp['name']}_path.png"), caption)]


BUILDERS: dict[str, Callable[[Store, dict[str, Any], Path], Built]] = {
    "trajectories": trajectories,
    "time_bars": time_bars,
    "vs_nodes": vs_nodes,
    "path": path,
    "verification": verification,
}
