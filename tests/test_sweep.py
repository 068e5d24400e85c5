"""Scalability sweeps (Fig. 8): parsing, summaries, the SQLite store under concurrent writers,
kill-and-resume of ``swarmnav sweep``, a dask LocalCluster against the process pool, and
``plot-sweep``'s figure and CSV.

The runs use a tiny scenario (two groups swapping places 5 m apart, ~0.3 s a run) and a sweep of
robots 4,6 x seeds 0-2 x both methods: 12 runs.
"""

import csv
import json
import math
import multiprocessing as mp
import os
import random
import re
import signal
import sqlite3
import subprocess
import sys
import time
import traceback
from pathlib import Path

import pytest
import yaml

from _util import TINY, swarmnav_here
from swarmnav.experiments.store import ResultStore
from swarmnav.experiments.summary import linear_fit, summarise
from swarmnav.experiments.sweep import parse_robots, run_sweep, sweep_hash
from swarmnav.scenario import load_scenario

CLI = [sys.executable, "-m", "swarmnav.cli"]

ROBOTS, SEEDS, METHODS = [4, 6], 3, ["coordinated", "uncoordinated"]
SWEEP_ARGS = ["--robots", "4,6", "--seeds", "3", "--methods", "coordinated,uncoordinated"]
EXPECTED_KEYS = {(n, s, m) for n in ROBOTS for s in range(SEEDS) for m in METHODS}


def keyed(db: Path) -> dict[tuple[int, int, str], tuple]:
    with ResultStore(db) as store:
        return {
            (r["robots"], r["seed"], r["method"]): (
                r["completed"], r["completion_step"], r["steps"], r["contacts"], r["congestion"]
            )
            for r in store.rows()
        }  # fmt: skip


def count_rows(db: Path) -> int:
    """Rows in the store, 0 while it or its table does not exist yet."""
    if not db.exists():  # connecting would create it
        return 0
    try:
        conn = sqlite3.connect(db, timeout=10)
        try:
            return conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.OperationalError:
        return 0


def integrity(db: Path) -> str:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]
    finally:
        conn.close()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scen") / "tiny.yaml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def pool_db(tiny, tmp_path_factory) -> Path:
    """A clean sweep on the local process pool: the reference of the other backends."""
    db = tmp_path_factory.mktemp("pool") / "pool.sqlite"
    scenario, _ = load_scenario(tiny)
    calls = []
    out = run_sweep(scenario, ROBOTS, SEEDS, METHODS, db, workers=2,
                    progress=lambda d, t, eta: calls.append((d, t, eta)))  # fmt: skip
    assert (out.total, out.skipped, out.ran, out.failures) == (12, 0, 12, [])
    # Progress: from 0 to 12 of 12, one step per run; an ETA once a run finished, 0 at the end.
    assert [d for d, _, _ in calls] == list(range(13))
    assert {t for _, t, _ in calls} == {12}
    assert calls[0][2] is None and calls[-1][2] == 0
    assert all(eta is not None and eta >= 0 for _, _, eta in calls[1:])
    return db


# -- parsing and summaries -------------------------------------------------------------------


def test_parse_robots():
    assert parse_robots("10:110:10") == [10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110]
    assert parse_robots("10:110:25") == [10, 35, 60, 85, 110]  # stop only if on the grid
    assert parse_robots("5:5:1") == [5]
    assert parse_robots("20, 40,100") == [20, 40, 100]
    assert parse_robots("7") == [7]


@pytest.mark.parametrize(
    "text", ["", "10:5:1", "10:110", "10:110:0", "0:10:5", "a,b", "0,10", "10,10", "1.5",
             "-5:10:1", "10:20:-1", "10,,20"],
)  # fmt: skip
def test_parse_robots_rejects(text):
    with pytest.raises(ValueError, match=r"\S"):
        parse_robots(text)


def row(n, seed, method, step):
    return {"robots": n, "seed": seed, "method": method, "completed": step is not None,
            "completion_step": step}  # fmt: skip


