"""Figures of plans, controllers and simulations (matplotlib, headless).

Each function returns a `matplotlib.figure.Figure` built without pyplot (no GUI backend,
nothing left open) and, if `path` is given, saves it as PNG there.

    rt.plot.states(sol, "x.png"); rt.plot.gains(rt.tvlqr(sol), "K.png")
    rt.plot.path(sol, rt.simulate(sol, ctrl), "path.png")
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .models import Model

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _figure(**kwargs: Any) -> Figure:
    """A new headless figure. matplotlib is imported here, on first use, so that
    `import rusttraj` stays fast."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def state_unit(model: Model, name: str) -> str:
    """Unit of a state, by name, from the model's facts ("-" if unknown)."""
    names = model.state_names
    return model.facts.state_units[names.index(name)] if name in names else "-"


def input_unit(model: Model) -> str:
    """Unit of the inputs (their units joined by ", " if they differ)."""
    units = list(dict.fromkeys(model.facts.input_units))
    return ", ".join(units) if units else "-"


def _save(fig: Figure, path: str | Path | None) -> Figure:
    if path is not None:
        fig.savefig(str(path), format="png", dpi=110)
    return fig


def _title(sol: Any) -> str:
    """The plan's name, scheme, N and T; a plan whose solve failed is marked as such."""
    prob = sol.problem
    title = f"{getattr(prob, 'name', '')}: {sol.scheme}, N = {sol.nodes}, T = {sol.T:.3f} s"
    if not getattr(sol, "success", True):
        title += f" [NOT SOLVED: {sol.status}]"
    return title


def _fine(sol: Any, per_interval: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0.0, sol.T, per_interval * (sol.nodes - 1) + 1)
    x, u = sol.interpolate(t)
    return t, x, u


