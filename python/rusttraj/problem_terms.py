"""General problem terms from CasADi expressions: a running cost `L(x, u)`, a terminal cost
`phi(x, T)` and path constraints `lo <= h(x, u) <= hi`.

Each callable is called once on CasADi SX symbols. CasADi gives the exact sparse Jacobian
and the Hessian of `lam . r` of the result `r`, and the three graphs cross to Rust as
tapes, as for a user model (see `casadi_model`). The transcription evaluates them in Rust
at every node (and Hermite-Simpson midpoint) with no Python in the solve loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import _core
from .casadi_model import RawTape, _casadi, _check_free, _function, _serialise

# The general terms, by their argument names on `rt.Problem`.
TERMS = ("running_cost", "terminal_cost", "path_constraints")

# What each term is a function of, as the error messages name it.
SIGNATURES = {
    "running_cost": "(x, u)",
    "terminal_cost": "(x, T)",
    "path_constraints": "(x, u)",
}


@dataclasses.dataclass(frozen=True)
class TracedTerm:
    """A term traced once: its tapes (it pickles without CasADi) and, for path
    constraints, the bounds of every row. `kind` is "running_cost", "terminal_cost" or
    "path_constraints"; `n_in` is the length of its argument (`nx + nu` or `nx + 1`) and
    `n_out` of its value (1 for a cost)."""

    kind: str
    n_in: int
    n_out: int
    value: RawTape
    jacobian: RawTape
    hessian: RawTape
    lo: tuple[float, ...] = ()
    hi: tuple[float, ...] = ()

    def build(self) -> _core.TermFunction:
        """The checked Rust term."""
        return _core.TermFunction(
            self.kind, self.value.build(), self.jacobian.build(), self.hessian.build()
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly form (the tapes as lists) that `TracedTerm.from_dict` rebuilds
        exactly."""
        return {
            "kind": self.kind,
            "n_in": self.n_in,
            "n_out": self.n_out,
            "value": self.value.to_dict(),
            "jacobian": self.jacobian.to_dict(),
            "hessian": self.hessian.to_dict(),
            "lo": list(self.lo),
            "hi": list(self.hi),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TracedTerm:
        """Inverse of `to_dict`."""
        return cls(
            str(d["kind"]),
            int(d["n_in"]),
            int(d["n_out"]),
            RawTape.from_dict(d["value"]),
            RawTape.from_dict(d["jacobian"]),
            RawTape.from_dict(d["hessian"]),
            tuple(float(v) for v in d["lo"]),
            tuple(float(v) for v in d["hi"]),
        )


def _expression(ca: Any, value: Any, what: str) -> Any:
    """`value` (SX, number, list of SX or numbers, numpy array) as a dense SX matrix."""
    try:
        if isinstance(value, (list, tuple)):
            expr = ca.vertcat(*[v if isinstance(v, ca.SX) else ca.SX(v) for v in value])
        else:
            expr = value if isinstance(value, ca.SX) else ca.SX(value)
    except (TypeError, NotImplementedError, RuntimeError) as exc:
        raise TypeError(
            f"{what}: expected CasADi SX expressions, got {type(value).__name__} ({exc})"
        ) from None
    return ca.densify(expr)


def _call(fn: Any, what: str, syms: Sequence[Any]) -> Any:
    """`fn(*syms)`; errors name `what`."""
    signature = SIGNATURES[what.split("[")[0]]
    if not callable(fn):
        raise TypeError(
            f"{what}: expected a callable {signature} returning a CasADi expression, "
            f"got {type(fn).__name__}"
        )
    try:
        return fn(*syms)
    except Exception as exc:
        raise ValueError(
            f"{what}: calling it on CasADi symbols {signature} failed: {type(exc).__name__}: {exc}"
        ) from exc


def _trace(
    ca: Any, what: str, kind: str, syms: Sequence[Any], given: str, r: Any
) -> tuple[RawTape, RawTape, RawTape]:
    """The value, Jacobian and Lagrangian-Hessian tapes of `r` in `v = vertcat(syms)`."""
    v = ca.vertcat(*syms)
    lam = ca.SX.sym("lam", r.shape[0])
    jac = ca.jacobian(r, v)
    hess = ca.tril(ca.hessian(ca.dot(lam, r), v)[0])
    value_fun = _function(ca, kind, what, [v], [r])
    _check_free(value_fun, what, given)
    jac_fun = _function(ca, kind + "_jac", what, [v], [r, jac])
    hess_fun = _function(ca, kind + "_hess", what, [v, lam], [hess])
    return (
        _serialise(ca, value_fun, what),
        _serialise(ca, jac_fun, what),
        _serialise(ca, hess_fun, what, mirror=True),
    )


def _scalar_cost(ca: Any, what: str, out: Any) -> Any:
    r = _expression(ca, out, what)
    if r.shape != (1, 1):
        raise ValueError(f"{what}: expected a scalar expression, got shape {r.shape}")
    return r


def running_cost(fn: Callable[..., Any], nx: int, nu: int) -> TracedTerm:
    """`fn(x, u)`, a scalar: traced as a running cost of `z = (x, u)`."""
    ca = _casadi()
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    r = _scalar_cost(ca, "running_cost", _call(fn, "running_cost", [x, u]))
    tapes = _trace(ca, "running_cost", "running_cost", [x, u], "x, u", r)
    return TracedTerm("running_cost", nx + nu, 1, *tapes)


def terminal_cost(fn: Callable[..., Any], nx: int) -> TracedTerm:
    """`fn(x, T)`, a scalar: traced as a terminal cost of `(x_N, T)`."""
    ca = _casadi()
    x, t = ca.SX.sym("x", nx), ca.SX.sym("T")
    r = _scalar_cost(ca, "terminal_cost", _call(fn, "terminal_cost", [x, t]))
    tapes = _trace(ca, "terminal_cost", "terminal_cost", [x, t], "x, T", r)
    return TracedTerm("terminal_cost", nx + 1, 1, *tapes)


def _bound(value: Any, what: str, m: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{what}: expected a number or {m} numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise ValueError(f"{what}: expected a number or {m} numbers, got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{what}: NaN is not allowed (use -inf or inf for no bound)")
    return arr


def path_constraints(items: Any, nx: int, nu: int) -> TracedTerm | None:
    """`[(h, lo, hi), ...]`, each `h(x, u)` a scalar or vector with scalar or vector bounds:
    traced as one vector function of `z = (x, u)` with the bounds of every row."""
    if items is None:
        return None
    if callable(items) or isinstance(items, (str, bytes)) or not isinstance(items, Sequence):
        raise TypeError(
            "path_constraints: expected a list of (h, lo, hi) with h a callable (x, u), "
            f"got {type(items).__name__}"
        )
    if len(items) == 0:
        return None
    ca = _casadi()
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    rows, lows, highs = [], [], []
    for i, item in enumerate(items):
        what = f"path_constraints[{i}]"
        try:
            fn, lo, hi = item
        except (TypeError, ValueError):
            raise TypeError(
                f"{what}: expected a tuple (h, lo, hi) with h a callable (x, u), got {item!r}"
            ) from None
        h = _expression(ca, _call(fn, what, [x, u]), what)
        if h.shape[1] != 1 and h.shape[0] == 1:
            h = h.T
        if h.shape[1] != 1 or h.shape[0] == 0:
            raise ValueError(f"{what}: expected a scalar or vector expression, got shape {h.shape}")
        m = h.shape[0]
        lo_arr, hi_arr = _bound(lo, f"{what} (lo)", m), _bound(hi, f"{what} (hi)", m)
        if np.any(lo_arr > hi_arr):
            j = int(np.argmax(lo_arr > hi_arr))
            raise ValueError(
                f"{what}: lo > hi at entry {j} (lo = {lo_arr[j]:g}, hi = {hi_arr[j]:g})"
            )
        # Each constraint's own symbols are checked, so the error names its index.
        _check_free(_function(ca, "h", what, [x, u], [h]), what, "x, u")
        rows.append(h)
        lows.append(lo_arr)
        highs.append(hi_arr)
    h_all = ca.vertcat(*rows)
    tapes = _trace(ca, "path_constraints", "path_constraints", [x, u], "x, u", h_all)
    lo_all, hi_all = np.concatenate(lows), np.concatenate(highs)
    return TracedTerm(
        "path_constraints",
        nx + nu,
        int(h_all.shape[0]),
        *tapes,
        lo=tuple(lo_all.tolist()),
        hi=tuple(hi_all.tolist()),
    )


def traced(value: Any, kind: str, nx: int, nu: int) -> TracedTerm | None:
    """`value` (None, a callable, or for path constraints a list of `(h, lo, hi)`, or an
    already traced term of this kind) as a traced term of `kind`."""
    if value is None:
        return None
    if isinstance(value, TracedTerm):
        if value.kind != kind:
            raise TypeError(f"{kind}: expected a {kind} term, got a traced {value.kind}")
        return value
    if kind == "running_cost":
        return running_cost(value, nx, nu)
    if kind == "terminal_cost":
        return terminal_cost(value, nx)
    return path_constraints(value, nx, nu)
