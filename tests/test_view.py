"""swarmnav view and the replay page, on the Python side: what the page holds, and bad input.

The page in a real browser: tests/test_view_browser.py.
"""

import base64
import json
import re
import shutil
import subprocess
import tomllib
from fnmatch import fnmatch
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from _util import TINY, swarmnav
from _view_util import FRAMES, make_grid_run, make_run, write_run_folder
from swarmnav.cli import main
from swarmnav.planning.maps import load_occupancy_grid
from swarmnav.viz.viewer import (
    SCRIPTS,
    RunFolderError,
    load_run,
    quantise_headings,
    quantise_positions,
    viewer_html,
)

ROOT = Path(__file__).resolve().parents[1]
VIEWER = ROOT / "src" / "swarmnav" / "viz" / "viewer"


def cli(*args: str, capsys) -> tuple[int, str, str]:
    """The command line in this process: (exit status, standard output, standard error)."""
    with pytest.raises(SystemExit) as exit_:
        main(list(args))
    out = capsys.readouterr()
    return exit_.value.code, out.out, out.err


def blobs_and_meta(page: str) -> tuple[dict, dict[str, bytes]]:
    meta = json.loads(re.search(r'<script type="application/json" id="sn-meta">(.*?)</script>',
                                page, re.S).group(1))  # fmt: skip
    found = re.finditer(r'<script type="application/octet-stream" id="sn-(\w+)">([^<]*)</script>',
                        page)  # fmt: skip
    blobs = {m.group(1): base64.b64decode(m.group(2)) for m in found}
    return meta, blobs


def test_positions_are_quantised_to_within_half_a_step():
    rng = np.random.default_rng(1)
    pos = rng.uniform([-20, -3], [40, 9], size=(7, 50, 2))
    q, lo, step = quantise_positions(pos)
    assert q.dtype == np.uint16 and q.shape == pos.shape
    back = np.asarray(lo) + q * np.asarray(step)
    assert np.abs(back - pos).max() <= np.max(step) / 2 + 1e-12
    assert q.min() == 0 and q.max() == 65535
    # A still run: one position everywhere, still exact.
    q, lo, step = quantise_positions(np.full((3, 4, 2), 2.5))
    np.testing.assert_array_equal(np.asarray(lo) + q * np.asarray(step), np.full((3, 4, 2), 2.5))


def test_headings_are_quantised_to_256_levels():
    h = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2, 2 * np.pi - 1e-9, 0.01])
    q = quantise_headings(h)
    assert q.tolist() == [0, 64, 128, 192, 0, 0]


def test_the_page_holds_the_run_and_its_scripts_and_needs_no_network(tmp_path):
    run = make_run()
    page = viewer_html(run)
    meta, blobs = blobs_and_meta(page)
    assert meta["n_robots"] == 4 and meta["n_frames"] == FRAMES
    assert [g["name"] for g in meta["groups"]] == ["east", "west"]
    assert meta["map"] == {"kind": "polygons", "polygons": [[[6, 5], [8, 5], [8, 7], [6, 7]]]}
    assert meta["steps"] == run.recording["steps"].tolist()
    assert meta["headings"] is False and "headings" not in blobs
    # The waypoints of each group, from its start.
    assert [w[:2] for w in meta["paths"][0]["waypoints"]] == [[-6, -4], [0, -6], [6, -4]]
    assert [w[:2] for w in meta["paths"][1]["waypoints"]] == [[6, 2], [-6, 4]]
    q = np.frombuffer(blobs["positions"], "<u2").reshape(FRAMES, 4, 2)
    back = np.asarray(meta["position_origin"]) + q * np.asarray(meta["position_step"])
    np.testing.assert_allclose(back, run.recording["positions"], atol=1e-3)
    params = np.frombuffer(blobs["params"], "<f4").reshape(FRAMES, 2, 5)
    np.testing.assert_allclose(params, run.recording["params"], rtol=1e-6)
    assert np.frombuffer(blobs["group"], "<u2").tolist() == [0, 0, 1, 1]
    assert len(blobs["positions"]) == 4 * 4 * FRAMES  # 4 bytes a robot-frame
    for name in (*SCRIPTS, "viewer.css"):
        assert (VIEWER / name).read_text().strip()[:200] in page
    # Nothing is fetched: no address, no linked file, no template token left.
    assert not re.search(r"https?://", page)
    assert not re.search(r"<(link|img|iframe)\b|\bsrc=", page)
    assert "{{" not in page.replace("{{SCRIPTS}}", "")