def test_summarise_against_hand_computed_values():
    rows = [
        row(10, 0, "coordinated", 100), row(10, 1, "coordinated", 110),
        row(10, 2, "coordinated", 120),
        row(10, 0, "uncoordinated", 200), row(10, 1, "uncoordinated", 220),
        row(10, 2, "uncoordinated", None),  # did not complete: counted, not averaged
        row(20, 0, "coordinated", 130), row(20, 1, "coordinated", 130),
        row(20, 0, "uncoordinated", 390),
        row(30, 0, "coordinated", 170), row(30, 1, "coordinated", 190),
        row(30, 0, "uncoordinated", None),
    ]  # fmt: skip
    random.Random(1).shuffle(rows)
    s = {(x["robots"], x["method"]): x for x in summarise(rows)}
    assert list(s) == sorted(s)
    c10, u10 = s[10, "coordinated"], s[10, "uncoordinated"]
    assert (c10["n"], c10["n_completed"], c10["n_not_completed"]) == (3, 3, 0)
    assert c10["mean"] == 110 and c10["std"] == pytest.approx(10.0)  # sample std, ddof=1
    assert (u10["n"], u10["n_completed"], u10["n_not_completed"]) == (3, 2, 1)
    assert u10["mean"] == 210 and u10["std"] == pytest.approx(math.sqrt(200))
    assert c10["gain"] == u10["gain"] == pytest.approx((210 - 110) / 210)
    assert c10["ratio"] == pytest.approx(210 / 110)
    assert s[20, "coordinated"]["std"] == 0.0
    assert s[20, "uncoordinated"]["std"] is None  # one completed run: no sample std
    assert s[20, "coordinated"]["gain"] == pytest.approx((390 - 130) / 390)
    u30 = s[30, "uncoordinated"]
    assert u30["mean"] is None and u30["n_not_completed"] == 1 and u30["gain"] is None
    # Coordinated means 110, 130, 180 at 10, 20, 30: slope 3.5, intercept 70,
    # residuals 5, -10, 5 -> SS_res 150; SS_tot 900 + 100 + 1600 = 2600.
    fit = linear_fit(list(s.values()))
    assert fit["slope"] == pytest.approx(3.5) and fit["intercept"] == pytest.approx(70.0)
    assert fit["r2"] == pytest.approx(1 - 150 / 2600)
    assert fit["points"] == 3
    assert linear_fit([s[10, "coordinated"]]) is None


def test_sweep_hash_ignores_method_and_seed_only(tiny):
    scenario, _ = load_scenario(tiny)
    h = sweep_hash(scenario)
    assert h == sweep_hash(scenario.with_overrides(method="uncoordinated", seed=7))
    assert h != sweep_hash(scenario.with_overrides(max_steps=100))


# -- the store -------------------------------------------------------------------------------


