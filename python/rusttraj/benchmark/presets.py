"""The paper's experiments as built-in specs: `paper` (the full study) and `quick` (a small
subset with the same experiment names, for CI and tests).

Experiment names, kinds and what the report makes of them:

- `goto` (trajectories): goto, Hermite-Simpson, linear init, SQP and IPOPT; figures of x,
  u and the TVLQR gains K from the SQP solution, or IPOPT's if the SQP failed.
- `time_lin_init`, `time_homo_init` (time_bars): solve time by task and solver,
  trapezoidal, linear and incremental init (b <- a, c <- b, d <- c).
- `nodes_sweep` (vs_nodes): one_obstacle, zero init, N = 10..200 step 5, three schemes,
  both solvers: runtime, TVLQR accuracy MSE and objective against N.
- `two_obstacles_init` (table): two_obstacles from the zero and the linear guess.
- `slalom_xy` (path): two_obstacles, Hermite-Simpson, IPOPT, planned vs simulated path.
- `quadrotor` (verification): the cylinder task, N = 50 and 75, both schemes and solvers.

Repeats: the timing experiments (goto, time_*, quadrotor, slalom_xy) take the median of
3 solves after a warm-up; the N sweep and the init table 1 (their figures are trends over
N, and a failed warm-up is never repeated anyway). Every solve has a time limit (a solve
over it is recorded as a failure with status "time_limit"): 60 s for both solvers in the N
sweep, so that a slow solve shows as a slow point on the figure rather than as a missing
one; 20-120 s elsewhere.
"""

from __future__ import annotations

from .spec import Experiment, Spec

BALLBOT = ("ballbot/goto", "ballbot/one_obstacle", "ballbot/two_obstacles")
BALLBOT_ALL = BALLBOT + ("ballbot/two_obstacles_bounds",)
BOTH_SCHEMES = ("trapezoidal", "hermite_simpson")
BOTH_SOLVERS = ("ipopt", "sqp")


def paper() -> Spec:
    """The full study of the paper (about 270 runs)."""
    return Spec(
        name="paper",
        experiments=(
            Experiment(
                name="goto",
                kind="trajectories",
                title="Optimal solution and stabiliser (goto, N = 100, Hermite-Simpson)",
                tasks=("ballbot/goto",),
                schemes=("hermite_simpson",),
                nodes=(100,),
                inits=("linear",),
                solvers=("sqp", "ipopt"),
                time_limit=120.0,
            ),
            Experiment(
                name="time_lin_init",
                kind="time_bars",
                title="Solve time by task, linear init (N = 100, trapezoidal)",
                tasks=BALLBOT_ALL,
                schemes=("trapezoidal",),
                nodes=(100,),
                inits=("linear",),
                solvers=BOTH_SOLVERS,
                time_limit=60.0,
            ),
            Experiment(
                name="time_homo_init",
                kind="time_bars",
                title="Solve time by task, incremental init (N = 100, trapezoidal)",
                tasks=BALLBOT_ALL[1:],
                schemes=("trapezoidal",),
                nodes=(100,),
                inits=("incremental",),
                solvers=BOTH_SOLVERS,
                init_from="time_lin_init",
                time_limit=60.0,
            ),
            Experiment(
                name="nodes_sweep",
                kind="vs_nodes",
                title="Integration scheme and solver against N (one_obstacle, zero init)",
                tasks=("ballbot/one_obstacle",),
                schemes=("trapezoidal", "hermite_simpson", "euler"),
                nodes=tuple(range(10, 201, 5)),
                inits=("zero",),
                solvers=BOTH_SOLVERS,
                repeats=1,
                accuracy=True,
                time_limit=60.0,
            ),
            Experiment(
                name="two_obstacles_init",
                kind="table",
                title="two_obstacles from the zero and the linear guess (N = 100)",
                tasks=("ballbot/two_obstacles",),
                schemes=BOTH_SCHEMES,
                nodes=(100,),
                inits=("zero", "linear"),
                solvers=BOTH_SOLVERS,
                repeats=1,
                time_limit=20.0,
            ),
            Experiment(
                name="slalom_xy",
                kind="path",
                title="two_obstacles: planned and simulated path (N = 100, Hermite-Simpson)",
                tasks=("ballbot/two_obstacles",),
                schemes=("hermite_simpson",),
                nodes=(100,),
                inits=("linear",),
                solvers=("ipopt",),
                accuracy=True,
                time_limit=60.0,
            ),
            Experiment(
                name="quadrotor",
                kind="verification",
                title="Verification on the quadrotor (cylinder, zero init)",
                tasks=("quadrotor/cylinder",),
                schemes=("hermite_simpson", "trapezoidal"),
                nodes=(50, 75),
                inits=("zero",),
                solvers=BOTH_SOLVERS,
                accuracy=True,
                time_limit=20.0,
            ),
        ),
    )


def quick() -> Spec:
    """The same experiments on small N with few repeats (about 30 runs, 1-2 minutes)."""
    return Spec(
        name="quick",
        experiments=(
            Experiment(
                name="goto",
                kind="trajectories",
                tasks=("ballbot/goto",),
                schemes=("hermite_simpson",),
                nodes=(30,),
                inits=("linear",),
                solvers=("sqp", "ipopt"),
                repeats=1,
                time_limit=5.0,
            ),
            Experiment(
                name="time_lin_init",
                kind="time_bars",
                tasks=BALLBOT,
                schemes=("trapezoidal",),
                nodes=(30,),
                inits=("linear",),
                solvers=BOTH_SOLVERS,
                repeats=1,
                time_limit=5.0,
            ),
            Experiment(
                name="time_homo_init",
                kind="time_bars",
                tasks=BALLBOT[1:],
                schemes=("trapezoidal",),
                nodes=(30,),
                inits=("incremental",),
                solvers=BOTH_SOLVERS,
                init_from="time_lin_init",
                repeats=1,
                time_limit=5.0,
            ),
            Experiment(
                name="nodes_sweep",
                kind="vs_nodes",
                tasks=("ballbot/one_obstacle",),
                schemes=BOTH_SCHEMES,
                nodes=(10, 20, 30),
                inits=("zero",),
                solvers=BOTH_SOLVERS,
                repeats=1,
                accuracy=True,
                time_limit=3.0,
            ),
            Experiment(
                name="two_obstacles_init",
                kind="table",
                tasks=("ballbot/two_obstacles",),
                schemes=("trapezoidal",),
                nodes=(30,),
                inits=("zero", "linear"),
                solvers=("ipopt",),
                repeats=1,
                time_limit=5.0,
            ),
            Experiment(
                name="slalom_xy",
                kind="path",
                tasks=("ballbot/two_obstacles",),
                schemes=("hermite_simpson",),
                nodes=(30,),
                inits=("linear",),
                solvers=("ipopt",),
                repeats=1,
                accuracy=True,
                time_limit=5.0,
            ),
            Experiment(
                name="quadrotor",
                kind="verification",
                tasks=("quadrotor/cylinder",),
                schemes=BOTH_SCHEMES,
                nodes=(20,),
                inits=("zero",),
                solvers=("ipopt",),
                repeats=1,
                time_limit=5.0,
            ),
        ),
    )


PRESETS = {"paper": paper, "quick": quick}
