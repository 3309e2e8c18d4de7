"""The `rusttraj` command line."""

from __future__ import annotations

import argparse

import numpy as np

from .models import Ballbot


def _demo(_args: argparse.Namespace) -> int:
    model = Ballbot()
    a, b = model.jacobians(np.zeros(model.nx), np.zeros(model.nu))
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    print("ballbot upright equilibrium (x = 0, u = 0)")
    print("A = df/dx:")
    print(a)
    print("B = df/du:")
    print(b)
    eig = np.linalg.eigvals(a)
    unstable = np.sort(eig.real[eig.real > 1e-9])
    print("unstable eigenvalues (1/s):", ", ".join(f"{v:.6f}" for v in unstable))
    return 0


def _stabilise_and_plot(sol: object, out_dir: str) -> None:
    """TVLQR around the plan, closed- and open-loop simulation, figures into `out_dir`."""
    from pathlib import Path

    from . import plot
    from .simulate import accuracy, simulate
    from .tvlqr import tvlqr

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctrl = tvlqr(sol)
    acc = accuracy(sol, ctrl)
    open_loop = simulate(sol)
    mse = "n/a" if acc.mse is None else f"{acc.mse:.3e}"
    print(f"  TVLQR         {ctrl.status}; accuracy MSE (u - u*) {mse}")
    print(f"  closed loop   final error {acc.simulation.final_error:.2e} ({acc.simulation.status})")
    print(f"  open loop     final error {open_loop.final_error:.2e} ({open_loop.status})")
    plot.states(sol, path=out / "states.png")
    plot.controls(sol, path=out / "controls.png")
    plot.gains(ctrl, path=out / "gains.png")
    plot.path(
        sol, sim={"closed loop": acc.simulation, "open loop": open_loop}, path=out / "path.png"
    )
    print(f"  figures       {out}/states.png, controls.png, gains.png, path.png")


def _solve(args: argparse.Namespace) -> int:
    import json

    from .solve import solve
    from .tasks import by_name

    sol = solve(
        by_name(args.task),
        scheme=args.scheme,
        nodes=args.nodes,
        solver=args.solver,
        init=args.init,
        tol=args.tol,
    )
    print(sol.summary())
    if args.plot:
        _stabilise_and_plot(sol, args.plot)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(sol.to_dict(), fh)
        print(f"solution saved to {args.json}")
    return 0 if sol.success else 1


def _bench_solvers(args: argparse.Namespace) -> int:
    from .bench import format_table, solver_table

    rows = solver_table(solvers=args.solvers, nodes=args.nodes, repeats=args.repeats)
    print(format_table(rows))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `rusttraj` command."""
    parser = argparse.ArgumentParser(prog="rusttraj", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="print the ballbot's upright linearisation")
    demo.set_defaults(func=_demo)
    solve = sub.add_parser("solve", help="solve one task and print a summary")
    solve.add_argument(
        "task",
        help="ballbot/<goto|one_obstacle|two_obstacles|two_obstacles_bounds> or quadrotor/cylinder",
    )
    solve.add_argument(
        "--scheme", default="hermite_simpson", choices=["euler", "trapezoidal", "hermite_simpson"]
    )
    solve.add_argument("--nodes", type=int, default=100)
    solve.add_argument("--solver", default="ipopt", choices=["ipopt", "sqp"])
    solve.add_argument("--init", default="linear", choices=["zero", "linear"])
    solve.add_argument("--tol", type=float, default=1e-6)
    solve.add_argument("--json", help="save the solution (lossless JSON) to this file")
    solve.add_argument(
        "--plot", metavar="DIR", help="stabilise with TVLQR, simulate, and save figures to DIR"
    )
    solve.set_defaults(func=_solve)
    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="suite", required=True)
    solvers = bench_sub.add_parser(
        "solvers", help="median solve times of the paper's ballbot tasks, N = 100, linear init"
    )
    solvers.add_argument("--solvers", nargs="+", default=["ipopt"], choices=["ipopt", "sqp"])
    solvers.add_argument("--nodes", type=int, default=100)
    solvers.add_argument("--repeats", type=int, default=3)
    solvers.set_defaults(func=_bench_solvers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `rusttraj` command."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))
