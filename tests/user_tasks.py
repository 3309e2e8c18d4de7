"""A user's own model and task, named by entry points in the tests
(`user_tasks:point_mass`), as a benchmark spec or `rusttraj solve` names them; and entry
points that are not problems, for the errors."""

import casadi as ca

import rusttraj as rt

NOT_A_FUNCTION = 3


def point_mass() -> rt.Problem:
    """A point mass in the plane, x = (px, py, vx, vy), u = (ax, ay), from rest at the
    origin to rest at (2, 0), around an obstacle just above the straight line."""
    model = rt.Model.from_casadi(
        lambda x, u: ca.vertcat(x[2], x[3], u[0], u[1]),
        nx=4,
        nu=2,
        name="point_mass",
        state_names=["px", "py", "vx", "vy"],
        input_names=["ax", "ay"],
        planar_position=((0, 1.0), (1, 1.0)),
        state_units=["m", "m", "m/s", "m/s"],
        input_units=["m/s^2", "m/s^2"],
    )
    return rt.Problem(
        model,
        x_init=[0, 0, 0, 0],
        x_goal=[2, 0, 0, 0],
        Q=[0, 0, 0.1, 0.1],
        R=[1.0, 1.0],
        t_bounds=(1.0, 3.0),
        obstacles=[(1.0, 0.05, 0.3)],
        input_bounds=([-4.0, -4.0], [4.0, 4.0]),
        name="point_mass/around",
    )


def not_a_problem() -> int:
    return 42


def fails() -> rt.Problem:
    raise RuntimeError("no model today")
