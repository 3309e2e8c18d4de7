"""The results store: one SQLite database, `DIR/results.sqlite`, one row per run.

Why SQLite: every finished run is one committed transaction, so a study that is
interrupted (Ctrl-C, a killed job, a crashed machine) keeps every run it finished and the
next invocation resumes from there; it is in the standard library (no extra dependency);
and the results are queryable with any SQLite client (`sqlite3 DIR/results.sqlite
"select task, solver, solve_time from runs"`). WAL mode lets `rusttraj report` read while
a study is still writing. Only the coordinating processes write; workers return rows.

Several coordinators (`rusttraj bench run` started twice on one directory) share a store:
the schema is created under a file lock (`.results.sqlite.lock`), and a coordinator
claims each run (table `claims`) before solving it, so that no run is solved twice. A
claim whose process is gone (same host, process id and start time no longer running) is
taken over. SQLite's WAL mode needs all processes on one host, so claims are only
checked on this host.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sqlite3
from collections.abc import Iterable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

FILENAME = "results.sqlite"
LOCK_NAME = ".results.sqlite.lock"  # held while a process creates or upgrades the store
FORMAT = "rusttraj-benchmark"
SCHEMA_VERSION = "1"

# (column, SQL type); JSON columns hold text. Order is the table's.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("key", "TEXT PRIMARY KEY"),
    ("experiment", "TEXT NOT NULL"),
    ("task", "TEXT NOT NULL"),
    ("scheme", "TEXT NOT NULL"),
    ("nodes", "INTEGER NOT NULL"),
    ("init", "TEXT NOT NULL"),
    ("solver", "TEXT NOT NULL"),
    ("options", "TEXT"),  # JSON
    ("tol", "REAL"),
    ("max_iter", "INTEGER"),
    ("repeats", "INTEGER"),
    ("accuracy_requested", "INTEGER"),
    ("time_limit", "REAL"),
    ("init_from", "TEXT"),
    ("init_source", "TEXT"),  # key of the run whose solution was the guess
    ("status", "TEXT NOT NULL"),
    ("success", "INTEGER NOT NULL"),
    ("iterations", "INTEGER"),
    ("setup_time", "REAL"),  # s, median
    ("solve_time", "REAL"),  # s, median of the timed solves
    ("solve_times", "TEXT"),  # JSON list, every timed solve
    ("timed_solves", "INTEGER"),
    ("timings", "TEXT"),  # JSON {part: s}, parts add to the solve time
    ("objective", "REAL"),
    ("T", "REAL"),
    ("max_defect", "REAL"),
    ("terminal_error", "REAL"),
    ("passes", "TEXT"),
    ("max_yaw", "REAL"),
    ("active_bounds", "INTEGER"),
    ("mse", "REAL"),
    ("accuracy_status", "TEXT"),
    ("error", "TEXT"),
    ("versions", "TEXT"),  # JSON
    ("machine", "TEXT"),  # JSON
    ("started_at", "TEXT"),
    ("finished_at", "TEXT"),
    ("wall_time", "REAL"),  # s, the whole run (all solves, accuracy)
    ("solution", "TEXT"),  # JSON, Solution.to_dict()
)
JSON_COLUMNS = ("options", "solve_times", "timings", "versions", "machine")
NAMES = tuple(c for c, _ in COLUMNS)


class StoreError(RuntimeError):
    """The directory holds no usable rusttraj benchmark store."""


# Runs stored with this status are solved again by the next invocation (a worker died).
RETRY_STATUS = "worker_error"


def _connect(path: Path) -> sqlite3.Connection:
    # Autocommit; writes go through `_write`, which takes the write lock at BEGIN.
    con = sqlite3.connect(path, timeout=60.0, isolation_level=None)
    con.row_factory = sqlite3.Row
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=NORMAL")
    return con


@contextlib.contextmanager
def _write(con: sqlite3.Connection) -> Iterator[None]:
    """One write transaction, holding SQLite's write lock from its start (BEGIN IMMEDIATE),
    so that a read-then-write (claims, schema) cannot interleave with another process."""
    con.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        con.execute("ROLLBACK")
        raise
    con.execute("COMMIT")


@contextlib.contextmanager
def _creation_lock(directory: Path) -> Iterator[None]:
    """Serialises store creation across processes: while one process turns a new file into
    a WAL database, SQLite may answer another one "database is locked" at once instead of
    waiting. The lock goes with the process, so a killed process leaves none behind."""
    with open(directory / LOCK_NAME, "a", encoding="ascii") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _process_token(pid: int) -> str | None:
    """`host:pid:start time` of a running process on this host (None if none runs), so that
    a reused process id does not look like the original process."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            start = fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        start = "?"
    return f"{socket.gethostname()}:{pid}:{start}"


