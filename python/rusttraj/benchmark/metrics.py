"""Per-run quantities that identify a local minimum (docs/ballbot.md 6.8): which side each
obstacle was passed on, max |yaw|, and the number of active bounds."""

from __future__ import annotations

import numpy as np

from ..solution import Solution


def passes(sol: Solution) -> str | None:
    """One letter per obstacle: "R" if the robot passes on the obstacle's right (obstacle
    on its left), "L" otherwise; None without obstacles. The slalom of two_obstacles is "RL"."""
    obstacles = sol.problem.obstacles
    if not obstacles:
        return None
    p = sol.problem.model.position(sol.x)
    n = len(p)
    letters = []
    for cx, cy, _ in obstacles:
        k = int(np.argmin(np.hypot(p[:, 0] - cx, p[:, 1] - cy)))
        d = p[min(k + 1, n - 1)] - p[max(k - 1, 0)]
        cross = d[0] * (cy - p[k, 1]) - d[1] * (cx - p[k, 0])
        letters.append("R" if cross > 0 else "L")
    return "".join(letters)


def max_yaw(sol: Solution) -> float | None:
    """Largest |yaw| over the nodes [rad]."""
    heading = sol.problem.model.facts.heading_state
    if heading is None:
        return None
    return float(np.max(np.abs(sol.x[:, heading])))


def active_bounds(sol: Solution, tol: float = 1e-4) -> int:
    """Number of state and input bounds within `tol` of the solution (fixed variables, such
    as the initial state, and the time step excluded)."""
    lo, hi = (np.asarray(b)[:-1] for b in sol.transcription.variable_bounds())
    y = sol.y[:-1]
    free = lo < hi
    at_lo = np.isfinite(lo) & (y - lo <= tol)
    at_hi = np.isfinite(hi) & (hi - y <= tol)
    return int(np.sum(free & (at_lo | at_hi)))
