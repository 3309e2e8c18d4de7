"""User models from CasADi expressions, evaluated in Rust.

`from_casadi` calls the user's `f(x, u)` once on CasADi SX symbols, asks CasADi for the
exact sparse Jacobian of `f` and the sparse Hessian of `lam . f`, and hands the three
expression graphs to Rust as tapes (CasADi's SX instruction lists, one register machine
instruction per operation). From then on every evaluation runs in Rust: no Python, no
GIL, no compiler. The structural sparsity is CasADi's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import _core
from .models import Model


@dataclasses.dataclass(frozen=True)
class RawTape:
    """One tape as plain arrays: `code (n, 4)` rows `[op, r, a, b]` (op indexes
    `_core.TAPE_OPS`), one constant per row, the register count, argument and output
    sizes."""

    code: np.ndarray
    constants: np.ndarray
    registers: int
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]

    def build(self) -> _core.Tape:
        """The checked Rust tape."""
        return _core.Tape(
            self.code, self.constants, self.registers, list(self.inputs), list(self.outputs)
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly form that `RawTape.from_dict` rebuilds exactly."""
        return {
            "code": self.code.tolist(),
            "constants": self.constants.tolist(),
            "registers": self.registers,
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RawTape:
        """Inverse of `to_dict` (the tape is checked when it is built)."""
        code = np.asarray(d["code"], dtype=np.int64).reshape(-1, 4)
        return cls(
            code,
            np.asarray(d["constants"], dtype=np.float64).reshape(-1),
            int(d["registers"]),
            tuple(int(i) for i in d["inputs"]),
            tuple(int(i) for i in d["outputs"]),
        )


@dataclasses.dataclass(frozen=True)
class ModelTapes:
    """Everything a user model is made of; it pickles, and rebuilds the model exactly."""

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    params: tuple[tuple[str, float], ...]
    planar_position: tuple[tuple[int, float], tuple[int, float]] | None
    facts: tuple[tuple[str, Any], ...]
    f: RawTape
    jacobian: RawTape
    hessian: RawTape


class UserModel(Model):
    """A model traced from CasADi expressions (see `Model.from_casadi`). Its `f`, Jacobian
    and Hessian are evaluated in Rust from the traced graphs; `params` can be changed
    with `with_params` without tracing again."""

    def __init__(self, tapes: ModelTapes) -> None:
        self._tapes = tapes
        self._core = _core.Model.from_tapes(
            tapes.name,
            list(tapes.state_names),
            list(tapes.input_names),
            [tuple(p) for p in tapes.params],
            None if tapes.planar_position is None else [tuple(p) for p in tapes.planar_position],
            _core.ModelFacts(len(tapes.state_names), len(tapes.input_names), **dict(tapes.facts)),
            tapes.f.build(),
            tapes.jacobian.build(),
            tapes.hessian.build(),
        )

    def with_params(self, params: dict[str, float]) -> UserModel:
        """The same model with some parameters set to new values (e.g. for model mismatch)."""
        if not isinstance(params, dict):
            raise TypeError("params: expected a dict {name: value}")
        known = dict(self._tapes.params)
        for key, val in params.items():
            if key not in known:
                raise ValueError(
                    f"params: unknown parameter {key!r}; allowed: {', '.join(known) or '(none)'}"
                )
            known[key] = _real(val, f"params[{key!r}]")
        return UserModel(dataclasses.replace(self._tapes, params=tuple(known.items())))

    @property
    def tape_lengths(self) -> dict[str, int]:
        """Instruction counts of the `f`, Jacobian and Hessian tapes."""
        t = self._tapes
        return {
            "f": len(t.f.code),
            "jacobian": len(t.jacobian.code),
            "hessian": len(t.hessian.code),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (UserModel, (self._tapes,))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly form (names, parameters, facts and the three tapes as lists)
        that `UserModel.from_dict` rebuilds into a model that evaluates bit for bit like
        this one, without CasADi and without the code that traced it."""
        t = self._tapes
        return {
            "name": t.name,
            "state_names": list(t.state_names),
            "input_names": list(t.input_names),
            "params": [[k, v] for k, v in t.params],
            "planar_position": None
            if t.planar_position is None
            else [list(p) for p in t.planar_position],
            "facts": {k: v for k, v in t.facts},
            "f": t.f.to_dict(),
            "jacobian": t.jacobian.to_dict(),
            "hessian": t.hessian.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> UserModel:
        """Inverse of `to_dict`; the tapes are checked again in Rust."""
        position = d["planar_position"]
        return cls(
            ModelTapes(
                name=str(d["name"]),
                state_names=tuple(str(n) for n in d["state_names"]),
                input_names=tuple(str(n) for n in d["input_names"]),
                params=tuple((str(k), float(v)) for k, v in d["params"]),
                planar_position=None
                if position is None
                else tuple((int(i), float(s)) for i, s in position),
                facts=tuple(dict(d["facts"]).items()),
                f=RawTape.from_dict(d["f"]),
                jacobian=RawTape.from_dict(d["jacobian"]),
                hessian=RawTape.from_dict(d["hessian"]),
            )
        )

    def __repr__(self) -> str:
        return f"UserModel({self.name!r}, nx={self.nx}, nu={self.nu})"


def _real(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name}: expected a number, got {type(value).__name__}")
    if not np.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value}")
    return float(value)


def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}: expected a positive integer, got {value!r}")
    if value > 10_000:
        raise ValueError(f"{name}: expected at most 10000, got {value}")
    return int(value)


def _names(value: Sequence[str] | None, name: str, n: int, prefix: str) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{prefix}{i}" for i in range(n))
    if isinstance(value, str) or not all(isinstance(v, str) for v in value):
        raise TypeError(f"{name}: expected a list of {n} strings")
    names = tuple(value)
    if len(names) != n:
        raise ValueError(f"{name}: expected {n} names, got {len(names)}")
    if len(set(names)) != n:
        raise ValueError(f"{name}: names must be unique, got {list(names)}")
    return names


def _position(value: Any, nx: int) -> tuple[tuple[int, float], tuple[int, float]] | None:
    if value is None:
        return None
    try:
        (ix, sx), (iy, sy) = value
    except (TypeError, ValueError):
        raise ValueError(
            "planar_position: expected ((index_x, scale_x), (index_y, scale_y))"
        ) from None
    out = []
    for i, s in ((ix, sx), (iy, sy)):
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < nx:
            raise ValueError(f"planar_position: state index must be in 0..{nx - 1}, got {i!r}")
        out.append((int(i), _real(s, "planar_position (scale)")))
    return out[0], out[1]


def _floats(value: Any, name: str, n: int) -> list[float]:
    arr = np.asarray(value, dtype=np.float64) if value is not None else None
    if arr is None or arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got {value!r}")
    return arr.tolist()


def _indices(value: Any, name: str, nx: int) -> list[int]:
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name}: expected a list of state indices")
    out = []
    for i in value:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < nx:
            raise ValueError(f"{name}: state indices must be in 0..{nx - 1}, got {i!r}")
        out.append(int(i))
    return out


def _facts(
    nx: int,
    nu: int,
    state_units: Any,
    input_units: Any,
    lqr_weights: Any,
    rest_input: Any,
    wrapped_states: Any,
    tilt_states: Any,
    heading_state: Any,
    clearance: Any,
) -> tuple[tuple[str, Any], ...]:
    """The keyword arguments of `_core.ModelFacts`, checked (errors name the argument)."""
    facts: dict[str, Any] = {"clearance": _real(clearance, "clearance")}
    if state_units is not None:
        facts["state_units"] = list(_names_any(state_units, "state_units", nx))
    if input_units is not None:
        facts["input_units"] = list(_names_any(input_units, "input_units", nu))
    if lqr_weights is not None:
        try:
            q, r = lqr_weights
        except (TypeError, ValueError):
            raise ValueError("lqr_weights: expected (q_diagonal, r_diagonal)") from None
        facts["lqr_q"] = _floats(q, "lqr_weights (Q)", nx)
        facts["lqr_r"] = _floats(r, "lqr_weights (R)", nu)
    if rest_input is not None:
        facts["rest_input"] = _floats(rest_input, "rest_input", nu)
    if wrapped_states is not None:
        facts["wrapped_states"] = _indices(wrapped_states, "wrapped_states", nx)
    if tilt_states is not None:
        facts["tilt_states"] = _indices(tilt_states, "tilt_states", nx)
    if heading_state is not None:
        facts["heading_state"] = _indices([heading_state], "heading_state", nx)[0]
    try:
        _core.ModelFacts(nx, nu, **facts)
    except ValueError as exc:
        raise ValueError(str(exc)) from None
    return tuple(facts.items())


def _names_any(value: Any, name: str, n: int) -> tuple[str, ...]:
    """`n` strings (not necessarily unique)."""
    if isinstance(value, str) or not all(isinstance(v, str) for v in value):
        raise TypeError(f"{name}: expected a list of {n} strings")
    names = tuple(value)
    if len(names) != n:
        raise ValueError(f"{name}: expected {n} names, got {len(names)}")
    return names


def _casadi() -> Any:
    try:
        import casadi
    except ImportError:
        raise ImportError(
            "Model.from_casadi needs CasADi: pip install 'rusttraj[casadi]'"
        ) from None
    return casadi


def _op_codes(ca: Any) -> dict[int, int]:
    """CasADi operation code -> index into `_core.TAPE_OPS`."""
    return {int(getattr(ca, "OP_" + name.upper())): i for i, name in enumerate(_core.TAPE_OPS)}


def _op_name(ca: Any, code: int) -> str:
    names = [n for n in dir(ca) if n.startswith("OP_") and getattr(ca, n) == code]
    return names[0] if names else f"operation {code}"


def _serialise(ca: Any, fun: Any, what: str, mirror: bool = False) -> RawTape:
    """The instruction list of SX function `fun` as a RawTape whose outputs are dense:
    output entry `(i, j)` of an `r x c` output is written to `i * c + j`. With `mirror`,
    the (lower-triangular) outputs are also written to `(j, i)`."""
    codes = _op_codes(ca)
    op_input, op_output, op_const = (
        codes[int(getattr(ca, n))] for n in ("OP_INPUT", "OP_OUTPUT", "OP_CONST")
    )
    dense = []
    for k in range(fun.n_out()):
        sp = fun.sparsity_out(k)
        rows, cols = sp.get_triplet()
        dense.append([(r, c, sp.size2()) for r, c in zip(rows, cols, strict=True)])
    n = fun.n_instructions()
    code = np.zeros((n + (n if mirror else 0), 4), dtype=np.int64)
    consts = np.zeros(code.shape[0])
    row = 0
    for k in range(n):
        op = int(fun.instruction_id(k))
        if op not in codes:
            raise ValueError(
                f"{what}: the expression uses CasADi's {_op_name(ca, op)}, which rusttraj cannot "
                f"evaluate; allowed: {', '.join(_core.TAPE_OPS[3:])}"
            )
        ins, outs = fun.instruction_input(k), fun.instruction_output(k)
        if codes[op] == op_input:
            code[row] = (op_input, outs[0], ins[0], ins[1])
        elif codes[op] == op_output:
            out, nz = outs
            r, c, ncol = dense[out][nz]
            code[row] = (op_output, ins[0], out, r * ncol + c)
            if mirror and r != c:
                row += 1
                code[row] = (op_output, ins[0], out, c * ncol + r)
        elif codes[op] == op_const:
            code[row] = (op_const, outs[0], 0, 0)
            consts[row] = fun.instruction_constant(k)
        else:
            a = ins[0]
            b = ins[1] if len(ins) > 1 else 0
            code[row] = (codes[op], outs[0], a, b)
        row += 1
    inputs = tuple(int(fun.nnz_in(i)) for i in range(fun.n_in()))
    outputs = tuple(int(fun.size1_out(i) * fun.size2_out(i)) for i in range(fun.n_out()))
    return RawTape(code[:row].copy(), consts[:row].copy(), int(fun.sz_w()), inputs, outputs)


def _function(ca: Any, name: str, what: str, args: list[Any], outs: list[Any]) -> Any:
    """`ca.Function`, with free symbols reported by name."""
    try:
        return ca.Function(name, args, outs, {"allow_free": True})
    except RuntimeError as exc:  # pragma: no cover - CasADi rejected the graph itself
        raise ValueError(f"{what}: CasADi could not build the function ({exc})") from None


def _check_free(fun: Any, what: str, given: str) -> None:
    if fun.has_free():
        names = sorted({str(s) for s in fun.free_sx()})
        raise ValueError(
            f"{what}: the expression uses symbols it was not given: {', '.join(names)} "
            f"(only {given} are passed in)"
        )


def _as_column(ca: Any, value: Any, what: str, n: int) -> Any:
    """`value` (SX, list of SX/numbers, numpy array) as a dense `(n, 1)` SX column."""
    try:
        if isinstance(value, (list, tuple)):
            expr = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in value])
        else:
            expr = ca.SX(value)
    except (TypeError, NotImplementedError, RuntimeError) as exc:
        raise TypeError(
            f"{what}: expected CasADi SX expressions, got {type(value).__name__} ({exc})"
        ) from None
    if expr.shape not in ((n, 1), (1, n)):
        raise ValueError(f"{what}: expected an output of shape ({n},), got {expr.shape}")
    return ca.densify(ca.reshape(expr, n, 1))


def from_casadi(
    f: Callable[..., Any],
    nx: int,
    nu: int,
    name: str = "user",
    state_names: Sequence[str] | None = None,
    input_names: Sequence[str] | None = None,
    params: dict[str, float] | None = None,
    planar_position: Any = None,
    state_units: Sequence[str] | None = None,
    input_units: Sequence[str] | None = None,
    lqr_weights: tuple[Any, Any] | None = None,
    rest_input: Any = None,
    wrapped_states: Sequence[int] | None = None,
    tilt_states: Sequence[int] | None = None,
    heading_state: int | None = None,
    clearance: float = 0.0,
) -> UserModel:
    """A model `xdot = f(x, u)` from CasADi expressions, evaluated in Rust.

    `f(x, u)` (or `f(x, u, p)` when `params` is given, `p` a dict of SX symbols by name) is
    called once with CasADi SX column symbols `x (nx)` and `u (nu)` and returns `xdot` (an
    SX column or a list of `nx` expressions). `params` are named constants whose values
    can be changed later (`with_params`). `planar_position=((ix, sx), (iy, sy))` maps the
    state to a planar position (`p = (sx x[ix], sy x[iy])`) for obstacles.

    The model's facts, all optional: units of the states and inputs (for plots), the
    default TVLQR weights `lqr_weights=(q_diagonal, r_diagonal)` (identity otherwise), the
    input that holds the model at rest (`rest_input`, zero otherwise; the start of the
    goal's equilibrium-input search), which states are angles (`wrapped_states`), tilt
    angles beyond which a simulation has fallen over (`tilt_states`), the heading state
    and the default obstacle clearance.
    """
    if not callable(f):
        raise TypeError(f"f: expected a callable f(x, u) returning xdot, got {type(f).__name__}")
    nx, nu = _count(nx, "nx"), _count(nu, "nu")
    if not isinstance(name, str) or not name:
        raise TypeError("name: expected a non-empty string")
    states = _names(state_names, "state_names", nx, "x")
    inputs = _names(input_names, "input_names", nu, "u")
    if params is not None and not isinstance(params, dict):
        raise TypeError("params: expected a dict {name: value} or None")
    param_items = tuple((str(k), _real(v, f"params[{k!r}]")) for k, v in (params or {}).items())
    position = _position(planar_position, nx)
    facts = _facts(
        nx,
        nu,
        state_units,
        input_units,
        lqr_weights,
        rest_input,
        wrapped_states,
        tilt_states,
        heading_state,
        clearance,
    )
    ca = _casadi()

    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    p = ca.SX.sym("p", len(param_items))
    given = "x, u" + (", params" if params is not None else "")
    try:
        out = (
            f(x, u, {k: p[i] for i, (k, _) in enumerate(param_items)})
            if params is not None
            else f(x, u)
        )
    except Exception as exc:
        raise ValueError(
            f"f: calling f({given}) on CasADi symbols failed: {type(exc).__name__}: {exc}"
        ) from exc
    xdot = _as_column(ca, out, "f", nx)
    z = ca.vertcat(x, u)
    lam = ca.SX.sym("lam", nx)
    jac = ca.jacobian(xdot, z)
    hess = ca.tril(ca.hessian(ca.dot(lam, xdot), z)[0])
    f_fun = _function(ca, name, "f", [x, u, p], [xdot])
    _check_free(f_fun, "f", given)
    jac_fun = _function(ca, name + "_jac", "f", [x, u, p], [xdot, jac])
    hess_fun = _function(ca, name + "_hess", "f", [x, u, lam, p], [hess])
    tapes = ModelTapes(
        name=name,
        state_names=states,
        input_names=inputs,
        params=param_items,
        planar_position=position,
        facts=facts,
        f=_serialise(ca, f_fun, "f"),
        jacobian=_serialise(ca, jac_fun, "f"),
        hessian=_serialise(ca, hess_fun, "f", mirror=True),
    )
    return UserModel(tapes)
