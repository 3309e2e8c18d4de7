"""rusttraj: robot motion planning by direct transcription, with a Rust core.

import rusttraj as rt
prob = rt.tasks.ballbot("two_obstacles")
sol = rt.solve(prob, scheme="hermite_simpson", nodes=100, solver="ipopt", init="linear")
print(sol.summary())
"""

from . import tasks
from ._core import __version__
from .models import Ballbot, Model, Quadrotor
from .problem import Problem
from .solution import Solution
from .solve import solve

__all__ = [
    "Ballbot",
    "Model",
    "Problem",
    "Quadrotor",
    "Solution",
    "__version__",
    "solve",
    "tasks",
]
