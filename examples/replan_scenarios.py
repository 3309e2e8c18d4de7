"""The ballbot's one_obstacle task in closed loop: a plan made once and tracked by TVLQR
against the same plan re-made every `REPLAN_EVERY` seconds by the SQP Replanner, in four
scenarios: a push mid-task, an obstacle that moves, an obstacle that appears, and a push
on a plant whose mass and height differ from the model's. Prints, per scenario and loop,
the final distance to the goal, the smallest clearance to the obstacles' keep-out circles
(negative: inside) and the replans' iterations and times."""

import statistics
from collections.abc import Callable
from typing import Any

import numpy as np

import rusttraj as rt

NODES = 30
REPLAN_EVERY = 0.25
PUSH = 0.2  # [rad/s] added to the roll rate over 0.1 s at t = 1 s


def push(task: rt.Problem) -> Callable[[float], np.ndarray]:
    roll_rate = task.model.state_names.index("dphi_r")

    def d(t: float) -> np.ndarray:
        out = np.zeros(task.model.nx)
        out[roll_rate] = PUSH / 0.1 if 1.0 <= t < 1.1 else 0.0
        return out

    return d


def scenarios(task: rt.Problem, plan: rt.Solution) -> dict[str, dict[str, Any]]:
    """Per scenario: the simulate keywords and the obstacles in force after t = 1 s."""
    cx, cy, rho = task.obstacles[0]
    moved = [(cx + 0.1, cy, rho)]
    px, py = rt.simulate(plan, rt.tvlqr(plan)).position[500]  # where the plan is at T / 2
    appeared = [*task.obstacles, (px, py + 0.05, 0.1)]
    plant = rt.Ballbot(
        params={"m_t": 1.05 * task.model.params["m_t"], "l": 1.04 * task.model.params["l"]}
    )
    return {
        "push": {"kw": {"disturbance": {"state": push(task)}}, "obstacles": task.obstacles},
        "obstacle moves 10 cm": {"see": moved, "kw": {}, "obstacles": moved},
        "obstacle appears": {"see": appeared, "kw": {}, "obstacles": appeared},
        "push, model mismatch": {
            "kw": {"disturbance": {"state": push(task)}, "model": plant},
            "obstacles": task.obstacles,
        },
    }


def clearance(sim: Any, obstacles: list[tuple[float, float, float]], margin: float) -> float:
    after = sim.t >= 1.0
    return min(
        float(np.min(np.hypot(*(sim.position[after] - (ox, oy)).T))) - rho - margin
        for ox, oy, rho in obstacles
    )


def main() -> list[dict[str, Any]]:
    task = rt.tasks.ballbot("one_obstacle")
    rows = []
    reference = rt.Replanner(task, nodes=NODES, solver="sqp").replan(0.0, task.x_init)
    for name, case in scenarios(task, reference).items():
        planner = rt.Replanner(task, nodes=NODES, solver="sqp")
        plan = planner.replan(0.0, task.x_init)
        once = rt.simulate(plan, rt.tvlqr(plan), **case["kw"])
        see = case.get("see")
        loop = rt.simulate(
            plan,
            replanner=planner,
            replan_every=REPLAN_EVERY,
            obstacles=(lambda t, s=see: s if t >= 1.0 else None) if see else None,
            **case["kw"],
        )
        for label, sim in (("plan once + TVLQR", once), ("replanning", loop)):
            steps = sim.replans
            rows.append(
                {
                    "scenario": name,
                    "loop": label,
                    "status": sim.status,
                    "goal error m": sim.final_position_error,
                    "clearance m": clearance(sim, case["obstacles"], task.clearance),
                    "replans ok": f"{sum(r.success for r in steps)}/{len(steps)}" if steps else "",
                    "iter (median)": statistics.median(r.iterations for r in steps)
                    if steps
                    else "",
                }
            )
    return rows


if __name__ == "__main__":
    rows = main()
    print("| " + " | ".join(rows[0]) + " |")
    print("|" + "---|" * len(rows[0]))
    for r in rows:
        cells = [f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()]
        print("| " + " | ".join(cells) + " |")
