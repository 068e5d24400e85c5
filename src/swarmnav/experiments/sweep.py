"""Scalability sweeps (paper Fig. 8): many runs of one scenario, resized, stored in SQLite.

A sweep runs every combination of a number of robots, a seed and a method. Each combination is
``resize_scenario(scenario, robots).with_overrides(method=method, seed=seed)``: the robots are
split equally between the scenario's groups and their ellipses scaled to keep the density.

The result store's key is ``(scenario_hash, robots, seed, method)`` where ``scenario_hash`` is
:func:`sweep_hash` of the *base* scenario (with ``--steps`` applied): its content hash with the
method and seed normalised, since the sweep overrides both. The key is therefore stable across
runs and machines and independent of what the base file says for ``method`` and ``seed``; any
other change to the scenario (gains, distances, ``max_steps``...) gives a new hash, so results of
different set-ups never mix.

Workers only compute; the parent process writes each result as it arrives, one transaction per
run, so a sweep killed at any moment loses at most the runs in flight, and running the same
command again does only the missing runs. Runs are deterministic for a seed, so the results do
not depend on the backend (local processes or dask) nor on the order of completion.

SQLite in WAL mode needs a local file system (not NFS): put the database on a local disk.
"""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import sqlite3
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from swarmnav.experiments.scenario import METHODS, Scenario, resize_scenario
from swarmnav.io import atomic_path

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

ProgressCallback = Callable[[int, int, float | None], None]


# -- parsing ---------------------------------------------------------------------------------


def parse_robots(text: str) -> list[int]:
    """Robot counts: ``START:STOP:STEP`` (inclusive stop, as in the paper's 10 to 110 by 10)
    or a comma list ``20,40,100``. Raises ``ValueError`` saying what is wrong."""
    s = text.strip()
    if not s:
        raise ValueError("'': expected START:STOP:STEP or a comma list of counts")
    if ":" in s:
        parts = s.split(":")
        if len(parts) != 3 or not all(re.fullmatch(r"\s*\d+\s*", p) for p in parts):
            raise ValueError(f"{text!r}: expected START:STOP:STEP with three integers")
        start, stop, step = (int(p) for p in parts)
        if step < 1:
            raise ValueError(f"{text!r}: STEP must be >= 1")
        if start < 1:
            raise ValueError(f"{text!r}: START must be >= 1")
        if stop < start:
            raise ValueError(f"{text!r}: STOP must be >= START")
        return list(range(start, stop + 1, step))
    counts = []
    for p in s.split(","):
        if not re.fullmatch(r"\s*\d+\s*", p):
            raise ValueError(f"{text!r}: {p.strip()!r} is not a positive integer")
        n = int(p)
        if n < 1:
            raise ValueError(f"{text!r}: counts must be >= 1")
        counts.append(n)
    if len(set(counts)) != len(counts):
        raise ValueError(f"{text!r}: a count is repeated")
    return counts


def sweep_hash(scenario: Scenario) -> str:
    """The store's key for a base scenario: its content hash, method and seed normalised."""
    return scenario.with_overrides(method=METHODS[0], seed=0).content_hash()