def test_differential_drives_carry_headings():
    meta, blobs = blobs_and_meta(viewer_html(make_run(differential=True)))
    assert meta["headings"] is True
    h = np.frombuffer(blobs["headings"], "u1").reshape(FRAMES, 4)
    assert (h[:, :2] == 0).all() and (h[:, 2:] == 128).all()


def test_a_name_with_markup_cannot_end_the_pages_scripts():
    run = make_run()
    run.metrics["scenario"] = "</script><script>alert(1)</script>"
    page = viewer_html(run)
    meta, _ = blobs_and_meta(page)
    assert meta["summary"]["scenario"] == run.metrics["scenario"]
    assert page.count("<script") == page.count("</script>")


def test_a_grid_map_is_an_image_of_its_cells(tmp_path):
    run = load_run(make_grid_run(tmp_path / "grid"))
    meta, _ = blobs_and_meta(viewer_html(run))
    grid = load_occupancy_grid(run.scenario.map.grid)
    assert meta["map"]["kind"] == "grid" and meta["map"]["bounds"] == list(grid.bounds)
    from PIL import Image

    png = base64.b64decode(meta["map"]["image"].split(",", 1)[1])
    img = np.asarray(Image.open(__import__("io").BytesIO(png)).convert("RGBA"))
    # The image's top row is the grid's highest row; occupied cells opaque, free transparent.
    np.testing.assert_array_equal(img[::-1, :, 3] == 255, grid.occupied)


def test_a_run_whose_map_file_moved_replays_without_the_map(tmp_path, capsys):
    # The run's grid, copied beside it, then moved away: the replay is made, without the map,
    # and says why on standard error.
    import yaml

    maps = tmp_path / "maps"
    maps.mkdir()
    from swarmnav.planning.maps import bundled_map_path, write_ros_map

    write_ros_map(maps / "rooms.yaml", load_occupancy_grid(bundled_map_path("rooms")))
    folder = make_grid_run(tmp_path / "grid")
    data = yaml.safe_load((folder / "scenario.yaml").read_text())
    data["map"]["grid"] = str(maps / "rooms.yaml")
    (folder / "scenario.yaml").write_text(yaml.safe_dump(data))
    assert load_run(folder).scenario.map is not None
    shutil.move(maps, tmp_path / "elsewhere")
    code, _, err = cli("view", str(folder), "--out", str(tmp_path / "v.html"), capsys=capsys)
    assert code == 0, err
    assert "the map is left out of the viewer" in err and "map.grid" in err
    meta, _ = blobs_and_meta((tmp_path / "v.html").read_text())
    assert meta["map"] is None and len(meta["summary"]) > 0


def test_view_writes_the_page_in_the_run_folder(tmp_path, capsys):
    folder = write_run_folder(tmp_path / "run", make_run())
    code, out, err = cli("view", str(folder), capsys=capsys)
    assert code == 0, err
    assert (folder / "view.html").read_text().startswith("<!doctype html>")
    assert "replay in" in out
    code, _, err = cli("view", str(folder), "--out", str(tmp_path / "a" / "b.html"), capsys=capsys)
    assert code == 0, err
    assert (tmp_path / "a" / "b.html").read_text().startswith("<!doctype html>")


def _bad_npz(folder: Path, **changes) -> None:
    rec = dict(np.load(folder / "trajectory.npz"))
    rec.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        del rec[k]
    np.savez(folder / "trajectory.npz", **rec)


BAD_FOLDERS = {
    "missing": (lambda f: shutil.rmtree(f), "no such folder"),
    "a file": (lambda f: (shutil.rmtree(f), f.write_text("x")), "is a file, not a run folder"),
    "empty": (lambda f: [p.unlink() for p in f.iterdir()], "not a run folder: no trajectory.npz"),
    "no metrics": (lambda f: (f / "metrics.json").unlink(), "no metrics.json"),
    "npz not a zip": (lambda f: (f / "trajectory.npz").write_text("x"), "not a .npz file"),
    "npz truncated": (
        lambda f: (f / "trajectory.npz").write_bytes((f / "trajectory.npz").read_bytes()[:200]),
        "not a readable .npz file",
    ),
    "no positions": (lambda f: _bad_npz(f, positions=None), "missing array(s) positions"),
    "bad shape": (lambda f: _bad_npz(f, radius=np.ones(3)), "radius has shape (3,)"),
    "not finite": (lambda f: _bad_npz(f, positions=np.full((FRAMES, 4, 2), np.nan)), "not finite"),
    "bad group": (lambda f: _bad_npz(f, group=np.array([0, 0, 1, 5])), "outside 0..1"),
    "metrics not json": (lambda f: (f / "metrics.json").write_text("{"), "metrics.json: not JSON"),
    "metrics a list": (lambda f: (f / "metrics.json").write_text("[]"), "not a JSON object"),
    "bad scenario": (
        lambda f: (f / "scenario.yaml").write_text("name: x\ngroups: []\n"),
        "scenario.yaml: groups",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FOLDERS))