def test_store_keeps_the_first_result_of_a_key(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        m = {"scenario": "x", "completed": True, "completion_step": 5, "contacts": 1}
        assert store.insert("h", 4, 0, "coordinated", m)
        assert not store.insert("h", 4, 0, "coordinated", {**m, "completion_step": 9})
        assert store.insert("h", 4, 1, "coordinated", {**m, "completed": False,
                                                          "completion_step": None})  # fmt: skip
        assert store.done_keys("h") == {(4, 0, "coordinated"), (4, 1, "coordinated")}
        assert store.done_keys("other") == set()
        rows = store.rows("h")
        assert [r["completion_step"] for r in rows] == [5, None]
        assert rows[0]["metrics"] == m and rows[1]["completed"] is False
        assert store.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


N_KEYS = 60


def _writer(db: str, worker: int, start, results) -> None:
    try:
        start.wait(300)  # (every writer imported: they open the store at once)
        store = ResultStore(db)  # opened by every writer at once: schema and WAL races too
        keys = list(range(N_KEYS))
        random.Random(worker).shuffle(keys)
        won = 0
        for k in keys:
            m = {"scenario": "w", "completed": True, "completion_step": 1000 + k, "w": worker}
            won += store.insert("h", 10 + k % 3, k, "coordinated", m)
        store.close()
        results.put((worker, won, None))
    except Exception:
        results.put((worker, 0, traceback.format_exc()))  # where it failed, not only what


def test_store_under_concurrent_writers(tmp_path):
    db = tmp_path / "shared.sqlite"
    ctx = mp.get_context("spawn")
    # A barrier of the writers, not an event set here: each takes seconds to import, and with
    # an event one could be done before another had opened the store.
    start, results = ctx.Barrier(4), ctx.Queue()
    procs = [ctx.Process(target=_writer, args=(str(db), w, start, results)) for w in range(4)]
    for p in procs:
        p.start()
    got = [results.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(30)
        assert p.exitcode == 0
    assert [e for _, _, e in got if e] == []
    assert sum(won for _, won, _ in got) == N_KEYS  # each key won by exactly one writer
    conn = sqlite3.connect(db)
    keys = conn.execute("SELECT robots, seed, method, completion_step FROM runs").fetchall()
    conn.close()
    assert len(keys) == N_KEYS
    assert sorted(keys) == sorted((10 + k % 3, k, "coordinated", 1000 + k) for k in range(N_KEYS))
    assert integrity(db) == "ok"


# -- running ---------------------------------------------------------------------------------


#: Seeds of the sweep that is killed: a run of the tiny scenario takes ~10 ms once its kernels
#: are loaded, so 12 runs could all be stored between two looks at the store; 160 cannot.
KILL_SEEDS = 40


def test_kill_and_resume(tiny, pool_db, tmp_path):
    db = tmp_path / "resume.sqlite"
    args = ["--robots", "4,6", "--seeds", str(KILL_SEEDS), "--methods", ",".join(METHODS)]
    expected = {(n, s, m) for n in ROBOTS for s in range(KILL_SEEDS) for m in METHODS}
    cmd = [*CLI, "sweep", str(tiny), *args, "--db", str(db), "--workers", "2"]
    # A new POSIX session: killing its process group kills the pool workers too.
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)  # fmt: skip
    try:
        # Wait for the first stored run, or for the sweep to end (it has bounded work).
        while count_rows(db) < 1 and proc.poll() is None:
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read().decode()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
    before = count_rows(db)
    assert 1 <= before < len(expected), "the sweep should be killed half-way"
    assert integrity(db) == "ok"

    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    assert f"{len(expected)} runs, {before} already in" in r.stdout
    conn = sqlite3.connect(db)
    keys = conn.execute("SELECT robots, seed, method FROM runs").fetchall()
    conn.close()
    assert len(keys) == len(set(keys)) == len(expected)
    assert set(keys) == expected
    assert integrity(db) == "ok"
    # Same results as a clean, uninterrupted sweep, on the runs both made.
    resumed = keyed(db)
    assert {k: resumed[k] for k in EXPECTED_KEYS} == keyed(pool_db)

    # Done: a third run does nothing.
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    total = len(expected)
    assert r.returncode == 0 and f"{total} runs, {total} already in" in r.stdout
    assert " 0 run now" in r.stdout


def test_workers_do_not_outlive_a_sweep_killed_with_sigkill(tiny, tmp_path):
    # Only the sweep itself is killed (not its process group): its pool's workers must see
    # it gone and exit on their own, not finish their run and wait on a pipe for ever.
    # (--no-batch: batched runs like these are made on threads of the sweep, not in workers.)
    import psutil

    db = tmp_path / "orphans.sqlite"
    cmd = [*CLI, "sweep", str(tiny), *SWEEP_ARGS, "--db", str(db), "--workers", "2",
           "--no-batch"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        while count_rows(db) < 1 and proc.poll() is None:
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read().decode()
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert workers, "the sweep should have worker processes by now"
    finally:
        proc.kill()
        proc.wait(30)
    gone, alive = psutil.wait_procs(workers, timeout=10)
    for p in alive:
        p.kill()
    assert not alive, f"{len(alive)} worker(s) alive 10 s after the sweep was killed"
    assert len(gone) == len(workers)


def test_batched_runs_are_made_on_threads_of_the_sweep(tiny, pool_db, tmp_path, monkeypatch):
    # pool_db's runs (batched, the default) were made on threads: no process pool at all, and
    # the same rows as one by one in worker processes (test_batched_and_unbatched_...).
    from concurrent.futures import ProcessPoolExecutor

    from swarmnav.experiments import sweep

    def no_pool(*args, **kwargs):
        raise AssertionError("batched runs of small swarms need no worker process")

    monkeypatch.setattr(sweep, "ProcessPoolExecutor", no_pool)
    scenario, _ = load_scenario(tiny)
    db = tmp_path / "threads.sqlite"
    out = run_sweep(scenario, ROBOTS, SEEDS, METHODS, db, workers=2)
    assert (out.ran, out.failures) == (12, [])
    assert keyed(db) == keyed(pool_db)
    # Unbatched runs still go to worker processes.
    monkeypatch.setattr(sweep, "ProcessPoolExecutor", ProcessPoolExecutor)
    seen = []
    monkeypatch.setattr(sweep, "_iter_threads", lambda *a: seen.append(a) or iter(()))
    run_sweep(scenario, [5], 1, ["coordinated"], tmp_path / "alone.sqlite", batched=False)
    assert not seen


def test_which_runs_go_on_threads(tiny):
    from swarmnav.experiments.sweep import threadable
    from swarmnav.sim.engine import PARALLEL_FROM

    scenario, _ = load_scenario(tiny)
    data = scenario.model_dump(mode="json")
    assert threadable(data)

    def changed(edit) -> bool:
        d = json.loads(json.dumps(data))
        edit(d)
        return threadable(d)

    # A swarm the engine runs on threads (its parallel kernels), the NumPy engine, another
    # robot model, noise: each made in a worker process.
    assert not changed(lambda d: d["groups"][0]["robots"].update(count=PARALLEL_FROM))
    assert changed(lambda d: d["groups"][0]["robots"].update(count=PARALLEL_FROM - 4))
    assert not changed(lambda d: d["simulation"].update(engine="reference"))
    assert not changed(lambda d: d["groups"][1]["robots"].update(model="differential"))
    assert not changed(lambda d: d["noise"].update(position=0.01))
    assert not changed(lambda d: d["sensing"].update(dropout=0.1))


def test_ctrl_c_stops_a_threaded_sweep_at_once(tmp_path):
    # Endless runs (no hierarchy: the groups never arrive), batched on the sweep's threads:
    # Ctrl-C must stop them half-way (their batch's cancel flag), store nothing of theirs and
    # exit with 130; the join at exit would wait for ever otherwise (the timeout guards).
    db = tmp_path / "ctrl-c.sqlite"
    # As in the paper (no return term, no waiting, no safety layer): abstraction-only runs
    # lose their robots and never complete.
    paper = tmp_path / "paper.yaml"
    paper.write_text(yaml.safe_dump(load_scenario("deviation-2groups")[0].as_in_the_paper()
                                    .model_dump(mode="json")))  # fmt: skip
    cmd = [
        *CLI,
        "sweep",
        str(paper),
        "--methods",
        "abstraction-only",
        "--robots",
        "10,20",
        "--seeds",
        "2",
        "--steps",
        "100000000",
        "--workers",
        "2",
        "--db",
        str(db),
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # (see test_bad_input: a shell without job control starts children ignoring SIGINT)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    time.sleep(4)  # loading, then stepping
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert count_rows(db) == 0
    assert integrity(db) == "ok"


@pytest.mark.acceptance
def test_sweep_from_a_plain_shell_compiles_in_its_workers(tiny, tmp_path):
    # A shell with no NUMBA_NUM_THREADS and a cold numba cache: each worker compiles the
    # kernels after numba has read its thread count. Changing that count under it (as the
    # workers once did, to run one thread each) made numba refuse to compile.
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    db = tmp_path / "cold.sqlite"
    cmd = [*CLI, "sweep", str(tiny), "--robots", "4", "--seeds", "1", "--methods",
           "coordinated", "--db", str(db), "--workers", "1"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert set(keyed(db)) == {(4, 0, "coordinated")}


def test_dask_local_cluster_matches_process_pool(tiny, pool_db, tmp_path):
    pytest.importorskip("distributed")
    scenario, _ = load_scenario(tiny)
    db = tmp_path / "dask.sqlite"
    out = run_sweep(scenario, ROBOTS, SEEDS, METHODS, db, dask_local=2)
    assert (out.ran, out.failures) == (12, [])
    rows = keyed(db)
    assert set(rows) == EXPECTED_KEYS
    assert rows == keyed(pool_db)
    assert all(v[0] for v in rows.values())  # the tiny runs all complete: steps are compared


def _stored(db: Path) -> dict[tuple, tuple]:
    # Every stored column of every run but the wall times, the metrics JSON too.
    with ResultStore(db) as store:
        out = {}
        for r in store.rows():
            m = {k: v for k, v in r["metrics"].items()
                 if k not in ("wall_time_s", "robot_steps_per_s")}  # fmt: skip
            cols = tuple(v for k, v in r.items() if k not in ("wall_time_s", "metrics"))
            out[(r["robots"], r["seed"], r["method"])] = (cols, m)
        return out


def test_batched_and_unbatched_sweeps_store_the_same_rows(tiny, pool_db, tmp_path):
    # pool_db's workers ran their tasks in batches (the default); here one by one.
    scenario, _ = load_scenario(tiny)
    db = tmp_path / "alone.sqlite"
    out = run_sweep(scenario, ROBOTS, SEEDS, METHODS, db, workers=2, batched=False)
    assert (out.ran, out.failures) == (12, [])
    alone, batched = _stored(db), _stored(pool_db)
    assert set(alone) == EXPECTED_KEYS
    assert alone == batched
    assert all(m["completed"] for _, m in alone.values())


def test_plot_sweep_writes_png_and_csv(pool_db, tmp_path):
    png, table = tmp_path / "fig" / "fig8.png", tmp_path / "runs.csv"
    r = subprocess.run([*CLI, "plot-sweep", str(pool_db), "--out", str(png), "--csv", str(table)],
                       capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with table.open(newline="") as f:
        lines = list(csv.DictReader(f))
    required = {"robots", "seed", "method", "completed", "completion_step", "contacts",
                "wall_time_s"}  # fmt: skip
    assert required <= set(lines[0])
    assert len(lines) == len(EXPECTED_KEYS)
    from_csv = {(int(x["robots"]), int(x["seed"]), x["method"]): int(x["completion_step"])
                for x in lines}  # fmt: skip
    assert from_csv == {k: v[1] for k, v in keyed(pool_db).items()}
    with ResultStore(pool_db) as store:
        summary = summarise(store.rows())
    for s in summary:
        assert f"{100 * s['gain']:.0f}%" in r.stdout
    fit = linear_fit(summary)
    assert f"R² = {fit['r2']:.4f}" in r.stdout
    assert not list(png.parent.glob(".*")) and not list(tmp_path.glob(".runs*"))  # no temp left


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["no-such-scenario"], "error: no-such-scenario: (file): "),
        (["{tiny}", "--robots", "10:5:1"], "error: --robots: '10:5:1': "),
        (["{tiny}", "--methods", "coordinated,warp"], "error: --methods: 'warp': unknown method"),
        (["{tiny}", "--seeds", "0"], "error: --seeds: 0: must be >= 1"),
        (["{tiny}", "--robots", "1"], "error: --robots: 1: need at least one robot per group"),
    ],
)
def test_sweep_bad_input_is_one_line(tiny, tmp_path, args, expected):
    db = tmp_path / "never.sqlite"
    args = [a.format(tiny=tiny) for a in args]
    r = swarmnav_here("sweep", *args, "--db", str(db))
    assert r.returncode == 2
    assert r.stderr.startswith(expected), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not db.exists()


def test_plot_sweep_without_a_store_is_one_line(tmp_path):
    r = subprocess.run([*CLI, "plot-sweep", str(tmp_path / "none.sqlite")], capture_output=True,
                       text=True, timeout=120, check=False)  # fmt: skip
    assert r.returncode == 2 and r.stderr.startswith("error: ")
    assert len(r.stderr.strip().splitlines()) == 1


def test_metrics_json_is_stored_whole(pool_db):
    with ResultStore(pool_db) as store:
        rows = store.rows()
    for r in rows:
        m = r["metrics"]
        assert m["n_robots"] == r["robots"] and m["seed"] == r["seed"]
        assert m["method"] == r["method"] and m["completion_step"] == r["completion_step"]
        assert "group_completion_steps" in m and "min_pair_distance" in m
        json.dumps(m)


def test_a_locked_file_is_retried_and_other_errors_are_not():
    from swarmnav.experiments.store import _retry_locked

    # A clock that stands still and a sleep that only records: no real time is involved.
    calls, waits = [], []

    def flaky():
        calls.append(1)
        if len(calls) < 3:
            raise sqlite3.OperationalError("database is locked")

    _retry_locked(flaky, 5.0, clock=lambda: 0.0, sleep=waits.append)
    assert len(calls) == 3 and waits == [0.005, 0.01]  # two waits, doubling
    # The deadline is the clock's: a refusal before it is retried, one after it is final.
    now, tries = iter([0.0, 1.0, 6.0]), []

    def locked():
        tries.append(1)
        raise sqlite3.OperationalError("database is locked")

    with pytest.raises(sqlite3.OperationalError, match="locked"):
        _retry_locked(locked, 5.0, clock=lambda: next(now), sleep=lambda s: None)
    assert len(tries) == 2

    def broken():
        calls.append(1)
        raise sqlite3.OperationalError("no such table: runs")

    calls.clear()
    with pytest.raises(sqlite3.OperationalError, match="no such table"):
        _retry_locked(broken, 5.0, clock=lambda: 0.0, sleep=waits.append)
    assert len(calls) == 1

    def always_locked():
        raise sqlite3.OperationalError("database is locked")

    with pytest.raises(sqlite3.OperationalError, match="locked"):
        # no time to wait: the first refusal is final
        _retry_locked(always_locked, 0.0, clock=lambda: 0.0, sleep=waits.append)


def test_two_identical_sweeps_on_one_store_share_the_work(tiny, pool_db, tmp_path):
    # Both start at once; each claims runs before computing them, so every run is computed
    # once, by one of the two, and both end with the whole sweep (the same rows as alone).
    db = tmp_path / "shared.sqlite"
    cmd = [*CLI, "sweep", str(tiny), *SWEEP_ARGS, "--db", str(db), "--workers", "1"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]  # fmt: skip
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
    ran = [int(re.search(r"(\d+) run now", out).group(1)) for out, _ in outs]
    assert sum(ran) == len(EXPECTED_KEYS), outs
    assert keyed(db) == keyed(pool_db)
    with sqlite3.connect(db) as c:
        assert c.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0  # all released
