"""The results store: one SQLite database, `DIR/results.sqlite`, one row per run.

Why SQLite: every finished run is one committed transaction, so a study that is
interrupted (Ctrl-C, a killed job, a crashed machine) keeps every run it finished and the
next invocation resumes from there; it is in the standard library (no extra dependency);
and the results are queryable with any SQLite client (`sqlite3 DIR/results.sqlite
"select task, solver, solve_time from runs"`). WAL mode lets `rusttraj report` read while
a study is still writing. Only the coordinating process writes; workers return rows.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any

FILENAME = "results.sqlite"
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


def _connect(path: Path) -> sqlite3.Connection:
    con = sqlite3.connect(path, timeout=30.0)
    con.row_factory = sqlite3.Row
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=NORMAL")
    return con


class Store:
    """Read and append runs of one study directory."""

    def __init__(self, con: sqlite3.Connection, path: Path) -> None:
        self.con = con
        self.path = path

    @classmethod
    def create(cls, directory: str | Path) -> Store:
        """Opens the store of `directory`, creating the directory and the store if needed."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        path = d / FILENAME
        if path.exists():
            return cls.open(d)
        con = _connect(path)
        with con:
            con.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            con.execute(
                "CREATE TABLE experiments (name TEXT PRIMARY KEY, kind TEXT NOT NULL, "
                "title TEXT, spec TEXT NOT NULL, position INTEGER NOT NULL)"
            )
            cols = ", ".join(f"{c} {t}" for c, t in COLUMNS)
            con.execute(f"CREATE TABLE runs ({cols})")
            con.execute("CREATE INDEX runs_experiment ON runs (experiment)")
            con.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [("format", FORMAT), ("schema_version", SCHEMA_VERSION)],
            )
        return cls(con, path)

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
            meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as exc:
            raise StoreError(
                f"{path}: not a rusttraj benchmark store ({exc}); {expected}"
            ) from None
        if meta.get("format") != FORMAT:
            raise StoreError(f"{path}: not a rusttraj benchmark store; {expected}")
        if meta.get("schema_version") != SCHEMA_VERSION:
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
        with self.con:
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
        """Keys of the stored runs."""
        return {r[0] for r in self.con.execute("SELECT key FROM runs")}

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
        with self.con:
            self.con.execute(f"INSERT OR REPLACE INTO runs VALUES ({marks})", values)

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
