"""Maps for planning: obstacle polygons, and occupancy grids in the ROS map_server format.

A ROS map is a YAML file naming an image (PGM or PNG, relative to the YAML's folder) and how to
read it. Occupancy follows map_server: ``p = (255 - v) / 255`` (``v / 255`` with ``negate``),
occupied if ``p > occupied_thresh``, free if ``p < free_thresh``, unknown otherwise. For planning,
unknown cells count as occupied. Row 0 of the image is the top of the map (largest y); the grid
here stores row 0 at the BOTTOM, so cell ``(i, j)`` covers
``[ox + j r, ox + (j+1) r] x [oy + i r, oy + (i+1) r]``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from PIL import Image, UnidentifiedImageError
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.validation import explain_validity

from swarmnav.io import InputError, atomic_save, atomic_write_text, load_yaml, read_text

#: The largest map image read, in pixels (a 7000 x 7000 grid; held as float64 while read).
MAX_MAP_PIXELS = 50_000_000
#: Folder of the maps shipped with the package.
BUNDLED_MAPS_DIR = Path(__file__).resolve().parents[1] / "data" / "maps"


class MapError(ValueError):
    """A map that cannot be used; ``str()`` is one line, ``FILE: FIELD: PROBLEM``."""

    def __init__(self, file: str | Path, field: str, problem: str) -> None:
        self.file = str(file)
        self.field = field
        self.problem = " ".join(str(problem).split())  # one line, whatever the cause said
        super().__init__(f"{self.file}: {self.field}: {self.problem}")

    def __str__(self) -> str:
        return f"{self.file}: {self.field}: {self.problem}"


Bounds = tuple[float, float, float, float]


def _check_bounds(bounds: Sequence[float]) -> Bounds:
    b = tuple(float(v) for v in bounds)
    if len(b) != 4 or not all(math.isfinite(v) for v in b):
        raise ValueError(f"bounds must be 4 finite numbers (xmin, ymin, xmax, ymax), got {bounds}")
    if not (b[0] < b[2] and b[1] < b[3]):
        raise ValueError(f"bounds must have xmin < xmax and ymin < ymax, got {b}")
    return b  # type: ignore[return-value]


@dataclass(frozen=True, init=False, eq=False)
class PolygonMap:
    """A rectangular world ``bounds = (xmin, ymin, xmax, ymax)`` with obstacle polygons.

    Each obstacle is a vertex list ``[(x, y), ...]`` (implicitly closed). Polygons must be valid
    (simple, per shapely) and have positive area; invalid ones raise ``ValueError``.
    """

    bounds: Bounds
    obstacles: tuple[NDArray[np.float64], ...] = field(default=())

    def __init__(self, bounds: Sequence[float], obstacles: Sequence[ArrayLike] = ()) -> None:
        object.__setattr__(self, "bounds", _check_bounds(bounds))
        polys = []
        for n, verts in enumerate(obstacles):
            v = np.asarray(verts, dtype=np.float64)
            if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
                raise ValueError(f"obstacle {n}: needs at least 3 (x, y) vertices, got {v.shape}")
            if not np.isfinite(v).all():
                raise ValueError(f"obstacle {n}: vertices must be finite")
            if np.allclose(v[0], v[-1]):  # tolerate an explicitly closed ring
                v = v[:-1]
            poly = Polygon(v)
            if not poly.is_valid:
                raise ValueError(f"obstacle {n}: invalid polygon ({explain_validity(poly)})")
            if poly.area <= 0.0:
                raise ValueError(f"obstacle {n}: degenerate polygon (zero area)")
            v = np.ascontiguousarray(v)
            v.setflags(write=False)
            polys.append(v)
        object.__setattr__(self, "obstacles", tuple(polys))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | Path = "<map>") -> PolygonMap:
        """Build from ``{"bounds": [...], "obstacles": [[[x, y], ...], ...]}``; MapError if bad."""
        if not isinstance(data, Mapping):
            raise MapError(source, "(top level)", "expected a mapping")
        if "bounds" not in data:
            raise MapError(source, "bounds", "missing")
        try:
            bounds = _check_bounds(data["bounds"])
        except (TypeError, ValueError) as exc:
            raise MapError(source, "bounds", str(exc)) from None
        obstacles = data.get("obstacles", []) or []
        if not isinstance(obstacles, Sequence) or isinstance(obstacles, str):
            raise MapError(source, "obstacles", "expected a list of vertex lists")
        for n, verts in enumerate(obstacles):
            try:
                cls(bounds, [verts])
            except (TypeError, ValueError) as exc:
                raise MapError(source, f"obstacles[{n}]", str(exc).split(": ", 1)[-1]) from None
        return cls(bounds, obstacles)

    def shapely_obstacles(self) -> list[Polygon]:
        """The obstacles as shapely polygons."""
        return [Polygon(v) for v in self.obstacles]

    def to_dict(self) -> dict[str, Any]:
        return {"bounds": list(self.bounds), "obstacles": [v.tolist() for v in self.obstacles]}


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A grid of square cells; ``occupied[i, j]`` with row 0 at the lowest y.

    ``origin`` is the world position of the lower-left corner of cell ``(0, 0)``; ``source`` the
    file it came from, if any.
    """

    occupied: NDArray[np.bool_]
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    source: str | None = None

    def __post_init__(self) -> None:
        occ = np.ascontiguousarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise ValueError(f"occupied must be a non-empty 2-D array, got shape {occ.shape}")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be positive, got {self.resolution}")
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> Bounds:
        """World extent ``(xmin, ymin, xmax, ymax)`` of the grid."""
        h, w = self.occupied.shape
        ox, oy = self.origin
        return (ox, oy, ox + w * self.resolution, oy + h * self.resolution)

    def cell_boxes(self) -> list[Polygon]:
        """The occupied cells as shapely squares."""
        r = self.resolution
        ox, oy = self.origin
        ii, jj = np.nonzero(self.occupied)
        return list(shapely.box(ox + jj * r, oy + ii * r, ox + (jj + 1) * r, oy + (ii + 1) * r))

    def obstacle_union(self) -> BaseGeometry:
        """The union of the occupied cells, one geometry (the cells tile the plane without
        overlapping, so their coverage union: much faster than a general union)."""
        return shapely.coverage_union_all(np.array(self.cell_boxes(), dtype=object))

    @classmethod
    def from_yaml(cls, path: str | Path) -> OccupancyGrid:
        """Load a ROS map_server map; raises MapError for any problem."""
        return load_occupancy_grid(path)

    def to_yaml(self, path: str | Path, image_name: str | None = None) -> Path:
        """Write this grid as a ROS map (YAML + binary PGM next to it); returns the YAML path."""
        return write_ros_map(path, self, image_name)


