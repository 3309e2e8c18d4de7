"""A unicycle (differential-drive car) parks between two obstacles: it starts at rest at
the origin facing +x, drives around a third obstacle that blocks the straight way, and
ends at rest in the gap between the two, facing +y. The model is a few lines of CasADi;
everything else is rusttraj."""

import casadi as ca
import numpy as np

import rusttraj as rt

GOAL = [3.0, 2.0, np.pi / 2, 0.0]  # in the gap, facing +y, at rest
# (cx, cy, radius): either side of the gap, and one on the straight way there
OBSTACLES = [(2.2, 2.0, 0.4), (3.8, 2.0, 0.4), (1.5, 0.9, 0.4)]
CLEARANCE = 0.25  # the car's half width plus a margin


def unicycle(x: ca.SX, u: ca.SX) -> ca.SX:
    """x = (px, py, heading, speed), u = (acceleration, turn rate)."""
    return ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), u[1], u[0])


def plan(solver: str = "ipopt") -> rt.Solution:
    car = rt.Model.from_casadi(
        unicycle,
        nx=4,
        nu=2,
        name="unicycle",
        state_names=["px", "py", "heading", "v"],
        input_names=["a", "omega"],
        planar_position=((0, 1.0), (1, 1.0)),
    )
    problem = rt.Problem(
        car,
        x_init=[0, 0, 0, 0],
        x_goal=GOAL,
        Q=[0, 0, 0, 0.1],
        R=[1.0, 1.0],
        t_bounds=(2.0, 8.0),
        obstacles=OBSTACLES,
        clearance=CLEARANCE,
        input_bounds=([-2.0, -1.5], [2.0, 1.5]),
        name="unicycle/parking",
    )
    return rt.solve(problem, scheme="hermite_simpson", nodes=40, init="linear", solver=solver)


if __name__ == "__main__":
    sol = plan()
    print(sol.summary())
    gaps = [np.min(np.hypot(sol.x[:, 0] - cx, sol.x[:, 1] - cy)) - r for cx, cy, r in OBSTACLES]
    print("closest approach to each obstacle's edge [m]:", np.round(gaps, 3))
