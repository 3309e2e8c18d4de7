"""One benchmark run, as executed by a worker process (or a Dask worker): plain dict in,
plain dict (one store row) out. Never raises: solver failures, time limits and errors are
recorded in the row's `status`."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import statistics
import threading
import time
import traceback
from collections.abc import Iterator
from datetime import UTC, datetime
from typing import Any

from ..simulate import accuracy
from ..solution import Solution
from ..solve import solve
from ..tasks import by_name
from . import environment, metrics
from .spec import RunConfig


class _TimeLimit(Exception):
    """Raised by the SIGALRM handler when a solve runs over its time limit."""


class _Alarm:
    """Whether the time limit fired (the SQP swallows the exception and stops itself)."""

    fired = False


@contextlib.contextmanager
def _deadline(seconds: float | None) -> Iterator[_Alarm]:
    """Interrupts the solve after `seconds` (SIGALRM; only in a process's main thread, so
    not on Dask's threaded workers, where the limit is not enforced)."""
    alarm = _Alarm()
    usable = (
        seconds is not None
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield alarm
        return

    def handler(_signum: int, _frame: Any) -> None:
        alarm.fired = True
        raise _TimeLimit

    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield alarm
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


# prctl(2) option: the signal this process gets when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def _exit_with_parent(parent: int) -> None:
    """Ends this process when `parent` dies: at once by the kernel on Linux (a SIGKILL on
    the parent's death, which also stops a solve in Rust or C), otherwise by a thread that
    checks every second whether the process was handed to another parent."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        armed = False
    if os.getppid() != parent:  # it died before the signal was armed
        os._exit(1)
    if armed:
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def init_worker(log_path: str | None, parent: int | None = None) -> None:
    """Process-pool initializer: exit when the coordinator (process id `parent`) dies;
    ignore Ctrl-C (the coordinator handles it, so no run is recorded as interrupted); and
    send the solvers' own stderr output to `log_path`."""
    if parent is not None:
        _exit_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if log_path is not None:
        fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(fd, 2)
        os.close(fd)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _solve_once(cfg: RunConfig, init: str | Solution) -> Solution | float:
    """One solve under the time limit: the Solution, or the elapsed time if it ran over."""
    t0 = time.perf_counter()
    try:
        with _deadline(cfg.time_limit) as alarm:
            sol = solve(
                by_name(cfg.task),
                scheme=cfg.scheme,
                nodes=cfg.nodes,
                solver=cfg.solver,
                init=init,
                tol=cfg.tol,
                max_iter=cfg.max_iter,
                options=cfg.options,
            )
    except _TimeLimit:
        return time.perf_counter() - t0
    return time.perf_counter() - t0 if alarm.fired else sol


def _measure(cfg: RunConfig, init: str | Solution) -> dict[str, Any]:
    """Warm-up solve, then `repeats` timed solves if the warm-up converged."""
    warm = _solve_once(cfg, init)
    if not isinstance(warm, Solution):
        return {"status": "time_limit", "success": False, "solve_time": warm, "timed_solves": 1}
    timed = [warm]
    if warm.success:
        timed = []
        for _ in range(cfg.repeats):
            s = _solve_once(cfg, init)
            if not isinstance(s, Solution):
                return {"status": "time_limit", "success": False, "solve_time": s}
            timed.append(s)
    times = [s.solve_time for s in timed]
    median = statistics.median(times)
    rep = min(timed, key=lambda s: abs(s.solve_time - median))
    return {
        "status": rep.status,
        "success": rep.success,
        "iterations": rep.iterations,
        "setup_time": statistics.median(s.setup_time for s in timed),
        "solve_time": median,
        "solve_times": times,
        "timed_solves": len(timed),
        "timings": dict(rep.timings),
        "objective": rep.objective,
        "T": rep.T,
        "max_defect": rep.max_defect,
        "terminal_error": rep.terminal_error,
        "passes": metrics.passes(rep),
        "max_yaw": metrics.max_yaw(rep),
        "active_bounds": metrics.active_bounds(rep),
        "solution": rep.to_dict(),
        "_sol": rep,
    }


def _accuracy(sol: Solution) -> dict[str, Any]:
    try:
        acc = accuracy(sol)
    except Exception as exc:  # a failed stabilisation is data, not a crash
        return {"mse": None, "accuracy_status": f"error: {exc}"}
    return {"mse": acc.mse, "accuracy_status": acc.status}


def execute(
    config: dict[str, Any], guess: dict[str, Any] | None = None, init_source: str | None = None
) -> dict[str, Any]:
    """Runs one configuration (`RunConfig` fields as a dict). `guess` is the stored solution
    (`Solution.to_dict()`) that an incremental run starts from, `init_source` its run key."""
    cfg = RunConfig(**config)
    row: dict[str, Any] = dict(config)
    row.update(
        key=cfg.key,
        accuracy_requested=cfg.accuracy,
        init_source=init_source,
        versions=environment.versions(),
        machine=environment.machine() | {"pid": os.getpid()},
        started_at=_now(),
    )
    t0 = time.perf_counter()
    try:
        if cfg.init == "incremental":
            if guess is None:
                row.update(status="no_predecessor", success=False)
                return row
            init: str | Solution = Solution.from_dict(guess)
        else:
            init = cfg.init
        result = _measure(cfg, init)
        sol = result.pop("_sol", None)
        row.update(result)
        if cfg.accuracy and sol is not None and sol.success:
            row.update(_accuracy(sol))
    except Exception as exc:  # recorded as data; the study goes on
        row.update(status="error", success=False, error=f"{exc!r}\n{traceback.format_exc()}")
    finally:
        row["wall_time"] = time.perf_counter() - t0
        row["finished_at"] = _now()
    return row
