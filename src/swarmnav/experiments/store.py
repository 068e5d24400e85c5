"""The result store of sweeps: one SQLite file, one row per run, resumable.

The key of a run is ``(scenario_hash, robots, seed, method)``. Every write is one short
transaction (WAL journal), so a sweep killed at any moment loses at most the runs in flight.
SQLite in WAL mode needs a local file system (not NFS): put the database on a local disk.
"""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from swarmnav.scenario import Scenario

#: The columns of one run in the store and in the CSV export (besides the metrics JSON).
RUN_COLUMNS: tuple[str, ...] = (
    "scenario_hash",
    "scenario",
    "robots",
    "seed",
    "method",
    "completed",
    "completion_step",
    "steps",
    "contacts",
    "wall_time_s",
    "congestion",
    "min_pair_distance",
)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    scenario_hash TEXT NOT NULL,
    scenario TEXT NOT NULL,
    robots INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    method TEXT NOT NULL,
    completed INTEGER NOT NULL,
    completion_step INTEGER,
    steps INTEGER,
    contacts INTEGER,
    wall_time_s REAL,
    congestion INTEGER,
    min_pair_distance REAL,
    metrics TEXT NOT NULL,
    created_at TEXT NOT NULL,
    PRIMARY KEY (scenario_hash, robots, seed, method)
);
CREATE TABLE IF NOT EXISTS scenarios (
    scenario_hash TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    yaml TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS cells (
    scenario_hash TEXT PRIMARY KEY,
    study_hash TEXT NOT NULL,
    overrides TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS stops (
    scenario_hash TEXT NOT NULL,
    robots INTEGER NOT NULL,
    method TEXT NOT NULL,
    target REAL NOT NULL,
    seeds INTEGER NOT NULL,
    mean REAL,
    sem REAL,
    reached INTEGER NOT NULL,
    PRIMARY KEY (scenario_hash, robots, method, target)
);
CREATE TABLE IF NOT EXISTS claims (
    scenario_hash TEXT NOT NULL,
    robots INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    method TEXT NOT NULL,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    claimed_at REAL NOT NULL,
    PRIMARY KEY (scenario_hash, robots, seed, method)
);
"""

#: A claim older than this is taken over even if its owner looks alive (another machine).
CLAIM_LEASE_S = 6 * 3600.0

Key = tuple[int, int, str]  # (robots, seed, method) within one scenario hash


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` still exists on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _retry_locked(
    action: Callable[[], object],
    timeout_s: float,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> None:
    """Run ``action``, again after a short wait (5 ms, doubling up to 0.2 s) while SQLite says
    the file is locked or busy, for at most ``timeout_s`` by ``clock``."""
    deadline = clock() + timeout_s
    wait = 0.005
    while True:
        try:
            action()
            return
        except sqlite3.OperationalError as exc:
            text = str(exc).lower()
            if ("locked" not in text and "busy" not in text) or clock() >= deadline:
                raise
        sleep(wait)
        wait = min(2 * wait, 0.2)


#: Marks an SQLite file as a swarmnav result store (``PRAGMA application_id``: "SWNV").
APPLICATION_ID = 0x53574E56


class NotAStore(ValueError):
    """An SQLite file (or other file) that is not a swarmnav result store: never written to."""


class ResultStore:
    """Runs of sweeps in an SQLite file, one row per ``(scenario_hash, robots, seed, method)``.

    WAL mode lets readers read while a writer writes; the busy timeout makes concurrent writers
    (several sweeps on one file) wait for each other instead of failing. Every write is one
    short ``BEGIN IMMEDIATE`` transaction. A new store is marked with ``APPLICATION_ID``; a
    file that holds anything else (another program's tables, a ``runs`` table of other
    columns) raises ``NotAStore`` before anything is written. ``read_only`` opens an existing
    store for reading alone (and never creates one).
    """

    def __init__(self, path: str | Path, timeout_s: float = 60.0, read_only: bool = False) -> None:
        self.path = Path(path)
        if read_only:
            self.conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=timeout_s,
                                        isolation_level=None)  # fmt: skip
            self._check_ours(required=True)
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # isolation_level=None: no implicit transactions; we open them explicitly.
        self.conn = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None)
        self.conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
        try:
            self._check_ours(required=False)
        except BaseException:
            self.conn.close()
            raise
        # Switching a new file to WAL needs an exclusive lock, and SQLite may answer "locked"
        # at once, without its busy handler, while another writer opens the same file: retry.
        _retry_locked(lambda: self.conn.execute("PRAGMA journal_mode = WAL"), timeout_s)
        _retry_locked(self._create_schema, timeout_s)

    def _check_ours(self, required: bool) -> None:
        """``NotAStore`` unless the file is empty (and not ``required``) or a store of ours."""
        try:
            app = int(self.conn.execute("PRAGMA application_id").fetchone()[0])
            tables = {r[0] for r in self.conn.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}  # fmt: skip
            cols = [r[1] for r in self.conn.execute("PRAGMA table_info(runs)")]
        except sqlite3.DatabaseError as exc:
            raise NotAStore(f"not an SQLite database ({exc})") from None
        if not tables and app == 0 and not required:
            return  # a new file: ours from now on
        expected = [*RUN_COLUMNS, "metrics", "created_at"]
        if (
            app not in (0, APPLICATION_ID)
            or tables - {"runs", "scenarios", "claims", "cells", "stops"}
            or ("runs" in tables and cols != expected)
        ):
            raise NotAStore("not a swarmnav result store (it holds other tables)")
        if required and "runs" not in tables:
            raise NotAStore("not a swarmnav result store (no runs table)")

    def _create_schema(self) -> None:
        with self.transaction():
            self.conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            for stmt in _SCHEMA.split(";"):
                if stmt.strip():
                    self.conn.execute(stmt)

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.conn.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One write transaction. IMMEDIATE takes the write lock at once, so the busy timeout
        applies here rather than failing on a lock upgrade half-way through."""
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    def add_scenario(self, scenario_hash: str, scenario: Scenario) -> None:
        """Remember the base scenario of a hash (to reproduce or inspect a sweep later)."""
        with self.transaction() as c:
            c.execute(
                "INSERT OR IGNORE INTO scenarios VALUES (?, ?, ?)",
                (scenario_hash, scenario.name, scenario.to_yaml()),
            )

    def add_cell(self, scenario_hash: str, study_hash: str, overrides: dict[str, Any]) -> None:
        """Remember that the runs of ``scenario_hash`` are the cell ``overrides`` (``{path:
        value}``, see ``experiments.study``) of the study of base ``study_hash``."""
        row = (scenario_hash, study_hash, json.dumps(overrides, sort_keys=True))
        with self.transaction() as c:
            c.execute("INSERT OR IGNORE INTO cells VALUES (?, ?, ?)", row)

    def cells(self, study_hash: str | None = None) -> dict[str, dict[str, Any]]:
        """``{scenario_hash: overrides}`` of the cells of a study (of every study if None)."""
        sql, args = "SELECT scenario_hash, overrides FROM cells", ()
        if study_hash is not None:
            sql, args = sql + " WHERE study_hash = ?", (study_hash,)
        return {str(h): json.loads(o) for h, o in self.conn.execute(sql, args)}

    def studies(self) -> list[tuple[str, str, int, int]]:
        """``(study_hash, scenario name, cells, runs)`` of each study in the store; a sweep
        stored before cells were kept counts as a study of one cell."""
        out = {}
        named = {str(h): str(n) for h, n in self.conn.execute(
            "SELECT scenario_hash, name FROM scenarios")}  # fmt: skip
        counts = {str(h): int(k) for h, k in self.conn.execute(
            "SELECT scenario_hash, COUNT(*) FROM runs GROUP BY scenario_hash")}  # fmt: skip
        of = {str(h): str(s) for h, s in self.conn.execute(
            "SELECT scenario_hash, study_hash FROM cells")}  # fmt: skip
        for h, k in counts.items():
            study = of.get(h, h)
            cells, runs = out.get(study, (0, 0))
            out[study] = (cells + 1, runs + k)
        return [(h, named.get(h, "?"), c, r) for h, (c, r) in sorted(out.items())]

    def add_stop(
        self, scenario_hash: str, robots: int, method: str, seeds: int, target: float,
        estimate: tuple[float, float] | None, reached: bool,
    ) -> None:  # fmt: skip
        """Record where an adaptive sweep (``--until-sem target``) stopped a cell: after
        ``seeds`` seeds, with ``estimate`` = ``(mean, standard error)`` of its iterations
        (None if undefined), ``reached`` if the error fell below ``target`` x mean (else the
        cap of seeds stopped it)."""
        mean, sem = estimate if estimate is not None else (None, None)
        row = (scenario_hash, int(robots), str(method), float(target), int(seeds), mean, sem,
               int(reached))  # fmt: skip
        with self.transaction() as c:
            c.execute("INSERT OR REPLACE INTO stops VALUES (?, ?, ?, ?, ?, ?, ?, ?)", row)

    def stops(self, scenario_hash: str) -> list[dict[str, Any]]:
        """The stops of adaptive sweeps on ``scenario_hash`` (``add_stop``), by robots, method
        and target."""
        cols = ("robots", "method", "target", "seeds", "mean", "sem", "reached")
        cur = self.conn.execute(
            f"SELECT {', '.join(cols)} FROM stops WHERE scenario_hash = ? "
            "ORDER BY robots, method, target", (scenario_hash,))  # fmt: skip
        return [{**dict(zip(cols, r, strict=True)), "reached": bool(r[-1])} for r in cur]

    def insert(
        self, scenario_hash: str, robots: int, seed: int, method: str, metrics: dict[str, Any]
    ) -> bool:
        """Store one run (one transaction). False if the key was already there (kept as is)."""
        completed = bool(metrics.get("completed"))
        row = (
            scenario_hash,
            str(metrics.get("scenario", "")),
            int(robots),
            int(seed),
            str(method),
            int(completed),
            metrics.get("completion_step"),
            metrics.get("steps"),
            metrics.get("contacts"),
            metrics.get("wall_time_s"),
            metrics.get("congestion"),
            metrics.get("min_pair_distance"),
            json.dumps(metrics, sort_keys=True),
            datetime.now(UTC).isoformat(timespec="seconds"),
        )
        with self.transaction() as c:
            cur = c.execute(f"INSERT OR IGNORE INTO runs VALUES ({', '.join('?' * 14)})", row)
            c.execute(
                "DELETE FROM claims WHERE scenario_hash = ? AND robots = ? AND seed = ? "
                "AND method = ?", (scenario_hash, int(robots), int(seed), str(method)),
            )  # fmt: skip
            return cur.rowcount == 1

    def claim(self, scenario_hash: str, keys: Iterable[Key]) -> list[Key]:
        """Claim the runs ``keys`` for this process, in one transaction; returns those it got:
        not stored yet, and not claimed by another live sweep. A claim whose owner is gone
        (its process is not alive on this host, or the lease ran out) is taken over."""
        me_host, me_pid, now = socket.gethostname(), os.getpid(), time.time()
        got: list[Key] = []
        with self.transaction() as c:
            done = self.done_keys(scenario_hash)
            held = {
                (int(r), int(s), str(m)): (h, int(p), float(t))
                for r, s, m, h, p, t in c.execute(
                    "SELECT robots, seed, method, host, pid, claimed_at FROM claims "
                    "WHERE scenario_hash = ?", (scenario_hash,))
            }  # fmt: skip
            for key in keys:
                if key in done:
                    continue
                owner = held.get(key)
                if owner is not None and (owner[0], owner[1]) != (me_host, me_pid):
                    host, pid, at = owner
                    fresh = now - at < CLAIM_LEASE_S
                    if fresh and (host != me_host or pid_alive(pid)):
                        continue  # another sweep is on it
                c.execute("INSERT OR REPLACE INTO claims VALUES (?, ?, ?, ?, ?, ?, ?)",
                          (scenario_hash, *key, me_host, me_pid, now))  # fmt: skip
                got.append(key)
        return got

    def release(self, scenario_hash: str) -> None:
        """Drop this process's claims on ``scenario_hash`` (done, failed or interrupted)."""
        with self.transaction() as c:
            c.execute("DELETE FROM claims WHERE scenario_hash = ? AND host = ? AND pid = ?",
                      (scenario_hash, socket.gethostname(), os.getpid()))  # fmt: skip

    def done_keys(self, scenario_hash: str) -> set[Key]:
        """The ``(robots, seed, method)`` already stored for a scenario hash."""
        cur = self.conn.execute(
            "SELECT robots, seed, method FROM runs WHERE scenario_hash = ?", (scenario_hash,)
        )
        return {(int(r), int(s), str(m)) for r, s, m in cur}

    def rows(self, scenario_hash: str | None = None) -> list[dict[str, Any]]:
        """Stored runs as dicts (``RUN_COLUMNS`` plus ``metrics``, parsed), sorted by key."""
        cols = ", ".join((*RUN_COLUMNS, "metrics"))
        sql = f"SELECT {cols} FROM runs"
        args: tuple[Any, ...] = ()
        if scenario_hash is not None:
            sql += " WHERE scenario_hash = ?"
            args = (scenario_hash,)
        sql += " ORDER BY scenario_hash, robots, method, seed"
        out = []
        for values in self.conn.execute(sql, args):
            row = dict(zip((*RUN_COLUMNS, "metrics"), values, strict=True))
            row["completed"] = bool(row["completed"])
            row["metrics"] = json.loads(row["metrics"])
            out.append(row)
        return out

    def hashes(self) -> list[tuple[str, str, int]]:
        """``(scenario_hash, scenario name, number of runs)`` of each sweep in the store."""
        cur = self.conn.execute(
            "SELECT scenario_hash, MIN(scenario), COUNT(*) FROM runs GROUP BY scenario_hash "
            "ORDER BY scenario_hash"
        )
        return [(str(h), str(n), int(k)) for h, n, k in cur]

    def integrity(self) -> str:
        return str(self.conn.execute("PRAGMA integrity_check").fetchone()[0])
