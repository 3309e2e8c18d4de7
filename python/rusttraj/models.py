"""Robot models: thin Python handles on the Rust models, with checked inputs."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import _core
from ._validate import batch, vector


class Model:
    """A robot model `xdot = f(x, u)` with exact derivatives (evaluated in Rust).

    Every method takes one point (`x` of shape `(nx,)`) or a batch (`(K, nx)`); batches are
    looped over in Rust.
    """

    _name: str = ""

    def __init__(self, params: dict[str, float] | None = None) -> None:
        if params is not None and not isinstance(params, dict):
            raise TypeError("params: expected a dict {name: value}")
        clean: dict[str, float] = {}
        for key, val in (params or {}).items():
            if not isinstance(key, str):
                raise TypeError(f"params: keys must be parameter names, got {key!r}")
            if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
                raise TypeError(f"params[{key!r}]: expected a number, got {type(val).__name__}")
            clean[key] = float(val)
        self._core = _core.Model(self._name, clean)

    @property
    def name(self) -> str:
        """The model's name."""
        return self._core.name

    @property
    def nx(self) -> int:
        """Number of states."""
        return self._core.nx

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self._core.nu

    @property
    def state_names(self) -> list[str]:
        """State names, in order."""
        return list(self._core.state_names)

    @property
    def input_names(self) -> list[str]:
        """Input names, in order."""
        return list(self._core.input_names)

    @property
    def params(self) -> dict[str, float]:
        """The physical parameters, by name."""
        return dict(self._core.parameters())

    @property
    def facts(self) -> _core.ModelFacts:
        """Units, default TVLQR weights (`lqr_q`, `lqr_r`), the rest input, the angle,
        tilt and heading states, the height of a 3D robot and the default obstacle
        clearance."""
        return self._core.facts

    @property
    def task_names(self) -> list[str]:
        """The names of the model's preset tasks (none for a user model)."""
        return list(self._core.task_names)

    @property
    def has_position(self) -> bool:
        """Whether the model has a planar position (which obstacles act on)."""
        return self._core.planar_position() is not None

    def position(self, x: Any) -> np.ndarray:
        """Planar position `(K, 2)` (or `(2,)`) of states `x`; obstacles act on it."""
        xs, single = batch(x, "x", self.nx)
        position = self._core.planar_position()
        if position is None:
            raise ValueError(f"model: {self.name!r} has no planar position")
        (ix, sx), (iy, sy) = position
        pos = np.stack([sx * xs[:, ix], sy * xs[:, iy]], axis=1)
        return pos[0] if single else pos

    def f(self, x: Any, u: Any) -> np.ndarray:
        """`f(x, u)`: `(nx,)` for one point, `(K, nx)` for a batch."""
        xs, single = batch(x, "x", self.nx)
        us, _ = batch(u, "u", self.nu)
        out = self._core.f(xs, us)
        return out[0] if single else out

    def jacobians(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """`(A, B) = (df/dx, df/du)`: `(nx, nx), (nx, nu)`, or batched with a leading K."""
        xs, single = batch(x, "x", self.nx)
        us, _ = batch(u, "u", self.nu)
        a, b = self._core.jacobians(xs, us)
        return (a[0], b[0]) if single else (a, b)

    def hessian(self, x: Any, u: Any, lam: Any) -> np.ndarray:
        """Hessian of `lam . f(x, u)` in `(x, u)`: `(nx+nu, nx+nu)`, or batched."""
        xs, single = batch(x, "x", self.nx)
        us, _ = batch(u, "u", self.nu)
        ls, _ = batch(lam, "lam", self.nx)
        out = self._core.hessian(xs, us, ls)
        return out[0] if single else out

    @staticmethod
    def from_casadi(
        f: Callable[..., Any],
        nx: int,
        nu: int,
        name: str = "user",
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        params: dict[str, float] | None = None,
        planar_position: Any = None,
        **facts: Any,
    ) -> Model:
        """A user model `xdot = f(x, u)` written with CasADi expressions and evaluated in
        Rust (needs `rusttraj[casadi]`). `f` is called once on SX symbols `x (nx)`, `u (nu)`
        (and `p`, a dict of SX symbols, when `params` is given); the exact sparse Jacobian
        and Hessian come from CasADi. `planar_position=((ix, sx), (iy, sy))` gives the
        position obstacles act on. Keyword `facts` (units, TVLQR weights, rest input, angle
        states, clearance) are described in `casadi_model.from_casadi` and
        `docs/user-models.md`."""
        from .casadi_model import from_casadi

        return from_casadi(
            f,
            nx,
            nu,
            name=name,
            state_names=state_names,
            input_names=input_names,
            params=params,
            planar_position=planar_position,
            **facts,
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(nx={self.nx}, nu={self.nu})"


class Ballbot(Model):
    """The ballbot of docs/ballbot.md: 10 states (torso angles and rates, ball angles and
    rates), 3 omniwheel torques. `params` overrides physical parameters by name."""

    _name = "ballbot"

    def mass_matrix(self, x: Any) -> np.ndarray:
        """The 5x5 mass matrix `M(q)`, `q = (phi_r, phi_p, phi_y, th_x, th_y)`."""
        return np.array(self._core.mass_matrix(vector(x, "x", 10)))

    def input_matrix(self, x: Any) -> np.ndarray:
        """The 5x3 input matrix `S(q)`: generalised wheel forces `Q = S(q) u`."""
        return np.array(self._core.input_matrix(vector(x, "x", 10)))

    def energy(self, x: Any) -> float:
        """Total energy `T + V` [J], `V = gam cos(phi_p) cos(phi_r)` (no constant)."""
        return float(self._core.energy(vector(x, "x", 10)))

    def motor_power(self, x: Any, u: Any) -> float:
        """Mechanical power delivered by the motors, `u . (S(q)^T qd)` [W]."""
        return float(self._core.motor_power(vector(x, "x", 10), vector(u, "u", 3)))


class Quadrotor(Model):
    """The 3D quadrotor of docs/quadrotor.md: 12 states, 4 rotor thrusts ("+" layout)."""

    _name = "quadrotor"

    @property
    def hover_thrust(self) -> float:
        """Thrust per rotor at hover, `m g / 4`."""
        p = self.params
        return p["m"] * p["g"] / 4.0


# The built-in models by name: the one place in Python that maps a name to a model.
BUILT_IN: dict[str, type[Model]] = {cls._name: cls for cls in (Ballbot, Quadrotor)}


def built_in(name: str, params: dict[str, float] | None = None) -> Model:
    """The built-in model called `name` with parameter overrides."""
    if name not in BUILT_IN:
        raise ValueError(
            f"model: {name!r} is not a built-in model; allowed: {', '.join(BUILT_IN)} "
            "(a user model is rebuilt with Model.from_casadi, from its dict or by pickling)"
        )
    return BUILT_IN[name](params=params)


def is_built_in(model: Model) -> bool:
    """Whether `model` is a built-in model, which a dict names by name and parameters (a
    user model is written as its tapes)."""
    return type(model) is BUILT_IN.get(model.name)


def from_record(name: str, params: dict[str, float], user_model: dict[str, Any] | None) -> Model:
    """The model a stored dict describes: a user model from its tapes (`user_model`, as
    `UserModel.to_dict` wrote it), else the built-in model `name` with `params`."""
    if user_model is None:
        return built_in(name, params)
    from .casadi_model import UserModel

    return UserModel.from_dict(user_model)