# -- ROS map_server loading -------------------------------------------------------------------

_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
#: The finest resolution a map file may have (metres per cell): finer is a unit mistake.
MIN_RESOLUTION = 1e-6


def _number(file: Path, data: Mapping[str, Any], key: str) -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MapError(file, key, f"expected a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise MapError(file, key, f"must be finite, got {value}")
    return value


def _threshold(file: Path, data: Mapping[str, Any], key: str) -> float:
    value = _number(file, data, key)
    if not 0.0 <= value <= 1.0:
        raise MapError(file, key, f"must be in [0, 1], got {value}")
    return value


def _read_gray(file: Path, image_path: Path) -> NDArray[np.float64]:
    """The image as 0..255 gray levels, ``(H, W)``, row 0 = top; colour averaged like ROS."""
    if not image_path.is_file():
        raise MapError(file, "image", f"image file not found: {image_path}")
    try:
        with warnings.catch_warnings():
            # Pillow warns of large images; the cap below says it in one clear error instead.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(image_path)
        with img:
            w, h = img.size  # from the header: nothing decoded yet
            if w * h > MAX_MAP_PIXELS:
                raise MapError(file, "image", f"{image_path.name} is {w} x {h} pixels, more "
                               f"than the {MAX_MAP_PIXELS} allowed")  # fmt: skip
            img.load()
            mode = img.mode
            if mode in ("I", "I;16", "I;16B", "I;16L", "F"):
                raise MapError(file, "image", f"unsupported image mode {mode} (need 8-bit)")
            if mode in ("L", "1"):
                return np.asarray(img.convert("L"), dtype=np.float64)
            # map_server averages the colour channels and ignores alpha.
            rgb = np.asarray(img.convert("RGB"), dtype=np.float64)
            return rgb.mean(axis=2)
    except MapError:
        raise
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError,
            SyntaxError) as exc:  # fmt: skip
        raise MapError(file, "image", f"cannot read image {image_path.name}: {exc}") from None


