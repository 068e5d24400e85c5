"""A run as a ROS 2 bag in MCAP, for Foxglove, Lichtblick, Rerun or ``ros2 bag``.

Topics (frame ``map``, timestamps the simulation's time from 0):

- ``/robots``: ``geometry_msgs/msg/PoseArray``, every recorded frame: each robot's position and
  heading (its yaw as a quaternion);
- ``/ellipses``: ``visualization_msgs/msg/MarkerArray``, every recorded frame: each group's
  ellipse as a flat cylinder in its colour (namespace ``ellipses``, id the group's index);
- ``/plan``: ``visualization_msgs/msg/MarkerArray``, once: each group's path as a line strip
  (namespace ``paths``) and its goal region as a flat cylinder (namespace ``goals``), and a
  polygon map's obstacles as line lists (namespace ``obstacles``);
- ``/map``: ``nav_msgs/msg/OccupancyGrid``, once, for a run on an occupancy grid (100 occupied,
  0 free).

The messages are encoded as CDR here, with NumPy for the poses (10^5 robots a frame), under the
message definitions of ``bag_schemas/`` (ROS 2's, as the ``ros2`` extra installs them), which
the file carries, so a reader needs no ROS installation. Needs the ``mcap`` package (the
``mcap`` extra).
"""

from __future__ import annotations

import math
import struct
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarmnav.io import atomic_path
from swarmnav.scenario import Scenario, goal_regions
from swarmnav.viz.viewer import COLOURS, Run, paths_of

FRAME_ID = "map"
#: Each topic's message type.
TOPICS = {
    "/robots": "geometry_msgs/msg/PoseArray",
    "/ellipses": "visualization_msgs/msg/MarkerArray",
    "/plan": "visualization_msgs/msg/MarkerArray",
    "/map": "nav_msgs/msg/OccupancyGrid",
}
#: visualization_msgs/Marker's types and action used here.
LINE_STRIP, LINE_LIST, CYLINDER, ADD = 4, 5, 3, 0


