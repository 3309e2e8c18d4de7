"""Benchmark specifications: experiments (sweeps) and the runs they expand to.

A spec is a list of experiments; each is a grid task x scheme x N x init x solver with its
measurement settings. TOML form (`rusttraj bench run SPEC.toml`):

    repeats = 3                      # defaults for every experiment (optional)

    [[experiment]]
    name = "sweep"                   # unique; names the figures
    kind = "vs_nodes"                # table | trajectories | time_bars | vs_nodes | path | verification
    tasks = ["ballbot/one_obstacle"]   # robot/task, or "module:function" (below)
    schemes = ["trapezoidal", "hermite_simpson"]
    nodes = { start = 10, stop = 50, step = 10 }     # or a list [10, 20, 30]
    inits = ["zero"]                 # zero | linear | incremental (needs init_from)
    solvers = ["ipopt", "sqp"]
    accuracy = true                  # TVLQR closed-loop MSE of converged plans
    time_limit = 30                  # s per solve (or per solver: { ipopt = 60, sqp = 10 })
    [experiment.options.ipopt]       # solver options, per solver (tol and max_iter are
    mu_strategy = "adaptive"         # settings above, not options)

A bad spec raises `SpecError` naming the key and its line, when it is loaded: unknown
keys and values, solver options the solver rejects, limits that are not finite, N above
100000, and sweeps of more than 1000 node counts per experiment or 20000 runs in all.

A task is a built-in `robot/task` or an entry point `"module:function"`: a function of no
arguments that returns an `rt.Problem` (a user's own model and task), imported as
`import module` would, from the current directory first under `rusttraj bench run`. It is
called once when the spec is loaded, so that a missing module or function, or a function
that does not return a Problem, is a `SpecError` naming the key.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .. import _core
from ..entry_point import is_entry_point, load_problem

KINDS = ("table", "trajectories", "time_bars", "vs_nodes", "path", "verification")
SOLVERS = ("ipopt", "sqp")
INITS = ("zero", "linear", "incremental")
TASKS = tuple(f"ballbot/{t}" for t in _core.BALLBOT_TASKS) + tuple(
    f"quadrotor/{t}" for t in _core.QUADROTOR_TASKS
)
# The paper's incremental chain: each task starts from the previous task's solution.
PREVIOUS_TASK = {
    "ballbot/one_obstacle": "ballbot/goto",
    "ballbot/two_obstacles": "ballbot/one_obstacle",
    "ballbot/two_obstacles_bounds": "ballbot/two_obstacles",
}
# Size limits of a spec, checked before anything is expanded.
MAX_NODE_COUNTS = 1000  # node counts in one experiment's `nodes`
MAX_NODES = 100_000  # largest N of a run
MAX_RUNS = 20_000  # runs of the whole spec
# Keys allowed at the top level (as defaults) and in an experiment.
SETTINGS = ("repeats", "tol", "max_iter", "accuracy", "time_limit")
EXPERIMENT_KEYS = (
    ("name", "kind", "title", "tasks", "schemes", "nodes", "inits", "solvers", "options")
    + SETTINGS
    + ("init_from",)
)


class SpecError(ValueError):
    """A bad benchmark specification; the message names the key and, for TOML, its line."""


@dataclass(frozen=True)
class RunConfig:
    """One run: a configuration solved `repeats` times after one warm-up solve."""

    experiment: str
    task: str
    scheme: str
    nodes: int
    init: str
    solver: str
    options: dict[str, Any] = field(default_factory=dict)
    tol: float = 1e-6
    max_iter: int | None = None
    repeats: int = 3
    accuracy: bool = False
    time_limit: float | None = None
    init_from: str | None = None

    @property
    def key(self) -> str:
        """Hash of the whole configuration (the store's primary key)."""
        text = json.dumps(asdict(self), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    @property
    def label(self) -> str:
        """A short human-readable name."""
        return (
            f"{self.experiment}: {self.task} {self.scheme} N={self.nodes} {self.init} {self.solver}"
        )

    def predecessor_task(self) -> str | None:
        """For an incremental run, the task whose linear-init solution is its guess."""
        return PREVIOUS_TASK.get(self.task) if self.init == "incremental" else None


@dataclass(frozen=True)
class Experiment:
    """A grid of runs with common settings; `kind` selects its figures in the report."""

    name: str
    tasks: tuple[str, ...]
    schemes: tuple[str, ...]
    nodes: tuple[int, ...]
    inits: tuple[str, ...]
    solvers: tuple[str, ...]
    kind: str = "table"
    title: str = ""
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    repeats: int = 3
    tol: float = 1e-6
    max_iter: int | None = None
    accuracy: bool = False
    time_limit: float | dict[str, float] | None = None
    init_from: str | None = None

    def limit(self, solver: str) -> float | None:
        """The time limit per solve of `solver`'s runs [s]."""
        if isinstance(self.time_limit, dict):
            return self.time_limit.get(solver)
        return self.time_limit

    def runs(self, repeats: int | None = None) -> list[RunConfig]:
        """The runs of this experiment (`repeats` overrides the experiment's own)."""
        out = []
        for task in self.tasks:
            for scheme in self.schemes:
                for n in self.nodes:
                    for init in self.inits:
                        if init == "incremental" and task not in PREVIOUS_TASK:
                            continue
                        for solver in self.solvers:
                            out.append(
                                RunConfig(
                                    experiment=self.name,
                                    task=task,
                                    scheme=scheme,
                                    nodes=n,
                                    init=init,
                                    solver=solver,
                                    options=dict(self.options.get(solver, {})),
                                    tol=self.tol,
                                    max_iter=self.max_iter,
                                    repeats=self.repeats if repeats is None else repeats,
                                    accuracy=self.accuracy,
                                    time_limit=self.limit(solver),
                                    init_from=self.init_from if init == "incremental" else None,
                                )
                            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (stored with the results)."""
        return asdict(self)


@dataclass(frozen=True)
class Spec:
    """A benchmark: its experiments, in order."""

    name: str
    experiments: tuple[Experiment, ...]

    def runs(self, repeats: int | None = None) -> list[RunConfig]:
        """All runs of all experiments."""
        return [r for e in self.experiments for r in e.runs(repeats)]


def _line_index(text: str) -> dict[tuple[Any, ...], int]:
    """Maps each key path (`("experiment", 1, "nodes")`, table headers too) to its line."""
    index: dict[tuple[Any, ...], int] = {}
    counts: dict[tuple[Any, ...], int] = {}
    table: tuple[Any, ...] = ()
    header = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?")
    keyline = re.compile(r"^\s*([A-Za-z0-9_.\"' -]+?)\s*=")

    def resolve(parts: list[str]) -> tuple[Any, ...]:
        path: tuple[Any, ...] = ()
        for p in parts:
            path += (p,)
            if path in counts:
                path += (counts[path],)
        return path

    for lineno, line in enumerate(text.splitlines(), start=1):
        m = header.match(line)
        if m:
            parts = [p.strip().strip("\"'") for p in m.group(2).split(".")]
            if m.group(1) == "[[":
                base = resolve(parts[:-1]) + (parts[-1],)
                counts[base] = counts.get(base, -1) + 1
                table = base + (counts[base],)
            else:
                table = resolve(parts)
            index.setdefault(table, lineno)
            continue
        m = keyline.match(line)
        if m and not line.lstrip().startswith("#"):
            parts = tuple(p.strip().strip("\"'") for p in m.group(1).split("."))
            index.setdefault(table + parts, lineno)
    return index


class _Checker:
    """Validates parsed TOML, reporting the key path and (if known) its line."""

    def __init__(self, text: str | None, source: str) -> None:
        self.lines = _line_index(text) if text is not None else {}
        self.source = source

    def fail(self, path: tuple[Any, ...], message: str) -> SpecError:
        line = None
        for cut in range(len(path), 0, -1):
            line = self.lines.get(path[:cut])
            if line is not None:
                break
        shown = ".".join(str(p) if isinstance(p, str) else f"[{p}]" for p in path)
        shown = shown.replace(".[", "[")
        where = f"{self.source}, line {line}" if line is not None else self.source
        return SpecError(f"{where}: key '{shown}': {message}")

    def names(self, value: Any, path: tuple[Any, ...], allowed: tuple[str, ...]) -> tuple:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            raise self.fail(path, "expected a non-empty list of names")
        for v in value:
            if v not in allowed:
                raise self.fail(path, f"unknown value {v!r}; allowed: {', '.join(allowed)}")
        return tuple(value)

    def tasks(self, value: Any, path: tuple[Any, ...]) -> tuple[str, ...]:
        """Built-in task names and entry points; each entry point is loaded once here."""
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            raise self.fail(path, "expected a non-empty list of tasks")
        for v in value:
            if isinstance(v, str) and is_entry_point(v):
                try:
                    load_problem(v, "task")
                except ValueError as exc:
                    raise self.fail(path, str(exc)) from None
            elif v not in TASKS:
                allowed = ", ".join(TASKS) + " or module:function"
                raise self.fail(path, f"unknown value {v!r}; allowed: {allowed}")
        return tuple(value)

    def nodes(self, value: Any, path: tuple[Any, ...]) -> tuple[int, ...]:
        if isinstance(value, dict):
            extra = set(value) - {"start", "stop", "step"}
            if extra or not {"start", "stop"} <= set(value):
                raise self.fail(path, "expected {start = .., stop = .., step = ..} (stop included)")
            start, stop, step = value["start"], value["stop"], value.get("step", 1)
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in (start, stop, step)):
                raise self.fail(path, "start, stop and step must be integers")
            if step < 1:
                raise self.fail(path, "step must be >= 1")
            sweep = range(start, stop + 1, step)
            if len(sweep) > MAX_NODE_COUNTS:
                raise self.fail(
                    path,
                    f"the range has {len(sweep)} node counts; at most {MAX_NODE_COUNTS} "
                    "per experiment (use a larger step)",
                )
            value = list(sweep)
        if isinstance(value, int) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list) or not value:
            raise self.fail(path, "expected a list of node counts or {start, stop, step}")
        if len(value) > MAX_NODE_COUNTS:
            raise self.fail(path, f"{len(value)} node counts; at most {MAX_NODE_COUNTS}")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int) or not 3 <= v <= MAX_NODES:
                raise self.fail(
                    path, f"node counts must be integers from 3 to {MAX_NODES}, got {v!r}"
                )
        return tuple(value)

    def settings(self, table: dict[str, Any], path: tuple[Any, ...], base: dict) -> dict:
        out = dict(base)
        for key in SETTINGS:
            if key not in table:
                continue
            v, p = table[key], path + (key,)
            if key == "repeats":
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise self.fail(p, f"expected an integer >= 1, got {v!r}")
            elif key == "max_iter":
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise self.fail(p, f"expected an integer >= 1, got {v!r}")
            elif key == "accuracy":
                if not isinstance(v, bool):
                    raise self.fail(p, f"expected true or false, got {v!r}")
            elif key == "time_limit" and isinstance(v, dict):
                for solver, lim in v.items():
                    if solver not in SOLVERS:
                        raise self.fail(
                            p + (solver,), f"unknown solver; allowed: {', '.join(SOLVERS)}"
                        )
                    v[solver] = self.positive(lim, p + (solver,))
            else:
                v = self.positive(v, p)
            out[key] = v
        return out

    def positive(self, v: Any, path: tuple[Any, ...]) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.inf:
            hint = " (leave the key out for no limit)" if path[-1:] == ("time_limit",) else ""
            raise self.fail(path, f"expected a finite number > 0, got {v!r}{hint}")
        return float(v)

    def solver_accepts(self, solver: str, options: dict, path: tuple[Any, ...]) -> None:
        try:
            OPTION_CHECKS[solver](options)
        except ValueError as exc:
            raise self.fail(path, str(exc)) from None

    def options(self, value: Any, path: tuple[Any, ...]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(path, "expected a table [experiment.options.<solver>]")
        for solver, opts in value.items():
            if solver not in SOLVERS:
                raise self.fail(path + (solver,), f"unknown solver; allowed: {', '.join(SOLVERS)}")
            if not isinstance(opts, dict):
                raise self.fail(path + (solver,), "expected a table of option = value")
            for k, v in opts.items():
                if not isinstance(v, (bool, int, float, str)):
                    raise self.fail(path + (solver, k), "expected a number, string or boolean")
                if k in ("tol", "max_iter"):
                    raise self.fail(
                        path + (solver, k), f"set {k} as an experiment setting, not an option"
                    )
                self.solver_accepts(solver, {k: v}, path + (solver, k))
            self.solver_accepts(solver, dict(opts), path + (solver,))  # together
        return {s: dict(o) for s, o in value.items()}


def _check_ipopt_options(options: dict[str, Any]) -> None:
    from ..ipopt import check_options

    check_options(options)


# Per solver: ValueError naming the option unless the solver accepts all of `options`.
OPTION_CHECKS = {"ipopt": _check_ipopt_options, "sqp": _core.check_sqp_options}


def parse_spec(data: dict[str, Any], name: str = "spec", text: str | None = None) -> Spec:
    """Validates a parsed spec (TOML tables as dicts); `text` locates errors by line."""
    ck = _Checker(text, name)
    for key in data:
        if key not in SETTINGS + ("experiment",):
            allowed = ", ".join(SETTINGS + ("experiment",))
            raise ck.fail((key,), f"unknown top-level key; allowed: {allowed}")
    defaults = ck.settings(data, (), {})
    tables = data.get("experiment")
    if not isinstance(tables, list) or not tables:
        raise ck.fail(("experiment",), "expected at least one [[experiment]] table")
    experiments: list[Experiment] = []
    for i, table in enumerate(tables):
        path: tuple[Any, ...] = ("experiment", i)
        if not isinstance(table, dict):
            raise ck.fail(path, "expected a table of settings ([[experiment]])")
        for key in table:
            if key not in EXPERIMENT_KEYS:
                raise ck.fail(path + (key,), f"unknown key; allowed: {', '.join(EXPERIMENT_KEYS)}")
        for key in ("name", "tasks", "schemes", "nodes", "inits", "solvers"):
            if key not in table:
                raise ck.fail(path, f"missing key '{key}'")
        exp_name = table["name"]
        if not isinstance(exp_name, str) or not re.fullmatch(r"[A-Za-z0-9_-]+", exp_name):
            raise ck.fail(path + ("name",), "expected a name of letters, digits, '_' or '-'")
        if any(e.name == exp_name for e in experiments):
            raise ck.fail(path + ("name",), f"duplicate experiment name {exp_name!r}")
        kind = table.get("kind", "table")
        if kind not in KINDS:
            raise ck.fail(path + ("kind",), f"unknown kind {kind!r}; allowed: {', '.join(KINDS)}")
        solvers = ck.names(table["solvers"], path + ("solvers",), SOLVERS)
        inits = ck.names(table["inits"], path + ("inits",), INITS)
        tasks = ck.tasks(table["tasks"], path + ("tasks",))
        init_from = table.get("init_from")
        if "incremental" in inits:
            if not any(t in PREVIOUS_TASK for t in tasks):
                chain = ", ".join(PREVIOUS_TASK)
                raise ck.fail(path + ("inits",), f"incremental needs one of the tasks {chain}")
            known = [e.name for e in experiments if "linear" in e.inits]
            if init_from not in known:
                raise ck.fail(
                    path + (("init_from",) if "init_from" in table else ("inits",)),
                    "incremental init needs init_from = the name of an earlier experiment "
                    f"with linear init (earlier ones: {', '.join(known) or 'none'})",
                )
        elif init_from is not None:
            raise ck.fail(path + ("init_from",), "only meaningful with inits = ['incremental']")
        settings = ck.settings(table, path, defaults)
        exp = Experiment(
            name=exp_name,
            tasks=tasks,
            schemes=ck.names(table["schemes"], path + ("schemes",), tuple(_core.SCHEME_NAMES)),
            nodes=ck.nodes(table["nodes"], path + ("nodes",)),
            inits=inits,
            solvers=solvers,
            kind=kind,
            title=str(table.get("title", "")),
            options=ck.options(table.get("options", {}), path + ("options",)),
            init_from=init_from,
            **settings,
        )
        if init_from is not None:
            _check_predecessors(ck, path, exp, next(e for e in experiments if e.name == init_from))
        experiments.append(exp)
    runs = sum(_run_count(e) for e in experiments)
    if runs > MAX_RUNS:
        raise ck.fail(("experiment",), f"the spec expands to {runs} runs; at most {MAX_RUNS}")
    return Spec(name=name, experiments=tuple(experiments))


def _run_count(e: Experiment) -> int:
    """Runs of `e`, counted without expanding them."""
    inits = sum(
        len(e.tasks) if i != "incremental" else sum(t in PREVIOUS_TASK for t in e.tasks)
        for i in e.inits
    )
    return inits * len(e.schemes) * len(e.nodes) * len(e.solvers)


def _check_predecessors(ck: _Checker, path: tuple, exp: Experiment, source: Experiment) -> None:
    for task in exp.tasks:
        prev = PREVIOUS_TASK.get(task)
        if prev is None:
            continue
        if prev not in source.tasks or not set(exp.nodes) <= set(source.nodes):
            raise ck.fail(
                path + ("init_from",),
                f"experiment {source.name!r} must contain {prev} (linear init) at every N of "
                f"this experiment, as the predecessor of {task}",
            )
        if not set(exp.schemes) <= set(source.schemes):
            raise ck.fail(path + ("init_from",), f"{source.name!r} lacks some of the schemes")


def load_spec(path: str | Path) -> Spec:
    """Reads and validates a TOML spec file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"{p}: cannot read the spec ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise SpecError(f"{p}: not UTF-8 text (byte {exc.start}); a spec is a TOML file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{p}: invalid TOML: {exc}") from None
    return parse_spec(data, name=str(p), text=text)