def load_occupancy_grid(path: str | Path) -> OccupancyGrid:
    """Load a ROS map_server YAML map into an ``OccupancyGrid`` (unknown counts as occupied)."""
    file = Path(path)
    try:
        data = load_yaml(read_text(file))
    except InputError as exc:
        raise MapError(file, exc.where, exc.problem) from None
    if not isinstance(data, Mapping):
        raise MapError(file, "(top level)", "expected a mapping of map_server keys")
    for key in _REQUIRED:
        if key not in data:
            raise MapError(file, key, "missing")

    image = data["image"]
    if not isinstance(image, str) or not image:
        raise MapError(file, "image", f"expected a file name, got {image!r}")
    resolution = _number(file, data, "resolution")
    if resolution <= 0:
        raise MapError(file, "resolution", f"must be positive, got {resolution}")
    if resolution < MIN_RESOLUTION:
        raise MapError(file, "resolution", f"{resolution:g} m: cells smaller than a micrometre "
                       "(a map's resolution is metres per cell)")  # fmt: skip
    origin = data["origin"]
    if (
        not isinstance(origin, Sequence)
        or isinstance(origin, str)
        or len(origin) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin)
        or not all(math.isfinite(float(v)) for v in origin)
    ):
        raise MapError(file, "origin", f"expected [x, y, yaw] (3 numbers), got {origin!r}")
    if float(origin[2]) != 0.0:
        raise MapError(file, "origin", f"rotated maps are not supported (yaw = {origin[2]})")
    negate = data["negate"]
    if isinstance(negate, bool):
        negate = int(negate)
    if not isinstance(negate, int) or negate not in (0, 1):
        raise MapError(file, "negate", f"expected 0 or 1, got {negate!r}")
    occ_t = _threshold(file, data, "occupied_thresh")
    free_t = _threshold(file, data, "free_thresh")
    if free_t > occ_t:
        raise MapError(file, "free_thresh", f"{free_t} is above occupied_thresh {occ_t}")
    mode = data.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        # "raw" stores occupancy values directly; nothing here writes such maps.
        raise MapError(file, "mode", f"expected 'trinary' or 'scale', got {mode!r}")

    image_path = Path(image) if Path(image).is_absolute() else file.parent / image
    gray = _read_gray(file, image_path)
    p = gray / 255.0 if negate else (255.0 - gray) / 255.0
    # Trinary and scale agree on what is free (p < free_thresh); everything else (occupied,
    # unknown, or scale mode's intermediate probabilities) is unsafe for planning.
    occupied_top_first = ~(p < free_t)
    return OccupancyGrid(
        occupied=np.flipud(occupied_top_first),
        resolution=resolution,
        origin=(float(origin[0]), float(origin[1])),
        source=str(file),
    )


