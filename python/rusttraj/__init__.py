"""rusttraj: robot motion planning by direct transcription, with a Rust core.

import rusttraj as rt
m = rt.Ballbot()
A, B = m.jacobians(np.zeros(10), np.zeros(3))
"""

from ._core import __version__
from .models import Ballbot, Model, Quadrotor

__all__ = ["Ballbot", "Model", "Quadrotor", "__version__"]
