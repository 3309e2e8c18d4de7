"""Time-varying LQR (TVLQR) stabilisation of a planned trajectory.

    ctrl = rt.tvlqr(sol)               # default weights for the plan's model
    u = ctrl.u(t, x)                   # u*(t) + K(t) (x*(t) - x)

The plan `(x*(t), u*(t))` is the solution's own interpolant (`Solution.interpolate`). On
every plan interval it is sampled at Chebyshev points together with the exact Rust
Jacobians `A(t), B(t)` (one batched call) and stored as a degree-7 Chebyshev polynomial per
interval: exact for the states and inputs (polynomials of degree <= 3), to ~1e-10 relative
for `A, B` (smooth inside an interval, only continuous at the nodes). The continuous
Riccati equation

    -dS/dt = A'S + SA - S B R^-1 B' S + Q,    S(T) = Qf

is integrated backward with DOP853 at tight tolerances, restarted at every node, and `S`
and `K = R^-1 B' S` are stored the same way. A sweep that blows up is reported in
`status`, never raised.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.polynomial import chebyshev

from ._validate import as_float_array
from .models import BUILT_IN, Model, from_record, is_built_in

# Chebyshev-Gauss points per plan interval (polynomial degree CHEB_POINTS - 1).
CHEB_POINTS = 8


@functools.lru_cache(maxsize=8)
def _cheb_setup(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss points `tau_j` in (0, 1) and the matrix mapping samples there to coefficients
    of the power series in `z = 2 tau - 1`."""
    j = np.arange(m)
    z = np.cos(np.pi * (2 * j + 1) / (2 * m))
    n = np.arange(m)[:, None]
    to_cheb = (2.0 / m) * np.cos(n * np.pi * (2 * j[None, :] + 1) / (2 * m))
    to_cheb[0] *= 0.5
    to_power = np.zeros((m, m))
    for k in range(m):
        e = np.zeros(m)
        e[k] = 1.0
        p = chebyshev.cheb2poly(e)
        to_power[: p.size, k] = p
    return 0.5 * (z + 1.0), to_power @ to_cheb


class Piecewise:
    """A vector function of time stored as one polynomial per interval of width `h` on
    `[0, n h]` (evaluation clips `t` to that range)."""

    def __init__(self, h: float, coeffs: np.ndarray) -> None:
        self.h = float(h)
        self.coeffs = coeffs  # (n_intervals, m, dim), power series in z = 2 tau - 1
        self.n = coeffs.shape[0]
        self.m = coeffs.shape[1]
        self.T = self.n * self.h
        self._powers = np.arange(self.m)

    @classmethod
    def fit(cls, h: float, n: int, func: Any, m: int = CHEB_POINTS) -> Piecewise:
        """Fits `func(times (n*m,)) -> values (n*m, dim)` on `n` intervals of width `h`."""
        vals = np.asarray(func(cls.sample_times(h, n, m)), dtype=np.float64)
        return cls.from_samples(h, vals.reshape(n, m, -1))

    @staticmethod
    def sample_times(h: float, n: int, m: int = CHEB_POINTS) -> np.ndarray:
        """The `n * m` Chebyshev-Gauss sample times, interval by interval."""
        tau, _ = _cheb_setup(m)
        return ((np.arange(n)[:, None] + tau[None, :]) * h).ravel()

    @classmethod
    def from_samples(cls, h: float, vals: np.ndarray) -> Piecewise:
        """From values `(n, m, dim)` at `sample_times(h, n, m)`."""
        _, mat = _cheb_setup(vals.shape[1])
        with np.errstate(all="ignore"):
            return cls(h, np.einsum("ij,njd->nid", mat, vals))

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.clip(t, 0.0, self.T) / self.h
        k = np.minimum(s.astype(int), self.n - 1)
        return k, 2.0 * (s - k) - 1.0

    def at(self, k: int, t: float) -> np.ndarray:
        """Values `(dim,)` of interval `k`'s polynomial at scalar `t` (may extrapolate)."""
        return ((2.0 * (t / self.h - k) - 1.0) ** self._powers) @ self.coeffs[k]

    def __call__(self, t: Any) -> np.ndarray:
        """Values at `t`: `(dim,)` for a scalar, `(K, dim)` for an array of times."""
        if np.ndim(t) == 0:
            s = min(max(float(t), 0.0), self.T) / self.h
            k = min(int(s), self.n - 1)
            return ((2.0 * (s - k) - 1.0) ** self._powers) @ self.coeffs[k]
        k, z = self._locate(np.asarray(t, dtype=np.float64).ravel())
        zp = z[:, None] ** self._powers[None, :]
        return np.einsum("km,kmd->kd", zp, self.coeffs[k])


