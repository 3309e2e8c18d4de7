"""The benchmark NLPs written independently in CasADi (optional extra `rusttraj[peers]`):
the ballbot's dynamics symbolically (M, h, dV/dq, S(q) u, the Schur-complement solve),
the quadrotor's rigid-body dynamics with Z-Y-X Euler angles, and the transcription, with
rusttraj's variable layout and constraint-row order so that the NLPs can be compared row
by row."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..problem import Problem


def _rotation(r: Any, p: Any, y: Any) -> Any:
    sr, cr, sp, cp, sy, cy = ca.sin(r), ca.cos(r), ca.sin(p), ca.cos(p), ca.sin(y), ca.cos(y)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


def _solve3(m: Any, b: Any) -> Any:
    """`m^-1 b` for a symmetric 3x3 `m`, by the adjugate (closed form)."""
    adj = ca.SX(3, 3)
    for i in range(3):
        for j in range(3):
            rows = [k for k in range(3) if k != j]
            cols = [k for k in range(3) if k != i]
            minor = (
                m[rows[0], cols[0]] * m[rows[1], cols[1]]
                - m[rows[0], cols[1]] * m[rows[1], cols[0]]
            )
            adj[i, j] = (-1) ** (i + j) * minor
    det = m[0, 0] * adj[0, 0] + m[0, 1] * adj[1, 0] + m[0, 2] * adj[2, 0]
    return ca.mtimes(adj, b) / det


def ballbot_dynamics(params: dict[str, float]) -> ca.Function:
    """`f(x, u)` of the ballbot as a CasADi SX Function (docs/ballbot.md 4.1-4.3)."""
    x, u = ca.SX.sym("x", 10), ca.SX.sym("u", 3)
    p = params
    jx = p["I_xx"] + p["m_t"] * p["l"] ** 2
    jy = p["I_yy"] + p["m_t"] * p["l"] ** 2
    jz = p["I_zz"]
    c = (p["m_b"] + p["m_t"]) * p["r_b"] ** 2 + p["I_b"]
    mu = p["m_t"] * p["r_b"] * p["l"]
    gam = p["m_t"] * p["g"] * p["l"]
    kw = p["r_b"] / p["r_w"]
    r, dr, pt, dp, yw, dy = x[0], x[1], x[2], x[3], x[4], x[5]
    deta = ca.vertcat(dr, dp, dy)
    sr, cr, sp, cp = ca.sin(r), ca.cos(r), ca.sin(pt), ca.cos(pt)
    rot = _rotation(r, pt, yw)
    e = ca.vertcat(ca.horzcat(1, 0, -sp), ca.horzcat(0, cr, sr * cp), ca.horzcat(0, -sr, cr * cp))
    w = ca.mtimes(e, deta)
    a = ca.vertcat(
        -cp * dp * dy,
        -sr * dr * dp + (cr * cp * dr - sr * sp * dp) * dy,
        -cr * dr * dp - (sr * cp * dr + cr * sp * dp) * dy,
    )
    jm = ca.diag(ca.vertcat(jx, jy, jz))
    g = ca.vertcat(
        *[
            ca.horzcat(*[rot[i, 0] * e[1, j] - rot[i, 1] * e[0, j] for j in range(3)])
            for i in range(2)
        ]
    )
    m11 = ca.mtimes([e.T, jm, e])
    h_eta = ca.mtimes(e.T, ca.mtimes(jm, a) + ca.cross(w, ca.mtimes(jm, w)))
    v = ca.vertcat(a[1] + w[0] * w[2], -a[0] + w[1] * w[2], -(w[0] ** 2 + w[1] ** 2))
    h_th = mu * ca.mtimes(rot, v)[0:2]
    dv_eta = ca.vertcat(-gam * cp * sr, -gam * sp * cr, 0)
    s3 = math.sqrt(3.0) / 2
    amat = ca.DM([[1, -0.5, -0.5], [0, s3, -s3], [-1, -1, -1]]) / math.sqrt(2.0)
    tau_t = kw * ca.mtimes(amat, u)
    q_eta = ca.mtimes(e.T, tau_t)
    tau_bw = -ca.mtimes(rot, tau_t)
    q_th = ca.vertcat(tau_bw[1], -tau_bw[0])
    rhs_eta = q_eta - h_eta - dv_eta
    rhs_th = q_th - h_th
    # Schur complement of the ball block c I_2: (M11 - mu^2 G'G / c) eta_dd = ...
    schur = m11 - mu**2 * ca.mtimes(g.T, g) / c
    eta_dd = _solve3(schur, rhs_eta - mu * ca.mtimes(g.T, rhs_th) / c)
    th_dd = (rhs_th - mu * ca.mtimes(g, eta_dd)) / c
    xdot = ca.vertcat(dr, eta_dd[0], dp, eta_dd[1], dy, eta_dd[2], x[7], th_dd[0], x[9], th_dd[1])
    return ca.Function("f", [x, u], [xdot], ["x", "u"], ["xdot"])


def quadrotor_dynamics(params: dict[str, float]) -> ca.Function:
    """`f(x, u)` of the quadrotor as a CasADi SX Function: x = (p, phi/theta/psi, v,
    body rates), u = the four rotor thrusts in the "+" layout."""
    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 4)
    p = params
    sphi, cphi = ca.sin(x[3]), ca.cos(x[3])
    sth, cth = ca.sin(x[4]), ca.cos(x[4])
    spsi, cpsi = ca.sin(x[5]), ca.cos(x[5])
    wp, wq, wr = x[9], x[10], x[11]
    a = (((u[0] + u[1]) + u[2]) + u[3]) / p["m"]
    tau_x = (u[1] - u[3]) * p["L"]
    tau_y = (u[2] - u[0]) * p["L"]
    tau_z = (u[0] - u[1] + u[2] - u[3]) * p["c_M"]
    s_term = sphi * wq + cphi * wr
    xdot = ca.vertcat(
        x[6],
        x[7],
        x[8],
        wp + s_term * (sth / cth),
        cphi * wq - sphi * wr,
        s_term / cth,
        a * (cpsi * sth * cphi + spsi * sphi),
        a * (spsi * sth * cphi - cpsi * sphi),
        a * (cth * cphi) - p["g"],
        (wq * (p["Iyy"] - p["Izz"]) * wr + tau_x) / p["Ixx"],
        (wp * (p["Izz"] - p["Ixx"]) * wr + tau_y) / p["Iyy"],
        (wp * (p["Ixx"] - p["Iyy"]) * wq + tau_z) / p["Izz"],
    )
    return ca.Function("f", [x, u], [xdot], ["x", "u"], ["xdot"])


# The CasADi re-implementations of the built-in models, by model name (peer benchmarks).
DYNAMICS: dict[str, Callable[[dict[str, float]], ca.Function]] = {
    "ballbot": ballbot_dynamics,
    "quadrotor": quadrotor_dynamics,
}


def transcribe(problem: Problem, scheme: str, nodes: int, f: ca.Function) -> dict[str, Any]:
    """The NLP `{x, f, g}` of `problem` in rusttraj's layout `y = (x_0, u_0, ..., dT)` and
    row order (defects by interval, terminal state, obstacles by node). Only the paper's
    problem form: the diagonal cost and a fully fixed goal."""
    if problem.terms or np.any(np.isnan(problem.x_goal)):
        raise ValueError(
            "problem: the CasADi reference NLP covers the diagonal cost and a fixed goal only; "
            f"this problem has {', '.join(problem.terms) or 'free final states'}"
        )
    nx, nu = problem.model.nx, problem.model.nu
    y = ca.SX.sym("y", nodes * (nx + nu) + 1)
    xs = [y[k * (nx + nu) : k * (nx + nu) + nx] for k in range(nodes)]
    us = [y[k * (nx + nu) + nx : (k + 1) * (nx + nu)] for k in range(nodes)]
    dt = y[-1]
    q, r = ca.DM(problem.Q), ca.DM(problem.R)

    def psi(xk: Any, uk: Any) -> Any:
        return ca.dot(q, xk**2) + ca.dot(r, uk**2)

    fs = [f(xs[k], us[k]) for k in range(nodes)]
    defects, cost = [], 0
    for k in range(nodes - 1):
        if scheme == "euler":
            defects.append(xs[k + 1] - xs[k] - dt * fs[k])
            cost += dt * psi(xs[k], us[k])
        elif scheme == "trapezoidal":
            defects.append(xs[k + 1] - xs[k] - dt / 2 * (fs[k] + fs[k + 1]))
            cost += dt / 2 * (psi(xs[k], us[k]) + psi(xs[k + 1], us[k + 1]))
        else:
            xc = (xs[k] + xs[k + 1]) / 2 + dt / 8 * (fs[k] - fs[k + 1])
            uc = (us[k] + us[k + 1]) / 2
            fc = f(xc, uc)
            defects.append(xs[k + 1] - xs[k] - dt / 6 * (fs[k] + 4 * fc + fs[k + 1]))
            cost += dt / 6 * (psi(xs[k], us[k]) + 4 * psi(xc, uc) + psi(xs[k + 1], us[k + 1]))
    rows = defects + ([xs[-1] - ca.DM(problem.x_goal)] if problem.terminal == "constraint" else [])
    (ix, sx), (iy, sy) = problem.model._core.planar_position()
    for k in range(nodes):
        for cx, cy, _ in problem.obstacles:
            rows.append((sx * xs[k][ix] - cx) ** 2 + (sy * xs[k][iy] - cy) ** 2)
    return {"x": y, "f": cost, "g": ca.vertcat(*rows)}


def check_transcription(nlp: dict[str, Any], tr: Any, points: list[np.ndarray]) -> float:
    """Largest relative difference of objective and constraints between the CasADi NLP and
    rusttraj's at `points`."""
    fun = ca.Function("nlp", [nlp["x"]], [nlp["f"], nlp["g"]])
    worst = 0.0
    for y in points:
        jf, g = fun(y)
        g_rt = np.zeros(tr.m)
        tr.constraints(y, g_rt)
        pairs = [(float(jf), float(tr.objective(y)))] + list(
            zip(np.asarray(g).ravel(), g_rt, strict=True)
        )
        for a, b in pairs:
            worst = max(worst, abs(a - b) / max(1.0, abs(b)))
    return worst
