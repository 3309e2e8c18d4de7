"""rusttraj: robot motion planning by direct transcription, with a Rust core.

import rusttraj as rt
prob = rt.tasks.ballbot("two_obstacles")
sol = rt.solve(prob, scheme="hermite_simpson", nodes=100, solver="ipopt", init="linear")
print(sol.summary())
"""

from . import entry_point, plot, tasks
from ._core import __version__
from .models import Ballbot, Model, Quadrotor
from .problem import Problem
from .replan import Replanner, ReplanStep
from .simulate import Accuracy, Simulation, accuracy, hardware_experiment, simulate
from .solution import Solution
from .solve import solve
from .tvlqr import Controller, tvlqr

__all__ = [
    "Accuracy",
    "Ballbot",
    "Controller",
    "Model",
    "Problem",
    "Quadrotor",
    "ReplanStep",
    "Replanner",
    "Simulation",
    "Solution",
    "__version__",
    "accuracy",
    "entry_point",
    "hardware_experiment",
    "plot",
    "simulate",
    "solve",
    "tasks",
    "tvlqr",
]
