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
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(sol.to_dict(), fh)
        print(f"solution saved to {args.json}")
    return 0 if sol.success else 1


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
    solve.set_defaults(func=_solve)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `rusttraj` command."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))