def integrate_segments(
    segments: list[tuple[float, float, Any]],
    y0: np.ndarray,
    rtol: float,
    atol: float,
    check: Any = None,
    t_eval: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, str, float | None, int]:
    """Integrates `y' = fun(t, y)` with DOP853 over consecutive `segments` `(t_start, t_end,
    fun)` (all forward or all backward), restarting at every segment boundary so that a
    right-hand side that is only piecewise smooth is integrated at full order. `check(t, y)
    -> bool` runs after every step; False stops with status "check_failed".

    Returns the states at `t_eval` (`(len(t_eval), ny)`, from DOP853's dense output; NaN
    where not reached), the last state, the status ("ok", "check_failed", "failed"), the
    failure time (end of the last step taken) and the number of evaluations. Never raises."""
    from scipy.integrate import DOP853

    y = np.asarray(y0, dtype=np.float64).copy()
    te = np.zeros(0) if t_eval is None else np.asarray(t_eval, dtype=np.float64).ravel()
    out = np.full((te.size, y.size), np.nan)
    h: float | None = None
    nfev = 0
    status, fail = "ok", None
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        for t0, t1, fun in segments:
            if t1 == t0:
                continue
            span = abs(t1 - t0)
            first = span if h is None else min(h, span)
            solver = DOP853(fun, t0, y, t1, rtol=rtol, atol=atol, first_step=first)
            while solver.status == "running":
                solver.step()
                if solver.status == "failed":
                    status, fail = "failed", float(solver.t)
                    break
                if not np.all(np.isfinite(solver.y)):
                    status, fail = "failed", float(solver.t_old)
                    break
                lo, hi = sorted((solver.t_old, solver.t))
                sel = np.flatnonzero((te >= lo) & (te <= hi))
                if sel.size:
                    out[sel] = solver.dense_output()(te[sel]).T
                y = solver.y
                if check is not None and not check(solver.t, y):
                    status, fail = "check_failed", float(solver.t)
                    break
            nfev += solver.nfev
            if status != "ok":
                break
            h = float(solver.h_abs)
    return out, y, status, fail, nfev


