"""The brachistochrone: the curve of fastest descent. A bead slides without friction
under gravity from (0, 10) at rest to x = 10, y = 5, steered by the angle theta of its
path; its final speed is free. The model and the minimum-time cost are a few lines of
CasADi; everything else is rusttraj. The known optimum of this setup is T* = 1.8016 s."""

import casadi as ca
import numpy as np

import rusttraj as rt

G = 9.80665  # [m/s^2]
T_STAR = 1.8016  # [s], the known minimum time
START = [0.0, 10.0, 0.0]  # x, y [m], v [m/s]
GOAL = [10.0, 5.0, np.nan]  # the final speed is free


def slide(s: ca.SX, u: ca.SX) -> ca.SX:
    """s = (x, y, v), u = (theta,): theta is the path's angle from straight down."""
    v, theta = s[2], u[0]
    return ca.vertcat(v * ca.sin(theta), -v * ca.cos(theta), G * ca.cos(theta))


def plan(solver: str = "ipopt", nodes: int = 50) -> rt.Solution:
    bead = rt.Model.from_casadi(
        slide,
        nx=3,
        nu=1,
        name="brachistochrone",
        state_names=["x", "y", "v"],
        input_names=["theta"],
        state_units=["m", "m", "m/s"],
        input_units=["rad"],
        planar_position=((0, 1.0), (1, 1.0)),
    )
    problem = rt.Problem(
        bead,
        x_init=START,
        x_goal=GOAL,
        terminal_cost=lambda x, T: T,  # minimum time
        t_bounds=(0.5, 10.0),
        input_bounds=([0.0], [np.pi]),
        name="brachistochrone",
    )
    return rt.solve(problem, scheme="hermite_simpson", nodes=nodes, init="linear", solver=solver)


if __name__ == "__main__":
    sol = plan()
    print(sol.summary())
    print(f"T = {sol.T:.6f} s (known optimum {T_STAR} s), final speed {sol.x[-1, 2]:.4f} m/s")
