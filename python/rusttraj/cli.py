"""The `rusttraj` command line."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import NoReturn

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
    from . import plot
    from .simulate import accuracy, simulate
    from .tvlqr import tvlqr

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctrl = tvlqr(sol)
    acc = accuracy(sol, ctrl)
    open_loop = simulate(sol)
    mse = "n/a" if acc.mse is None else f"{acc.mse:.3e}"
    print(f"  TVLQR         {ctrl.status}; accuracy MSE (u - u*) {mse} ({acc.status})")
    if acc.simulation is not None:
        sim = acc.simulation
        print(f"  closed loop   final error {sim.final_error:.2e} ({sim.status})")
    print(f"  open loop     final error {open_loop.final_error:.2e} ({open_loop.status})")
    plot.states(sol, path=out / "states.png")
    plot.controls(sol, path=out / "controls.png")
    plot.gains(ctrl, path=out / "gains.png")
    runs = {"open loop": open_loop}
    if acc.simulation is not None:
        runs = {"closed loop": acc.simulation, **runs}
    figures = ["states.png", "controls.png", "gains.png"]
    if sol.problem.model.has_position:
        plot.path(sol, sim=runs, path=out / "path.png")
        figures.append("path.png")
    print(f"  figures       {out}/" + ", ".join(figures))


# The SQP's globalisations and Hessian convexifications, as its `globalization` and
# `convexification` options name them (the benchmarks compare them).
GLOBALIZATIONS = ["funnel", "merit", "filter", "trust_region"]
CONVEXIFICATIONS = ["augmented", "inertia", "gershgorin", "kkt_inertia"]

# What `rusttraj solve --verbose` sets per solver.
VERBOSE_OPTIONS: dict[str, dict[str, object]] = {
    "ipopt": {"print_level": 5},
    "sqp": {"verbose": True},
}


def _option(text: str) -> tuple[str, object]:
    """`KEY=VALUE` of `--options`: VALUE as an int, a float, true/false, else a string."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    value: object = raw
    if raw.lower() in ("true", "false"):
        value = raw.lower() == "true"
    else:
        for convert in (int, float):
            try:
                value = convert(raw)
                break
            except ValueError:
                continue
    return key, value


