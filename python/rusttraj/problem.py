"""Motion problems: the continuous task that a transcription discretises."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import _core
from ._validate import as_float_array, choice, finite, vector
from .models import Ballbot, Model, Quadrotor, from_record, is_built_in
from .problem_terms import TERMS, TracedTerm, traced

Bounds = tuple[np.ndarray, np.ndarray]


def _diag(value: Any, name: str, n: int) -> np.ndarray:
    arr = finite(as_float_array(value, name), name)
    if arr.shape == (n, n):
        if np.any(arr != np.diag(np.diag(arr))):
            raise ValueError(f"{name}: only diagonal weights are supported")
        arr = np.diag(arr).copy()
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},) or ({n}, {n}), got {arr.shape}")
    if np.any(arr < 0):
        raise ValueError(f"{name}: weights must be >= 0")
    return arr


def _bounds(value: Any, name: str, n: int) -> Bounds | None:
    if value is None:
        return None
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a pair (lower, upper) of shape ({n},) each") from None
    lo = as_float_array(lo, f"{name} (lower)")
    hi = as_float_array(hi, f"{name} (upper)")
    for part, arr in (("lower", lo), ("upper", hi)):
        if arr.shape != (n,):
            raise ValueError(f"{name} ({part}): expected shape ({n},), got {arr.shape}")
        if np.any(np.isnan(arr)):
            raise ValueError(f"{name} ({part}): NaN is not allowed (use +-inf for no bound)")
    if np.any(lo > hi):
        i = int(np.argmax(lo > hi))
        raise ValueError(f"{name}: lower bound {lo[i]} exceeds upper bound {hi[i]} at index {i}")
    return lo, hi


def _goal(value: Any, n: int) -> np.ndarray:
    """The goal state: finite entries, or NaN for a free final state component."""
    arr = as_float_array(value, "x_goal")
    if arr.shape != (n,):
        raise ValueError(f"x_goal: expected shape ({n},), got {arr.shape}")
    if np.any(np.isinf(arr)):
        raise ValueError("x_goal: values must be finite, or NaN for a free final state")
    return arr


def _check_within(name: str, x: np.ndarray, bounds: Bounds | None, names: list[str]) -> None:
    """The fixed boundary state `x` must satisfy the state bounds, which also hold at the
    node where the NLP pins it (NaN, free, goal components are not pinned)."""
    if bounds is None:
        return
    lo, hi = bounds
    outside = (lo > x) | (x > hi)
    if np.any(outside):
        i = int(np.argmax(outside))
        raise ValueError(
            f"{name}: component {i} ({names[i]}) = {x[i]:g} lies outside state_bounds "
            f"[{lo[i]:g}, {hi[i]:g}]; widen state_bounds or move {name}"
        )


class Problem:
    """A motion task: minimise the integral of `x'Qx + u'Ru` (plus `running_cost`) plus
    `terminal_cost` from `x_init` to the hard goal `x_goal` with duration `T` in `t_bounds`,
    outside circular obstacles `(cx, cy, rho)` on the model's planar position (kept out to
    `rho + clearance`), within optional bounds and `path_constraints`.

    `Q` and `R` are diagonal weights (default zero). The general terms are Python callables
    on CasADi SX symbols, traced once and evaluated in Rust with exact derivatives:
    `running_cost=lambda x, u: ...` (a scalar, quadratured by each scheme like `x'Qx +
    u'Ru`), `terminal_cost=lambda x, T: ...` (a scalar; `lambda x, T: T` is minimum time),
    `path_constraints=[(lambda x, u: h, lo, hi), ...]` (`lo <= h <= hi` at every node, `h`
    a scalar or vector, the bounds scalars or vectors, +-inf for none). NaN entries of
    `x_goal` are free final states.

    `clearance` defaults to the model's (`model.facts.clearance`: the ballbot's ball radius,
    the quadrotor's 0.25 m safety margin, 0 for a user model). `terminal` is "constraint" (goal as constraint rows)
    or "bounds" (goal as fixed variable bounds). `t_init` is the duration of the zero and
    linear initial guesses (default: the middle of `t_bounds`).
    """

    def __init__(
        self,
        model: Model,
        x_init: Any,
        x_goal: Any,
        Q: Any = None,
        R: Any = None,
        t_bounds: Sequence[float] = (1.0, 3.5),
        obstacles: Sequence[Sequence[float]] = (),
        state_bounds: Any = None,
        input_bounds: Any = None,
        clearance: float | None = None,
        terminal: str = "constraint",
        t_init: float | None = None,
        name: str = "custom",
        running_cost: Callable[[Any, Any], Any] | TracedTerm | None = None,
        terminal_cost: Callable[[Any, Any], Any] | TracedTerm | None = None,
        path_constraints: Sequence[tuple[Any, Any, Any]] | TracedTerm | None = None,
    ) -> None:
        if not isinstance(model, Model):
            raise TypeError(
                "model: expected a rusttraj model (rt.Ballbot(), rt.Quadrotor() or "
                "rt.Model.from_casadi(...))"
            )
        nx, nu = model.nx, model.nu
        self.model = model
        self.name = name
        self.x_init = vector(x_init, "x_init", nx)
        self.x_goal = _goal(x_goal, nx)
        self.Q = _diag(np.zeros(nx) if Q is None else Q, "Q", nx)
        self.R = _diag(np.zeros(nu) if R is None else R, "R", nu)
        tb = finite(as_float_array(t_bounds, "t_bounds"), "t_bounds")
        if tb.shape != (2,) or not 0 < tb[0] <= tb[1]:
            raise ValueError(f"t_bounds: expected (min, max) with 0 < min <= max, got {t_bounds}")
        self.t_bounds = (float(tb[0]), float(tb[1]))
        obs = finite(as_float_array(list(obstacles), "obstacles"), "obstacles")
        if obs.size and (obs.ndim != 2 or obs.shape[1] != 3 or np.any(obs[:, 2] < 0)):
            raise ValueError("obstacles: expected a list of (cx, cy, rho) with rho >= 0")
        self.obstacles = [tuple(map(float, o)) for o in obs.reshape(-1, 3)]
        self.state_bounds = _bounds(state_bounds, "state_bounds", nx)
        self.input_bounds = _bounds(input_bounds, "input_bounds", nu)
        for label, x in (("x_init", self.x_init), ("x_goal", self.x_goal)):
            _check_within(label, x, self.state_bounds, model.state_names)
        if clearance is None:
            clearance = model.facts.clearance
        if not np.isfinite(clearance) or clearance < 0:
            raise ValueError(f"clearance: expected a finite value >= 0, got {clearance}")
        self.clearance = float(clearance)
        self.terminal = choice(terminal, "terminal", ("constraint", "bounds"))
        if t_init is None:
            t_init = 0.5 * (self.t_bounds[0] + self.t_bounds[1])
        if not np.isfinite(t_init) or t_init <= 0:
            raise ValueError(f"t_init: expected a finite positive duration, got {t_init}")
        self.t_init = float(t_init)
        self.running_cost = traced(running_cost, "running_cost", nx, nu)
        self.terminal_cost = traced(terminal_cost, "terminal_cost", nx, nu)
        self.path_constraints = traced(path_constraints, "path_constraints", nx, nu)
        self._core = self._rust_problem()

    def _rust_problem(self) -> _core.Problem:
        """The problem built and validated once in Rust; every transcription starts from it."""
        bounds = [
            None if b is None else (b[0].tolist(), b[1].tolist())
            for b in (self.state_bounds, self.input_bounds)
        ]
        return _core.Problem(
            self.model._core,
            self.x_init.tolist(),
            self.x_goal.tolist(),
            self.Q.tolist(),
            self.R.tolist(),
            self.t_bounds,
            self.obstacles,
            self.clearance,
            bounds[0],
            bounds[1],
            self.terminal,
            self.t_init,
            running_cost=None if self.running_cost is None else self.running_cost.build(),
            terminal_cost=None if self.terminal_cost is None else self.terminal_cost.build(),
            path_constraints=None
            if self.path_constraints is None
            else (
                self.path_constraints.build(),
                list(self.path_constraints.lo),
                list(self.path_constraints.hi),
            ),
        )

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_core"]  # rebuilt from the fields on unpickling
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        for term in TERMS:
            state.setdefault(term, None)  # pickled before problems had general terms
        self.__dict__.update(state)
        self._core = self._rust_problem()

    def transcribe(self, scheme: str, nodes: int) -> _core.Transcription:
        """The NLP of this problem under `scheme` on `nodes` nodes (built in Rust)."""
        choice(scheme, "scheme", _core.SCHEME_NAMES)
        if isinstance(nodes, bool) or not isinstance(nodes, (int, np.integer)) or nodes < 2:
            raise ValueError(f"nodes: expected an integer >= 2, got {nodes!r}")
        if nodes >= 2**64:
            raise ValueError(f"nodes: {nodes} nodes exceed any addressable size; use fewer nodes")
        return self._core.transcribe(scheme, int(nodes))

    @property
    def terms(self) -> list[str]:
        """The names of the general terms this problem has (running_cost, ...)."""
        return [k for k in TERMS if getattr(self, k) is not None]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly description that `Problem.from_dict` rebuilds exactly. The
        general terms are written as their traced tapes (not the callables), and so is a
        user model (`user_model`: its tapes, names and facts), so the copy evaluates bit
        for bit like the original; a built-in model is written by name and parameters."""

        def b(v: Bounds | None) -> Any:
            return None if v is None else [v[0].tolist(), v[1].tolist()]

        return {
            "name": self.name,
            "model": self.model.name,
            "params": self.model.params,
            "x_init": self.x_init.tolist(),
            "x_goal": self.x_goal.tolist(),
            "Q": self.Q.tolist(),
            "R": self.R.tolist(),
            "t_bounds": list(self.t_bounds),
            "obstacles": [list(o) for o in self.obstacles],
            "clearance": self.clearance,
            "state_bounds": b(self.state_bounds),
            "input_bounds": b(self.input_bounds),
            "terminal": self.terminal,
            "t_init": self.t_init,
            **{k: getattr(self, k).to_dict() for k in self.terms},
            **({} if is_built_in(self.model) else {"user_model": self.model.to_dict()}),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Problem:
        """Inverse of `to_dict`."""
        fields = {k: v for k, v in d.items() if k not in ("model", "params", "user_model")}
        for k in TERMS:
            if fields.get(k) is not None:
                fields[k] = TracedTerm.from_dict(fields[k])
        return cls(from_record(d["model"], d["params"], d.get("user_model")), **fields)

    def replace(self, **changes: Any) -> Problem:
        """A copy with the named constructor arguments changed (e.g. `x_init=`,
        `obstacles=`, `model=`), built and checked as a new Problem."""
        fields = {
            "model": self.model,
            "x_init": self.x_init,
            "x_goal": self.x_goal,
            "Q": self.Q,
            "R": self.R,
            "t_bounds": self.t_bounds,
            "obstacles": self.obstacles,
            "state_bounds": self.state_bounds,
            "input_bounds": self.input_bounds,
            "clearance": self.clearance,
            "terminal": self.terminal,
            "t_init": self.t_init,
            "name": self.name,
            "running_cost": self.running_cost,
            "terminal_cost": self.terminal_cost,
            "path_constraints": self.path_constraints,
        }
        unknown = sorted(set(changes) - set(fields))
        if unknown:
            raise TypeError(f"replace: unknown field(s) {unknown}; allowed: {sorted(fields)}")
        return Problem(**{**fields, **changes})

    def __repr__(self) -> str:
        return f"Problem({self.name!r}, model={self.model.name}, obstacles={len(self.obstacles)})"


def preset(model: Model, name: str) -> Problem:
    """The preset task `name` of a built-in model (its `task_names`), labelled
    "<model>/<task>"."""
    choice(name, "task", model.task_names or ["(none: user models have no presets)"])
    core = _core.Problem.task(model._core, name)
    return Problem(
        model,
        core.x_init,
        core.x_goal,
        core.q,
        core.r,
        t_bounds=core.t_bounds,
        obstacles=core.obstacles,
        state_bounds=core.state_bounds,
        input_bounds=core.input_bounds,
        clearance=core.clearance,
        terminal=core.terminal,
        t_init=core.t_init,
        name=f"{model.name}/{name}",
    )


def ballbot_task(name: str, model: Ballbot | None = None) -> Problem:
    """A ballbot task of the paper: goto, one_obstacle, two_obstacles, two_obstacles_bounds."""
    return preset(model or Ballbot(), name)


def quadrotor_task(name: str = "cylinder", model: Quadrotor | None = None) -> Problem:
    """The quadrotor task of the paper: cylinder."""
    return preset(model or Quadrotor(), name)
