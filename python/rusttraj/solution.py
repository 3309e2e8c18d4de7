"""The result of a solve: trajectory, statistics, constraint report, interpolation."""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field
from os import PathLike
from typing import Any

import numpy as np

from ._validate import as_float_array
from .problem import Problem


@dataclass
class Solution:
    """A solved (or failed) transcription. `y` is the full decision vector
    `(x_0, u_0, ..., x_{N-1}, u_{N-1}, dT)`; everything else derives from it and the
    problem. Solver failures are Solutions with `success = False`, never exceptions.

    `multipliers` are the constraint multipliers and `bound_multipliers` the (lower, upper)
    variable-bound multipliers, in the solver's own sign convention. `warm_start` says how
    `init` was used: "primal_dual" (point and multipliers), "primal" (point only; then
    `warm_start_note` says why the multipliers were not used, or that the point was
    re-gridded) or "none" (a "zero" or "linear" guess). `working_set` is the SQP's final
    working set (constraint rows, variables: -1 at the lower bound, 1 at the upper bound or
    an equality, 0 neither), which a warm start from this solution begins with."""

    problem: Problem
    scheme: str
    nodes: int
    solver: str
    y: np.ndarray
    success: bool
    status: str
    iterations: int
    objective: float
    setup_time: float
    solve_time: float
    timings: dict[str, float] = field(default_factory=dict)
    multipliers: np.ndarray | None = None
    init: str = "linear"
    stats: dict[str, Any] = field(default_factory=dict)
    bound_multipliers: tuple[np.ndarray, np.ndarray] | None = None
    warm_start: str = "none"
    warm_start_note: str = ""
    working_set: tuple[np.ndarray, np.ndarray] | None = None
    tr: InitVar[Any] = None
    """The transcription solved, if at hand (else it is built from the problem)."""

    def __post_init__(self, tr: Any) -> None:
        self._tr = tr
        self.y = np.asarray(self.y, dtype=np.float64)
        tr = self.transcription
        if self.y.shape != (tr.n,):
            raise ValueError(f"y: expected shape ({tr.n},) for this NLP, got {self.y.shape}")
        # NaN propagates through every metric; a point with NaN or inf is not a solution.
        if not np.all(np.isfinite(self.y)):
            self.success = False
        self.max_defect = float(tr.max_defect(self.y))
        self.terminal_error = float(tr.terminal_error(self.y))
        # Constraint rows, then variable bounds (which hold x_init, a goal given as bounds,
        # the state and input bounds and the bounds on dT).
        self._violations = np.concatenate(
            [np.asarray(tr.row_violations(self.y)), np.asarray(tr.variable_violations(self.y))]
        )

    def __getstate__(self) -> dict[str, Any]:
        """Pickle and copy support: everything but the Rust NLP, which is rebuilt on use."""
        state = self.__dict__.copy()
        state.pop("_tr", None)
        return state

    @property
    def transcription(self) -> Any:
        """The Rust NLP this solution belongs to (built on first use)."""
        if getattr(self, "_tr", None) is None:
            self._tr = self.problem.transcribe(self.scheme, self.nodes)
        return self._tr

    @property
    def nx(self) -> int:
        return self.problem.model.nx

    @property
    def nu(self) -> int:
        return self.problem.model.nu

    @property
    def dt(self) -> float:
        """The time step `dT`."""
        return float(self.y[-1])

    @property
    def T(self) -> float:
        """The duration `(N - 1) dT`."""
        return (self.nodes - 1) * self.dt

    @property
    def t(self) -> np.ndarray:
        """Node times, `(N,)`."""
        return np.arange(self.nodes) * self.dt

    @property
    def x(self) -> np.ndarray:
        """States at the nodes, `(N, nx)`."""
        return self.y[:-1].reshape(self.nodes, self.nx + self.nu)[:, : self.nx]

    @property
    def u(self) -> np.ndarray:
        """Inputs at the nodes, `(N, nu)`."""
        return self.y[:-1].reshape(self.nodes, self.nx + self.nu)[:, self.nx :]

    @property
    def max_violation(self) -> float:
        """Largest violation of a constraint row or a variable bound (NaN if any is NaN)."""
        return float(self._violations.max()) if self._violations.size else 0.0

    def violations(self, top: int = 10) -> list[tuple[str, float]]:
        """The `top` largest violations of constraint rows (by row name) and variable bounds
        (`"bound, node k, name"`), largest first; NaN entries first of all."""
        v = self._violations
        order = np.argsort(-np.where(np.isnan(v), np.inf, v), kind="stable")[:top]
        tr = self.transcription
        names = tr.row_names() + [f"bound, {name}" for name in tr.variable_names()]
        return [(names[i], float(v[i])) for i in order if not v[i] <= 0]

    def interpolate(self, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """`x(t), u(t)` with the scheme's own interpolant: `(K, nx), (K, nu)` for times `t`
        (clipped to `[0, T]`).

        - hermite_simpson: cubic Hermite states with slopes `f(x_k, u_k)`; controls
          quadratic through `u_k`, `u_c = (u_k + u_{k+1})/2`, `u_{k+1}` (which is linear);
        - trapezoidal: quadratic states `x_k + f_k s + (f_{k+1} - f_k) s^2 / (2 dT)`,
          linear controls;
        - euler: linear states, piecewise-constant controls.
        """
        ts = np.atleast_1d(as_float_array(t, "t"))
        if ts.ndim != 1:
            raise ValueError(f"t: expected a time or a 1-D array of times, got shape {ts.shape}")
        if np.any(np.isnan(ts)):
            raise ValueError("t: times must not be NaN")
        h = self.dt
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"the solution's dT is {h}: no trajectory to interpolate")
        ts = np.clip(ts, 0.0, self.T)
        k = np.minimum((ts / h).astype(int), self.nodes - 2)
        s = ts - k * h
        x, u = self.x, self.u
        xa, xb, ua, ub = x[k], x[k + 1], u[k], u[k + 1]
        tau = (s / h)[:, None]
        if self.scheme == "euler":
            xs = xa + tau * (xb - xa)
            us = ua
        else:
            f = self.problem.model.f(x, u)
            fa, fb = f[k], f[k + 1]
            us = ua + tau * (ub - ua)
            if self.scheme == "trapezoidal":
                xs = xa + fa * s[:, None] + (fb - fa) * (s**2)[:, None] / (2 * h)
            else:
                h00 = 2 * tau**3 - 3 * tau**2 + 1
                h10 = tau**3 - 2 * tau**2 + tau
                h01 = -2 * tau**3 + 3 * tau**2
                h11 = tau**3 - tau**2
                xs = h00 * xa + h10 * h * fa + h01 * xb + h11 * h * fb
        return xs, us

    def regrid(self, nodes: int) -> np.ndarray:
        """This trajectory as a decision vector on `nodes` nodes (the layout is the same
        for every scheme): states and inputs from this solution's own interpolant
        (`interpolate`) at the new nodes over the same duration `T`, and
        `dT = T / (nodes - 1)`."""
        if isinstance(nodes, bool) or not isinstance(nodes, (int, np.integer)) or nodes < 2:
            raise ValueError(f"nodes: expected an integer >= 2, got {nodes!r}")
        xs, us = self.interpolate(np.linspace(0.0, self.T, int(nodes)))
        return np.concatenate([np.hstack([xs, us]).ravel(), [self.T / (int(nodes) - 1)]])

    def summary(self) -> str:
        """A one-screen summary."""
        lines = [
            f"{self.problem.name}: {self.scheme}, N = {self.nodes}, {self.solver}, init {self.init}"
            + (f" (warm start {self.warm_start})" if self.warm_start != "none" else ""),
            f"  status        {self.status} ({'solved' if self.success else 'NOT solved'})",
            f"  iterations    {self.iterations}",
            f"  objective     {self.objective:.10g}",
            f"  T             {self.T:.6f} s (dT = {self.dt:.6g} s)",
            f"  max defect    {self.max_defect:.3e}",
            f"  terminal err  {self.terminal_error:.3e}",
            f"  setup time    {1e3 * self.setup_time:.2f} ms",
            f"  solve time    {1e3 * self.solve_time:.2f} ms",
        ]
        if self.timings:
            parts = ", ".join(f"{k} {1e3 * v:.1f}" for k, v in self.timings.items())
            lines.append(f"  timings (ms)  {parts}")
        worst = self.violations(top=3)
        if worst:
            lines.append("  largest violations: " + "; ".join(f"{n}: {v:.2e}" for n, v in worst))
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """Lossless JSON-friendly form (floats round-trip exactly through JSON)."""
        return {
            "problem": self.problem.to_dict(),
            "scheme": self.scheme,
            "nodes": self.nodes,
            "solver": self.solver,
            "init": self.init,
            "y": self.y.tolist(),
            "success": self.success,
            "status": self.status,
            "iterations": self.iterations,
            "objective": self.objective,
            "setup_time": self.setup_time,
            "solve_time": self.solve_time,
            "timings": dict(self.timings),
            "multipliers": None if self.multipliers is None else self.multipliers.tolist(),
            "bound_multipliers": None
            if self.bound_multipliers is None
            else [z.tolist() for z in self.bound_multipliers],
            "warm_start": self.warm_start,
            "warm_start_note": self.warm_start_note,
            "working_set": None
            if self.working_set is None
            else [a.tolist() for a in self.working_set],
            "stats": dict(self.stats),
        }

    def columns(self) -> dict[str, np.ndarray]:
        """The node values by name: `t`, then every state and input (the model's names)."""
        names = ["t", *self.problem.model.state_names, *self.problem.model.input_names]
        if len(set(names)) != len(names):
            raise ValueError(f"columns: the model's state and input names repeat: {names}")
        values = np.column_stack([self.t, self.x, self.u])
        return {name: values[:, i] for i, name in enumerate(names)}

    def to_csv(self, path: str | PathLike[str]) -> None:
        """Writes the nodes as CSV: a header of column names (`columns()`), one row per
        node, floats with 17 significant digits (they read back exactly)."""
        cols = self.columns()
        np.savetxt(
            path,
            np.column_stack(list(cols.values())),
            fmt="%.17g",
            delimiter=",",
            header=",".join(cols),
            comments="",
        )

    def to_npz(self, path: str | PathLike[str]) -> None:
        """Writes the nodes as a NumPy `.npz` archive: one array per column name
        (`columns()`), plus `state_names`, `input_names`, `status` and `objective`."""
        cols = self.columns()
        extra = {
            "state_names": np.array(self.problem.model.state_names),
            "input_names": np.array(self.problem.model.input_names),
            "status": np.array(self.status),
            "objective": np.array(self.objective),
        }
        clash = sorted(set(cols) & set(extra))
        if clash:
            raise ValueError(f"to_npz: the model names a state or input {clash[0]!r}")
        np.savez(path, **cols, **extra)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Solution:
        """Inverse of `to_dict`."""
        mult = d.get("multipliers")
        zb = d.get("bound_multipliers")
        ws = d.get("working_set")
        return cls(
            problem=Problem.from_dict(d["problem"]),
            scheme=d["scheme"],
            nodes=int(d["nodes"]),
            solver=d["solver"],
            y=np.asarray(d["y"], dtype=np.float64),
            success=bool(d["success"]),
            status=d["status"],
            iterations=int(d["iterations"]),
            objective=float(d["objective"]),
            setup_time=float(d["setup_time"]),
            solve_time=float(d["solve_time"]),
            timings=dict(d.get("timings", {})),
            multipliers=None if mult is None else np.asarray(mult, dtype=np.float64),
            init=d.get("init", "linear"),
            stats=dict(d.get("stats", {})),
            bound_multipliers=None
            if zb is None
            else (np.asarray(zb[0], dtype=np.float64), np.asarray(zb[1], dtype=np.float64)),
            warm_start=d.get("warm_start", "none"),
            warm_start_note=d.get("warm_start_note", ""),
            working_set=None
            if ws is None
            else (np.asarray(ws[0], dtype=np.int8), np.asarray(ws[1], dtype=np.int8)),
        )

    def __repr__(self) -> str:
        return (
            f"Solution({self.problem.name}, {self.scheme}, N={self.nodes}, {self.solver}: "
            f"{self.status}, J={self.objective:.6g}, T={self.T:.4f})"
        )
