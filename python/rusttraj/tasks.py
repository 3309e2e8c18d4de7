"""The paper's tasks as presets: `rt.tasks.ballbot("two_obstacles")`, `rt.tasks.quadrotor()`.

The definitions live in Rust (`crates/transcription/src/tasks.rs`); these return Python
`Problem` objects built from them.
"""

from __future__ import annotations

from . import _core
from .entry_point import is_entry_point, load_problem
from .models import BUILT_IN, Ballbot, Quadrotor
from .problem import Problem, ballbot_task, preset, quadrotor_task

BALLBOT_TASKS: tuple[str, ...] = tuple(_core.BALLBOT_TASKS)
QUADROTOR_TASKS: tuple[str, ...] = tuple(_core.QUADROTOR_TASKS)


def ballbot(name: str, model: Ballbot | None = None) -> Problem:
    """A ballbot task: goto | one_obstacle | two_obstacles | two_obstacles_bounds."""
    return ballbot_task(name, model)


def quadrotor(name: str = "cylinder", model: Quadrotor | None = None) -> Problem:
    """The quadrotor task: cylinder."""
    return quadrotor_task(name, model)


def by_name(spec: str, argument: str = "task") -> Problem:
    """`"ballbot/two_obstacles"` or `"quadrotor/cylinder"` as a Problem; a name with a ':'
    is an entry point `"module:function"` (`rt.entry_point.load_problem`), whose errors
    name `argument`."""
    if is_entry_point(spec):
        return load_problem(spec, argument)
    robot, _, task = spec.partition("/")
    if robot not in BUILT_IN:
        allowed = ", ".join(f"{name}/<task>" for name in BUILT_IN) + " or module:function"
        raise ValueError(f"{argument}: unknown robot {robot!r} in {spec!r}; allowed: {allowed}")
    model = BUILT_IN[robot]()
    names = model.task_names
    # A model with a single preset task may be named alone ("quadrotor").
    return preset(model, task or (names[0] if len(names) == 1 else task))
