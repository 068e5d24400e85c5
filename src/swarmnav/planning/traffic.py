"""Several groups among obstacles: congestion control kept in free space, and deadlocks.

Each group follows its own planned path; eqs. 5-7 deviate the groups from each other. The paper
plans one group alone, and its congestion control knows nothing of the map: a deviation can
push an ellipse into a wall, and two groups meeting head on in a corridor one ellipse wide have
no way out. Before the run, ``Traffic`` orders the groups' paths in time (``planning.schedule``:
``make_schedule``, with ``detour`` where no order works, then ``follow_schedule`` as groups
pass the waypoints that release others); a deadlock drops that order. Around the controller's
step it adds two things, both outside eqs. 5-7:

* **Free space** (``keep_free``). After each step, a group whose ellipse has come within its
  planning margin of an obstacle (the exact test of ``validity``, against the map alone, any
  shape) keeps only the part of its motion that stays clear: the centre's displacement turned
  towards the obstacle's tangent (by 30 and 60 degrees either way, scaled by the cosine, then
  along x or y alone), the rotation and shape change dropped if needed, at worst the whole step
  undone. The rates of what was dropped are zeroed. Since the step before was clear, no
  ellipse ever comes closer to an obstacle than its margin (to the map's cell). The same cut
  applies to a step that would overlap another group's ellipse deeper than ``OVERLAP_CAP`` of
  the smaller one's extent along their centres' line (and deeper than before): eqs. 5-7 need
  an overlap, but between walls a deep one squeezes robots out of their own ellipse.
* **Deadlocks.** A group that has not gained ``progress`` metres along its path (the centre's
  remaining path length) for ``deadlock_time`` seconds is stuck: a deadlock detected (once,
  however many times it is tried again before it is resolved). A group standing idle in its
  way (arrived, or waiting for it to pass) steps aside first, if it can get off its path. Else
  the jam is the stuck group and the groups whose bounding circles come within
  ``neighbour_gap`` of its own, and the lowest-priority group of the jam (the last in the
  scenario file) that can, backs off: back the way it came to the first place clear of the
  other groups' remaining paths; else to a refuge drawn (seeded) in free space clear of them,
  the nearest first, along a path planned with the others' ellipses as obstacles; else back
  the way it came by ``RETREAT`` bounding diameters.
  At the refuge it waits until every group it yielded to has arrived or no longer has a
  remaining path meeting its own (or ``wait_timeout``), then replans to its goal. A stuck group
  that no neighbour gives way to replans from where it is (round the other groups, else round
  those standing still, else through them). A deadlock is resolved when its group, on a path
  to its goal, gains ``progress`` again or arrives.

Replans grow a PRM of at most ``replan_vertices`` vertices with no time limit, so a run repeats
bit for bit on a busy machine; one round other groups that part its start from its goal (for a
disc of the group's least semi-minor axis plus margin, ``centres_connected``) fails at once.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy import ndimage

from swarmnav.control.controller import Controller
from swarmnav.geometry.ellipse import contains
from swarmnav.planning.group_paths import (
    densify,
    margin_for,
    obstacle_polygons,
    scenario_planner,
    shape_limits,
)
from swarmnav.planning.maps import Map, OccupancyGrid, PolygonMap
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.schedule import (
    Schedules,
    allowed_states,
    prioritised_schedules,
    wake_states,
)
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import GridValidityChecker, make_checker
from swarmnav.scenario import MAX_EXTENT, Scenario
from swarmnav.sim.watch import GRID_MAP, POLYGON_MAP, TrafficWatch

FloatArray = NDArray[np.float64]

#: How the free-space filter turns a blocked displacement: angles (radians) tried in order.
SLIDE_ANGLES = (math.pi / 6, -math.pi / 6, math.pi / 3, -math.pi / 3)
#: How deep two groups' ellipses may overlap along the line of their centres, as a share of
#: the smaller one's extent along it: eq. 5 needs an overlap, but a deeper one squeezes the
#: robots between the walls of two ellipses out of their own.
OVERLAP_CAP = 0.5
#: Vertices of the polygon circumscribing an ellipse when its clearance is measured.
CLEARANCE_VERTICES = 64
#: Refuge candidates drawn per search, and how many of them (the nearest, spread apart) are
#: planned to.
REFUGE_SAMPLES = 4000
REFUGE_TRIES = 3
#: Robots stick out of their ellipse by up to their radius: other groups' ellipses grown by
#: this much are obstacles when a group backs off.
BLOCKER_GROWTH = 0.2
#: With no refuge off the others' paths, a group backs off this many of its bounding
#: diameters along the way it came.
RETREAT = 1.5

GO, TO_REFUGE, WAITING = 0, 1, 2
#: ``Traffic.wake`` of a group no held group waits for.
NO_WAKE = np.iinfo(np.int64).max // 2


def support(e: FloatArray, ux: float, uy: float) -> float:
    """How far the ellipse ``e`` reaches from its centre along the unit vector ``(ux, uy)``
    (its support function)."""
    c, sn = math.cos(e[2]), math.sin(e[2])
    return math.hypot(e[3] * (ux * c + uy * sn), e[4] * (uy * c - ux * sn))


def overlap_depth(a: FloatArray, b: FloatArray) -> tuple[float, float]:
    """``(depth, cap)`` of two ellipses along the line of their centres: how far their extents
    along it overlap (negative: apart), and ``OVERLAP_CAP`` times the smaller extent."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    d = math.hypot(dx, dy)
    ux, uy = (dx / d, dy / d) if d > 0 else (1.0, 0.0)
    ha, hb = support(a, ux, uy), support(b, ux, uy)
    return ha + hb - d, OVERLAP_CAP * min(ha, hb)