class PlanTable:
    """`x*(t), u*(t), A(t), B(t)` of a plan, from its interpolant and the Rust Jacobians."""

    def __init__(self, sol: Any, model: Model | None = None) -> None:
        model = model or sol.problem.model
        core = model._core
        T, n = float(sol.T), int(sol.nodes) - 1

        def sample(times: np.ndarray) -> np.ndarray:
            xs, us = sol.interpolate(times)
            xs = np.ascontiguousarray(xs, dtype=np.float64)
            us = np.ascontiguousarray(us, dtype=np.float64)
            with np.errstate(all="ignore"):
                a, b = core.jacobians(xs, us)
            k = xs.shape[0]
            return np.hstack([xs, us, np.reshape(a, (k, -1)), np.reshape(b, (k, -1))])

        self._set(model, T, Piecewise.fit(T / n, n, sample))

    def _set(self, model: Model, T: float, table: Piecewise) -> None:
        self.model = model
        self.nx, self.nu = model.nx, model.nu
        self.T = T
        self.n = table.n
        self.h = table.h
        self.table = table
        self._split = np.cumsum([self.nx, self.nu, self.nx * self.nx])
        self._defect: Piecewise | None = None

    @classmethod
    def from_table(cls, model: Model, T: float, table: Piecewise) -> PlanTable:
        """A plan from its stored polynomial table (as `Controller.from_dict` reads it)."""
        plan = cls.__new__(cls)
        plan._set(model, float(T), table)
        return plan

    @property
    def defect(self) -> Piecewise:
        """`c(t) = f(x*(t), u*(t)) - dx*/dt`: how far the interpolant is from satisfying the
        dynamics (zero at the collocation points of a converged plan)."""
        if self._defect is None:
            core, nx, nu, h = self.model._core, self.nx, self.nu, self.h
            cx = self.coeffs("x")
            m = cx.shape[1]
            dcx = np.zeros_like(cx)
            dcx[:, :-1] = cx[:, 1:] * (np.arange(1, m)[None, :, None] * (2.0 / h))
            dtab = Piecewise(h, dcx)
            xtab = Piecewise(h, np.concatenate([cx, self.coeffs("u")], axis=-1))

            def c_values(times: np.ndarray) -> np.ndarray:
                v = xtab(times)
                xs = np.ascontiguousarray(v[:, :nx])
                us = np.ascontiguousarray(v[:, nx : nx + nu])
                with np.errstate(all="ignore"):
                    return np.asarray(core.f(xs, us)) - dtab(times)

            self._defect = Piecewise.fit(h, self.n, c_values)
        return self._defect

    @property
    def breakpoints(self) -> np.ndarray:
        """Interval boundaries (the node times), `(n + 1,)`."""
        return np.arange(self.n + 1) * self.h

    def __call__(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """`x*, u*, A, B` at scalar `t` (shapes `(nx,), (nu,), (nx, nx), (nx, nu)`) or at an
        array of times (with a leading K)."""
        v = self.table(t)
        i, j, k = self._split
        lead = v.shape[:-1]
        return (
            v[..., :i],
            v[..., i:j],
            v[..., j:k].reshape(lead + (self.nx, self.nx)),
            v[..., k:].reshape(lead + (self.nx, self.nu)),
        )

    def plan(self, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """`x*(t), u*(t)` only."""
        v = self.table(t)
        return v[..., : self.nx], v[..., self.nx : self.nx + self.nu]

    def coeffs(self, part: str) -> np.ndarray:
        """Polynomial coefficients `(n, m, ...)` of one part: "x", "u", "A" or "B"."""
        i, j, k = self._split
        c = self.table.coeffs
        n, m = c.shape[:2]
        return {
            "x": lambda: c[..., :i],
            "u": lambda: c[..., i:j],
            "A": lambda: c[..., j:k].reshape(n, m, self.nx, self.nx),
            "B": lambda: c[..., k:].reshape(n, m, self.nx, self.nu),
        }[part]()


@dataclass
class Controller:
    """A TVLQR tracking controller for a plan.

    Sign convention: `u(t, x) = u*(t) + K(t) (x*(t) - x)`, i.e. `u = u* - K (x - x*)`, with
    `K(t) = R^-1 B(t)' S(t)` (nu x nx); with `affine=True` also `- k0(t)`. `status` is "ok",
    "plan_not_solved" (the plan's solve failed; no sweep, NaN gains), "riccati_diverged"
    (max |S_ij| above `max_norm`) or "non_finite" (the sweep hit NaN/inf, e.g. a plan
    through a model singularity); then `failure_time` is the end of the last step the backward sweep took
    (the first one over the threshold): the gains are NaN before it (and on the whole plan
    interval where it happened). `t_grid, S_grid,
    K_grid` sample `S` and `K` uniformly (a few points per plan interval). After `T` the
    law holds the goal: `x*(T)`, the equilibrium input `u_goal` and `K(T)`.
    """

    plan: PlanTable
    Q: np.ndarray
    R: np.ndarray
    Qf: np.ndarray
    T: float
    status: str
    failure_time: float | None
    t_grid: np.ndarray
    S_grid: np.ndarray
    K_grid: np.ndarray
    u_goal: np.ndarray | None = None
    qf_source: str = "care"
    nfev: int = 0
    _S: Piecewise | None = field(default=None, repr=False)
    _K: Piecewise | None = field(default=None, repr=False)
    affine: bool = False
    _k0: Piecewise | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        """Whether the Riccati sweep covered all of `[0, T]`."""
        return self.status == "ok"

    def _masked(self, t: Any, table: Piecewise | None, shape: tuple[int, int]) -> np.ndarray:
        ts = np.asarray(t, dtype=np.float64)
        if table is None:
            return np.full(ts.shape + shape, np.nan)
        out = table(t).reshape(ts.shape + shape)
        if self.failure_time is not None:
            out = np.where((ts < self.failure_time)[..., None, None], np.nan, out)
        return out

    def K(self, t: Any) -> np.ndarray:
        """Gain `K(t)`: `(nu, nx)`, or `(K, nu, nx)` for an array of times."""
        return self._masked(t, self._K, (self.plan.nu, self.plan.nx))

    def k0(self, t: Any) -> np.ndarray:
        """Affine correction `k0(t)` (`(nu,)` or `(K, nu)`; zero unless `affine=True`)."""
        ts = np.asarray(t, dtype=np.float64)
        if not self.affine:
            return np.zeros(ts.shape + (self.plan.nu,))
        return self._masked(t, self._k0, (self.plan.nu, 1))[..., 0]

    def S(self, t: Any) -> np.ndarray:
        """Riccati solution `S(t)`: `(nx, nx)`, or `(K, nx, nx)`."""
        return self._masked(t, self._S, (self.plan.nx, self.plan.nx))

    def u(self, t: float, x: Any) -> np.ndarray:
        """Control `u*(t) + K(t) (x*(t) - x)` for one time and state."""
        xs, us = self.plan.plan(t)
        if t > self.T and self.u_goal is not None:
            us = self.u_goal
        elif self.affine:
            us = us - self.k0(t)
        return us + self.K(t) @ (xs - np.asarray(x, dtype=np.float64))

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (floats round-trip exactly through JSON): the model by name
        and parameters, the polynomial tables of the plan, `S`, `K` and `k0`, the weights
        and the status. `Controller.from_dict` rebuilds a controller whose `u(t, x)` is
        bit-for-bit the same, without the plan's solution or a solver."""

        def table(p: Piecewise | None) -> Any:
            return None if p is None else p.coeffs.tolist()

        def array(a: np.ndarray | None) -> Any:
            return None if a is None else np.asarray(a).tolist()

        model = self.plan.model
        return {
            "model": {
                "name": model.name,
                "params": model.params,
                "nx": model.nx,
                "nu": model.nu,
                **({} if is_built_in(model) else {"user_model": model.to_dict()}),
            },
            "T": self.T,
            "plan_T": self.plan.T,
            "h": self.plan.h,
            "plan": table(self.plan.table),
            "S": table(self._S),
            "K": table(self._K),
            "k0": table(self._k0),
            "Q": array(self.Q),
            "R": array(self.R),
            "Qf": array(self.Qf),
            "status": self.status,
            "failure_time": self.failure_time,
            "t_grid": array(self.t_grid),
            "S_grid": array(self.S_grid),
            "K_grid": array(self.K_grid),
            "u_goal": array(self.u_goal),
            "qf_source": self.qf_source,
            "nfev": self.nfev,
            "affine": self.affine,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], model: Model | None = None) -> Controller:
        """Inverse of `to_dict`. The model is rebuilt from the dict (a built-in one from its
        name and parameters, a user model from its tapes) unless `model` is given, which
        must have the saved name and sizes."""
        saved = d["model"]
        if model is None:
            if saved.get("user_model") is None and saved["name"] not in BUILT_IN:
                raise ValueError(
                    f"model: {saved['name']!r} is not a built-in model ({', '.join(BUILT_IN)}) "
                    "and the dict has no user_model; pass the model as from_dict(d, model=...)"
                )
            model = from_record(saved["name"], saved["params"], saved.get("user_model"))
        elif (model.name, model.nx, model.nu) != (saved["name"], saved["nx"], saved["nu"]):
            raise ValueError(
                f"model: the controller was made for {saved['name']!r} (nx={saved['nx']}, "
                f"nu={saved['nu']}), got {model.name!r} (nx={model.nx}, nu={model.nu})"
            )
        nx, nu = model.nx, model.nu
        h = float(d["h"])

        def table(v: Any) -> Piecewise | None:
            return None if v is None else Piecewise(h, np.asarray(v, dtype=np.float64))

        def array(v: Any, shape: tuple[int, ...]) -> np.ndarray:
            return np.asarray(v, dtype=np.float64).reshape(shape)

        plan = table(d["plan"])
        if plan is None:
            raise ValueError("plan: missing")
        fail = d["failure_time"]
        return cls(
            plan=PlanTable.from_table(model, d["plan_T"], plan),
            Q=array(d["Q"], (nx, nx)),
            R=array(d["R"], (nu, nu)),
            Qf=array(d["Qf"], (nx, nx)),
            T=float(d["T"]),
            status=str(d["status"]),
            failure_time=None if fail is None else float(fail),
            t_grid=array(d["t_grid"], (-1,)),
            S_grid=array(d["S_grid"], (-1, nx, nx)),
            K_grid=array(d["K_grid"], (-1, nu, nx)),
            u_goal=None if d["u_goal"] is None else array(d["u_goal"], (nu,)),
            qf_source=str(d["qf_source"]),
            nfev=int(d["nfev"]),
            affine=bool(d["affine"]),
            _S=table(d["S"]),
            _K=table(d["K"]),
            _k0=table(d["k0"]),
        )

    def __repr__(self) -> str:
        fail = "" if self.failure_time is None else f", failure_time={self.failure_time:.4g}"
        return f"Controller(T={self.T:.4g}, status={self.status!r}{fail})"


def default_weights(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """The default TVLQR `(Q, R)` matrices of a model: the diagonals its facts give (the
    built-in models' are documented in docs/ballbot.md and docs/quadrotor.md; identity for
    a user model that gives none)."""
    facts = model.facts
    return np.diag(np.asarray(facts.lqr_q)), np.diag(np.asarray(facts.lqr_r))


def _matrix(value: Any, name: str, n: int) -> np.ndarray:
    arr = as_float_array(value, name)
    if arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ValueError(f"{name}: expected shape ({n},) or ({n}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite")
    return 0.5 * (arr + arr.T)


def lqr(a: Any, b: Any, q: Any, r: Any) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon continuous LQR: `(K, S)` with `K = R^-1 B' S` (scipy's CARE; raises
    if it has no stabilising solution)."""
    import scipy.linalg  # on first use: keeps `import rusttraj` fast

    s = scipy.linalg.solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, np.asarray(b).T @ s), s


def goal_input(model: Model, x_goal: Any, u_guess: Any) -> np.ndarray:
    """The equilibrium input at `x_goal` (`f(x_goal, u) = 0` in least squares, by Gauss-Newton
    from `u_guess`; exact in one step for input-affine models): 0 for the ballbot at rest
    upright, the hover thrust for the quadrotor. Falls back to `u_guess` if no input holds
    the goal (residual above 1e-8)."""
    x = np.asarray(x_goal, dtype=np.float64)
    u = np.asarray(u_guess, dtype=np.float64).copy()
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            for _ in range(3):
                _, b = model.jacobians(x, u)
                u = u - np.linalg.lstsq(b, model.f(x, u), rcond=None)[0]
            if np.max(np.abs(model.f(x, u))) <= 1e-8:
                return u
        except (np.linalg.LinAlgError, ValueError):
            pass
    return np.asarray(u_guess, dtype=np.float64).copy()


def plan_goal(sol: Any) -> np.ndarray:
    """The goal state the plan `sol` reaches: its problem's `x_goal`, with the free (NaN)
    components taken from the plan's final state."""
    x_goal = np.asarray(sol.problem.x_goal, dtype=np.float64)
    if not np.any(np.isnan(x_goal)):
        return x_goal
    return np.where(np.isnan(x_goal), sol.x[-1], x_goal)


def plan_goal_input(sol: Any) -> np.ndarray:
    """`goal_input` at the plan's goal, starting from the model's rest input (zero for the
    ballbot, the hover thrust for the quadrotor)."""
    model = sol.problem.model
    return goal_input(model, plan_goal(sol), np.asarray(model.facts.rest_input))


def terminal_weight(sol: Any, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, str, np.ndarray]:
    """`S(T)`: the infinite-horizon LQR Riccati solution at `(x_goal, u_goal)`, `u_goal` the
    goal's equilibrium input (`goal_input`, from the model's rest input); `Q` if the CARE
    fails. Returns the matrix, its source
    ("care" or "Q") and `u_goal`."""
    model = sol.problem.model
    x_goal = plan_goal(sol)
    u_goal = plan_goal_input(sol)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            a, b = model.jacobians(x_goal, u_goal)
            _, s = lqr(a, b, Q, R)
        if np.all(np.isfinite(s)):
            return 0.5 * (s + s.T), "care", u_goal
    except (np.linalg.LinAlgError, ValueError):
        pass
    return Q.copy(), "Q", u_goal


def tvlqr(
    sol: Any,
    Q: Any = None,
    R: Any = None,
    Qf: Any = None,
    rtol: float = 1e-9,
    atol: float = 1e-9,
    max_norm: float = 1e10,
    grid_per_interval: int = 4,
    affine: bool = False,
    require_solved: bool = True,
) -> Controller:
    """TVLQR along the plan `sol` (a `Solution`, or any object with `.problem` (`model`,
    `x_goal`), `.T`, `.nodes` and `.interpolate(t)`).

    Defaults: `Q, R` from `default_weights` (ballbot: diag(10,1,10,1,10,1,1,0.1,1,0.1), I3;
    quadrotor: diag(10,10,10,1,1,1,1,1,1,0.1,0.1,0.1), I4); `Qf` from `terminal_weight`
    (CARE at the goal, falling back to `Q`). Weights are diagonals or symmetric matrices.
    The sweep is DOP853 (`rtol`, `atol`) restarted at every node, where `A, B` have kinks.
    It stops, without raising, when max |S_ij| exceeds `max_norm` or turns non-finite.
    `affine=True` also solves for the affine term of the value function driven by the plan's
    defect `c(t) = f(x*, u*) - dx*/dt` (as Drake does) and adds `-k0(t)` to the law.
    A plan whose solve failed (`sol.success` False) is not stabilised: the controller has
    status "plan_not_solved" and NaN gains, unless `require_solved=False`.
    """
    model: Model = sol.problem.model
    nx, nu = model.nx, model.nu
    q0, r0 = default_weights(model)
    Qm = q0 if Q is None else _matrix(Q, "Q", nx)
    Rm = r0 if R is None else _matrix(R, "R", nu)
    if np.any(np.linalg.eigvalsh(Rm) <= 0):
        raise ValueError("R: must be positive definite")
    Qfm, source, u_goal = terminal_weight(sol, Qm, Rm)
    if Qf is not None:
        Qfm, source = _matrix(Qf, "Qf", nx), "given"
    plan = PlanTable(sol, model)
    T, h, n = plan.T, plan.h, plan.n
    Rinv = np.linalg.inv(Rm)
    # Riccati table: [A | B L] with L L' = R^-1, so that S B R^-1 B' S = (S B L)(S B L)'.
    L = np.linalg.cholesky(Rinv)
    ab = np.concatenate([plan.coeffs("A"), plan.coeffs("B") @ L], axis=-1)
    ricc = Piecewise(h, ab.reshape(n, ab.shape[1], -1))

    nss = nx * nx
    ctab = plan.defect if affine else None

    def make_rhs(k: int) -> Any:
        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            S = y[:nss].reshape(nx, nx)
            abl = ricc.at(k, t).reshape(nx, nx + nu)
            m = S @ abl
            sa, sb = m[:, :nx], m[:, nx:]
            ds = -(sa + sa.T - sb @ sb.T + Qm).ravel()
            if ctab is None:
                return ds
            s1 = y[nss:]
            # -ds1/dt = (A - B K)' s1 + S c
            ds1 = -(abl[:, :nx].T @ s1 - sb @ (abl[:, nx:].T @ s1) + S @ ctab.at(k, t))
            return np.concatenate([ds, ds1])

        return rhs

    def check(t: float, y: np.ndarray) -> bool:
        return bool(np.max(np.abs(y[:nss])) <= max_norm)

    y_T = Qfm.ravel() if ctab is None else np.concatenate([Qfm.ravel(), np.zeros(nx)])
    status, failure, nfev = "ok", None, 0
    S_tab = K_tab = k0_tab = None
    if require_solved and not getattr(sol, "success", True):
        status, failure = "plan_not_solved", T
    elif not check(T, y_T):
        status, failure = "riccati_diverged", T
    else:
        segments = [((k + 1) * h, k * h, make_rhs(k)) for k in range(n - 1, -1, -1)]
        times = Piecewise.sample_times(h, n)
        vals, _, how, failure, nfev = integrate_segments(
            segments, y_T, rtol, atol, check, t_eval=times
        )
        status = {"ok": "ok", "check_failed": "riccati_diverged", "failed": "non_finite"}[how]
        s = vals[:, :nss].reshape(-1, nx, nx)
        s = 0.5 * (s + np.swapaxes(s, 1, 2))
        _, _, _, b = plan(times)
        with np.errstate(all="ignore"):
            k = np.einsum("ij,kxj,kxy->kiy", Rinv, b, s)
            S_tab = Piecewise.from_samples(h, s.reshape(n, CHEB_POINTS, -1))
            K_tab = Piecewise.from_samples(h, k.reshape(n, CHEB_POINTS, -1))
            if ctab is not None:
                k0 = np.einsum("ij,kxj,kx->ki", Rinv, b, vals[:, nss:])
                k0_tab = Piecewise.from_samples(h, k0.reshape(n, CHEB_POINTS, -1))
    t_grid = np.linspace(0.0, T, grid_per_interval * n + 1)
    ctrl = Controller(
        plan=plan,
        Q=Qm,
        R=Rm,
        Qf=Qfm,
        T=T,
        status=status,
        failure_time=failure,
        t_grid=t_grid,
        S_grid=np.empty((0, nx, nx)),
        K_grid=np.empty((0, nu, nx)),
        u_goal=u_goal,
        qf_source=source,
        nfev=nfev,
        affine=ctab is not None,
        _S=S_tab,
        _K=K_tab,
        _k0=k0_tab,
    )
    with np.errstate(all="ignore"):
        ctrl.S_grid = ctrl.S(t_grid)
        ctrl.K_grid = ctrl.K(t_grid)
    return ctrl


__all__ = ["Controller", "PlanTable", "default_weights", "lqr", "terminal_weight", "tvlqr"]
