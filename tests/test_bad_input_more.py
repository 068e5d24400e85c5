"""The last bad inputs of a run or a plan: each gives one line naming the file and the field or
option, exit status 2, no traceback, and nothing written."""

import shutil
from pathlib import Path

import pytest

from _util import one_line_error
from _util import swarmnav_here as swarmnav
from swarmnav.planning.maps import bundled_map_path

PLANNED = """\
name: {name}
world: {{xmin: 0, xmax: 10, ymin: 0, ymax: 10}}
map: {{obstacles: [[[4, 4], [5, 4], [5, 5]]]}}
{planning}
groups:
  - name: a
    robots: {{count: 4, radius: 0.1}}
    ellipse: [1, 1, 0, 0.5, 0.5]
    target: [8, 8, 0, 0.5, 0.5]
    plan: true
"""


@pytest.mark.parametrize(
    ("planning", "field"),
    [("planning: {min_area: 100.0, shape_bounds: [0.3, 1.0]}", "planning.min_area"),
     ("planning: {min_area: 100.0}", "planning.min_area"),  # bounds from the robots
     ("planning: {planner: 'ompl:NoSuchPlanner'}", "planning.planner")],
)  # fmt: skip
def test_planning_that_cannot_be_made_is_the_files_error(tmp_path, planning, field):
    f = tmp_path / "s.yaml"
    f.write_text(PLANNED.format(name="bad", planning=planning))
    out = tmp_path / "out"
    one_line_error(swarmnav("run", str(f), "--out", str(out), "--no-render"), f"{f}: {field}")
    assert not out.exists()


@pytest.mark.parametrize("where", ["/proc", "/sys"])
def test_an_output_in_a_pseudo_file_system_is_refused(where, tmp_path):
    if not Path(where).is_dir():
        pytest.skip(f"no {where} here")
    one_line_error(swarmnav("run", "aggregation", "--out", f"{where}/swarmnav-out", "--steps",
                            "5", "--no-render"), "--out")  # fmt: skip


@pytest.mark.parametrize("name", ["metrics.json", "snapshots.png", "trajectory.npz"])
def test_a_folder_where_a_result_file_goes_is_refused_before_the_run(tmp_path, name):
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    one_line_error(swarmnav("run", "aggregation", "--out", str(out), "--steps", "5"),
                   f"--out: {out / name}: is a folder")  # fmt: skip
    assert [p.name for p in out.iterdir()] == [name]  # nothing else written


def test_compare_refuses_a_file_where_a_methods_folder_goes(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "uncoordinated").write_text("not a folder")
    one_line_error(swarmnav("compare", "deviation-2groups", "--out", str(out), "--steps", "5"),
                   f"--out: {out / 'uncoordinated'}: is a file")  # fmt: skip
    assert sorted(p.name for p in out.iterdir()) == ["uncoordinated"]


def _map_copy(tmp_path: Path, resolution: str) -> Path:
    src = bundled_map_path("rooms")
    shutil.copy(src.with_suffix(".pgm"), tmp_path / "rooms.pgm")
    text = src.read_text().splitlines()
    text = [f"resolution: {resolution}" if line.startswith("resolution:") else line
            for line in text]  # fmt: skip
    path = tmp_path / "map.yaml"
    path.write_text("\n".join(text) + "\n")
    return path


@pytest.mark.parametrize(("resolution", "problem"),
                         [("1.0e-9", "cells smaller than a micrometre"),
                          ("1.0e-4", "smaller than a robot")])  # fmt: skip
def test_a_map_of_absurd_resolution_is_an_error(tmp_path, resolution, problem):
    grid = _map_copy(tmp_path, resolution)
    f = tmp_path / "s.yaml"
    f.write_text(
        "name: m\nmap: {grid: map.yaml}\ngroups:\n  - name: a\n"
        "    robots: {count: 4, radius: 0.1}\n    ellipse: [0.5, 0.5, 0, 0.5, 0.5]\n"
    )
    r = swarmnav("run", str(f), "--out", str(tmp_path / "out"), "--no-render")
    one_line_error(r, f"{f}: map.grid")
    assert problem in r.stderr
    if resolution == "1.0e-9":  # the map file alone, planned on
        one_line_error(swarmnav("plan", str(grid), "--start", "1,1", "--goal", "2,2", "--out",
                                str(tmp_path / "p")), f"{grid}: resolution")  # fmt: skip


def test_a_name_both_a_bundled_scenario_and_map_is_the_scenario_and_says_so(tmp_path):
    r = swarmnav("plan", "rooms", "--out", str(tmp_path / "a"), "--vertices", "1500")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "rooms: the bundled scenario (map:rooms is the bundled map)"
    r = swarmnav("plan", "map:rooms", "--start", "3,3,0,1,1", "--goal", "16,9,0,1,1", "--out",
                 str(tmp_path / "b"), "--vertices", "1500")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "bundled scenario" not in r.stdout
    one_line_error(swarmnav("plan", "map:nowhere", "--start", "3,3", "--goal", "16,9", "--out",
                            str(tmp_path / "c")), "map:nowhere: no bundled map")  # fmt: skip


def test_a_recording_the_bridge_cannot_write_is_refused_before_it_starts(tmp_path):
    folder = tmp_path / "bag.mcap"
    folder.mkdir()
    one_line_error(swarmnav("ros2", "epuck-aggregation", "--record", str(folder)),
                   f"--record: {folder}: is a folder")  # fmt: skip
    one_line_error(swarmnav("ros2", "epuck-aggregation", "--record", "/proc/swarmnav.mcap"),
                   "--record")  # fmt: skip