def circumscribed(configs: FloatArray, n: int = CLEARANCE_VERTICES) -> Any:
    """Shapely n-gons circumscribing the ellipses ``(G, 5)`` (each contains its ellipse)."""
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    k = 1.0 / math.cos(math.pi / n)
    c = np.asarray(configs, dtype=float).reshape(-1, 5)
    x, y, th, s, t = (c[:, i : i + 1] for i in range(5))
    lx, ly = s * np.cos(a) * k, t * np.sin(a) * k
    co, sn = np.cos(th), np.sin(th)
    return shapely.polygons(np.stack((x + co * lx - sn * ly, y + sn * lx + co * ly), axis=-1))


class Clearance:
    """Lower bounds on the distance from ellipses to a map's obstacles and its edge."""

    def __init__(self, world: Map, polygons: list | None = None) -> None:
        self.bounds = world.bounds
        self.tree = shapely.STRtree(obstacle_polygons(world) if polygons is None else polygons)

    def of(self, configs: FloatArray) -> FloatArray:
        """Per ellipse ``(G, 5)``: the distance from its circumscribed polygon to the nearest
        obstacle or the map's edge (0 when they meet)."""
        polys = circumscribed(configs)
        out = np.full(len(polys), np.inf)
        if len(self.tree.geometries):
            idx, dist = self.tree.query_nearest(polys, return_distance=True, all_matches=False)
            np.minimum.at(out, idx[0], dist)
        xmin, ymin, xmax, ymax = self.bounds
        b = shapely.bounds(polys)
        edge = np.min([b[:, 0] - xmin, b[:, 1] - ymin, xmax - b[:, 2], ymax - b[:, 3]], axis=0)
        return np.maximum(np.minimum(out, edge), 0.0)


def map_with_blockers(world: Map, blockers: FloatArray, keep_free: FloatArray | None) -> Map:
    """``world`` with the ellipses ``blockers (K, 5)`` added as obstacles, except where they
    meet the ellipse ``keep_free`` (the group that plans starts there)."""
    blockers = np.asarray(blockers, dtype=float).reshape(-1, 5)
    if isinstance(world, OccupancyGrid):
        h, w = world.shape
        r = world.resolution
        ox, oy = world.origin
        xs = ox + (np.arange(w) + 0.5) * r
        ys = oy + (np.arange(h) + 0.5) * r
        pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        extra = np.zeros(len(pts), dtype=bool)
        grow = r * math.sqrt(0.5)  # a cell whose centre is this close may meet the ellipse
        for e in blockers:
            extra |= contains(pts, e[0], e[1], e[2], e[3] + grow, e[4] + grow)
        if keep_free is not None:
            k = keep_free
            extra &= ~contains(pts, k[0], k[1], k[2], k[3], k[4])
        occ = world.occupied | extra.reshape(h, w)
        return OccupancyGrid(occ, r, world.origin)
    assert isinstance(world, PolygonMap)
    shapes = shapely.union_all(circumscribed(blockers)) if len(blockers) else None
    if shapes is not None and keep_free is not None:
        shapes = shapes.difference(circumscribed(keep_free)[0])
    polys = [np.asarray(o) for o in world.obstacles]
    if shapes is not None and not shapes.is_empty:
        parts = getattr(shapes, "geoms", [shapes])
        polys += [np.asarray(p.exterior.coords)[:-1] for p in parts if p.area > 0]
    return PolygonMap(world.bounds, polys)


