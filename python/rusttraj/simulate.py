"""Closed-loop (or open-loop) simulation of a plan on the true nonlinear dynamics, the
paper's accuracy metric, and the hardware experiment in simulation.

    ctrl = rt.tvlqr(sol)
    sim = rt.simulate(sol, ctrl, x0=sol.x[0] + 0.01)
    acc = rt.accuracy(sol)             # MSE between planned and applied inputs

The dynamics `f` is the Rust model's (the plan's model, or `model=` for a mismatch study),
integrated with DOP853, restarted at every plan node (where `u*(t)` and `K(t)` have kinks)
and at every control update when measurement noise is simulated.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validate import as_float_array
from .models import Ballbot, Model
from .tvlqr import (
    Controller,
    Piecewise,
    PlanTable,
    integrate_segments,
    plan_goal,
    plan_goal_input,
    tvlqr,
)

# Euler-angle models are singular at pitch = +-pi/2; a simulation in which one of the
# model's tilt states (its facts' `tilt_states`: roll and pitch) passes FALL_ANGLE has
# fallen over (ballbot) or flipped (quadrotor).
FALL_ANGLE = 1.4


@dataclass
class Simulation:
    """A simulated run: samples `t (K,)`, `x (K, nx)`, the applied (feedforward + feedback)
    input `u (K, nu)` (an input disturbance, which acts on the plant, is not included), and
    the plan `x_plan, u_plan` at the same times (with replanning: the plan in force at each
    time; `replans` then holds one `ReplanStep` per replan, and `plans` the plan tracked in
    each window with the window's start time). `status` is "ok", "diverged" (tilt over
    `FALL_ANGLE` or deviation over `max_deviation`), "failed" (the integrator could not
    continue, e.g. non-finite f) or "controller_failed" (the controller's Riccati sweep had
    failed; nothing is simulated). Samples after `failure_time` are NaN, and `x_end`,
    `t_end` are the last integrated state and time. Final errors are at `t_final` (inf if
    it was not reached): `final_error` is `||x - x_goal||_inf`, `final_plan_error`
    `||x - x*(t_final)||_inf`, `final_position_error` the distance to the goal position; the
    max deviations are over the samples reached. Positions in metres (the model's planar
    position; xyz for the quadrotor; NaN for a model without a planar position)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_plan: np.ndarray
    u_plan: np.ndarray
    status: str
    failure_time: float | None
    t_end: float
    x_end: np.ndarray
    final_error: float
    final_plan_error: float
    final_position_error: float
    max_position_deviation: float
    max_state_deviation: float
    position: np.ndarray
    nfev: int = 0
    closed_loop: bool = True
    replans: list[Any] = field(default_factory=list)
    plans: list[tuple[float, Any]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether the run reached `t_final`."""
        return self.status == "ok"

    def __repr__(self) -> str:
        return (
            f"Simulation({self.status}, t_end={self.t_end:.4g}, final position error "
            f"{self.final_position_error:.3g} m, max deviation {self.max_position_deviation:.3g} m)"
        )


@dataclass
class Accuracy:
    """The paper's accuracy metric of a plan under its stabilising controller.

    `mse`: mean over the `samples` uniform times `t = 0, T/(samples-1), ..., T` (1001 by
    default: step T/1000) and over the inputs of `(u(t) - u*(t))^2`; None if the controller
    or the simulation failed (see `status`)."""

    mse: float | None
    status: str
    samples: int
    max_state_deviation: float | None
    max_position_deviation: float | None
    final_error: float | None
    final_position_error: float | None
    controller: Controller
    simulation: Simulation | None

    def __repr__(self) -> str:
        mse = "None" if self.mse is None else f"{self.mse:.4g}"
        return f"Accuracy(mse={mse}, status={self.status!r}, samples={self.samples})"


def position(model: Model, x: np.ndarray) -> np.ndarray:
    """Positions `(K, 2)` (planar; `(K, 3)` xyz for a model whose facts give a height, as
    the quadrotor's) of states `(K, nx)`; NaN for a model without a planar position."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    height = model.facts.height
    out = np.full((x.shape[0], 2 if height is None else 3), np.nan)
    good = np.all(np.isfinite(x), axis=1)
    if model.has_position and np.any(good):
        out[good, :2] = model.position(x[good])
    if height is not None:
        index, scale = height
        out[:, 2] = scale * x[:, index]
    return out


def _disturbances(disturbance: Any) -> tuple[Callable | None, Callable | None]:
    if disturbance is None:
        return None, None
    if callable(disturbance):
        return disturbance, None
    if isinstance(disturbance, dict):
        unknown = set(disturbance) - {"input", "state"}
        if unknown:
            raise ValueError(f"disturbance: unknown keys {sorted(unknown)}; allowed: input, state")
        return disturbance.get("input"), disturbance.get("state")
    raise TypeError("disturbance: expected a callable d(t) -> (nu,) or a dict of callables")


def simulate(
    sol: Any,
    controller: Controller | None = None,
    x0: Any = None,
    t_final: float | None = None,
    disturbance: Any = None,
    rtol: float = 1e-9,
    atol: float = 1e-9,
    model: Model | None = None,
    noise: Any = None,
    seed: int | None = None,
    samples: int = 1001,
    control_rate: float = 1000.0,
    max_deviation: float = 10.0,
    saturate: bool = True,
    replanner: Any = None,
    replan_every: float = 0.1,
    obstacles: Callable[[float], Any] | None = None,
) -> Simulation:
    """Simulates the plan `sol` on the nonlinear dynamics from `x0` (default: the plan's
    initial state) over `[0, t_final]` (default `T`; after `T` the reference holds `x*(T)`
    with the goal's equilibrium input, see `tvlqr.goal_input`).

    `controller=None` is open loop, `u = u*(t)`; otherwise `u = controller` law.
    `disturbance`: `d(t) -> (nu,)` added to the plant input, or `{"input": d_u, "state":
    d_x}` with `d_x(t) -> (nx,)` added to `xdot`. `model`: the plant (default the plan's
    model), e.g. `rt.Ballbot(params={"m_t": 20.0})` for model mismatch. `noise`: std (scalar
    or per state) of Gaussian measurement noise added to the state the controller sees,
    drawn (with `seed`) at `control_rate` Hz and held in between (closed loop only). The
    run stops as "diverged" when roll or pitch exceeds `FALL_ANGLE` or `||x - x*(t)||_inf`
    exceeds `max_deviation`. Outputs are sampled at `samples` uniform times. The reference
    is the controller's plan. With `saturate` (default) the commanded input is clipped to
    the problem's `input_bounds`, as a real actuator saturates; `saturate=False` applies it
    unclipped. Divergence is a status, never an exception.

    With `replanner` (an `rt.Replanner` whose latest plan is `sol`, made at its `t_plan`),
    the loop replans every `replan_every` seconds from the simulated state (and from
    `obstacles(t)`, the obstacles known at time t, if given) and tracks each plan with
    `tvlqr(plan)` (default weights) until the next; after a failed replan it tracks the last
    good plan, shifted (`Replanner.continuation`). `controller` must then be None, and
    `t_final` defaults to the first plan's `T`.
    """
    if replanner is not None:
        return _simulate_replanning(
            sol,
            replanner,
            replan_every,
            obstacles,
            controller,
            x0,
            t_final,
            disturbance,
            rtol=rtol,
            atol=atol,
            model=model,
            noise=noise,
            seed=seed,
            samples=samples,
            control_rate=control_rate,
            max_deviation=max_deviation,
            saturate=saturate,
        )
    if obstacles is not None:
        raise ValueError("obstacles: only with a replanner (a fixed plan cannot react to them)")
    plan_model: Model = sol.problem.model
    plant = plan_model if model is None else model
    if not isinstance(plant, Model) or (plant.nx, plant.nu) != (plan_model.nx, plan_model.nu):
        raise ValueError("model: expected a model of the same kind as the plan's")
    nx, nu = plan_model.nx, plan_model.nu
    T = float(sol.T)
    t_final = T if t_final is None else float(t_final)
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final: expected a finite positive duration, got {t_final}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise ValueError(f"samples: expected an integer >= 2, got {samples!r}")
    d_in, d_state = _disturbances(disturbance)
    x_start = as_float_array(sol.x[0] if x0 is None else x0, "x0").copy()
    if x_start.shape != (nx,) or not np.all(np.isfinite(x_start)):
        raise ValueError(f"x0: expected a finite state of shape ({nx},)")
    closed = controller is not None
    if closed and controller.status != "ok":
        return _empty(sol, x_start, samples, t_final, "controller_failed")
    if closed:
        plan_tab = controller.plan
    else:
        plan_tab = PlanTable(sol, plan_model)
    h, n = plan_tab.h, plan_tab.n
    parts = [plan_tab.coeffs("x"), plan_tab.coeffs("u")]
    if closed:
        parts.append(controller._K.coeffs)
        if controller.affine:
            parts.append(controller._k0.coeffs)
    affine = closed and controller.affine
    ik = nx + nu + nu * nx  # start of k0 in a track row
    track = Piecewise(h, np.concatenate(parts, axis=-1))
    # After T: hold x*(T) with the goal's equilibrium input and K(T).
    u_goal = controller.u_goal if closed else None
    if u_goal is None:
        u_goal = plan_goal_input(sol)
    v_hold = track(T).copy()
    v_hold[nx : nx + nu] = u_goal

    # Measurement noise, zero-order hold at control_rate.
    if noise is not None:
        std = as_float_array(noise, "noise")
        if std.shape not in ((), (nx,)) or not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ValueError(f"noise: expected a finite std >= 0, scalar or of shape ({nx},)")
        std = np.broadcast_to(std, (nx,))
        n_ticks = int(np.ceil(t_final * control_rate)) + 1
        noise_tab = np.random.default_rng(seed).standard_normal((n_ticks, nx)) * std
        ticks = np.arange(n_ticks) / control_rate
    else:
        noise_tab, ticks = None, np.zeros(0)
    use_noise = closed and noise_tab is not None

    core = plant._core
    tilt = list(plan_model.facts.tilt_states)
    bounds = getattr(sol.problem, "input_bounds", None) if saturate else None
    u_lo, u_hi = (None, None) if bounds is None else bounds

    def make_rhs(k: int, nz: np.ndarray | None) -> Callable:
        def rhs(t: float, x: np.ndarray) -> np.ndarray:
            v = v_hold if k < 0 else track.at(k, t)
            u = v[nx : nx + nu]
            if closed:
                e = v[:nx] - x if nz is None else v[:nx] - x - nz
                u = u + v[nx + nu : ik].reshape(nu, nx) @ e
                if affine and k >= 0:
                    u = u - v[ik:]
            if bounds is not None:
                u = np.clip(u, u_lo, u_hi)
            if d_in is not None:
                u = u + np.asarray(d_in(t), dtype=np.float64)
            xd = core.f(x.reshape(1, nx), u.reshape(1, nu))[0]
            if d_state is not None:
                xd = xd + np.asarray(d_state(t), dtype=np.float64)
            return xd

        return rhs

    def check(t: float, x: np.ndarray) -> bool:
        if tilt and np.max(np.abs(x[tilt])) > FALL_ANGLE:
            return False
        xs = v_hold[:nx] if t > T else track(t)[:nx]
        return bool(np.max(np.abs(x - xs)) <= max_deviation)

    cuts = np.arange(n + 1) * h
    cuts = cuts[cuts < t_final]
    if use_noise:
        cuts = np.union1d(cuts, ticks[ticks < t_final])
    cuts = np.append(cuts, t_final)
    cuts = cuts[np.r_[True, np.diff(cuts) > 1e-12 * max(1.0, t_final)]]
    cuts[-1] = t_final
    segments = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        mid = 0.5 * (a + b)
        k = -1 if a >= T else min(int(mid / h), n - 1)
        nz = noise_tab[min(int(mid * control_rate), len(noise_tab) - 1)] if use_noise else None
        segments.append((float(a), float(b), make_rhs(k, nz)))
    ts = np.linspace(0.0, t_final, samples)
    xs, x_end, how, fail, nfev = integrate_segments(segments, x_start, rtol, atol, check, t_eval=ts)
    status = {"ok": "ok", "check_failed": "diverged", "failed": "failed"}[how]
    t_end = t_final if fail is None else fail
    xs[ts > t_end] = np.nan
    xs[0] = x_start
    v = track(ts)
    v[ts > T] = v_hold
    x_plan, u_plan = v[:, :nx], v[:, nx : nx + nu]
    u = u_plan.copy()
    if closed:
        e = x_plan - xs
        if use_noise:
            e = e - noise_tab[np.minimum((ts * control_rate).astype(int), len(noise_tab) - 1)]
        u = u + np.einsum("kij,kj->ki", v[:, nx + nu : ik].reshape(-1, nu, nx), e)
        if affine:
            u[ts <= T] -= v[ts <= T, ik:]
    if bounds is not None:
        u = np.clip(u, u_lo, u_hi)
    return _finish(sol, ts, xs, u, x_plan, u_plan, status, fail, t_end, x_end, nfev, closed)


def _simulate_replanning(
    sol: Any,
    replanner: Any,
    replan_every: float,
    obstacles: Callable[[float], Any] | None,
    controller: Controller | None,
    x0: Any,
    t_final: float | None,
    disturbance: Any,
    samples: int,
    seed: int | None,
    **sim_kwargs: Any,
) -> Simulation:
    """`simulate` with replanning: windows of `replan_every` seconds, each tracking the plan
    made at its start with TVLQR; the windows' samples joined into one Simulation. Window
    `i` draws its measurement noise with `seed + i`."""
    if controller is not None:
        raise ValueError("controller: with a replanner, each plan gets its own tvlqr(plan)")
    if replanner.solution is not sol or replanner.t_plan is None:
        raise ValueError("sol: expected the replanner's latest plan (planner.solution)")
    if not (
        isinstance(replan_every, (int, float)) and np.isfinite(replan_every) and replan_every > 0
    ):
        raise ValueError(
            f"replan_every: expected a positive number of seconds, got {replan_every!r}"
        )
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise ValueError(f"samples: expected an integer >= 2, got {samples!r}")
    d_in, d_state = _disturbances(disturbance)
    t_start = float(replanner.t_plan)
    duration = float(sol.T) if t_final is None else float(t_final)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"t_final: expected a finite positive duration, got {t_final}")
    x = as_float_array(sol.x[0] if x0 is None else x0, "x0").copy()
    windows = int(np.ceil(duration / replan_every - 1e-9))
    per_window = max(2, int(np.ceil(samples / windows)) + 1)
    plan, first = sol, len(replanner.history)
    pieces: list[tuple[float, Simulation, Any]] = []
    for i in range(windows):
        t_now = t_start + i * replan_every
        if i > 0:
            known = None if obstacles is None else obstacles(t_now - t_start)
            plan = replanner.replan(t_now, x, obstacles=known)
            if not plan.success:
                plan = replanner.continuation(t_now, x)
        span = min(replan_every, duration - i * replan_every)
        offset = t_now - t_start

        def shifted(d: Callable | None, offset: float = offset) -> Callable | None:
            return None if d is None else (lambda t: d(t + offset))

        window = simulate(
            plan,
            tvlqr(plan, require_solved=False),
            x0=x,
            t_final=span,
            disturbance={"input": shifted(d_in), "state": shifted(d_state)}
            if d_in is not None or d_state is not None
            else None,
            samples=per_window,
            seed=None if seed is None else seed + i,
            **sim_kwargs,
        )
        pieces.append((offset, window, plan))
        if not window.ok:
            break
        x = window.x_end
    ts = np.concatenate(
        [o + w.t[: None if k == len(pieces) - 1 else -1] for k, (o, w, _) in enumerate(pieces)]
    )

    def joined(name: str) -> np.ndarray:
        return np.concatenate(
            [
                getattr(w, name)[: None if k == len(pieces) - 1 else -1]
                for k, (_, w, _) in enumerate(pieces)
            ]
        )

    offset, last, _ = pieces[-1]
    fail = None if last.failure_time is None else offset + last.failure_time
    status = last.status
    t_end = offset + last.t_end
    x_goal = plan_goal(sol)
    reached = status == "ok" and bool(np.all(np.isfinite(last.x_end)))
    model = sol.problem.model
    pe = position(model, last.x_end[None])[0] if reached else None
    pg = position(model, x_goal[None])[0]
    inf = float("inf")
    return Simulation(
        t=ts,
        x=joined("x"),
        u=joined("u"),
        x_plan=joined("x_plan"),
        u_plan=joined("u_plan"),
        status=status,
        failure_time=fail,
        t_end=float(t_end),
        x_end=last.x_end,
        final_error=float(np.max(np.abs(last.x_end - x_goal))) if reached else inf,
        final_plan_error=last.final_plan_error,
        final_position_error=float(np.linalg.norm(pe - pg)) if pe is not None else inf,
        max_position_deviation=float(np.nanmax([w.max_position_deviation for _, w, _ in pieces])),
        max_state_deviation=float(np.nanmax([w.max_state_deviation for _, w, _ in pieces])),
        position=joined("position"),
        nfev=sum(w.nfev for _, w, _ in pieces),
        closed_loop=True,
        replans=list(replanner.history[first:]),
        plans=[(offset, plan) for offset, _, plan in pieces],
    )


def _finish(
    sol: Any,
    ts: np.ndarray,
    xs: np.ndarray,
    u: np.ndarray,
    x_plan: np.ndarray,
    u_plan: np.ndarray,
    status: str,
    fail: float | None,
    t_end: float,
    x_end: np.ndarray,
    nfev: int,
    closed: bool,
) -> Simulation:
    model = sol.problem.model
    x_goal = plan_goal(sol)
    xe_plan = sol.interpolate(np.array([min(t_end, float(sol.T))]))[0][0]
    pos = position(model, xs)
    pos_plan = position(model, x_plan)
    with np.errstate(invalid="ignore"):
        dev = np.linalg.norm(pos - pos_plan, axis=1)
        sdev = np.max(np.abs(xs - x_plan), axis=1)
    reached = status == "ok" and bool(np.all(np.isfinite(x_end)))
    pe = position(model, x_end[None])[0] if reached else np.full(pos.shape[1], np.inf)
    pg = position(model, x_goal[None])[0]
    inf = float("inf")
    return Simulation(
        t=ts,
        x=xs,
        u=u,
        x_plan=x_plan,
        u_plan=u_plan,
        status=status,
        failure_time=fail,
        t_end=float(t_end),
        x_end=np.asarray(x_end, dtype=np.float64),
        final_error=float(np.max(np.abs(x_end - x_goal))) if reached else inf,
        final_plan_error=float(np.max(np.abs(x_end - xe_plan))) if reached else inf,
        final_position_error=float(np.linalg.norm(pe - pg)) if reached else inf,
        max_position_deviation=float(np.nanmax(dev)) if np.any(np.isfinite(dev)) else np.nan,
        max_state_deviation=float(np.nanmax(sdev)) if np.any(np.isfinite(sdev)) else np.nan,
        position=pos,
        nfev=nfev,
        closed_loop=closed,
    )


def _empty(sol: Any, x0: np.ndarray, samples: int, t_final: float, status: str) -> Simulation:
    model = sol.problem.model
    ts = np.linspace(0.0, t_final, samples)
    x_plan, u_plan = sol.interpolate(ts)
    xs = np.full((samples, model.nx), np.nan)
    us = np.full((samples, model.nu), np.nan)
    return _finish(sol, ts, xs, us, x_plan, u_plan, status, 0.0, 0.0, x0, 0, True)


def accuracy(
    sol: Any, controller: Controller | None = None, samples: int = 1001, **sim_kwargs: Any
) -> Accuracy:
    """The paper's accuracy metric: simulate `sol` under `controller` (default: `tvlqr(sol)`
    with its default weights) over `[0, T]` and take the MSE between the applied and the
    planned input on `samples` uniform times (`t = 0, T/1000, ..., T` for 1001), averaged
    over samples and inputs. `sim_kwargs` go to `simulate` (x0, model, noise, ...). A failed
    controller or simulation gives `mse = None` and its status; so does a plan whose solve
    failed (status "plan_not_solved"): its inputs are not a trajectory worth tracking."""
    ctrl = tvlqr(sol) if controller is None else controller
    if not getattr(sol, "success", True):
        return Accuracy(None, "plan_not_solved", samples, None, None, None, None, ctrl, None)
    if ctrl.status != "ok":
        return Accuracy(None, ctrl.status, samples, None, None, None, None, ctrl, None)
    sim_kwargs.pop("t_final", None)
    sim = simulate(sol, ctrl, samples=samples, **sim_kwargs)
    if sim.status != "ok":
        return Accuracy(None, sim.status, samples, None, None, None, None, ctrl, sim)
    mse = float(np.mean((sim.u - sim.u_plan) ** 2))
    return Accuracy(
        mse=mse,
        status="ok",
        samples=samples,
        max_state_deviation=sim.max_state_deviation,
        max_position_deviation=sim.max_position_deviation,
        final_error=sim.final_error,
        final_position_error=sim.final_position_error,
        controller=ctrl,
        simulation=sim,
    )


# The hardware experiment: parameter perturbations of the mismatch run (relative) and the
# measurement noise std per ballbot state (IMU-like for the torso, encoder-like for the ball).
MISMATCH: dict[str, float] = {
    "m_t": 1.05,
    "m_b": 0.97,
    "l": 1.04,
    "I_xx": 1.05,
    "I_yy": 0.95,
    "I_zz": 1.05,
    "I_b": 0.97,
}
SENSOR_NOISE = (1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e-2, 1e-3, 1e-2)


def hardware_experiment(seed: int = 0, nodes: int = 100) -> dict[str, Any]:
    """The paper's hardware run in simulation: plan the ballbot `two_obstacles` task with
    the `two_obstacles_bounds` preset's bounds and `T in [1, 7] s` (Hermite-Simpson, IPOPT,
    linear guess), stabilise with TVLQR and simulate (a) the nominal model and (b) a model
    with `MISMATCH` parameters and `SENSOR_NOISE` measurement noise (1 kHz, `seed`), plus
    the open loop for reference. Returns the plan and, per run ("open_loop", "nominal",
    "mismatch_noise"), its status, max xy deviation [m] and final errors."""
    from .problem import Problem
    from .solve import solve
    from .tasks import ballbot

    preset = ballbot("two_obstacles_bounds")
    prob = Problem(
        Ballbot(),
        preset.x_init,
        preset.x_goal,
        preset.Q,
        preset.R,
        t_bounds=(1.0, 7.0),
        obstacles=preset.obstacles,
        state_bounds=preset.state_bounds,
        input_bounds=preset.input_bounds,
        clearance=preset.clearance,
        terminal=preset.terminal,
        name="ballbot/hardware",
    )
    sol = solve(prob, scheme="hermite_simpson", nodes=nodes, solver="ipopt", init="linear")
    ctrl = tvlqr(sol)
    base = prob.model.params
    mismatch = Ballbot(params={k: base[k] * f for k, f in MISMATCH.items()})
    runs = {
        "open_loop": simulate(sol),
        "nominal": simulate(sol, ctrl),
        "mismatch_noise": simulate(sol, ctrl, model=mismatch, noise=SENSOR_NOISE, seed=seed),
    }
    out: dict[str, Any] = {
        "solution": sol,
        "controller": ctrl,
        "plan": {"status": sol.status, "success": sol.success, "T": sol.T, "J": sol.objective},
    }
    for name, sim in runs.items():
        out[name] = {
            "status": sim.status,
            "max_xy_deviation": sim.max_position_deviation,
            "final_position_error": sim.final_position_error,
            "final_error": sim.final_error,
            "simulation": sim,
        }
    return out


def bench_tvlqr(n_repeat: int = 5, nodes: int = 100, task: str = "one_obstacle") -> dict:
    """Times `tvlqr(sol)` + `accuracy(sol, ctrl)` (which simulates) for a ballbot
    Hermite-Simpson plan (solved once, untimed). Returns the times and the median [s]."""
    from .solve import solve
    from .tasks import ballbot

    sol = solve(ballbot(task), scheme="hermite_simpson", nodes=nodes, init="zero")
    times, mse = [], None
    for _ in range(n_repeat):
        t0 = time.perf_counter()
        acc = accuracy(sol, tvlqr(sol))
        times.append(time.perf_counter() - t0)
        mse = acc.mse
    return {"times": times, "median": statistics.median(times), "mse": mse, "nodes": nodes}


__all__ = [
    "Accuracy",
    "Simulation",
    "accuracy",
    "bench_tvlqr",
    "hardware_experiment",
    "position",
    "simulate",
]