def states(sol: Any, path: str | Path | None = None) -> Figure:
    """The planned states over time (the scheme's interpolant; dots at the nodes), one panel
    per state."""
    model = sol.problem.model
    names = model.state_names
    t, x, _ = _fine(sol)
    ncols = 2 if len(names) <= 10 else 3
    nrows = math.ceil(len(names) / ncols)
    fig = _figure(figsize=(5.0 * ncols, 1.9 * nrows + 0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False).ravel()
    for i, name in enumerate(names):
        ax = axes[i]
        ax.plot(t, x[:, i], lw=1.4, label="interpolant")
        ax.plot(sol.t, sol.x[:, i], ".", ms=3, label="nodes")
        ax.set_ylabel(f"{name} [{state_unit(model, name)}]")
        ax.grid(alpha=0.3)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    for ax in axes[len(names) - ncols : len(names)]:
        ax.set_xlabel("t [s]")
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle("States — " + _title(sol))
    return _save(fig, path)


def _input_groups(model: Model) -> dict[str, list[int]]:
    """Input indices by unit, in order of first appearance."""
    groups: dict[str, list[int]] = {}
    for i, unit in enumerate(model.facts.input_units):
        groups.setdefault(unit, []).append(i)
    return groups


def controls(sol: Any, path: str | Path | None = None) -> Figure:
    """The planned inputs over time (interpolant; dots at the nodes): one panel per input
    unit, so that inputs of one kind share an axis and each axis has its unit."""
    model = sol.problem.model
    t, _, u = _fine(sol)
    groups = _input_groups(model)
    fig = _figure(figsize=(8.0, 2.6 * len(groups) + 1.4), layout="constrained")
    axes = fig.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (unit, indices) in zip(axes, groups.items(), strict=True):
        for i in indices:
            name = model.input_names[i]
            (line,) = ax.plot(t, u[:, i], lw=1.4, label=name)
            ax.plot(sol.t, sol.u[:, i], ".", ms=3, color=line.get_color())
        label = model.input_names[indices[0]] if len(indices) == 1 else "input"
        ax.set_ylabel(f"{label} [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Inputs — " + _title(sol))
    return _save(fig, path)


def gains(controller: Any, path: str | Path | None = None) -> Figure:
    """TVLQR gains `K(t)` grouped by control input (one panel per input, one line per state),
    as the paper's feedback-gain figure. A failed sweep's `failure_time` is marked."""
    model = controller.plan.model
    t, K = controller.t_grid, controller.K_grid
    nu = K.shape[1]
    fig = _figure(figsize=(9.0, 2.6 * nu + 0.6), layout="constrained")
    axes = fig.subplots(nu, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        for j, name in enumerate(model.state_names):
            ax.plot(t, K[:, i, j], lw=1.2, label=name)
        if controller.failure_time is not None:
            ax.axvline(controller.failure_time, color="k", ls="--", lw=1, label="sweep failed")
        unit = input_unit(model)
        ax.set_ylabel(f"K[{model.input_names[i]}, :]\n[{unit} per state unit]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle(f"TVLQR gains u = u* + K(t)(x* - x) ({controller.status})")
    return _save(fig, path)


def _sims(sim: Any) -> list[tuple[str, Any]]:
    if sim is None:
        return []
    if isinstance(sim, dict):
        return list(sim.items())
    if isinstance(sim, Iterable):
        return [(f"simulated {i + 1}", s) for i, s in enumerate(sim)]
    return [("simulated", sim)]


def path(sol: Any, sim: Any = None, path: str | Path | None = None) -> Figure:
    """Top view (x, y) of the planned path and simulated path(s) with the obstacles (filled
    circles of radius rho) and their clearance rings (rho + clearance, dashed); a 3D view
    with the obstacles as cylinders for a model whose facts give a height (the quadrotor).
    `sim` is a Simulation, a list of them or a dict {label: Simulation}. ValueError for a
    model without a planar position (`states` and `controls` draw every model)."""
    prob = sol.problem
    model = prob.model
    if not model.has_position:
        raise ValueError(
            f"sol: the model {model.name!r} has no planar position to draw a path of "
            "(give one with planar_position=...; plot.states and plot.controls draw any model)"
        )
    _, x, _ = _fine(sol)
    runs = _sims(sim)
    if model.facts.height is not None:
        return _save(_path3d(sol, x, runs), path)
    p = model.position(x)
    from matplotlib.patches import Circle

    fig = _figure(figsize=(6.5, 6.5), layout="constrained")
    ax = fig.subplots()
    for k, (cx, cy, rho) in enumerate(prob.obstacles):
        ax.add_patch(
            Circle((cx, cy), rho, color="0.6", alpha=0.6, label="obstacle" if k == 0 else None)
        )
        ax.add_patch(
            Circle(
                (cx, cy),
                rho + prob.clearance,
                fill=False,
                ls="--",
                color="0.3",
                label="clearance" if k == 0 else None,
            )
        )
    ax.plot(p[:, 0], p[:, 1], lw=2, label=f"plan ({sol.scheme}, N = {sol.nodes})")
    nodes = model.position(sol.x)
    ax.plot(nodes[:, 0], nodes[:, 1], ".", ms=3, color="C0")
    for label, s in runs:
        ok = np.all(np.isfinite(s.position), axis=1)
        ax.plot(s.position[ok, 0], s.position[ok, 1], lw=1.2, ls="-", label=f"{label} ({s.status})")
    start = model.position(prob.x_init)
    goal = model.position(prob.x_goal)
    ax.plot(*start, "go", label="start")
    ax.plot(*goal, "r*", ms=12, label="goal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Path (top view) — " + _title(sol), fontsize=10)
    return _save(fig, path)


def replans(sim: Any, path: str | Path | None = None) -> Figure:
    """Top view (x, y) of a simulation that replanned (`rt.simulate(..., replanner=...)`):
    each plan from the time it was made (coloured by that time), the executed path, the
    first plan's obstacles (dashed) and the last plan's (filled)."""
    if not sim.plans:
        raise ValueError("sim: expected a simulation with a replanner (it has no plans)")
    model = sim.plans[0][1].problem.model
    if not model.has_position:
        raise ValueError("sim: the model has no planar position to draw")
    from matplotlib import colormaps
    from matplotlib.patches import Circle

    fig = _figure(figsize=(6.5, 6.5), layout="constrained")
    ax = fig.subplots()
    first, last = sim.plans[0][1].problem, sim.plans[-1][1].problem
    for k, (cx, cy, rho) in enumerate(first.obstacles):
        label = "obstacle at the start" if k == 0 else None
        ax.add_patch(Circle((cx, cy), rho, fill=False, ls="--", color="0.5", label=label))
    for k, (cx, cy, rho) in enumerate(last.obstacles):
        label = "obstacle at the last replan" if k == 0 else None
        ax.add_patch(Circle((cx, cy), rho, color="0.6", alpha=0.6, label=label))
    cmap = colormaps["viridis"]
    t_last = max(sim.plans[-1][0], 1e-12)
    for k, (t0, plan) in enumerate(sim.plans):
        _, x, _ = _fine(plan)
        p = model.position(x)
        label = "plans (colour: time made)" if k == 0 else None
        ax.plot(p[:, 0], p[:, 1], lw=1, color=cmap(t0 / t_last), alpha=0.8, label=label)
    ok = np.all(np.isfinite(sim.position), axis=1)
    ax.plot(sim.position[ok, 0], sim.position[ok, 1], "k", lw=2, label=f"executed ({sim.status})")
    ax.plot(*model.position(first.x_goal), "r*", ms=12, label="goal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"Replanning: {len(sim.plans)} plans, {first.name}", fontsize=10)
    return _save(fig, path)


def _path3d(sol: Any, x: np.ndarray, runs: list[tuple[str, Any]]) -> Figure:
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)

    from .simulate import position

    prob = sol.problem
    model = prob.model
    p = position(model, x)
    start, goal = position(model, prob.x_init)[0], position(model, prob.x_goal)[0]
    fig = _figure(figsize=(7.5, 6.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    z_top = max(float(np.max(p[:, 2])), float(goal[2])) + 0.5
    z_bot = min(float(np.min(p[:, 2])), 0.0)
    th = np.linspace(0, 2 * np.pi, 60)
    zz = np.linspace(z_bot, z_top, 2)
    for k, (cx, cy, rho) in enumerate(prob.obstacles):
        tg, zg = np.meshgrid(th, zz)
        ax.plot_surface(cx + rho * np.cos(tg), cy + rho * np.sin(tg), zg, color="0.6", alpha=0.35)
        r2 = rho + prob.clearance
        for z in (z_bot, z_top):
            ax.plot(
                cx + r2 * np.cos(th),
                cy + r2 * np.sin(th),
                np.full_like(th, z),
                "--",
                color="0.3",
                lw=0.8,
                label="clearance" if (k == 0 and z == z_bot) else None,
            )
    ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=2, label=f"plan ({sol.scheme}, N = {sol.nodes})")
    for label, s in runs:
        ok = np.all(np.isfinite(s.position), axis=1)
        pos = s.position[ok]
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], lw=1.2, label=f"{label} ({s.status})")
    ax.scatter(*start, color="g", label="start")
    ax.scatter(*goal, color="r", marker="*", s=80, label="goal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Path — " + _title(sol))
    return fig


__all__ = ["controls", "gains", "input_unit", "path", "state_unit", "states"]
