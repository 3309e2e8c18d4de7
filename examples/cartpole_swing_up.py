"""Cart-pole swing-up: a pole hanging from a cart is swung up to balance upright in 2 s,
with the cart force limited to 20 N. The model is written with CasADi expressions (its
physical constants as named parameters) and evaluated in Rust."""

import casadi as ca
import numpy as np

import rusttraj as rt

PARAMS = {"m_cart": 1.0, "m_pole": 0.3, "length": 0.5, "g": 9.81}


def cartpole(x: ca.SX, u: ca.SX, p: dict[str, ca.SX]) -> ca.SX:
    """x = (cart position, pole angle (0 = hanging down), their rates), u = (force,)."""
    th, v, w = x[1], x[2], x[3]
    s, c = ca.sin(th), ca.cos(th)
    mc, mp, length, g = p["m_cart"], p["m_pole"], p["length"], p["g"]
    den = mc + mp * s**2
    acc = (u[0] + mp * s * (length * w**2 + g * c)) / den
    alpha = -(u[0] * c + mp * length * w**2 * c * s + (mc + mp) * g * s) / (length * den)
    return ca.vertcat(v, w, acc, alpha)


def model() -> rt.Model:
    return rt.Model.from_casadi(
        cartpole,
        nx=4,
        nu=1,
        name="cartpole",
        state_names=["p", "th", "v", "w"],
        input_names=["F"],
        params=PARAMS,
    )


def plan(solver: str = "ipopt") -> rt.Solution:
    problem = rt.Problem(
        model(),
        x_init=[0, 0, 0, 0],
        x_goal=[0, np.pi, 0, 0],
        Q=[1.0, 1.0, 0.1, 0.1],
        R=[0.1],
        t_bounds=(2.0, 2.0),
        state_bounds=([-1.0, -10, -10, -10], [1.0, 10, 10, 10]),
        input_bounds=([-20.0], [20.0]),
        name="cartpole/swing_up",
    )
    return rt.solve(problem, scheme="hermite_simpson", nodes=40, init="linear", solver=solver)


if __name__ == "__main__":
    sol = plan()
    print(sol.summary())
    ctrl = rt.tvlqr(sol)
    sim = rt.simulate(sol, ctrl, model=model().with_params({"m_pole": 0.33}))
    print(f"closed loop with a 10 % heavier pole: {sim.status}, final error {sim.final_error:.2e}")
