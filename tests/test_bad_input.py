"""Bad input, each root cause once: one line naming the file and the field or option, exit 2,
no traceback, nothing written; and nothing left behind by an interrupted run."""

import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from _util import GOOD, has_loaded, one_line_error
from _util import swarmnav as swarmnav_process
from _util import swarmnav_here as swarmnav

GRID = "image: {image}\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n" \
       "free_thresh: 0.2\n"  # fmt: skip


SCENARIOS = {
    "infinite gain": (GOOD.replace("1.2]", "1.2]\n    gains: {k1: .inf}"), "groups[0].gains.k1"),
    "infinite bound": (GOOD + "world: {xmin: -.inf}\n", "world.xmin"),
    "nan hold": (
        GOOD.replace("1.2]", "1.2]\n    controller: {hold: .nan}"),
        "groups[0].controller.hold",
    ),
    "duplicate key": (GOOD.replace("max_steps: 60,", "max_steps: 60, max_steps: 70,"), "line 7"),
    "boolean count": (GOOD.replace("count: 8", "count: true"), "groups[0].robots.count"),
    "binary name": (GOOD.replace("name: tiny", "name: !!binary aGVsbG8="), "name"),
    "nested": ("name: x\ngroups: " + "[" * 3000 + "]" * 3000 + "\n", "(root)"),
    # Robots that cannot fit: said at once with the areas, not after minutes of searching.
    "no room": (GOOD.replace("count: 8", "count: 500"), "groups[0].robots: 500 robots"),
    "no room on a grid": (
        GOOD.replace("count: 8", "count: 5000, distribution: {kind: grid}"),
        "groups[0].robots: 5000 robots",
    ),
    "huge roadmap": (GOOD + "planning: {vertices: 100000000}\n", "planning.vertices"),
    "safety rate above 1": (GOOD + "safety: {rate: 2}\n", "safety.rate"),
    "negative return speed": (
        GOOD.replace("1.2]", "1.2]\n    gains: {return_speed: -1}"),
        "groups[0].gains.return_speed",
    ),
    "wait for every robot": (
        GOOD.replace("1.2]", "1.2]\n    controller: {cohesion_wait: 1.0}"),
        "groups[0].controller.cohesion_wait",
    ),
    "tiny resolution": (GOOD + "planning: {resolution: 1.0e-9}\n", "planning.resolution"),
    "huge gain": (
        GOOD.replace("1.2]", "1.2]\n    gains: {k_rep: 1.0e+308}"),
        "groups[0].gains.k_rep",
    ),
    "huge ellipse": (
        GOOD.replace("[0, 0, 0, 1.5, 1.5]", "[0, 0, 0, 1.5e9, 1.5]"),
        "groups[0].ellipse",
    ),
}


@pytest.mark.parametrize("case", sorted(SCENARIOS))
def test_a_bad_scenario_value_is_one_line(tmp_path, case):
    text, field = SCENARIOS[case]
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    # (swarmnav() gives up after 120 s: a search of minutes or a hang fails the test.)
    r = swarmnav("run", str(f), "--out", str(tmp_path / "o"))
    one_line_error(r, f"{f}: {field}")
    assert not (tmp_path / "o").exists()