# -- the result store ------------------------------------------------------------------------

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
"""

Key = tuple[int, int, str]  # (robots, seed, method) within one scenario hash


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


class ResultStore:
    """Runs of sweeps in an SQLite file, one row per ``(scenario_hash, robots, seed, method)``.

    WAL mode lets readers read while a writer writes; the busy timeout makes concurrent writers
    (several sweeps on one file) wait for each other instead of failing. Every write is one
    short ``BEGIN IMMEDIATE`` transaction.
    """

    def __init__(self, path: str | Path, timeout_s: float = 60.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # isolation_level=None: no implicit transactions; we open them explicitly.
        self.conn = sqlite3.connect(self.path, timeout=timeout_s, isolation_level=None)
        self.conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
        # Switching a new file to WAL needs an exclusive lock, and SQLite may answer "locked"
        # at once, without its busy handler, while another writer opens the same file: retry.
        _retry_locked(lambda: self.conn.execute("PRAGMA journal_mode = WAL"), timeout_s)
        _retry_locked(self._create_schema, timeout_s)

    def _create_schema(self) -> None:
        with self.transaction():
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
            return cur.rowcount == 1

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


# -- running ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepTask:
    """One run of a sweep: the key and the resolved scenario (as JSON-able data for workers)."""

    robots: int
    seed: int
    method: str
    scenario: dict[str, Any] = field(repr=False, compare=False)

    @property
    def key(self) -> Key:
        return (self.robots, self.seed, self.method)


@dataclass
class SweepOutcome:
    scenario_hash: str
    total: int
    skipped: int  # already in the store
    ran: int  # computed and stored now
    failures: list[tuple[Key, str]] = field(default_factory=list)


class SweepError(RuntimeError):
    """Some runs raised; the others are stored. ``outcome`` says which."""

    def __init__(self, outcome: SweepOutcome) -> None:
        self.outcome = outcome
        (r, s, m), msg = outcome.failures[0]
        super().__init__(
            f"{len(outcome.failures)} run(s) failed; first: robots={r} seed={s} method={m}: {msg}"
        )


def _seed_list(seeds: int | Sequence[int]) -> list[int]:
    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"{seeds}: must be >= 1")
        return list(range(seeds))
    out = [int(s) for s in seeds]
    if not out or min(out) < 0:
        raise ValueError(f"{out}: give at least one seed, each >= 0")
    return sorted(set(out))


def plan_sweep(
    scenario: Scenario,
    robots: Sequence[int],
    seeds: int | Sequence[int],
    methods: Sequence[str],
) -> list[SweepTask]:
    """Every combination, validated (``ValueError`` naming the option) before anything runs.

    Seeds: an int ``k`` means seeds ``0 .. k-1``. Ordered largest robots first: the longest
    runs start first, which shortens the makespan on a pool and makes the ETA pessimistic
    rather than optimistic.
    """
    try:
        seed_list = _seed_list(seeds)
    except ValueError as exc:
        raise ValueError(f"--seeds: {exc}") from None
    if not methods:
        raise ValueError("--methods: give at least one method")
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"--methods: {m!r}: unknown method (one of {', '.join(METHODS)})")
    if not robots:
        raise ValueError("--robots: give at least one count")
    tasks = []
    for n in sorted(set(robots), reverse=True):
        try:
            sized = resize_scenario(scenario, n)
        except ValueError as exc:
            raise ValueError(f"--robots: {n}: {exc}") from None
        for m in dict.fromkeys(methods):
            for s in seed_list:
                data = sized.with_overrides(method=m, seed=s).model_dump(mode="json")
                tasks.append(SweepTask(n, s, m, data))
    return tasks


def _init_worker() -> None:
    # The parent handles Ctrl-C and stops the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_task(scenario: dict[str, Any]) -> dict[str, Any]:
    """Worker side: run one resolved scenario and return its metrics (JSON-able)."""
    import numba

    # One numba thread per run, so N workers use N cores rather than N x cores. Set at run
    # time, not through NUMBA_NUM_THREADS: numba (which unpickling this function imports)
    # has read that already, and refuses to compile once it changes under launched threads.
    # Thread-local in numba: also right for a dask worker's task thread.
    numba.set_num_threads(1)
    from swarmnav.experiments.runner import run_scenario

    return run_scenario(Scenario.model_validate(scenario)).metrics


def _iter_processes(
    tasks: list[SweepTask], workers: int
) -> Iterator[tuple[SweepTask, dict[str, Any] | None, str | None]]:
    # spawn: fresh interpreters, safe with numba's (and BLAS') threads in the parent.
    ex = ProcessPoolExecutor(
        max_workers=workers, mp_context=get_context("spawn"), initializer=_init_worker
    )
    try:
        pending = {ex.submit(run_task, t.scenario): t for t in tasks}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                task = pending.pop(fut)
                exc = fut.exception()
                if exc is None:
                    yield task, fut.result(), None
                else:
                    yield task, None, f"{type(exc).__name__}: {exc}"
    except BaseException:
        # Interrupted (Ctrl-C, or the consumer stopped): do not wait for the runs in flight.
        for p in list(getattr(ex, "_processes", {}).values()):
            p.terminate()
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


def _iter_dask(
    tasks: list[SweepTask], scheduler: str | None, dask_local: int | None
) -> Iterator[tuple[SweepTask, dict[str, Any] | None, str | None]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # the optional extra "sweep"
        raise RuntimeError(
            "the dask backend needs dask[distributed]: pip install swarmnav[sweep]"
        ) from exc
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=dask_local or os.cpu_count() or 1,
            threads_per_worker=1,  # numba's workqueue layer is not safe in threads at once
            processes=True,
            dashboard_address=None,
            env={"NUMBA_NUM_THREADS": "1"},
        )
    client = Client(cluster if cluster is not None else scheduler)
    try:
        futures = {}
        for t in tasks:
            key = f"swarmnav-run-{t.robots}-{t.seed}-{t.method}-{uuid.uuid4().hex[:8]}"
            futures[client.submit(run_task, t.scenario, key=key, pure=False)] = t
        for fut in as_completed(futures):
            task = futures[fut]
            if fut.status == "error":
                exc = fut.exception()
                yield task, None, f"{type(exc).__name__}: {exc}"
            else:
                yield task, fut.result(), None
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(
    scenario: Scenario,
    robots: Sequence[int],
    seeds: int | Sequence[int],
    methods: Sequence[str],
    db: str | Path,
    backend: str = "processes",
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    progress: ProgressCallback | None = None,
) -> SweepOutcome:
    """Run the combinations not yet in ``db``; store each as it finishes.

    ``backend="processes"``: a local process pool of ``workers`` (default: the CPU count).
    ``backend="dask"`` (implied by ``scheduler`` or ``dask_local``): an existing cluster at
    ``scheduler`` (``tcp://host:port``; its workers need swarmnav installed and one thread each)
    or a ``LocalCluster`` of ``dask_local`` single-threaded worker processes.
    ``progress(done, total, eta_seconds)``: ``done`` counts runs already stored; the ETA
    (None until a run has finished) comes from this sweep's throughput so far.
    Raises ``ValueError`` on bad input before running anything, ``SweepError`` at the end if
    some runs raised (the others are stored).
    """
    if scheduler is not None or dask_local is not None:
        backend = "dask"
    if backend not in ("processes", "dask"):
        raise ValueError(f"--backend: {backend!r}: expected processes or dask")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers: {workers}: must be >= 1")
    if dask_local is not None and dask_local < 1:
        raise ValueError(f"--dask-local: {dask_local}: must be >= 1")
    if scheduler is not None and dask_local is not None:
        raise ValueError("--scheduler: give either --scheduler or --dask-local, not both")
    tasks = plan_sweep(scenario, robots, seeds, methods)
    key_hash = sweep_hash(scenario)
    with ResultStore(db) as store:
        store.add_scenario(key_hash, scenario)
        done_keys = store.done_keys(key_hash)
        todo = [t for t in tasks if t.key not in done_keys]
        outcome = SweepOutcome(key_hash, len(tasks), len(tasks) - len(todo), 0)
        done = outcome.skipped
        if progress is not None:
            progress(done, outcome.total, None if todo else 0.0)
        if not todo:
            return outcome
        if backend == "processes":
            n = min(workers or os.cpu_count() or 1, len(todo))
            results = _iter_processes(todo, n)
        else:
            results = _iter_dask(todo, scheduler, dask_local)
        t0 = time.monotonic()
        # closing(): if storing fails or is interrupted, the pool stops at once.
        with closing(results):
            for task, metrics, error in results:
                if metrics is not None:
                    store.insert(key_hash, task.robots, task.seed, task.method, metrics)
                    outcome.ran += 1
                else:
                    outcome.failures.append((task.key, error or "unknown error"))
                done += 1
                if progress is not None:
                    finished = outcome.ran + len(outcome.failures)
                    rate = finished / max(time.monotonic() - t0, 1e-9)
                    progress(done, outcome.total, (outcome.total - done) / rate)
    if outcome.failures:
        raise SweepError(outcome)
    return outcome


# -- summaries -------------------------------------------------------------------------------


def summarise(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per ``(robots, method)``, sorted: the iterations to completion (``completion_step``).

    ``n``: runs; ``n_completed`` / ``n_not_completed``: runs that did / did not complete within
    ``max_steps``. ``mean``, ``std``, ``min``, ``max`` are over the *completed* runs only (a run
    that did not complete has no completion step; it is counted, not dropped silently — note
    that leaving it out biases the mean low). ``std`` is the sample standard deviation
    (``ddof=1``; the paper does not say which), None with fewer than two completed runs.
    ``mean`` is None when no run completed. ``gain`` = ``(T_unc - T_coord) / T_unc`` and
    ``ratio`` = ``T_unc / T_coord`` of the means at that size (the same on both methods' rows;
    None unless both have a mean).
    """
    groups: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((int(r["robots"]), str(r["method"])), []).append(r)
    out = []
    for (n, m), rs in sorted(groups.items()):
        steps = np.array([r["completion_step"] for r in rs if r["completed"]], dtype=float)
        k = len(steps)
        out.append(
            {
                "robots": n,
                "method": m,
                "n": len(rs),
                "n_completed": k,
                "n_not_completed": len(rs) - k,
                "mean": float(steps.mean()) if k else None,
                "std": float(steps.std(ddof=1)) if k > 1 else None,
                "min": float(steps.min()) if k else None,
                "max": float(steps.max()) if k else None,
                "gain": None,
                "ratio": None,
            }
        )
    means = {(s["robots"], s["method"]): s["mean"] for s in out}
    for s in out:
        t_unc = means.get((s["robots"], "uncoordinated"))
        t_coord = means.get((s["robots"], "coordinated"))
        if t_unc and t_coord:
            s["gain"] = (t_unc - t_coord) / t_unc
            s["ratio"] = t_unc / t_coord
    return out


def gains(summary: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per size: ``robots``, ``T_coord``, ``T_unc``, ``gain``, ``ratio``."""
    by_n: dict[int, dict[str, Any]] = {}
    for s in summary:
        row = by_n.setdefault(
            s["robots"],
            {"robots": s["robots"], "T_coord": None, "T_unc": None},
        )
        row["gain"], row["ratio"] = s["gain"], s["ratio"]
        if s["method"] == "coordinated":
            row["T_coord"] = s["mean"]
        elif s["method"] == "uncoordinated":
            row["T_unc"] = s["mean"]
    return [by_n[n] for n in sorted(by_n)]


def linear_fit(
    summary: Sequence[dict[str, Any]], method: str = "coordinated"
) -> dict[str, float] | None:
    """Least-squares line (``numpy.polyfit``) of a method's mean iterations vs robots.

    Returns ``slope``, ``intercept``, ``r2`` (``1 - SS_res / SS_tot``; 1.0 for constant data)
    and ``points``; None with fewer than two sizes that have a mean.
    """
    pts = [
        (s["robots"], s["mean"]) for s in summary if s["method"] == method and s["mean"] is not None
    ]
    if len({x for x, _ in pts}) < 2:
        return None
    x = np.array([p[0] for p in pts], dtype=float)
    y = np.array([p[1] for p in pts], dtype=float)
    slope, intercept = np.polyfit(x, y, 1)
    ss_res = float(((y - (slope * x + intercept)) ** 2).sum())
    ss_tot = float(((y - y.mean()) ** 2).sum())
    # Constant data: the fitted line is exact, so R² = 1 by convention.
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    return {"slope": float(slope), "intercept": float(intercept), "r2": r2, "points": len(pts)}


def export_csv(rows: Iterable[dict[str, Any]], path: str | Path) -> Path:
    """One line per run (``RUN_COLUMNS``), written atomically (temp file, then rename)."""
    path = Path(path)
    with atomic_path(path, suffix=".csv") as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(RUN_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({**r, "completed": int(bool(r["completed"]))})
    return path
