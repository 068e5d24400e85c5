"""Maps: ROS map_server loading, the bundled map, polygon maps, and MapError for bad maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from swarmnav.planning.maps import (
    MapError,
    OccupancyGrid,
    PolygonMap,
    bundled_map_path,
    load_occupancy_grid,
    make_rooms_grid,
    write_ros_map,
)

# A 4 x 3 image (row 0 = top): 0 occupied, 254/255 free, 128 unknown, 200 unknown (p = 0.216).
PIXELS = np.array(
    [
        [0, 254, 254, 255],
        [254, 128, 254, 0],
        [200, 254, 10, 254],
    ],
    dtype=np.uint8,
)
# Occupied for planning (unknown counts), in the grid's convention (row 0 = BOTTOM).
EXPECTED = np.flipud(PIXELS < 250)


def write_map(folder: Path, image: str = "tiny.pgm", **overrides) -> Path:
    meta = {
        "image": image,
        "resolution": 0.5,
        "origin": "[-1.0, 2.0, 0.0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    meta.update(overrides)
    lines = [f"{k}: {v}" for k, v in meta.items() if v is not None]
    path = folder / "tiny.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    Image.fromarray(PIXELS).save(tmp_path / "tiny.pgm")
    return tmp_path


def test_tiny_pgm_cells(tiny: Path):
    grid = load_occupancy_grid(write_map(tiny))
    assert grid.shape == (3, 4)
    assert np.array_equal(grid.occupied, EXPECTED)
    # Row 0 of the image is the top: the top-left pixel (0) is cell (2, 0).
    assert grid.occupied[2, 0] and not grid.occupied[2, 1]
    assert grid.resolution == 0.5
    assert grid.origin == (-1.0, 2.0)
    assert grid.bounds == (-1.0, 2.0, 1.0, 3.5)


def test_thresholds_and_negate(tiny: Path):
    # free_thresh 0.3: 200 (p = 0.216) becomes free; 128 (p = 0.498) stays unknown.
    grid = load_occupancy_grid(write_map(tiny, free_thresh=0.3))
    assert not grid.occupied[0, 0]
    assert grid.occupied[1, 1]
    # negate: p = v / 255, so white is occupied and black is free.
    neg = load_occupancy_grid(write_map(tiny, negate=1, free_thresh=0.05))
    assert neg.occupied[2, 1]  # 254 -> p = 0.996
    assert not neg.occupied[2, 0]  # 0 -> p = 0
    assert not neg.occupied[0, 2]  # 10 -> p = 0.039 < 0.05


def test_png_colour_is_averaged(tmp_path: Path):
    rgb = np.zeros((2, 2, 3), dtype=np.uint8)
    rgb[0, 0] = (255, 255, 255)  # free
    rgb[0, 1] = (255, 0, 0)  # mean 85: p = 0.667 -> occupied
    rgb[1, 0] = (255, 255, 240)  # mean 250: free
    rgb[1, 1] = (0, 0, 0)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    grid = load_occupancy_grid(write_map(tmp_path, image="c.png", mode="trinary"))
    assert np.array_equal(grid.occupied, np.flipud([[False, True], [False, True]]))


def test_write_and_reload_round_trip(tmp_path: Path):
    rng = np.random.default_rng(0)
    grid = OccupancyGrid(rng.random((7, 9)) < 0.3, 0.25, (1.5, -2.0))
    path = write_ros_map(tmp_path / "m.yaml", grid)
    back = load_occupancy_grid(path)
    assert np.array_equal(back.occupied, grid.occupied)
    assert back.resolution == grid.resolution and back.origin == grid.origin
    assert (tmp_path / "m.pgm").read_bytes()[:2] == b"P5"  # binary PGM


def test_bundled_rooms_map():
    path = bundled_map_path("rooms")
    grid = load_occupancy_grid(path)
    assert grid.shape == (120, 200) and grid.resolution == 0.1
    assert np.array_equal(grid.occupied, make_rooms_grid().occupied)
    assert grid.bounds == (0.0, 0.0, 20.0, 12.0)
    # Border walls, and the lower doorway of the vertical wall at x = 10 m (y 2.0-4.4 m).
    assert grid.occupied[0].all() and grid.occupied[:, 0].all()
    assert grid.occupied[10, 100] and not grid.occupied[30, 100]


def _error(path: Path) -> MapError:
    with pytest.raises(MapError) as info:
        load_occupancy_grid(path)
    err = info.value
    text = str(err)
    assert "\n" not in text
    assert text == f"{err.file}: {err.field}: {err.problem}"
    return err


@pytest.mark.parametrize(
    "key", ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"]
)
def test_missing_key(tiny: Path, key: str):
    err = _error(write_map(tiny, **{key: None}))
    assert err.field == key and err.problem == "missing"
    assert err.file.endswith("tiny.yaml")


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"resolution": "fine"}, "resolution"),
        ({"resolution": -0.1}, "resolution"),
        ({"origin": "[1.0, 2.0]"}, "origin"),
        ({"origin": "[1.0, 2.0, 0.5]"}, "origin"),  # rotated map
        ({"origin": "[a, 2.0, 0.0]"}, "origin"),
        ({"negate": 2}, "negate"),
        ({"occupied_thresh": 1.5}, "occupied_thresh"),
        ({"free_thresh": -0.1}, "free_thresh"),
        ({"free_thresh": "low"}, "free_thresh"),
        ({"free_thresh": 0.9}, "free_thresh"),  # above occupied_thresh
        ({"mode": "raw"}, "mode"),
        ({"image": "nothere.pgm"}, "image"),
        ({"image": "[1, 2]"}, "image"),
    ],
)
def test_bad_values(tiny: Path, overrides: dict, field: str):
    assert _error(write_map(tiny, **overrides)).field == field


def test_unreadable_image(tmp_path: Path):
    (tmp_path / "tiny.pgm").write_bytes(b"this is not an image")
    err = _error(write_map(tmp_path))
    assert err.field == "image" and "cannot read" in err.problem


def test_missing_yaml_and_bad_yaml(tmp_path: Path):
    assert _error(tmp_path / "absent.yaml").field == "(file)"
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: [unclosed\n  resolution: :\n")
    err = _error(bad)
    assert err.field.startswith("line ") and "YAML syntax error" in err.problem
    bad.write_text("image: a.pgm\nimage: b.pgm\n")
    assert _error(bad).field == "line 2" and "duplicate key" in _error(bad).problem
    bad.write_text("- just\n- a list\n")
    assert _error(bad).field == "(top level)"


def test_polygon_map_validation():
    PolygonMap((0, 0, 10, 10), [[(1, 1), (2, 1), (2, 2)]])
    with pytest.raises(ValueError, match="invalid polygon"):
        PolygonMap((0, 0, 10, 10), [[(0, 0), (2, 2), (2, 0), (0, 2)]])  # bow tie
    with pytest.raises(ValueError, match=r"zero area|invalid"):
        PolygonMap((0, 0, 10, 10), [[(0, 0), (1, 1), (2, 2)]])  # collinear
    with pytest.raises(ValueError, match="at least 3"):
        PolygonMap((0, 0, 10, 10), [[(0, 0), (1, 1)]])
    with pytest.raises(ValueError, match="bounds"):
        PolygonMap((0, 0, -1, 10), [])
    # A closed ring (first vertex repeated) is accepted and stored open.
    m = PolygonMap((0, 0, 10, 10), [[(1, 1), (2, 1), (2, 2), (1, 1)]])
    assert m.obstacles[0].shape == (3, 2)


def test_polygon_map_from_dict_errors():
    m = PolygonMap.from_dict({"bounds": [0, 0, 5, 5], "obstacles": [[[1, 1], [2, 1], [2, 2]]]})
    assert len(m.obstacles) == 1
    with pytest.raises(MapError) as info:
        PolygonMap.from_dict({"obstacles": []}, source="s.yaml")
    assert str(info.value) == "s.yaml: bounds: missing"
    with pytest.raises(MapError) as info:
        PolygonMap.from_dict(
            {"bounds": [0, 0, 5, 5], "obstacles": [[[0, 0], [2, 2], [2, 0], [0, 2]]]}, "s.yaml"
        )
    assert info.value.field == "obstacles[0]"
