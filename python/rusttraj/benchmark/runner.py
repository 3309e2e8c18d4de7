"""Executes a spec: runs not yet in the store go to worker processes (or a Dask cluster),
each finished run is appended to the store at once, and incremental runs are submitted as
soon as their predecessors are stored. Re-running resumes: stored runs are skipped, except
those a worker failed to finish. Each run is claimed in the store before it is submitted,
so that coordinators sharing a directory split the runs instead of repeating them."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .progress import Progress
from .spec import RunConfig, Spec
from .store import Store
from .worker import execute, init_worker

LOG_NAME = "worker.log"
# Seconds between looks at the store while the remaining runs are another process's.
POLL_INTERVAL = 1.0


@dataclass
class StudyResult:
    """What one invocation did."""

    directory: Path
    planned: int
    skipped: int
    executed: int
    failed: int
    wall_time: float


def plan(spec: Spec, out: str | Path, repeats: int | None = None) -> list[tuple[str, int, int]]:
    """Per experiment: (name, runs, runs already stored in `out`)."""
    stored: set[str] = set()
    if (Path(out) / "results.sqlite").exists():
        store = Store.open(out)
        stored = store.keys()
        store.close()
    return [
        (e.name, len(runs), sum(r.key in stored for r in runs))
        for e in spec.experiments
        for runs in [e.runs(repeats)]
    ]


class _LocalPool:
    """A process pool (spawned workers, Ctrl-C ignored there, stderr to the log)."""

    retry_crashes = True

    def __init__(self, jobs: int, log: Path) -> None:
        self.jobs, self.log = jobs, log
        self.pool = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=self.jobs,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=init_worker,
            initargs=(str(self.log), os.getpid()),
        )

    def submit(self, cfg: RunConfig, guess: dict | None, source: str | None) -> Any:
        if getattr(self.pool, "_broken", False):
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._new()
        return self.pool.submit(execute, asdict(cfg), guess, source)

    @staticmethod
    def wait(futures: Any) -> set:
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED)[0]

    def close(self, cancel: bool) -> None:
        if cancel:
            # Stop the runs in progress too: these are our own worker processes.
            for proc in list(getattr(self.pool, "_processes", {}).values()):
                proc.terminate()
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _DaskPool:
    """The same run function on a `dask.distributed` cluster."""

    retry_crashes = False  # Dask reschedules tasks of lost workers itself

    def __init__(self, address: str) -> None:
        try:
            from dask import distributed
        except ImportError:
            raise RuntimeError(
                "--scheduler needs dask.distributed: pip install 'rusttraj[dask]'"
            ) from None
        self.distributed = distributed
        try:
            self.client = distributed.Client(address)
        except (OSError, ValueError, TypeError) as exc:
            raise RuntimeError(f"--scheduler {address}: cannot connect ({exc})") from None

    def submit(self, cfg: RunConfig, guess: dict | None, source: str | None) -> Any:
        return self.client.submit(execute, asdict(cfg), guess, source, pure=False)

    def wait(self, futures: Any) -> set:
        return set(self.distributed.wait(list(futures), return_when="FIRST_COMPLETED").done)

    def close(self, cancel: bool) -> None:
        self.client.close()


def _error_row(cfg: RunConfig, exc: BaseException) -> dict[str, Any]:
    return asdict(cfg) | {
        "key": cfg.key,
        "status": "worker_error",
        "success": False,
        "accuracy_requested": cfg.accuracy,
        "error": repr(exc),
    }


class _Dependencies:
    """Incremental runs and the linear-init runs they may start from."""

    def __init__(self, configs: list[RunConfig]) -> None:
        self.candidates: dict[str, list[RunConfig]] = {}
        for c in configs:
            prev = c.predecessor_task()
            if prev is None:
                continue
            self.candidates[c.key] = [
                p
                for p in configs
                if p.experiment == c.init_from
                and p.task == prev
                and p.init == "linear"
                and (p.scheme, p.nodes) == (c.scheme, c.nodes)
            ]

    def needed(self) -> set[str]:
        return {p.key for ps in self.candidates.values() for p in ps}

    def ready(self, cfg: RunConfig, done: set[str]) -> bool:
        return all(p.key in done for p in self.candidates.get(cfg.key, []))

    def guess(self, cfg: RunConfig, store: Store) -> tuple[dict | None, str | None]:
        """The converged predecessor of the same solver, else of another solver."""
        cands = sorted(self.candidates.get(cfg.key, []), key=lambda p: p.solver != cfg.solver)
        ok = {r["key"] for r in store.runs(cands[0].experiment) if r["success"]} if cands else set()
        for p in cands:
            if p.key in ok:
                return store.solution(p.key), p.key
        return None, None


def run_study(
    spec: Spec,
    out: str | Path,
    jobs: int | None = None,
    scheduler: str | None = None,
    repeats: int | None = None,
    progress: bool = True,
) -> StudyResult:
    """Runs every configuration of `spec` not yet stored in `out` (created if needed) with
    `jobs` worker processes (default: all cores) or on the Dask scheduler at `scheduler`."""
    t0 = time.perf_counter()
    out = Path(out)
    pool: Any = _DaskPool(scheduler) if scheduler else None
    store = Store.create(out)
    store.add_experiments(spec.experiments)
    configs = list({c.key: c for c in spec.runs(repeats)}.values())
    done = store.keys()
    pending = [c for c in configs if c.key not in done]
    deps = _Dependencies(configs)
    needed = deps.needed()
    # Predecessors first, then the largest problems (better load balance at the end).
    pending.sort(key=lambda c: (c.key not in needed, c.init == "incremental", -c.nodes))
    bar = Progress(len(pending)) if progress and pending else None
    if pool is None:
        pool = _LocalPool(jobs or os.cpu_count() or 1, out / LOG_NAME)
    executed = failed = 0
    crashes: Counter[str] = Counter()
    in_flight: dict[Any, RunConfig] = {}
    try:
        while pending or in_flight:
            elsewhere = False  # some ready run is being solved by another process
            for cfg in [c for c in pending if deps.ready(c, done)]:
                state = store.claim(cfg.key)
                if state == "busy":
                    elsewhere = True
                    continue
                pending.remove(cfg)
                if state == "done":  # stored by another process meanwhile
                    done.add(cfg.key)
                    if bar is not None:
                        bar.update(f"{cfg.label}: stored by another process")
                    continue
                guess, source = (
                    deps.guess(cfg, store) if cfg.init == "incremental" else (None, None)
                )
                in_flight[pool.submit(cfg, guess, source)] = cfg
            if not in_flight:
                if not pending:
                    break
                if not elsewhere:
                    raise RuntimeError("runs wait on predecessors that are not scheduled")
                time.sleep(POLL_INTERVAL)  # the rest is another process's: wait for it
                done |= store.keys()
                continue
            for fut in pool.wait(in_flight):
                cfg = in_flight.pop(fut)
                try:
                    row = fut.result()
                except Exception as exc:  # a worker died; retry once, then record it
                    crashes[cfg.key] += 1
                    if pool.retry_crashes and crashes[cfg.key] < 2:
                        pending.append(cfg)
                        continue
                    row = _error_row(cfg, exc)
                store.insert(row)
                done.add(cfg.key)
                executed += 1
                failed += not row["success"]
                if bar is not None:
                    bar.update(f"{cfg.label}: {row['status']}", failed=not row["success"])
    except BaseException:
        pool.close(cancel=True)
        store.release()
        store.close()
        raise
    pool.close(cancel=False)
    store.release()
    store.close()
    return StudyResult(
        directory=out,
        planned=len(configs),
        skipped=len(configs) - executed,
        executed=executed,
        failed=failed,
        wall_time=time.perf_counter() - t0,
    )
