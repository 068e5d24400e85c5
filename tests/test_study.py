"""Parameter studies (``swarmnav sweep --set``, ``plot-sweep --x/--y``): paths into the schema,
value lists and ranges, the grid, the store's cells, and one-line errors before any work."""

import numpy as np
import pytest

from _util import TINY, one_line_error, swarmnav
from _util import swarmnav_here as in_process
from swarmnav.experiments.store import ResultStore
from swarmnav.experiments.study import StudyError, apply_overrides, check_path, grid, parse_set
from swarmnav.experiments.summary import study_points
from swarmnav.experiments.sweep import (
    LAYOUTS,
    resize_for_layout,
    run_sweep,
    standard_error,
    study_cells,
    sweep_hash,
)
from swarmnav.scenario import load_scenario, resize_scenario

#: The sweeps' tiny scenario, with room to finish at the slower speeds studied here.
SMALL = TINY.replace("max_steps: 3000", "max_steps: 4000").replace("tiny-swap", "small-swap")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "small.yaml"
    path.write_text(SMALL)
    return path


@pytest.mark.parametrize(
    ("spec", "values"),
    [("gains.k1=1,2,4", [1, 2, 4]), ("controller.max_speed=0.2:0.6:0.1", [0.2, 0.3, 0.4, 0.5, 0.6]),
     ("simulation.dt=0.01,0.02", [0.01, 0.02]), ("groups[1].gains.k2=1:5:2", [1, 3, 5]),
     ("simulation.stop_on_completion=true,false", [True, False])],
)  # fmt: skip
def test_set_values(spec, values):
    assert parse_set(spec, 2)[1] == values


@pytest.mark.parametrize(
    ("spec", "says"),
    [("gains.nope=1", "no field 'nope'"), ("gains=1", "is a section"),
     ("method=coordinated", "--methods"), ("simulation.seed=1,2", "--seeds"),
     ("robots.count=4", "--robots"), ("groups[2].gains.k1=1", "2 group"),
     ("nowhere.x=1", "no such field"), ("gains.k1", "PATH=VALUES"), ("gains.k1=", "no values"),
     ("gains.k1=1:2", "START:STOP:STEP"), ("gains.k1=3:1:1", "STOP must be"),
     ("gains.k1=1:2:0", "STEP must be"), ("gains.k1=1,1", "repeated"),
     ("gains.k1.x=1", "a value, not a section")],
)  # fmt: skip
def test_bad_sets_say_why(spec, says):
    with pytest.raises(StudyError, match=says.replace("[", r"\[")):
        parse_set(spec, 2)


def test_overrides_reach_every_group_or_one(small):
    sc, _ = load_scenario(small)
    every = apply_overrides(sc, {"gains.k1": 7.0, "simulation.dt": 0.01})
    assert [g.gains.k1 for g in every.groups] == [7.0, 7.0] and every.simulation.dt == 0.01
    one = apply_overrides(sc, {"groups[1].controller.max_speed": 0.5})
    assert [g.controller.max_speed for g in one.groups] == [0.3, 0.5]
    with pytest.raises(StudyError, match=r"groups\[0\]\.gains\.k1"):
        apply_overrides(sc, {"gains.k1": -1})  # validated like the file
    assert check_path("completion.goal_scale", 2) == (None, ["completion", "goal_scale"])
    assert grid([("a.b", [1, 2]), ("c.d", ["x", "y"])]) == [
        {"a.b": 1, "c.d": "x"}, {"a.b": 1, "c.d": "y"}, {"a.b": 2, "c.d": "x"},
        {"a.b": 2, "c.d": "y"},
    ]  # fmt: skip
    with pytest.raises(StudyError, match="set twice"):
        grid([("a.b", [1]), ("a.b", [2])])