def write_map_pair(
    path: str | Path,
    pixels_bottom_first: NDArray[np.uint8],
    resolution: float,
    origin: tuple[float, float],
    image_name: str | None = None,
) -> Path:
    """Write a ROS map_server pair: the PGM of ``pixels_bottom_first`` (row 0 = lowest y; stored
    top row first, as map_server reads it) and its YAML (trinary, negate 0), each atomically,
    the YAML last. Returns the YAML's path."""
    yaml_path = Path(path)
    image_name = image_name or yaml_path.with_suffix(".pgm").name
    pixels = np.ascontiguousarray(np.flipud(pixels_bottom_first), dtype=np.uint8)
    atomic_save(yaml_path.parent / image_name,
                lambda tmp: Image.fromarray(pixels, mode="L").save(tmp, format="PPM"))  # fmt: skip
    # Written by hand rather than yaml.dump so the origin stays on one line, as ROS tools do.
    atomic_write_text(
        yaml_path,
        f"image: {image_name}\n"
        f"resolution: {float(resolution)!r}\n"
        f"origin: [{float(origin[0])!r}, {float(origin[1])!r}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
        "mode: trinary\n",
    )
    return yaml_path


def write_ros_map(path: str | Path, grid: OccupancyGrid, image_name: str | None = None) -> Path:
    """Write ``grid`` as a ROS map: binary PGM (occupied 0, free 254) and its YAML."""
    pixels = np.where(grid.occupied, 0, 254).astype(np.uint8)
    return write_map_pair(path, pixels, grid.resolution, grid.origin, image_name)


# -- the bundled map --------------------------------------------------------------------------


def make_rooms_grid() -> OccupancyGrid:
    """The bundled ``rooms`` map: 200 x 120 cells at 0.1 m (20 x 12 m), four rooms.

    A border wall, a vertical wall at x = 10 m with two doorways, and a horizontal wall at
    y = 6 m with a doorway in each half; walls are 0.3 m thick, doorways 1.6 to 2.4 m wide.
    """
    h, w, r = 120, 200, 0.1
    occ = np.zeros((h, w), dtype=bool)

    def fill(x0: float, y0: float, x1: float, y1: float) -> None:
        occ[round(y0 / r) : round(y1 / r), round(x0 / r) : round(x1 / r)] = True

    def clear(x0: float, y0: float, x1: float, y1: float) -> None:
        occ[round(y0 / r) : round(y1 / r), round(x0 / r) : round(x1 / r)] = False

    fill(0.0, 0.0, 20.0, 0.3)  # border
    fill(0.0, 11.7, 20.0, 12.0)
    fill(0.0, 0.0, 0.3, 12.0)
    fill(19.7, 0.0, 20.0, 12.0)
    fill(9.9, 0.0, 10.2, 12.0)  # vertical wall
    clear(9.9, 2.0, 10.2, 4.4)  # doorway 2.4 m, lower rooms
    clear(9.9, 8.0, 10.2, 9.6)  # doorway 1.6 m, upper rooms
    fill(0.0, 5.9, 20.0, 6.2)  # horizontal wall
    clear(4.0, 5.9, 6.0, 6.2)  # doorway 2.0 m, left rooms
    clear(14.5, 5.9, 16.3, 6.2)  # doorway 1.8 m, right rooms
    fill(3.0, 9.0, 5.0, 10.5)  # a block (furniture) in the upper-left room
    return OccupancyGrid(occupied=occ, resolution=r, origin=(0.0, 0.0))


def bundled_map_path(name: str = "rooms") -> Path:
    """Path of a bundled map's YAML (``data/maps/<name>.yaml``)."""
    return BUNDLED_MAPS_DIR / f"{name}.yaml"


def write_bundled_maps(folder: str | Path = BUNDLED_MAPS_DIR) -> list[Path]:
    """Regenerate the bundled map files (``rooms.yaml`` + ``rooms.pgm``)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [write_ros_map(folder / "rooms.yaml", make_rooms_grid())]


Map = PolygonMap | OccupancyGrid