def test_a_fifo_or_a_device_is_refused_before_it_is_read(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    one_line_error(swarmnav("run", str(fifo)), f"{fifo}: (file): is not a regular file")
    one_line_error(swarmnav("run", "/dev/zero"), "/dev/zero: (file): is not a regular file")


def test_a_bad_map_under_run_names_the_scenario_and_the_map(tmp_path):
    base = GOOD.replace("1.2]", "1.2]\n    plan: true")
    missing = tmp_path / "missing.yaml"
    missing.write_text(base + "map: {grid: nowhere.yaml}\n")
    one_line_error(swarmnav("run", str(missing)), f"{missing}: map.grid")
    # A PGM whose header claims a 10^10-pixel image: refused before it is decoded.
    (tmp_path / "huge.pgm").write_bytes(b"P5\n100000 100000\n255\n" + bytes(64))
    (tmp_path / "huge.yaml").write_text(GRID.format(image="huge.pgm"))
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(base + "map: {grid: huge.yaml}\n")
    r = swarmnav("run", str(bomb), "--out", str(tmp_path / "o"))
    one_line_error(r, f"{bomb}: map.grid:")
    assert "image" in r.stderr
    one_line_error(swarmnav("plan", str(tmp_path / "huge.yaml"), "--start", "1,1,0,1,1", "--goal",
                            "2,2,0,1,1"), f"{tmp_path / 'huge.yaml'}: image")  # fmt: skip


def test_an_output_that_cannot_be_written_is_refused_before_the_run(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    one_line_error(swarmnav("run", "aggregation", "--out", str(afile)), "--out:")
    one_line_error(swarmnav("run", "aggregation", "--out", str(afile / "sub")), "--out:")
    one_line_error(swarmnav("run", "aggregation", "--out", ""), "--out: give a folder")
    one_line_error(swarmnav("plan", "corridor", "--out", str(afile)), "--out:")
    one_line_error(swarmnav("plot-sweep", str(afile), "--out", str(tmp_path)), "--out:")
    assert afile.read_text() == "x"


@pytest.mark.parametrize(
    ("args", "starts"),
    [
        (["plan", "corridor", "--margin", "-5"], "--margin"),
        (["plan", "corridor", "--vertices", "100000000"], "--vertices"),
        (["plan", "rooms", "--start", "3,3,0,1e9,1", "--goal", "16,9,0,1,1"], "--start"),
        (["sweep", "deviation-2groups", "--scheduler", "notaurl"], "--scheduler"),
        (["sweep", "deviation-2groups", "--robots", "100000000"], "--robots: 100000000"),
        (["run", "aggregation", "--steps", "many"], "--steps"),
        (["run", "aggregation", "--seed", "-1"], "--seed"),
        (["run", "aggregation", "--colour", "red"], "--colour: no such option"),
        (["run"], "SCENARIO: missing"),
        (["run", "aggregation", "--method", "telepathy"], "--method"),
    ],
)  # fmt: skip
def test_bad_options_and_usage_are_one_line_without_a_usage_box(tmp_path, monkeypatch, args,
                                                               starts):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    r = swarmnav(*args)
    one_line_error(r, starts)
    assert "Usage" not in r.stderr and "╭" not in r.stderr


def test_the_installed_command_says_a_bad_option_in_one_line(tmp_path):
    # The same through the interpreter and the console entry point (the rest run in-process).
    r = swarmnav_process("run", "aggregation", "--colour", "red", cwd=tmp_path)
    one_line_error(r, "--colour: no such option")
    assert "Usage" not in r.stderr and "╭" not in r.stderr


def test_a_database_that_is_not_swarmnavs_is_never_written(tmp_path):
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as c:
        c.execute("CREATE TABLE runs (a, b)")
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as c:
        c.execute("CREATE TABLE t (a)")
    for db in (foreign, other):
        before = db.read_bytes()
        one_line_error(swarmnav("sweep", "deviation-2groups", "--robots", "4", "--seeds", "1",
                                "--db", str(db)), f"{db}: (database): not a swarmnav")  # fmt: skip
        one_line_error(swarmnav("plot-sweep", str(db), "--out", str(tmp_path / "f.png")),
                       f"{db}: (database): not a swarmnav")  # fmt: skip
        assert db.read_bytes() == before


def test_no_render_into_an_old_folder_leaves_no_file_of_the_old_run(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(GOOD)
    out = tmp_path / "out"
    # An old run's folder: every file a rendered run writes (the run itself is
    # test_cli.test_run_writes_every_output's).
    out.mkdir()
    for name in ("animation.gif", "snapshots.png", "metrics.json", "scenario.yaml",
                 "trajectory.npz"):  # fmt: skip
        (out / name).write_bytes(b"old")
    assert swarmnav("run", str(f), "--out", str(out), "--no-render", "--seed", "4").returncode == 0
    assert not (out / "animation.gif").exists()
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json", "scenario.yaml", "snapshots.png", "trajectory.npz"]  # fmt: skip
    assert all(p.read_bytes() != b"old" for p in out.iterdir())  # each written by the new run


def test_ctrl_c_during_a_run_says_so_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    # An ellipse that moves a nanometre a second never arrives: the run is still going when
    # it is interrupted, however fast the machine.
    f = tmp_path / "never.yaml"
    f.write_text(GOOD.replace("1.2]", "1.2]\n    controller: {max_speed: 1.0e-9}"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmnav.cli", "run", str(f), "--steps", "100000000",
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # A shell without job control starts background jobs with SIGINT ignored, and a child
        # inherits that (Python then never turns it into KeyboardInterrupt): restore it.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    # Interrupted once the command has begun its work: the compiler's library is loaded by
    # the run itself (the command line's own imports do not load it).
    while not has_loaded(proc.pid, "llvmlite"):
        assert proc.poll() is None, proc.communicate()[1]
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (out / "metrics.json").exists()
