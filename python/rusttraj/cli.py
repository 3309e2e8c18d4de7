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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `rusttraj` command."""
    parser = argparse.ArgumentParser(prog="rusttraj", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="print the ballbot's upright linearisation")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `rusttraj` command."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))