_CLAIMS_TABLE = (
    "CREATE TABLE IF NOT EXISTS claims (key TEXT PRIMARY KEY, owner TEXT NOT NULL, "
    "pid INTEGER NOT NULL, claimed_at TEXT NOT NULL)"
)


def _claim_alive(owner: str, pid: int) -> bool:
    """Whether the process that made a claim still runs (claims of other hosts count as
    alive: they cannot be checked from here)."""
    if owner.split(":", 1)[0] != socket.gethostname():
        return True
    return _process_token(pid) == owner


class Store:
    """Read and append runs of one study directory."""

    def __init__(self, con: sqlite3.Connection, path: Path) -> None:
        self.con = con
        self.path = path
        self.owner = _process_token(os.getpid()) or f"{socket.gethostname()}:{os.getpid()}"

    @classmethod
    def create(cls, directory: str | Path) -> Store:
        """Opens the store of `directory`, creating the directory and the store if needed
        (safe when several processes do it at once)."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        path = d / FILENAME
        with _creation_lock(d):
            try:
                con = _connect(path)
                with _write(con):
                    tables = {
                        r[0]
                        for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")
                    }
                    if not tables:
                        cls._create_schema(con)
                    elif "meta" in tables:
                        con.execute(_CLAIMS_TABLE)  # stores written before claims existed
            except sqlite3.DatabaseError as exc:
                raise StoreError(f"{path}: not a rusttraj benchmark store ({exc})") from None
            return cls._checked(con, d)

    @staticmethod
    def _create_schema(con: sqlite3.Connection) -> None:
        con.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        con.execute(
            "CREATE TABLE experiments (name TEXT PRIMARY KEY, kind TEXT NOT NULL, "
            "title TEXT, spec TEXT NOT NULL, position INTEGER NOT NULL)"
        )
        cols = ", ".join(f"{c} {t}" for c, t in COLUMNS)
        con.execute(f"CREATE TABLE runs ({cols})")
        con.execute("CREATE INDEX runs_experiment ON runs (experiment)")
        con.execute(_CLAIMS_TABLE)
        con.executemany(
            "INSERT INTO meta VALUES (?, ?)",
            [("format", FORMAT), ("schema_version", SCHEMA_VERSION)],
        )

    @classmethod
    def open(cls, directory: str | Path) -> Store:
        """Opens an existing store; StoreError (saying what was expected) otherwise."""
        d = Path(directory)
        path = d / FILENAME
        expected = (
            f"expected {path} written by `rusttraj bench` (e.g. `rusttraj bench quick --out {d}`)"
        )
        if not d.is_dir():
            raise StoreError(f"{d}: no such directory; {expected}")
        if not path.is_file():
            raise StoreError(f"{d}: no benchmark results here; {expected}")
        try:
            con = _connect(path)
        except sqlite3.DatabaseError as exc:
            raise StoreError(
                f"{path}: not a rusttraj benchmark store ({exc}); {expected}"
            ) from None
        return cls._checked(con, d)

    @classmethod
    def _checked(cls, con: sqlite3.Connection, d: Path) -> Store:
        """The store on `con` after checking its format, version and integrity."""
        path = d / FILENAME
        expected = (
            f"expected {path} written by `rusttraj bench` (e.g. `rusttraj bench quick --out {d}`)"
        )
        try:
            meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as exc:
            con.close()
            raise StoreError(
                f"{path}: not a rusttraj benchmark store, or a damaged one ({exc}); {expected}"
            ) from None
        if meta.get("format") != FORMAT:
            con.close()
            raise StoreError(f"{path}: not a rusttraj benchmark store; {expected}")
        try:
            problems = [r[0] for r in con.execute("PRAGMA quick_check")]
        except sqlite3.DatabaseError as exc:
            problems = [str(exc)]
        if problems != ["ok"]:
            con.close()
            detail = " ".join(problems[0].split())  # SQLite's report spans lines
            raise StoreError(
                f"{path}: the store is damaged (SQLite integrity check: {detail}); "
                "restore a copy, or re-run the study into a new directory"
            )
        if meta.get("schema_version") != SCHEMA_VERSION:
            con.close()
            raise StoreError(
                f"{path}: store schema version {meta.get('schema_version')}, this rusttraj "
                f"reads version {SCHEMA_VERSION}; re-run the study into a new directory"
            )
        return cls(con, path)

    def close(self) -> None:
        """Closes the connection."""
        self.con.close()

    def add_experiments(self, experiments: Iterable[Any]) -> None:
        """Records the experiments (name, kind, title, settings) of a spec."""
        with _write(self.con):
            start = self.con.execute("SELECT COUNT(*) FROM experiments").fetchone()[0]
            for i, e in enumerate(experiments):
                self.con.execute(
                    "INSERT INTO experiments VALUES (?, ?, ?, ?, ?) ON CONFLICT(name) DO UPDATE "
                    "SET kind = excluded.kind, title = excluded.title, spec = excluded.spec",
                    (e.name, e.kind, e.title, json.dumps(e.to_dict()), start + i),
                )

    def experiments(self) -> list[dict[str, Any]]:
        """The recorded experiments, in the order they were first added."""
        rows = self.con.execute("SELECT * FROM experiments ORDER BY position").fetchall()
        return [dict(r) | {"spec": json.loads(r["spec"])} for r in rows]

    def keys(self) -> set[str]:
        """Keys of the stored runs that are final: all but those a worker failed to
        finish (status "worker_error"), which a resume runs again."""
        sql = "SELECT key FROM runs WHERE status != ?"
        return {r[0] for r in self.con.execute(sql, (RETRY_STATUS,))}

    def claim(self, key: str) -> str:
        """Claims run `key` for this process: "claimed" (solve it), "done" (stored by now)
        or "busy" (claimed by another process that is still running)."""
        with _write(self.con):
            r = self.con.execute("SELECT status FROM runs WHERE key = ?", (key,)).fetchone()
            if r is not None and r[0] != RETRY_STATUS:
                return "done"
            c = self.con.execute("SELECT owner, pid FROM claims WHERE key = ?", (key,)).fetchone()
            if c is not None and c["owner"] != self.owner and _claim_alive(c["owner"], c["pid"]):
                return "busy"
            self.con.execute(
                "INSERT OR REPLACE INTO claims VALUES (?, ?, ?, ?)",
                (key, self.owner, os.getpid(), datetime.now(UTC).isoformat()),
            )
        return "claimed"

    def release(self) -> None:
        """Drops this process's claims on runs it did not finish."""
        with _write(self.con):
            self.con.execute("DELETE FROM claims WHERE owner = ?", (self.owner,))

    def count(self) -> int:
        """Number of stored runs."""
        return int(self.con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def insert(self, row: dict[str, Any]) -> None:
        """Appends one run (committed at once)."""
        values = []
        for name in NAMES:
            v = row.get(name)
            if name in JSON_COLUMNS and v is not None:
                v = json.dumps(v)
            elif name == "solution" and v is not None:
                v = json.dumps(v)
            elif isinstance(v, bool):
                v = int(v)
            values.append(v)
        marks = ", ".join("?" * len(NAMES))
        with _write(self.con):
            self.con.execute(f"INSERT OR REPLACE INTO runs VALUES ({marks})", values)
            self.con.execute("DELETE FROM claims WHERE key = ?", (row["key"],))

    def runs(self, experiment: str | None = None) -> list[dict[str, Any]]:
        """Stored runs (without solutions), JSON columns decoded, oldest first; of one
        experiment if given, the latest per configuration when repeats changed."""
        cols = ", ".join(n for n in NAMES if n != "solution")
        sql = f"SELECT {cols} FROM runs"
        args: tuple = ()
        if experiment is not None:
            sql += " WHERE experiment = ?"
            args = (experiment,)
        latest: dict[tuple, dict[str, Any]] = {}
        for r in self.con.execute(sql + " ORDER BY finished_at", args):
            d = dict(r)
            for name in JSON_COLUMNS:
                if d[name] is not None:
                    d[name] = json.loads(d[name])
            d["success"] = bool(d["success"])
            ident = (d["experiment"], d["task"], d["scheme"], d["nodes"], d["init"], d["solver"])
            latest.pop(ident, None)
            latest[ident] = d
        return list(latest.values())

    def solution(self, key: str) -> dict[str, Any] | None:
        """The stored `Solution.to_dict()` of a run, if any."""
        r = self.con.execute("SELECT solution FROM runs WHERE key = ?", (key,)).fetchone()
        return None if r is None or r[0] is None else json.loads(r[0])