def test_a_study_is_stored_by_cell_and_resumes(small, tmp_path):
    sc, _ = load_scenario(small)
    db = tmp_path / "study.sqlite"
    cells = grid([parse_set("controller.max_speed=0.2,0.4", 2)])
    out = run_sweep(sc, [4], 2, ["coordinated", "uncoordinated"], db, workers=2, cells=cells)
    assert (out.total, out.ran, out.failures) == (8, 8, [])
    with ResultStore(db) as store:
        linked = store.cells(sweep_hash(sc))
        assert sorted(linked.values(), key=str) == sorted(cells, key=str)
        steps = {}
        for h, over in linked.items():
            rows = store.rows(h)
            assert len(rows) == 4
            steps[over["controller.max_speed"]] = sorted(r["completion_step"] for r in rows)
        assert steps[0.2] != steps[0.4]  # the override changed the runs
        assert store.studies() == [(sweep_hash(sc), "small-swap", 2, 8)]
    again = run_sweep(sc, [4], 2, ["coordinated", "uncoordinated"], db, workers=2, cells=cells)
    assert (again.skipped, again.ran) == (8, 0)


def test_plot_sweep_against_a_swept_field(small, tmp_path):
    db = tmp_path / "s.sqlite"
    r = swarmnav("sweep", str(small), "--robots", "4", "--seeds", "2", "--db", str(db),
                 "--set", "controller.max_speed=0.2,0.4", timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "cell controller.max_speed=0.4" in r.stdout
    png = tmp_path / "k.png"
    r = swarmnav("plot-sweep", str(db), "--x", "controller.max_speed", "--y", "congestion",
                 "--out", str(png))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with ResultStore(db) as store:
        cells = store.cells()
        rows = [x for h in cells for x in store.rows(h)]
    # The plotted means are the stored runs' means, per method and value.
    points = study_points(rows, cells, "controller.max_speed", "congestion")
    assert len(points) == 4
    for p in points:
        vals = [x["congestion"] for x in rows if x["method"] == p["method"]
                and cells[x["scenario_hash"]]["controller.max_speed"] == p["x"]]  # fmt: skip
        assert p["n"] == len(vals) == 2 and p["mean"] == pytest.approx(np.mean(vals))
    one_line_error(in_process("plot-sweep", str(db), "--x", "gains.k2", "--out", str(png)),
                   "--x")  # fmt: skip
    one_line_error(in_process("plot-sweep", str(db), "--y", "nope", "--x", "robots",
                              "--out", str(png)), "--y")  # fmt: skip


@pytest.mark.parametrize(
    "args",
    [["--set", "gains.nope=1"], ["--set", "gains.k1=-1"], ["--set", "gains.k1=1:2"],
     ["--set", "method=coordinated"], ["--set", "gains.k1=1", "--set", "gains.k1=2"]],
)  # fmt: skip
def test_bad_set_is_one_line_before_any_work(small, tmp_path, args):
    db = tmp_path / "never.sqlite"
    r = in_process("sweep", str(small), "--robots", "4", "--seeds", "1", "--db", str(db), *args)
    one_line_error(r, "--set")
    assert not db.exists()


def test_standard_error_is_the_sample_one():
    vals = [3.0, 5.0, 4.0, 10.0]
    mean, sem = standard_error(vals)
    assert mean == pytest.approx(np.mean(vals))
    assert sem == pytest.approx(np.std(vals, ddof=1) / np.sqrt(len(vals)))
    assert standard_error([1.0]) is None


@pytest.mark.parametrize("fraction", [0.5, 0.002])
def test_until_sem_adds_seeds_until_the_error_is_small(small, tmp_path, fraction):
    sc, _ = load_scenario(small)
    db = tmp_path / "sem.sqlite"
    cap = 8
    out = run_sweep(sc, [4, 6], cap, ["coordinated", "uncoordinated"], db, workers=2,
                    until_sem=fraction)  # fmt: skip
    assert out.failures == []
    with ResultStore(db) as store:
        h = sweep_hash(sc)
        stops = store.stops(h)
        rows = store.rows(h)
    assert len(stops) == 4
    for s in stops:
        mine = [r for r in rows if (r["robots"], r["method"]) == (s["robots"], s["method"])]
        # The store says how many seeds the cell took: those and no more were run.
        assert s["seeds"] == len(mine) and {r["seed"] for r in mine} == set(range(s["seeds"]))
        assert s["seeds"] in (3, 6, cap)
        steps = [r["completion_step"] for r in mine if r["completed"]]
        est = standard_error(steps) if len(steps) == len(mine) else None
        assert s["reached"] == (est is not None and est[1] < fraction * est[0])
        assert s["reached"] or s["seeds"] == cap
        if s["seeds"] > 3:  # it went on because the round before did not reach the target
            before = {6: 3, cap: 6}[s["seeds"]]
            fewer = [r for r in mine if r["seed"] < before]
            est = standard_error([r["completion_step"] for r in fewer if r["completed"]])
            assert not all(r["completed"] for r in fewer) or not est[1] < fraction * est[0]
    if fraction == 0.5:
        assert all(s["reached"] and s["seeds"] == 3 for s in stops)
    else:
        assert any(s["seeds"] > 3 for s in stops)
    again = run_sweep(sc, [4, 6], cap, ["coordinated", "uncoordinated"], db, workers=2,
                      until_sem=fraction)  # fmt: skip
    assert again.ran == 0  # resumed: every round's runs are stored


@pytest.mark.parametrize("value", ["0", "-1", "1.5", "nan"])
def test_bad_until_sem_is_one_line(small, tmp_path, value):
    db = tmp_path / "never.sqlite"
    r = in_process("sweep", str(small), "--robots", "4", "--db", str(db), "--until-sem", value)
    one_line_error(r, "--until-sem")
    assert not db.exists()


def test_layouts_scale_the_start_as_they_say():
    sc, _ = load_scenario("deviation-2groups")
    dense = resize_for_layout(sc, 60, "density", 110)
    assert dense == resize_scenario(sc, 60)
    spaced = resize_for_layout(sc, 60, "spacing", 110)
    base = [g.ellipse for g in sc.groups]
    for layout in (dense, spaced):
        assert [g.robots.count for g in layout.groups] == [30, 30]
    # spacing: the same ellipses as density, moved out so that the gap between the two start
    # ellipses (and from each start to the other's, its target) is the scenario file's.
    e0, e1 = (g.ellipse for g in spaced.groups)
    assert e0[3:] == dense.groups[0].ellipse[3:]
    gap = (e1[0] - e1[3]) - (e0[0] + e0[3])
    assert gap == pytest.approx((base[1][0] - base[1][3]) - (base[0][0] + base[0][3]))
    assert spaced.groups[0].target[0] == pytest.approx(e1[0])
    assert abs(e0[0]) > abs(dense.groups[0].ellipse[0])  # larger groups start farther apart
    # area: the largest swarm's ellipses for every size, so the density grows.
    area = resize_for_layout(sc, 20, "area", 110)
    big = resize_scenario(sc, 110)
    assert [g.ellipse for g in area.groups] == [g.ellipse for g in big.groups]
    assert [g.robots.count for g in area.groups] == [10, 10]


def test_each_layout_is_a_cell_of_its_own(small, tmp_path):
    sc, _ = load_scenario(small)
    hashes = {lay: study_cells(sc, None, lay)[0].hash for lay in LAYOUTS}
    assert hashes["density"] == sweep_hash(sc) and len(set(hashes.values())) == 3
    assert study_cells(sc, None, "spacing")[0].overrides == {"layout": "spacing"}
    one_line_error(in_process("sweep", str(small), "--layout", "wide", "--db",
                              str(tmp_path / "x.sqlite")), "--layout")  # fmt: skip
    assert not (tmp_path / "x.sqlite").exists()