class Cdr:
    """A little-endian CDR (XCDR1) message, as ROS 2 puts it on the wire: the encapsulation
    header, then each field aligned to its own size from the start of the data."""

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def align(self, n: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % n)

    def put(self, fmt: str, *values: Any) -> None:
        """``values`` packed by ``fmt`` (one struct type, or a count and one: ``"7d"``), aligned
        to the type's size."""
        self.align(struct.calcsize("<" + fmt.lstrip("0123456789")[0]))
        self.buf += struct.pack("<" + fmt, *values)

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.put("I", len(data))
        self.buf += data

    def raw(self, data: bytes, align: int) -> None:
        self.align(align)
        self.buf += data

    def time(self, ns: int) -> None:
        self.put("iI", ns // 1_000_000_000, ns % 1_000_000_000)

    def header(self, ns: int) -> None:
        self.time(ns)
        self.string(FRAME_ID)

    def pose(self, x: float, y: float, yaw: float) -> None:
        self.put("7d", x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _rgba(hex_colour: str, alpha: float) -> tuple[float, float, float, float]:
    v = int(hex_colour[1:], 16)
    return ((v >> 16) & 255) / 255, ((v >> 8) & 255) / 255, (v & 255) / 255, alpha


def pose_array(ns: int, positions: np.ndarray, headings: np.ndarray) -> bytes:
    """``geometry_msgs/PoseArray``: robots at ``positions`` ``(N, 2)`` facing ``headings``."""
    m = Cdr()
    m.header(ns)
    m.put("I", len(positions))
    poses = np.zeros((len(positions), 7))
    poses[:, :2] = positions
    poses[:, 5] = np.sin(headings / 2)
    poses[:, 6] = np.cos(headings / 2)
    m.raw(poses.astype("<f8").tobytes(), 8)
    return bytes(m.buf)


def _marker(
    m: Cdr, ns: int, name: str, ident: int, kind: int, pose: tuple[float, float, float],
    scale: tuple[float, float, float], colour: tuple[float, float, float, float],
    points: np.ndarray | None = None,
) -> None:  # fmt: skip
    m.header(ns)
    m.string(name)
    m.put("iii", ident, kind, ADD)
    m.pose(*pose)
    m.put("3d", *scale)
    m.put("4f", *colour)
    m.put("iI", 0, 0)  # lifetime: 0, for ever
    m.put("?", False)  # frame_locked
    pts = np.zeros((0, 3)) if points is None else points
    m.put("I", len(pts))
    if len(pts):
        m.raw(np.asarray(pts, dtype="<f8").tobytes(), 8)
    m.put("I", 0)  # colors
    m.string("")  # texture_resource
    m.header(ns)  # texture: an empty sensor_msgs/CompressedImage
    m.string("")
    m.put("I", 0)
    m.put("I", 0)  # uv_coordinates
    m.string("")  # text
    m.string("")  # mesh_resource
    m.string("")  # mesh_file: filename, data
    m.put("I", 0)
    m.put("?", False)  # mesh_use_embedded_materials


def ellipse_markers(ns: int, params: np.ndarray, name: str = "ellipses") -> bytes:
    """``visualization_msgs/MarkerArray``: each ellipse ``[x, y, theta, s, t]`` as a flat
    cylinder, id its index, in its group's colour."""
    m = Cdr()
    m.put("I", len(params))
    for g, (x, y, th, s, t) in enumerate(np.asarray(params, dtype=float)):
        _marker(m, ns, name, g, CYLINDER, (x, y, th), (2 * s, 2 * t, 0.02),
                _rgba(COLOURS[g % len(COLOURS)], 0.35))  # fmt: skip
    return bytes(m.buf)


def plan_markers(sc: Scenario, metrics: dict[str, Any]) -> bytes:
    """``visualization_msgs/MarkerArray``: the groups' paths (``metrics``: a run's, for the
    planned ones), goal regions and a polygon map's obstacles."""
    paths = paths_of(sc, metrics)
    goals = goal_regions(sc)
    polygons = [] if sc.map is None or sc.map.grid is not None else sc.map.obstacles
    m = Cdr()
    m.put("I", 2 * len(paths) + (1 if polygons else 0))
    for g, path in enumerate(paths):
        pts = np.zeros((len(path["waypoints"]), 3))
        pts[:, :2] = np.asarray(path["waypoints"], dtype=float)[:, :2]
        _marker(m, 0, "paths", g, LINE_STRIP, (0.0, 0.0, 0.0), (0.05, 0.0, 0.0),
                _rgba(COLOURS[g % len(COLOURS)], 1.0), pts)  # fmt: skip
    for g, (x, y, th, s, t) in enumerate(goals):
        _marker(m, 0, "goals", g, CYLINDER, (x, y, th), (2 * s, 2 * t, 0.01),
                _rgba(COLOURS[g % len(COLOURS)], 0.15))  # fmt: skip
    if polygons:
        segments = []
        for poly in polygons:
            ring = np.asarray(poly, dtype=float)
            for a, b in zip(ring, np.roll(ring, -1, axis=0), strict=True):
                segments += [(*a, 0.0), (*b, 0.0)]
        _marker(m, 0, "obstacles", 0, LINE_LIST, (0.0, 0.0, 0.0), (0.05, 0.0, 0.0),
                (0.3, 0.3, 0.3, 1.0), np.asarray(segments))  # fmt: skip
    return bytes(m.buf)


def occupancy_grid(grid: Any) -> bytes:
    """``nav_msgs/OccupancyGrid``: 100 for an occupied cell, 0 for a free one, row 0 the
    lowest y (as ROS has it)."""
    h, w = grid.shape
    m = Cdr()
    m.header(0)
    m.time(0)  # map_load_time
    m.put("f", grid.resolution)
    m.put("II", w, h)
    m.pose(grid.origin[0], grid.origin[1], 0.0)
    m.put("I", w * h)
    m.raw((np.asarray(grid.occupied, dtype=np.int8) * 100).tobytes(), 1)
    return bytes(m.buf)


def _schema(kind: str) -> bytes:
    name = kind.rsplit("/", 1)[-1]
    return resources.files("swarmnav.viz").joinpath(f"bag_schemas/{name}.msg").read_bytes()


class BagWriter:
    """An MCAP file of the topics above, written as it goes and in place only once ``close``
    finishes it (until then it is a hidden temporary file beside ``path``).

    ``/map`` (for an occupancy ``grid``) and ``/plan`` are written at the start, then
    ``frame`` adds ``/robots`` and ``/ellipses``. Needs the ``mcap`` package.
    """

    def __init__(self, path: str | Path, scenario: Scenario, metrics: dict[str, Any] | None = None,
                 grid: Any = None, start_ns: int = 0) -> None:  # fmt: skip
        from mcap.writer import Writer

        self._place = atomic_path(path)
        self._file = open(self._place.__enter__(), "wb")  # (closed by close or abandon)
        self._writer = Writer(self._file)
        w = self._writer
        w.start(profile="ros2", library="swarmnav")
        schemas = {k: w.register_schema(k, "ros2msg", _schema(k)) for k in set(TOPICS.values())}
        used = {t: kind for t, kind in TOPICS.items() if t != "/map" or grid is not None}
        self._channels = {
            t: w.register_channel(t, "cdr", schemas[kind]) for t, kind in used.items()
        }
        self.counts = dict.fromkeys(TOPICS, 0)
        if grid is not None:
            self._add("/map", start_ns, occupancy_grid(grid))
        self._add("/plan", start_ns, plan_markers(scenario, metrics or {}))

    def _add(self, topic: str, ns: int, data: bytes) -> None:
        self._writer.add_message(self._channels[topic], log_time=int(ns), data=data,
                                 publish_time=int(ns), sequence=self.counts[topic])  # fmt: skip
        self.counts[topic] += 1

    def frame(self, ns: int, positions: np.ndarray, headings: np.ndarray,
              params: np.ndarray) -> None:  # fmt: skip
        """The robots at ``positions`` ``(N, 2)`` facing ``headings`` and the groups'
        ellipses ``params`` ``(G, 5)``, at ``ns`` nanoseconds."""
        self._add("/robots", ns, pose_array(int(ns), positions, headings))
        self._add("/ellipses", ns, ellipse_markers(int(ns), params))

    def abandon(self) -> None:
        """Drop the file: nothing is put in place."""
        if not self._file.closed:
            self._file.close()
            gone = OSError("abandoned")
            self._place.__exit__(OSError, gone, None)

    def close(self) -> dict[str, int]:
        """Finish the file and put it in place; returns the messages per topic."""
        if self._file.closed:
            return {k: v for k, v in self.counts.items() if v}
        self._writer.finish()
        self._file.close()
        self._place.__exit__(None, None, None)
        return {k: v for k, v in self.counts.items() if v}


def write_bag(run: Run, path: str | Path) -> dict[str, int]:
    """Write ``run`` as MCAP to ``path`` (atomically); returns the messages per topic."""
    from swarmnav.planning.group_paths import scenario_map

    rec = run.recording
    times = np.rint(np.asarray(rec["time"], dtype=float) * 1e9).astype(np.int64)
    headings = rec.get("headings")
    if headings is None:
        headings = np.zeros(rec["positions"].shape[:2])
    grid = None
    if run.scenario.map is not None and run.scenario.map.grid is not None:
        grid = scenario_map(run.scenario, run.source)
    bag = BagWriter(path, run.scenario, run.metrics, grid, int(times[0]))
    try:
        for k, ns in enumerate(times):
            bag.frame(int(ns), rec["positions"][k], headings[k], rec["params"][k])
    except BaseException:
        bag.abandon()
        raise
    return bag.close()