def centres_connected(world: Map, start: FloatArray, goal: FloatArray, radius: float) -> bool:
    """Whether a disc of ``radius`` can go from ``start`` to ``goal`` (points) in ``world``.

    Necessary for any path of an ellipse whose semi-axes are at least ``radius`` less its
    margin: such an ellipse, grown by the margin, holds that disc about its centre. Lenient by
    a grid cell's half-diagonal (a point's cell is kept if its centre might be the point), so
    it never rules out a path that exists; it lets a replan that cannot succeed (a corridor
    closed by another group) fail at once rather than grow a roadmap to its limit."""
    if isinstance(world, OccupancyGrid):
        r = world.resolution
        room = ndimage.distance_transform_edt(~world.occupied) * r
        ok = room >= radius - r * math.sqrt(0.5)
        labels, _ = ndimage.label(ok, structure=np.ones((3, 3), dtype=bool))
        h, w = world.shape
        ox, oy = world.origin
        cells = [
            (min(max(int((p[1] - oy) // r), 0), h - 1), min(max(int((p[0] - ox) // r), 0), w - 1))
            for p in (start, goal)
        ]
        a, b = (int(labels[c]) for c in cells)
        return a != 0 and a == b
    assert isinstance(world, PolygonMap)
    obstacles = world.shapely_obstacles()
    if not obstacles:
        return True
    blocked = shapely.union_all(obstacles).buffer(radius * (1.0 - 1e-9))
    free = shapely.box(*world.bounds).difference(blocked)
    pa, pb = shapely.points(start[:2]), shapely.points(goal[:2])
    for part in getattr(free, "geoms", [free]):
        if part.covers(pa):
            return bool(part.covers(pb))
    return False


def inscribed_radius(space: EllipseStateSpace) -> float:
    """The least semi-minor axis an ellipse of ``space`` can have: its shape bounds' lower
    end, or what the least area allows within their upper end."""
    lo = min(space.s_bounds[0], space.t_bounds[0])
    hi = max(space.s_bounds[1], space.t_bounds[1])
    return max(lo, space.min_area / (math.pi * hi))


@dataclass
class TrafficStats:
    """What ``Traffic`` counted: the keys it adds to ``metrics.json``."""

    free_space_corrections: int = 0
    deadlocks_detected: int = 0
    deadlocks_resolved: int = 0
    yields: int = 0
    replans: int = 0
    failed_replans: int = 0
    plans_ruled_out: int = 0
    scheduled: bool = False  # the groups' paths were ordered in time (planning.schedule)
    detours: int = 0  # ... and that many of them go by way of a refuge
    holds: int = 0  # times a group was held by that order
    schedule_dropped: int = 0  # ... and a deadlock dropped that order
    min_clearance: list[float] = field(default_factory=list)

    def to_dict(self, margins: FloatArray) -> dict[str, Any]:
        """The counters, each group's least measured clearance and by how much it fell short
        of the group's margin at worst (0: never)."""
        slack = [c - m for c, m in zip(self.min_clearance, margins, strict=True)]
        return {
            "free_space_corrections": self.free_space_corrections,
            "deadlocks_detected": self.deadlocks_detected,
            "deadlocks_resolved": self.deadlocks_resolved,
            "yields": self.yields,
            "replans": self.replans,
            "failed_replans": self.failed_replans,
            "plans_ruled_out": self.plans_ruled_out,
            "scheduled": self.scheduled,
            "detours": self.detours,
            "holds": self.holds,
            "schedule_dropped": self.schedule_dropped,
            "min_ellipse_clearance": [None if math.isinf(c) else c for c in self.min_clearance],
            "ellipse_margins": [float(m) for m in margins],
            "max_margin_shortfall": float(max(0.0, -min(slack, default=0.0))),
        }


class Traffic:
    """Free space and deadlocks for ``controller``'s groups on ``world`` (module docstring).

    Call ``before_step()`` before each step and ``after_step(step)`` after it. ``polygons``:
    the map's obstacles as shapely polygons, if already made (``obstacle_polygons``).
    """

    def __init__(
        self, scenario: Scenario, world: Map, controller: Controller, polygons: list | None = None
    ) -> None:
        self.scenario = scenario
        self.world = world
        self.controller = controller
        self.config = scenario.traffic
        tr = scenario.traffic
        groups = scenario.groups
        self.dt = scenario.simulation.dt
        self.keep_free = tr.keep_free if tr.keep_free is not None else len(groups) > 1
        self.margins = np.array([margin_for(scenario.planning, g.robots.radius) for g in groups])
        # The map alone, any shape: what a step must keep clear of.
        free = EllipseStateSpace(world.bounds, (1e-9, MAX_EXTENT), (1e-9, MAX_EXTENT))
        by_margin = {m: make_checker(free, world, m) for m in set(self.margins.tolist())}
        self.checkers = [by_margin[m] for m in self.margins.tolist()]
        self._by_checker = [(ck, [g for g, m in enumerate(self.margins.tolist()) if m == key])
                            for key, ck in by_margin.items()]  # fmt: skip
        self.clearance = Clearance(world, polygons)
        self.stats = TrafficStats(min_clearance=[math.inf] * len(groups))
        self.rng = np.random.default_rng([scenario.simulation.seed, 16])
        self._plans = 0
        self._step = 0
        g = len(groups)
        c = controller
        paths = c.paths
        self.goal_configs = paths.waypoints[np.arange(g), paths.n_waypoints - 1].copy()
        self.spaces = []  # each group's planning space (group_paths.group_space)
        for k, grp in enumerate(groups):
            semi = (*grp.ellipse[3:], *self.goal_configs[k, 3:])
            lo, hi, area = shape_limits(scenario.planning, grp.robots.count, grp.robots.radius,
                                        semi, grp.gains.delta)  # fmt: skip
            self.spaces.append(EllipseStateSpace(world.bounds, (lo, hi), (lo, hi), area))
        self.mode = np.full(g, GO, dtype=np.int64)
        self.yield_to: list[list[int]] = [[] for _ in range(g)]
        self.saved: list[FloatArray] = [np.zeros((0, 3)) for _ in range(g)]
        self.wait_since = np.zeros(g, dtype=np.int64)
        self.stuck = np.zeros(g, dtype=bool)
        self._tails = [self._tail(k) for k in range(g)]
        self.best = self.remaining()
        self.since = np.zeros(g, dtype=np.int64)
        self._prev = c.params.copy()
        self.measure(c.params)
        # The schedule (planning.schedule): each group's whole path, and the state index at
        # which each group lets a held one go on.
        self.full_waypoints = paths.n_waypoints.copy()
        self.wake = np.full(g, NO_WAKE, dtype=np.int64)
        self.schedule: Schedules | None = None
        if tr.schedule and g > 1:
            self.make_schedule()

    # -- paths ---------------------------------------------------------------------------------
    def _tail(self, g: int) -> FloatArray:
        """Centre path length from each waypoint of ``g`` to its last."""
        paths = self.controller.paths
        w = paths.waypoints[g, : paths.n_waypoints[g], :2]
        seg = np.hypot(*np.diff(w, axis=0).T) if len(w) > 1 else np.zeros(0)
        return np.concatenate((np.cumsum(seg[::-1])[::-1], [0.0]))

    def remaining(self) -> FloatArray:
        """Each group's remaining centre path length, ``(G,)``."""
        c = self.controller
        paths = c.paths
        idx = np.minimum(paths.waypoint_index, paths.n_waypoints - 1)
        target = paths.current_targets()[:, :2]
        d = np.hypot(*(c.params[:, :2] - target).T)
        return d + np.array([t[i] for t, i in zip(self._tails, idx, strict=True)])

    def path_discs(self, g: int) -> FloatArray:
        """``(K, 3)``: centre and bounding radius (plus margin) of ``g``'s ellipse now and at
        every waypoint still ahead of it."""
        c = self.controller
        paths = c.paths
        i = min(int(paths.waypoint_index[g]), int(paths.n_waypoints[g]) - 1)
        w = np.vstack((c.params[g : g + 1], paths.waypoints[g, i : paths.n_waypoints[g]]))
        return np.column_stack((w[:, :2], np.maximum(w[:, 3], w[:, 4]) + self.margins[g]))

    def set_path(self, g: int, configs: FloatArray) -> None:
        """Follow a new path (densified), with the progress measure restarted."""
        self.drop_schedule()  # (its states were those of the old path)
        wps = densify(np.asarray(configs, dtype=float), self.scenario.planning.waypoint_spacing)
        self.controller.paths.set_path(g, wps)
        self.full_waypoints[g] = self.controller.paths.n_waypoints[g]
        self._tails[g] = self._tail(g)
        self.best[g] = self.remaining()[g]
        self.since[g] = self._step

    # -- the schedule --------------------------------------------------------------------------
    def footprints(self, g: int) -> FloatArray:
        """Group ``g``'s path as ``planning.schedule`` sees it: ``(N, 5)``, each waypoint's
        ellipse grown to hold its robots (they stand out of it by up to their radius)."""
        paths = self.controller.paths
        return self._footprint(g, paths.waypoints[g, : paths.n_waypoints[g]])

    def _footprint(self, g: int, waypoints: FloatArray) -> FloatArray:
        # Each ellipse scaled by 1 + r / (its semi-minor axis): it then holds every point
        # within the robots' radius r of the ellipse (its support grows by at least r).
        r = self.scenario.groups[g].robots.radius
        grow = 1.0 + r / np.minimum(waypoints[:, 3], waypoints[:, 4])
        return np.column_stack((waypoints[:, :3], waypoints[:, 3:5] * grow[:, None]))

    def behind(self, g: int) -> int:
        """How many waypoints a state of ``g`` covers behind its own: its controller passes a
        waypoint from ``pass_factor`` times its position tolerance away."""
        c = self.controller
        lag = c.group_gains.position_tol[g] * c.group_gains.pass_factor[g]
        return 1 + math.ceil(lag / self.scenario.planning.waypoint_spacing - 1e-9)

    def make_schedule(self) -> None:
        """Order the groups' paths in time (``planning.schedule``), with detours by refuges
        where no order of the paths as they are works; without a schedule every path is as
        it was."""
        c = self.controller
        paths = c.paths
        g_n = c.n_groups
        self._detours: dict[int, list[list[FloatArray]]] = {g: [] for g in range(g_n)}
        # The detours draw refuges and seed plans from the rules' own streams; those are put
        # back after, so that the rules act as they would have without the schedule, and so
        # is the count of plans ruled out, a figure of the run.
        draws, plans = self.rng.bit_generator.state, self._plans
        ruled_out = self.stats.plans_ruled_out
        self.schedule = prioritised_schedules(
            [self.footprints(g) for g in range(g_n)], [self.behind(g) for g in range(g_n)],
            detour=self.detour, max_detours=2 * g_n,
        )  # fmt: skip
        self.rng.bit_generator.state, self._plans = draws, plans
        self.stats.plans_ruled_out = ruled_out
        taken = self.schedule.detoured if self.schedule is not None else {}
        for g, (call, k) in taken.items():
            paths.set_path(g, self._detours[g][call][k])
            self._tails[g] = self._tail(g)
            self.full_waypoints[g] = paths.n_waypoints[g]
        self.best[:] = self.remaining()
        self.stats.scheduled = self.schedule is not None
        self.stats.detours = len(taken)
        self.follow_schedule()

    def detour(self, g: int, before: list[int]) -> Iterator[FloatArray]:
        """Other paths for ``g`` (``planning.schedule.Detour``), planned one at a time as they
        are asked for; their footprints (their waypoints kept for ``make_schedule``). First
        a way to its goal around the goals of the groups ``before`` it (it gives way to them,
        and they park there for good), then ways by a refuge, where it waits, and on to its
        goal. The refuges: the nearest clear of every other group's path, then the nearest
        clear of the paths of the groups ``before`` it and of the others' starts
        (``REFUGE_TRIES`` of each)."""
        c = self.controller
        start = c.params[g].copy()
        others = [k for k in range(c.n_groups) if k != g]
        rest = [k for k in others if k not in before]
        spacing = self.scenario.planning.waypoint_spacing
        paths: list[FloatArray] = []
        self._detours[g].append(paths)
        goal = self.goal_configs[g]
        for avoid in (self._ways_of(g, before), self.goal_configs[before]) if before else ():
            around = self._plan(g, start, goal, avoid) if len(avoid) else None
            if around is not None:
                paths.append(densify(around, spacing))
                yield self._footprint(g, paths[-1])
        for found in (lambda: self.refuges(g, others), lambda: self.refuges(g, before, rest)):
            for q in found():
                # (From the refuge straight to the goal: back to its own path, it may have
                # to pass where a group before it has parked for good.)
                there = self._plan(g, start, q, [])
                on = None if there is None else self._leg_on(g, q, before)
                if on is None:
                    continue
                paths.append(densify(np.vstack((there, on[1:])), spacing))
                yield self._footprint(g, paths[-1])
            if len(before) == len(others):
                return  # (the same refuges again)

    def _ways_of(self, g: int, others: list[int]) -> FloatArray:
        # The ellipses along the others' paths (``(K, 5)``, about one per semi-minor axis),
        # but for those that meet g's start or goal: g must be there whatever way it takes.
        c = self.controller
        paths = c.paths
        ends = np.vstack((c.params[g], self.goal_configs[g]))
        reach = np.max(ends[:, 3:], axis=1) + self.margins[g]
        out = []
        for k in others:
            w = paths.waypoints[k, : paths.n_waypoints[k]]
            step = max(1, int(np.min(w[:, 3:]) / self.scenario.planning.waypoint_spacing))
            w = w[::step]
            d = np.hypot(w[:, None, 0] - ends[None, :, 0], w[:, None, 1] - ends[None, :, 1])
            meets = d < reach[None, :] + np.max(w[:, 3:], axis=1)[:, None] + self.margins[k]
            out.append(w[~meets.any(axis=1)])
        return np.vstack(out) if out else np.zeros((0, 5))

    def _leg_on(self, g: int, q: FloatArray, before: list[int]) -> Any:
        # From a refuge to the goal: around the goals of the groups ``before`` it, where they
        # may have parked for good by then, or else as it may.
        goal = self.goal_configs[g]
        on = self._plan(g, q, goal, self.goal_configs[before]) if before else None
        return on if on is not None else self._plan(g, q, goal, [])

    def follow_schedule(self) -> None:
        """Hold each group at the last state the schedule lets it enter now (its waypoints
        cut short there; it stops at that waypoint as at a goal), release those that may go
        on, and set ``wake``."""
        sch, c = self.schedule, self.controller
        paths = c.paths
        if sch is None:
            return
        allowed = allowed_states(sch.needs, paths.waypoint_index)
        for g in range(c.n_groups):
            n = int(allowed[g]) + 1
            if n < self.full_waypoints[g] and paths.n_waypoints[g] >= self.full_waypoints[g]:
                self.stats.holds += 1  # (a group held again after a release counts again)
            released = n > paths.n_waypoints[g] and paths.arrived[g]  # it was held, and stopped
            paths.n_waypoints[g] = n
            if released:
                paths.arrived[g] = False
                # Its wait was no deadlock: progress is measured from now.
                self.best[g] = self.remaining()[g]
                self.since[g] = self._step
        self.wake[:] = wake_states(sch.needs, allowed, paths.waypoint_index)

    def drop_schedule(self) -> None:
        """Back to the reactive rules alone: every group's whole path, nobody held."""
        if self.schedule is None:
            return
        paths = self.controller.paths
        held = paths.n_waypoints < self.full_waypoints
        paths.arrived[held] = False
        paths.n_waypoints[:] = self.full_waypoints
        self.wake[:] = NO_WAKE
        self.schedule = None
        self.stats.schedule_dropped += 1

    # -- compiled stretches ------------------------------------------------------------------
    def quiet_watch(self) -> TrafficWatch | None:
        """The record of what the fused engine's compiled loop checks after each step
        (``sim.watch``): None when no step can be quiet now (a group backing off, waiting or
        stuck: those steps are Python's)."""
        if np.any(self.mode != GO) or np.any(self.stuck):
            return None
        c = self.controller
        tails = np.zeros(c.paths.waypoints.shape[:2])
        for g, t in enumerate(self._tails):
            tails[g, : len(t)] = t
        checks = np.array([ck.params for ck in self.checkers])
        first = self.checkers[0]
        if isinstance(first, GridValidityChecker):
            kind, grid = GRID_MAP, first.map
            prefix, clear = first.grid_arrays
            origin, res = np.asarray(grid.origin, dtype=np.float64), float(grid.resolution)
            verts, starts, boxes = np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros((0, 4))
        else:
            kind, p = POLYGON_MAP, first.polygons
            verts, starts, boxes = p.verts, p.starts, p.boxes
            prefix, clear = np.zeros((1, 1), dtype=np.int32), np.zeros((1, 1))
            origin, res = np.zeros(2), 1.0
        tr = self.config
        return TrafficWatch(True, bool(self.keep_free), kind, checks, verts, starts, boxes,
                            prefix, clear, origin, res, tails, self.best, self.since, self.mode,
                            self.stuck, float(tr.progress), round(tr.deadlock_time / self.dt),
                            np.zeros((c.n_groups, 5)), self.wake)  # fmt: skip

    # -- a step --------------------------------------------------------------------------------
    def before_step(self) -> None:
        """Keep the ellipses as they are before the step."""
        self._prev = self.controller.params.copy()

    def after_step(self, step: int) -> None:
        """The free-space filter, the clearance measure and the deadlock rules, after ``step``."""
        c = self.controller
        self._step = step
        if self.keep_free:
            self.keep_clear()
        if step % self.scenario.simulation.record_stride == 0:
            self.measure(c.params)
        if self.schedule is not None and (c.paths.waypoint_index >= self.wake).any():
            self.follow_schedule()
        self.watch(step)

    def _needs_filter(self, p1: FloatArray) -> NDArray[np.bool_]:
        """The groups whose new ellipse may fail the filter: not clear of the map (the
        checkers' batch test, the same exact test as ``is_valid_one``), or whose bounding
        circle meets another group's (only those can overlap it at all)."""
        g = len(p1)
        bad = np.zeros(g, dtype=bool)
        for checker, members in self._by_checker:
            bad[members] = ~checker.is_valid(p1[members])
        r = np.maximum(p1[:, 3], p1[:, 4])
        d = np.hypot(p1[:, None, 0] - p1[None, :, 0], p1[:, None, 1] - p1[None, :, 1])
        # (A little wider than squeezes' own test: a hypot a rounding off cannot hide a pair.)
        meet = d < (r[:, None] + r[None, :]) * (1 + 1e-9) + 1e-12
        meet[np.arange(g), np.arange(g)] = False
        return bad | meet.any(axis=1)

    def keep_clear(self) -> None:
        """The free-space filter on every group (module docstring)."""
        c = self.controller
        p0, p1 = self._prev, c.params
        for g in self._needs_filter(p1).nonzero()[0].tolist():
            free = self.checkers[g].is_valid_one

            def ok(q: FloatArray, g: int = g, free: Any = free) -> bool:
                return free(*q) and not self.squeezes(g, q, p0[g], p1)

            if ok(p1[g]) or not free(*p0[g]):
                continue
            self.stats.free_space_corrections += 1
            best = p0[g].copy()
            d = p1[g, :2] - p0[g, :2]
            moves = [d * math.cos(a) @ np.array([[math.cos(a), math.sin(a)],
                                                 [-math.sin(a), math.cos(a)]])
                     for a in SLIDE_ANGLES]  # fmt: skip
            moves += [np.array([d[0], 0.0]), np.array([0.0, d[1]]), np.zeros(2)]
            found = turned = False
            for rest in (p1[g, 2:], p0[g, 2:]):
                for mv in moves:
                    cand = np.concatenate((p0[g, :2] + mv, rest))
                    if ok(cand):
                        best, found = cand, True
                        break
                if found:
                    break
                turned = True  # the rotation and shape change are dropped from here on
            r = c.rates[g]
            r[:2] = (best[:2] - p0[g, :2]) / self.dt if found else 0.0
            if turned:
                r[2:] = 0.0
            p1[g] = best

    def squeezes(self, g: int, q: FloatArray, q0: FloatArray, params: FloatArray) -> bool:
        """Whether ``g`` at ``q`` (from ``q0``) overlaps another group's ellipse deeper than
        ``OVERLAP_CAP`` allows and deeper than it did from ``q0`` (``overlap_depth``)."""
        r = max(q[3], q[4])
        for h in range(len(params)):
            e = params[h]
            if h == g or math.hypot(q[0] - e[0], q[1] - e[1]) >= r + max(e[3], e[4]):
                continue
            depth, cap = overlap_depth(q, e)
            if depth > cap and depth > overlap_depth(q0, e)[0] + 1e-12:
                return True
        return False

    def measure(self, params: FloatArray) -> None:
        """Record each ellipse's clearance (lower bound) from the obstacles."""
        clear = self.clearance.of(params)
        mc = self.stats.min_clearance
        for g, v in enumerate(clear.tolist()):
            mc[g] = min(mc[g], v)

    # -- deadlocks -----------------------------------------------------------------------------
    def watch(self, step: int) -> None:
        """Progress, detection, waiting and resumption (module docstring)."""
        c, tr, st = self.controller, self.config, self.stats
        rem = self.remaining()
        gained = rem <= self.best - tr.progress
        self.best[:] = np.where(gained, rem, self.best)  # (in place: the watch shares it)
        self.since[gained] = step
        going = self.mode == GO
        done = (self.stuck & going & (gained | c.paths.arrived)).nonzero()[0]
        st.deadlocks_resolved += len(done)
        self.stuck[done] = False
        window = round(tr.deadlock_time / self.dt)
        for g in range(c.n_groups):
            if self.mode[g] == TO_REFUGE and c.paths.arrived[g]:
                self.mode[g], self.wait_since[g] = WAITING, step
            if self.mode[g] == WAITING:
                self._maybe_resume(g, step)
                continue
            if c.paths.arrived[g] or step - self.since[g] < window:
                continue
            self.since[g] = step
            if self.mode[g] == TO_REFUGE:  # backed off as far as it could
                self.mode[g], self.wait_since[g] = WAITING, step
                continue
            # A group stuck although scheduled: the schedule did not hold, the rules take over.
            self.drop_schedule()
            # One deadlock until it is resolved, however many attempts it takes.
            st.deadlocks_detected += int(not self.stuck[g])
            self.stuck[g] = True
            if tr.resolve and st.yields + st.replans + st.failed_replans < tr.max_resolutions:
                self.resolve(g)

    def neighbours(self, g: int) -> list[int]:
        """Groups whose bounding circles come within ``neighbour_gap`` of ``g``'s."""
        p = self.controller.params
        r = np.maximum(p[:, 3], p[:, 4])
        d = np.hypot(*(p[:, :2] - p[g, :2]).T)
        near = d < r + r[g] + self.config.neighbour_gap
        near[g] = False
        return near.nonzero()[0].tolist()

    def resolve(self, g: int) -> None:
        """Resolve ``g``'s deadlock: a yield by the jam's lowest-priority group, or a replan.

        Groups already backing off or waiting are not part of a new jam: each detection makes
        the next group of lowest priority give way. But a group standing idle in ``g``'s way
        steps aside first, whatever its priority, if it can get off ``g``'s path: one that has
        arrived would hold ``g`` for good (it returns once ``g`` has passed), and one waiting
        for ``g`` to pass (``g`` replanned since it gave way, or it could not back off far
        enough) would hold it until its wait timed out.
        A replan goes round the other groups, else round those that stand still (waiting, or
        arrived), else through them all."""
        c = self.controller
        paths = c.paths
        near = self.neighbours(g)
        for k in near:
            done = self.mode[k] == GO and paths.arrived[k]
            waits_for_g = self.mode[k] == WAITING and g in self.yield_to[k]
            if (done or waits_for_g) and not self.off_paths(k, c.params[k : k + 1], [g])[0]:
                if self.back_off(k, [g], retreat=False):
                    return
        jam = [g, *(k for k in near if self.mode[k] == GO)]
        for y in sorted(jam, reverse=True):
            others = [k for k in jam if k != y]
            if others and self.back_off(y, others):
                return
        others = [k for k in range(c.n_groups) if k != g]
        still = [k for k in others if self.mode[k] != GO or paths.arrived[k]]
        self.replan(g, others, still)

    def _plan(
        self,
        g: int,
        start: FloatArray,
        goal: FloatArray,
        blockers: list[int] | FloatArray,
    ) -> Any:
        """A path for ``g`` from ``start`` to ``goal`` on the map, with the ellipses of the
        groups ``blockers`` where they are now, or the ellipses ``blockers`` ``(K, 5)``
        themselves (grown by ``BLOCKER_GROWTH``), as obstacles; None if none is found.

        The PRM is bounded by ``traffic.replan_vertices`` roadmap vertices and not by the
        clock, so that a run repeats bit for bit however busy the machine (an OMPL planner
        keeps ``planning.time_limit``). With blockers, a replan whose start and goal the
        blockers part (``centres_connected``) fails at once."""
        sc, p = self.scenario, self.scenario.planning
        c = self.controller
        world = self.world
        if isinstance(blockers, list):
            blockers = c.params[blockers]
        if len(blockers):
            b = np.array(blockers, dtype=float).reshape(-1, 5)
            b[:, 3:] += BLOCKER_GROWTH
            own = start.copy()
            own[3:] += self.margins[g] + BLOCKER_GROWTH
            world = map_with_blockers(self.world, b, own)
        space = self.spaces[g]
        self._plans += 1
        if len(blockers):
            r = inscribed_radius(space) + float(self.margins[g])
            if not centres_connected(world, start, goal, r):
                self.stats.plans_ruled_out += 1
                return None
        checker = make_checker(space, world, float(self.margins[g]))
        planner = scenario_planner(
            p, space, checker, world, sc.simulation.seed + 1000 * self._plans,
            vertices=min(p.vertices, self.config.replan_vertices), clock=False,
        )  # fmt: skip
        try:
            res = planner.plan(PlanningProblem(start, goal))
        except ValueError:
            return None
        return np.asarray(res.configurations, dtype=float) if res.found else None

    def replan(self, g: int, blockers: list[int], fewer: list[int] | None = None) -> bool:
        """Replan ``g`` from where it is to its goal (with ``blockers`` as obstacles, then with
        ``fewer`` of them if given, then without); False if no path is found."""
        start = self.controller.params[g].copy()
        tries = [blockers] + ([fewer] if fewer and fewer != blockers else []) + [[]]
        for b in tries:
            path = self._plan(g, start, self.goal_configs[g], b)
            if path is not None:
                self.set_path(g, path)
                self.mode[g] = GO
                self.stats.replans += 1
                return True
        self.stats.failed_replans += 1
        return False

    def refuges(self, g: int, others: list[int], rest: Sequence[int] = ()) -> FloatArray:
        """Candidate refuges for ``g``: valid configurations of its current shape clear of the
        others' remaining paths and of the ``rest`` of the groups where they are now, the
        nearest first, at least two bounding radii apart."""
        c = self.controller
        e = c.params[g]
        xmin, ymin, xmax, ymax = self.world.bounds
        n = REFUGE_SAMPLES
        pts = self.rng.uniform((xmin, ymin), (xmax, ymax), size=(n, 2))
        th = e[2] + self.rng.integers(0, 2, size=n) * (math.pi / 2)
        cand = np.column_stack((pts, th, np.full(n, e[3]), np.full(n, e[4])))
        checker = make_checker(self.spaces[g], self.world, float(self.margins[g]))
        cand = cand[checker.is_valid(cand)]
        cand = cand[self.off_paths(g, cand, others, rest)]
        r = max(e[3], e[4]) + self.margins[g] + BLOCKER_GROWTH
        cand = cand[np.argsort(np.hypot(*(cand[:, :2] - e[:2]).T), kind="stable")]
        picked: list[FloatArray] = []
        for q in cand:
            if all(math.hypot(*(q[:2] - p[:2])) > 2 * r for p in picked):
                picked.append(q)
            if len(picked) == REFUGE_TRIES:
                break
        return np.asarray(picked).reshape(-1, 5)

    def off_paths(
        self, g: int, configs: FloatArray, others: list[int], current: Sequence[int] = ()
    ) -> NDArray[np.bool_]:
        """Which configurations of ``g`` (``(M, 5)``, any shape) keep their bounding circle
        (plus margin and ``BLOCKER_GROWTH``) clear of the others' ``path_discs`` and of the
        ``current`` groups' ellipses where they are now."""
        p = self.controller.params
        now = [np.array([[*p[k, :2], max(p[k, 3], p[k, 4]) + self.margins[k]]]) for k in current]
        discs = np.vstack([self.path_discs(k) for k in others] + now)
        r = np.maximum(configs[:, 3], configs[:, 4]) + self.margins[g] + BLOCKER_GROWTH
        d = np.hypot(configs[:, None, 0] - discs[None, :, 0],
                     configs[:, None, 1] - discs[None, :, 1])  # fmt: skip
        return (d > discs[None, :, 2] + r[:, None]).all(axis=1)

    def back_off(self, y: int, others: list[int], retreat: bool = True) -> bool:
        """``y`` yields to ``others``: a path to a refuge off their paths, or else (with
        ``retreat``) back along the way it came by ``RETREAT`` bounding diameters; False if it
        can do neither."""
        c = self.controller
        start = c.params[y].copy()
        if self.mode[y] == WAITING:  # gives way again: it still means to take its saved path
            saved = self.saved[y]
        else:
            saved = self.path_discs(y)
            if c.paths.arrived[y]:
                saved = saved[-1:]
        rest = [k for k in range(c.n_groups) if k != y and k not in others]
        path = self.retreat(y, others, rest)
        if path is None:
            for q in self.refuges(y, others, rest):
                path = self._plan(y, start, q, [*others, *rest])
                if path is not None:
                    break
        if path is None and retreat:
            path = self.retreat(y)
        if path is None:
            return False
        self.set_path(y, path)
        self.mode[y] = TO_REFUGE
        self.yield_to[y] = list(dict.fromkeys([*self.yield_to[y], *others]))
        self.saved[y] = saved
        self.stats.yields += 1
        return True

    def retreat(
        self, y: int, others: list[int] | None = None, rest: Sequence[int] = ()
    ) -> FloatArray | None:
        """The way ``y`` came (its waypoints already passed, in reverse): with ``others``, back
        to the first of them clear of the others' remaining paths, all the way clear of the
        ``rest`` of the groups where they are now (None if there is no such way); without,
        back ``RETREAT`` bounding diameters (None if it has not come that far)."""
        c = self.controller
        paths = c.paths
        i = min(int(paths.waypoint_index[y]), int(paths.n_waypoints[y]) - 1)
        back = paths.waypoints[y, : i + 1][::-1]
        if len(back) < 2:
            return None
        e = c.params[y]
        if others:
            clear = self.off_paths(y, back, others).nonzero()[0]
            clear = clear[clear > 0]
            if not len(clear):
                return None
            way = back[1 : clear[0] + 1]
            if rest and not self.off_paths(y, way, [], rest).all():
                return None
            return np.vstack((e[None], way))
        reach = RETREAT * 2 * max(e[3], e[4])
        run = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(back[:, :2], axis=0).T))))
        k = int(np.searchsorted(run, reach))
        return np.vstack((e[None], back[1 : k + 1]))

    def _maybe_resume(self, y: int, step: int) -> None:
        c = self.controller
        timeout = (step - self.wait_since[y]) * self.dt >= self.config.wait_timeout
        mine = self.saved[y]
        clear = True
        for h in self.yield_to[y]:
            if c.paths.arrived[h] and self.mode[h] == GO:
                continue
            d = self.path_discs(h)
            gap = np.hypot(d[:, None, 0] - mine[None, :, 0], d[:, None, 1] - mine[None, :, 1])
            if (gap < d[:, None, 2] + mine[None, :, 2]).any():
                clear = False
                break
        if not (clear or timeout):
            return
        if self.replan(y, []):
            self.yield_to[y] = []
            self.since[y] = step
        else:
            self.wait_since[y] = step  # try again later

    def metrics(self, done: list[bool] | None = None) -> dict[str, Any]:
        """What ``swarmnav run`` adds to ``metrics.json`` (``TrafficStats.to_dict``). ``done``:
        which groups have all their robots in their goal region (a deadlock of such a group is
        resolved, even if the run ended before its ellipse settled)."""
        out = self.stats.to_dict(self.margins)
        if done is not None:
            out["deadlocks_resolved"] += int((self.stuck & np.asarray(done, dtype=bool)).sum())
        return out