def _check_writable(path: str, what: str) -> None:
    """OSError unless a file `path` can be created (checked before a long solve)."""
    p = Path(path)
    if p.is_dir():
        raise OSError(f"{what} {path}: is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OSError(f"{what} {path}: no such directory {parent}")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise OSError(f"{what} {path}: not writable")


def _solve(args: argparse.Namespace) -> int:
    import json

    from .solve import solve
    from .tasks import by_name

    problem = by_name(args.task)
    if args.json:
        _check_writable(args.json, "--json")
    if args.plot:
        Path(args.plot).mkdir(parents=True, exist_ok=True)
        _check_writable(str(Path(args.plot) / "states.png"), "--plot")
    options = dict(VERBOSE_OPTIONS[args.solver]) if args.verbose else {}
    for key, value in args.options or []:
        if key in ("tol", "max_iter"):
            raise ValueError(f"--options {key}=...: use --{key.replace('_', '-')} instead")
        options[key] = value
    sol = solve(
        problem,
        scheme=args.scheme,
        nodes=args.nodes,
        solver=args.solver,
        init=args.init,
        tol=args.tol,
        max_iter=args.max_iter,
        options=options,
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
    from .benchmark.solvers import format_table, solver_table

    rows = solver_table(solvers=args.solvers, nodes=args.nodes, repeats=args.repeats)
    print(format_table(rows))
    return 0


def _bench_sqp(args: argparse.Namespace) -> int:
    from .benchmark import sqp_ratios

    cases = sqp_ratios.default_cases(
        nodes=args.nodes, schemes=args.schemes, quadrotor_nodes=args.quadrotor_nodes
    )
    variants = [("globalization", name) for name in args.globalization or []] + [
        ("convexification", name) for name in args.convexification or []
    ]
    rows_by_name: dict[str, list[dict[str, object]]] = {}
    for option, name in variants or [(None, None)]:
        rows = sqp_ratios.compare(
            cases,
            repeats=args.repeats,
            sqp_time_limit=args.time_limit,
            progress=lambda what: print(what, file=sys.stderr, flush=True),
            sqp_options={option: name} if option else None,
        )
        if option:
            print(f"\n{option} = {name}\n")
            rows_by_name[name] = rows
        print(sqp_ratios.format_table(rows))
    if len(rows_by_name) > 1:
        print("\nSQP iterations and SQP/IPOPT time ratio by SQP option:\n")
        print(sqp_ratios.format_globalizations(rows_by_name))
    return 0


def _bench_ipopt_options(args: argparse.Namespace) -> int:
    import json

    from .benchmark import ipopt_options as m

    cases = m.preset_cases(args.stride)
    wanted = set(args.sets) or set(m.SET_NAMES)
    unknown = wanted - set(m.SET_NAMES)
    if unknown:
        return _fail(f"--sets: unknown {sorted(unknown)}; allowed: {list(m.SET_NAMES)}")
    sets = [s for s in m.OPTION_SETS if s.name == "defaults" or s.name in wanted]
    rows = m.measure(
        cases, args.libraries, sets, progress=lambda what: print(what, file=sys.stderr, flush=True)
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    print(m.format_table(m.summary(rows)))
    return 0


def _bench_replan(args: argparse.Namespace) -> int:
    from .benchmark.replan import (
        FULL_TASKS,
        closed_loop_table,
        format_closed_loop,
        format_table,
        replan_table,
    )

    full = args.full
    sqp_options = {"convexification": args.convexification} if args.convexification else None
    rows = replan_table(
        tasks=args.tasks or (FULL_TASKS if full else ["ballbot/one_obstacle"]),
        nodes=args.nodes or ([25, 50, 100] if full else [50]),
        solvers=args.solvers,
        scheme=args.scheme,
        moves=args.moves or (50 if full else 20),
        distance=args.distance,
        push=args.push,
        push_state=args.push_state,
        scenarios=args.scenarios,
        seed=args.seed,
        sqp_options=sqp_options,
    )
    print(format_table(rows))
    if args.replan_every > 0:
        print()
        loop = closed_loop_table(
            solvers=args.solvers,
            replan_every=args.replan_every,
            push=args.push,
            push_state=args.push_state,
            scheme=args.scheme,
            sqp_options=sqp_options,
        )
        print(format_closed_loop(loop))
    return 0


def _fail(message: str) -> int:
    print(f"rusttraj: error: {message}", file=sys.stderr)
    return 2


def _terminate(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def _print_plan(rows: list[tuple[str, int, int]]) -> None:
    for name, total, stored in rows:
        print(f"{name:24s} {total:5d} runs, {stored:5d} stored, {total - stored:5d} to run")
    print(f"{'total':24s} {sum(r[1] for r in rows):5d} runs")


def _bench_study(args: argparse.Namespace) -> int:
    from .benchmark import SpecError, StoreError, load_spec, plan, presets, run_study, write_report

    signal.signal(signal.SIGTERM, _terminate)
    try:
        spec = load_spec(args.spec) if args.suite == "run" else presets.PRESETS[args.suite]()
        if args.dry_run:
            _print_plan(plan(spec, args.out, args.repeats))
            return 0
        result = run_study(spec, args.out, args.jobs, args.scheduler, args.repeats)
    except KeyboardInterrupt:
        print(f"\ninterrupted; finished runs are in {args.out}: re-run to resume", file=sys.stderr)
        return 130
    except (SpecError, StoreError, RuntimeError) as exc:
        return _fail(str(exc))
    print(
        f"{spec.name}: {result.planned} runs, {result.skipped} already stored, "
        f"{result.executed} run now ({result.failed} failed) in {result.wall_time:.1f} s; "
        f"store {result.directory / 'results.sqlite'}"
    )
    if not args.no_report:
        md, page = write_report(args.out)
        print(f"report {md} and {page}")
    return 0


def _bench_peers(args: argparse.Namespace) -> int:
    from .benchmark import peers

    if not peers.available():
        return _fail(peers.INSTALL_HINT)
    rows = peers.compare(
        tasks=args.tasks,
        schemes=tuple(args.schemes),
        nodes=args.nodes,
        quadrotor_nodes=args.quadrotor_nodes,
        repeats=args.repeats,
        solvers=tuple(args.solvers),
        ipopt_variants={v: dict(_option(kv) for kv in v.split(",")) for v in args.ipopt_variants},
    )
    print(peers.format_table(rows))
    return 0 if all(r["same_objective"] for r in rows) else 1


def _bench_user_model(args: argparse.Namespace) -> int:
    from .benchmark import user_model

    try:
        text = user_model.report(repeats=args.repeats)
    except ImportError as exc:
        return _fail(f"{exc}; the user-model path needs: pip install 'rusttraj[casadi]'")
    print(text)
    return 0


def _report(args: argparse.Namespace) -> int:
    from .benchmark import StoreError, write_report

    try:
        md, page = write_report(args.dir)
    except StoreError as exc:
        return _fail(str(exc))
    print(f"report {md} and {page}")
    return 0


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def _study_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", required=True, metavar="DIR", help="study directory (store, figures, report)"
    )
    p.add_argument("--jobs", type=_positive, help="worker processes (default: all cores)")
    p.add_argument(
        "--repeats",
        type=_positive,
        help="timed solves per run after the warm-up (default: as the spec says)",
    )
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on this dask.distributed scheduler instead"
    )
    p.add_argument("--no-report", action="store_true", help="do not build the report afterwards")
    p.add_argument("--dry-run", action="store_true", help="print the runs per experiment and exit")
    p.set_defaults(func=_bench_study)


class _Parser(argparse.ArgumentParser):
    """Argument errors as one `rusttraj: error:` line with exit code 2, like all errors."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"rusttraj: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `rusttraj` command."""
    parser = _Parser(prog="rusttraj", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="print the ballbot's upright linearisation")
    demo.set_defaults(func=_demo)
    solve = sub.add_parser("solve", help="solve one task and print a summary")
    solve.add_argument(
        "task",
        help="ballbot/<goto|one_obstacle|two_obstacles|two_obstacles_bounds>, quadrotor/cylinder "
        "or module:function (a function returning an rt.Problem)",
    )
    solve.add_argument(
        "--scheme", default="hermite_simpson", choices=["euler", "trapezoidal", "hermite_simpson"]
    )
    solve.add_argument("--nodes", type=int, default=100)
    solve.add_argument("--solver", default="ipopt", choices=["ipopt", "sqp"])
    solve.add_argument("--init", default="linear", choices=["zero", "linear"])
    solve.add_argument("--tol", type=float, default=1e-6)
    solve.add_argument(
        "--max-iter",
        type=_positive,
        help="iteration limit (default: 3000 for IPOPT, 1000 major iterations for the SQP)",
    )
    solve.add_argument(
        "--options",
        nargs="+",
        type=_option,
        metavar="KEY=VALUE",
        help="solver options, e.g. mu_strategy=adaptive (IPOPT) or hessian=bfgs (SQP); "
        "numbers and true/false are converted",
    )
    solve.add_argument(
        "--verbose",
        action="store_true",
        help="print the solver's iterations (IPOPT print_level 5, SQP verbose)",
    )
    solve.add_argument("--json", help="save the solution (lossless JSON) to this file")
    solve.add_argument(
        "--plot", metavar="DIR", help="stabilise with TVLQR, simulate, and save figures to DIR"
    )
    solve.set_defaults(func=_solve)
    bench = sub.add_parser(
        "bench", help="benchmark studies (paper, quick, run SPEC), solver timings and peers"
    )
    bench_sub = bench.add_subparsers(dest="suite", required=True)
    paper = bench_sub.add_parser("paper", help="the paper's full study (about 270 runs)")
    _study_arguments(paper)
    quick = bench_sub.add_parser("quick", help="a small subset of the study (1-2 minutes)")
    _study_arguments(quick)
    from .benchmark import spec as spec_format

    run = bench_sub.add_parser(
        "run",
        help="a sweep from a TOML spec",
        description=spec_format.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("spec", metavar="SPEC.toml", help="the sweep: experiments as [[experiment]]")
    _study_arguments(run)
    solvers = bench_sub.add_parser(
        "solvers", help="median solve times of the paper's ballbot tasks, N = 100, linear init"
    )
    solvers.add_argument("--solvers", nargs="+", default=["ipopt"], choices=["ipopt", "sqp"])
    solvers.add_argument("--nodes", type=int, default=100)
    solvers.add_argument("--repeats", type=_positive, default=3)
    solvers.set_defaults(func=_bench_solvers)
    sqp = bench_sub.add_parser(
        "sqp",
        help="the SQP against IPOPT on the same NLPs, as ratios, with the SQP's failures",
    )
    sqp.add_argument("--nodes", type=int, default=100, help="ballbot nodes")
    sqp.add_argument("--quadrotor-nodes", type=int, nargs="*", default=[50, 75])
    sqp.add_argument(
        "--schemes",
        nargs="+",
        default=["hermite_simpson", "trapezoidal"],
        choices=["euler", "trapezoidal", "hermite_simpson"],
    )
    sqp.add_argument("--repeats", type=_positive, default=3)
    sqp.add_argument("--time-limit", type=float, default=120.0, help="per SQP solve [s]")
    sqp.add_argument(
        "--globalization",
        nargs="+",
        choices=GLOBALIZATIONS,
        help="run the cases once per SQP globalisation given and compare them (default: "
        "the SQP's default only)",
    )
    sqp.add_argument(
        "--convexification",
        nargs="+",
        choices=CONVEXIFICATIONS,
        help="run the cases once per Hessian convexification given and compare them "
        "(after the --globalization runs, if any)",
    )
    sqp.set_defaults(func=_bench_sqp)
    replan = bench_sub.add_parser(
        "replan",
        help="cold against warm re-solves after obstacle moves and pushes, and a replanning "
        "closed loop",
    )
    replan.add_argument(
        "--full",
        action="store_true",
        help="the whole grid: ballbot one_obstacle and two_obstacles and the quadrotor, "
        "N = 25 50 100, 50 changes (default: ballbot/one_obstacle, N = 50, 20 changes)",
    )
    replan.add_argument("--tasks", nargs="+", metavar="TASK")
    replan.add_argument("--nodes", type=_positive, nargs="+")
    replan.add_argument("--solvers", nargs="+", default=["ipopt", "sqp"], choices=["ipopt", "sqp"])
    replan.add_argument(
        "--scheme", default="hermite_simpson", choices=["euler", "trapezoidal", "hermite_simpson"]
    )
    replan.add_argument(
        "--scenarios", nargs="+", default=["obstacle", "push"], choices=["obstacle", "push"]
    )
    replan.add_argument("--moves", type=_positive, help="changes per case")
    replan.add_argument("--distance", type=float, default=0.05, help="obstacle step [m]")
    replan.add_argument("--push", type=float, default=0.2, help="push on --push-state")
    replan.add_argument("--push-state", default="dphi_r", help="state the push is added to")
    replan.add_argument(
        "--convexification",
        choices=CONVEXIFICATIONS,
        help="the SQP's Hessian convexification for every start (default: rt.solve's for the "
        "cold and warm solves, the Replanner's for the replanner and rti rows)",
    )
    replan.add_argument(
        "--replan-every",
        type=float,
        default=0.05,
        help="closed loop (ballbot/one_obstacle, N = 50, push at 1 s): seconds between "
        "replans; 0 skips it",
    )
    replan.add_argument("--seed", type=int, default=0)
    replan.set_defaults(func=_bench_replan)
    peers = bench_sub.add_parser(
        "peers", help="the same NLPs in CasADi vs rusttraj (needs rusttraj[peers])"
    )
    peers.add_argument(
        "--tasks",
        nargs="+",
        default=["goto", "one_obstacle", "two_obstacles", "quadrotor/cylinder"],
        metavar="TASK",
        help="ballbot tasks (from the linear guess) or robot/task (the quadrotor from zero)",
    )
    peers.add_argument(
        "--schemes",
        nargs="+",
        default=["hermite_simpson", "trapezoidal"],
        choices=["euler", "trapezoidal", "hermite_simpson"],
    )
    peers.add_argument("--nodes", type=int, default=100, help="ballbot nodes")
    peers.add_argument("--quadrotor-nodes", type=int, default=50)
    peers.add_argument(
        "--solvers",
        nargs="+",
        default=["ipopt", "sqp"],
        choices=["ipopt", "sqp"],
    )
    peers.add_argument("--repeats", type=_positive, default=3)
    peers.add_argument(
        "--ipopt-variants",
        nargs="+",
        default=[],
        metavar="KEY=VALUE[,KEY=VALUE]",
        help="also rusttraj's IPOPT with these options, one column each, in the same rounds "
        "(e.g. mumps_permuting_scaling=0 fixed_variable_treatment=relax_bounds)",
    )
    peers.set_defaults(func=_bench_peers)
    opts = bench_sub.add_parser(
        "ipopt-options",
        help="IPOPT option sets on the paper preset's IPOPT runs, as ratios to the defaults",
    )
    opts.add_argument(
        "--stride", type=_positive, default=1, help="keep every STRIDE-th N of the N sweep"
    )
    opts.add_argument(
        "--libraries",
        nargs="+",
        default=["casadi", "cyipopt"],
        choices=["casadi", "cyipopt"],
        help="the libipopt builds to run (CasADi's, cyipopt-wheels')",
    )
    opts.add_argument(
        "--sets",
        nargs="+",
        default=[],
        metavar="SET",
        help="option sets besides the defaults (default: all of them)",
    )
    opts.add_argument("--json", metavar="FILE", help="also write every solve as JSON")
    opts.set_defaults(func=_bench_ipopt_options)
    user = bench_sub.add_parser(
        "user-model",
        help="the ballbot from CasADi expressions vs the native model: graph transfer, "
        "per-point derivatives, one_obstacle solve (needs rusttraj[casadi])",
    )
    user.add_argument("--repeats", type=_positive, default=3)
    user.set_defaults(func=_bench_user_model)
    report = sub.add_parser("report", help="rebuild figures and report of a study directory")
    report.add_argument("dir", metavar="DIR")
    report.set_defaults(func=_report)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `rusttraj` command."""
    args = build_parser().parse_args(argv)
    # Entry points (`module:function` tasks) import from the current directory first, as
    # with `python -m`; spawned benchmark workers inherit this path.
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        return int(args.func(args))
    except (ValueError, TypeError, OSError, MemoryError) as exc:
        # Bad input met past the parser (task names, sizes, options, files): one line.
        return _fail(_message(exc))
    except KeyboardInterrupt:  # outside a solve (which returns status "interrupted")
        print("rusttraj: interrupted", file=sys.stderr)
        return 130


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc) or type(exc).__name__