def test_a_bad_run_folder_is_one_line_and_exit_status_2(tmp_path, case, capsys):
    folder = write_run_folder(tmp_path / "run", make_run())
    spoil, expected = BAD_FOLDERS[case]
    spoil(folder)
    code, _, err = cli("view", str(folder), capsys=capsys)
    assert code == 2
    assert err.startswith("error: RUN_DIR: ") and err.count("\n") == 1, err
    assert expected in err and "Traceback" not in err
    assert not (folder / "view.html").exists() if folder.is_dir() else True


def test_a_bad_out_is_refused_before_anything_is_read(tmp_path, capsys):
    folder = write_run_folder(tmp_path / "run", make_run())
    (tmp_path / "taken").mkdir()
    for out, expected in ((tmp_path / "taken", "is a folder, not a file"),
                          (folder / "metrics.json" / "x.html", "is a file, not a folder"),
                          ("", "give a file")):  # fmt: skip
        code, _, err = cli("view", str(folder), "--out", str(out), capsys=capsys)
        assert code == 2 and err.startswith("error: --out: ") and expected in err, err
        assert err.count("\n") == 1


def test_run_view_writes_the_replay_and_a_run_without_it_removes_it(tmp_path):
    scen = tmp_path / "tiny.yaml"
    scen.write_text(TINY)
    out = tmp_path / "out"
    r = swarmnav("run", str(scen), "--out", str(out), "--steps", "100", "--view", "--no-render")
    assert r.returncode == 0, r.stderr
    meta, _ = blobs_and_meta((out / "view.html").read_text())
    traj = np.load(out / "trajectory.npz")
    assert meta["n_robots"] == 6 and meta["steps"] == traj["steps"].tolist()
    assert set(meta["series"]) >= {"time", "cohesion", "coherence", "mean_speed"}
    r = swarmnav("run", str(scen), "--out", str(out), "--steps", "50", "--no-render")
    assert r.returncode == 0, r.stderr
    assert not (out / "view.html").exists()  # no replay of the earlier run beside this one


def test_the_paper_report_links_each_runs_replay():
    from swarmnav.experiments.paper import Section, render_html

    s = Section("Arc", "Fig. 5", views=[Path("arc"), Path("deviation-2groups/coordinated")])
    text = render_html([s], quick=True, wall=1.0)
    assert "<a href='arc/view.html'>arc</a>" in text
    assert "<a href='deviation-2groups/coordinated/view.html'>" in text


def test_the_viewers_files_are_package_data():
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]["swarmnav"]
    # Every file the page is made of (not the module, nor ESLint's configuration).
    assets = [p for p in VIEWER.iterdir() if p.suffix in (".js", ".css", ".html")]
    assert {p.name for p in assets} >= {*SCRIPTS, "viewer.css", "viewer.html"}
    for p in assets:
        rel = p.relative_to(ROOT / "src" / "swarmnav").as_posix()
        assert any(fnmatch(rel, g) for g in globs), rel
    # and the module reads them from the package, wherever it is installed
    assert resources.files("swarmnav.viz.viewer").joinpath("viewer.js").is_file()


@pytest.mark.skipif(shutil.which("node") is None, reason="no node to check the scripts' syntax")
def test_the_scripts_parse():
    for name in SCRIPTS:
        r = subprocess.run(["node", "--check", str(VIEWER / name)], capture_output=True,
                           text=True, check=False)  # fmt: skip
        assert r.returncode == 0, r.stderr


def test_run_folder_error_names_the_file(tmp_path):
    with pytest.raises(RunFolderError, match=r"trajectory\.npz: not a \.npz file"):
        folder = write_run_folder(tmp_path / "r", make_run())
        (folder / "trajectory.npz").write_text("no")
        load_run(folder)
