"""Re-planning from any pose: hybrid A* over the kinematic model with Reeds-Shepp expansions.

Used by :meth:`controls.expert.Expert.label` when the car has left its plan. From a car at
rest (any heading, in the aisle, half in a slot, past it, close to a kerb or a neighbour):

1. **Fast path**: if the car heads along the aisle (+-30 deg), today's manoeuvres
   (:func:`controls.expert.planner.build_legs`, the style's candidates in order) from the
   current pose; a candidate whose reference footprints hit an obstacle (0.1 m margin) is
   dropped before its check.
2. **Search** otherwise, or when none of those passes the check: hybrid A* on the rear axle
   (x, y, yaw). Expansions: arcs of 0.75 m in both gears at five curvatures up to the one
   of steer 0.6 (turning radius 3.2 m; the tracker keeps 0.1 of steer in reserve), and
   where such an arc hits, the same arc 0.3 m long (the shuffles of a many-point turn,
   on finer cells: 0.2 m / 5 deg instead of 0.4 m / 10 deg). Cost = length (reverse x 1.2)
   + 3 m per gear change + steering effort; heuristic (x 2) = the larger of the distance
   plus 1 m per radian of heading to the pre-goal and the obstacle-free Reeds-Shepp
   distance (computed lazily, only for nodes that are popped). Every expansion among the
   first ten, then every third, a Reeds-Shepp path (:mod:`controls.expert.reeds_shepp`;
   the 12 shortest words from the start, 4 later) is tried from the node to the
   *pre-goal*: the goal pose 1.6 m out of the slot along its axis, from which a straight
   reverse leg ends exactly on the goal. Gear changes make the multi-point turns.
   Poses are tested on two rasters of one distance field (0.1 m cells over the goal's
   part of the lot, built once per expert): certainly free (12 circles covering the grown
   footprint) or certainly hit (discs on the centre line inside it); only the poses in
   between get the exact box test (controls/expert/collision.py). Deterministic: no
   clock, no RNG, expansion limits; ``SPEEDUPS`` (issue 36) makes the same plans faster,
   its inner loops compiled (controls/expert/kernels.py: the footprint test, the shots,
   a node's children).
3. **The check** (controls/expert/check.py), for both: the legs are driven the way they will be driven (a fresh
   :class:`~controls.expert.tracker.Tracker` in ``scenarios.core.vehicle.step`` from the true
   state) and every tick's footprint is tested against the obstacle boxes with the
   planner's separating-axis test and its 0.2 m margin, as ``plan_route`` does. The one
   exception is a start closer than that to an obstacle: for the first 3 m the rear axle
   drives the footprint must keep a quarter of the start's clearance (the search keeps all
   of it), then the margin grows by 0.05 m per metre (search 0.1) up to the full one. The
   car must end parked (|dx| <= 0.25 m, |dy| <= 0.15 m, yaw <= 3 deg). The search runs
   with a 0.3 m margin first; a path that fails its check is searched again at 0.2 m,
   then 0.45 m, then with smoother steering (``ATTEMPTS``). A standing car whose wheels
   are more than 5 deg off the first leg's steer turns them first, brake held
   (:func:`presteer`, part of the check).
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from controls.expert import kernels
from controls.expert import reeds_shepp as rs
from controls.expert.check import (PLATEAU, check_drive, presteer,  # noqa: F401 - re-exported
                                   reference_collides)
from controls.expert.collision import (DistanceField, Footprint, _near,  # noqa: F401
                                       clearance, overlap_grown)
from controls.expert.path import DS, Leg
from controls.expert.planner import (SAFETY_MARGIN, Plan, PlanningError, build_legs,
                                     candidates, rear_axle)
from controls.expert.styles import ExpertStyle
from controls.expert.tracker import Speeds, TrackerConfig
from scenarios.core import lot
from scenarios.core.geometry import boxes_overlap_many
from scenarios.core.vehicle import VehicleParams, VehicleState

SEARCH_STEER = 0.6  # largest |steer| the search plans with (the grid allows 0.7)
STEP = 0.75  # m, arc length of one expansion
SHORT_STEP = 0.3  # m, where a long arc hits
SAMPLES_PER_STEP = 4
XY_RES = 0.4  # m, closed-set cells of the nodes reached by a long arc
YAW_BINS = 36  # 10 deg
FINE_XY_RES = 0.2  # m, cells of the nodes reached by a short arc
FINE_YAW_BINS = 72  # 5 deg
REVERSE_WEIGHT = 1.2
SWITCH_COST = 3.0  # m-equivalent per gear change (stop, change gear, start)
STEER_WEIGHT = 0.15
STEER_CHANGE_WEIGHT = 0.3
HEURISTIC_WEIGHT = 2.0
YAW_HEURISTIC = 1.0  # m per rad of heading error to the pre-goal
PRE_GOAL = 1.6  # m of straight reverse into the slot at the end
PARALLEL_PRE_GOAL = 0.4  # m, a parallel bay's: the cars before and behind leave no more
RS_EVERY = 3  # try an analytic expansion every n expansions (and at the start)
RS_RANGE = 14.0  # m, only this close to the pre-goal
RS_TRIES = 4  # shortest Reeds-Shepp words collision-tested per analytic expansion
RS_FIRST_TRIES = 12  # from the start itself
RS_EARLY = 10  # analytic expansions at each of the first n expansions
MAX_EXPANSIONS = 6000
SHOT_CHUNK = 16  # poses of a Reeds-Shepp shot collision-tested at a time, from its end
# the search's speed-ups of issue 36 (the same plans, faster); False gives the search as it
# was, for bench/bench_planner.py and the comparison test
SPEEDUPS = True
SEARCHES_KEPT = 512  # searches remembered per process (HybridAStar.search), then forgotten
_SEARCHES: dict = {}
# (margin, steer-change weight) of the searches, tried in order while the check fails: a
# wider berth first, then smoother steering (the tracker lags on a full-lock reversal)
ATTEMPTS = ((0.3, STEER_CHANGE_WEIGHT), (SAFETY_MARGIN, STEER_CHANGE_WEIGHT),
            (0.45, STEER_CHANGE_WEIGHT), (SAFETY_MARGIN, 3.0), (0.3, 3.0))
MARGINS = tuple(sorted({m for m, _ in ATTEMPTS}))
# a close start's margin grows by this past PLATEAU m (controls/expert/check.py)
SEARCH_GROWTH = 0.1  # m of margin per m driven, search
SCREEN_MARGIN = 0.1  # m, reference footprints of today's manoeuvres, before their check
BOUNDS = (lot.LOT_X_MIN - 1.0, lot.LOT_X_MAX + 1.0, lot.LOT_Y_MIN - 3.0, lot.ROAD_Y_MAX)
# a parallel bay's search keeps to the road (the lot's end strip beside it included)
ROAD_BOUNDS = (lot.ROAD_X_MIN, lot.ROAD_X_MAX, lot.ROAD_Y_MIN - 1.0, lot.ROAD_Y_MAX)
REGION_GOAL, REGION_START = 22.0, 10.0  # m along the aisle around the goal / the start
FIELD_REACH = 1.3  # m, covers the largest raster radius (circle + 0.45 m + cell slack)


# --------------------------------------------------------------------------- path -> legs
def _arc(x, y, th, d, c, s):
    """Rear-axle poses after travelling ``s`` (array) in gear ``d`` at steering curvature c."""
    if abs(c) < 1e-12:
        return x + d * s * math.cos(th), y + d * s * math.sin(th), np.full_like(s, th)
    dth = d * c * s
    lx, ly = np.sin(dth) / c, (1 - np.cos(dth)) / c
    ct, st = math.cos(th), math.sin(th)
    return x + ct * lx - st * ly, y + st * lx + ct * ly, th + dth


def sample_path(start: tuple[float, float, float], segments, spacing: float) -> np.ndarray:
    """:func:`sample_segments` in one compiled pass (the same poses to rounding): each
    segment's start from the closed-form end of the one before, then every sample."""
    segs = np.asarray(segments, dtype=float).reshape(-1, 3)
    return kernels.sample_path(float(start[0]), float(start[1]), float(start[2]), segs, spacing)


def sample_segments(start: tuple[float, float, float], segments, spacing: float) -> np.ndarray:
    """Rear-axle poses (N, 3) every <= ``spacing`` m along segments (the start excluded)."""
    x, y, th = start
    out = []
    for d, c, length in segments:
        n = max(int(math.ceil(length / spacing)), 1)
        ax, ay, ath = _arc(x, y, th, d, c, np.linspace(length / n, length, n))
        out.append(np.stack([ax, ay, ath], axis=1))
        x, y, th = float(ax[-1]), float(ay[-1]), float(ath[-1])
    return np.concatenate(out) if out else np.zeros((0, 3))


def segments_to_legs(start: tuple[float, float, float],
                     segments: list[tuple[int, float, float]]) -> list[Leg]:
    """Segments (gear, steering curvature, length) from a rear-axle pose -> one Leg per gear,
    sampled exactly every <= DS (travel heading and travel curvature)."""
    legs: list[Leg] = []
    x, y, th = start
    cur: dict | None = None
    for d, c, length in segments:
        if length <= 1e-9:
            continue
        n = max(int(math.ceil(length / DS)), 1)
        s = np.linspace(0.0, length, n + 1)
        ax, ay, ath = _arc(x, y, th, d, c, s)
        if cur is None or cur["d"] != d:
            if cur is not None:
                legs.append(_make(cur))
            cur = {"d": d, "x": [ax[:1]], "y": [ay[:1]], "th": [ath[:1]], "k": [[d * c]],
                   "s": [np.zeros(1)], "s0": 0.0}
        cur["x"].append(ax[1:])
        cur["y"].append(ay[1:])
        cur["th"].append(ath[1:])
        cur["k"].append(np.full(n, d * c))
        cur["s"].append(cur["s0"] + s[1:])
        cur["s0"] += length
        x, y, th = float(ax[-1]), float(ay[-1]), float(ath[-1])
    if cur is not None:
        legs.append(_make(cur))
    return legs


def _make(cur: dict) -> Leg:
    d = cur["d"]
    th = np.concatenate(cur["th"])
    heading = th if d > 0 else th + math.pi
    heading = np.arctan2(np.sin(heading), np.cos(heading))
    k = np.concatenate(cur["k"])
    k[0] = k[1] if len(k) > 1 else k[0]
    return Leg(d, np.stack([np.concatenate(cur["x"]), np.concatenate(cur["y"])], axis=1),
               np.unwrap(heading), k, np.concatenate(cur["s"]))


# --------------------------------------------------------------------------- hybrid A*
class HybridAStar:
    """The search for one goal among fixed obstacles (rasters are built per margin, lazily)."""

    def __init__(self, obstacles: np.ndarray, goal: lot.Pose2D, params: VehicleParams,
                 parking: lot.ParkingKind = lot.ParkingKind.REVERSE_IN,
                 fast: bool | None = None):
        self.obs = obstacles
        self.fast = SPEEDUPS if fast is None else fast  # False: the search before issue 36
        self._scene_key = (obstacles.tobytes(), obstacles.shape, goal, params, parking)
        self.goal = goal
        self.params = params
        self.field: DistanceField | None = None
        self.kmax = math.tan(SEARCH_STEER * params.max_steer_angle) / params.wheelbase
        self.radius = 1.0 / self.kmax
        # the last straight into the slot: reverse (reverse-in, parallel) or forward (nose-in)
        self.final_gear = parking.final_gear
        self.parallel = parallel = parking.is_parallel
        self.bounds = ROAD_BOUNDS if parallel else BOUNDS
        self.pre_len = PARALLEL_PRE_GOAL if parallel else PRE_GOAL
        gx, gy = rear_axle(goal.x, goal.y, goal.yaw, params)
        self.goal_axle = (float(gx), float(gy), goal.yaw)
        # pre-goal: out of the slot along its axis, the final straight's length back from
        # the goal (reverse-in: along the parked car's heading; nose-in: against it)
        back = -self.final_gear * self.pre_len
        self.pre_goal = (float(gx + back * math.cos(goal.yaw)),
                         float(gy + back * math.sin(goal.yaw)), goal.yaw)
        self._footprints: dict[float, Footprint] = {}
        ks = (-self.kmax, -self.kmax / 2, 0.0, self.kmax / 2, self.kmax)
        # long arcs, then short ones (tried where the long one of the same gear and curvature
        # hits: the shuffles of a many-point turn in a tight spot)
        self.prims = [(d, c, ln) for ln in (STEP, SHORT_STEP) for d in (1, -1) for c in ks]
        frac = np.arange(1, SAMPLES_PER_STEP + 1) / SAMPLES_PER_STEP
        self.sample_s = np.array([ln * frac for _, _, ln in self.prims])  # (P, S)
        local = [np.stack(_arc(0.0, 0.0, 0.0, d, c, ln * frac), axis=1)
                 for d, c, ln in self.prims]
        self.local = np.stack(local)  # (P, S, 3)
        self.prim_table = np.array(self.prims, dtype=float)  # (P, 3): gear, curvature, length

    def prepare(self, start_y: float, start_x: float | None = None) -> None:
        """Distance field over the goal's part of the lot, grown to hold the start (along
        the aisle, y; a parallel bay's: along the road, x)."""
        b = self.bounds
        if self.parallel:
            sx = self.goal.x if start_x is None else start_x
            x0 = max(min(self.goal.x - REGION_GOAL, sx - REGION_START), b[0])
            x1 = min(max(self.goal.x + REGION_GOAL, sx + REGION_START), b[1])
            f = self.field
            if f is None or f.region[0] > x0 or f.region[1] < x1:
                self.field = DistanceField(self.obs, (x0, x1, b[2], b[3]), FIELD_REACH)
                self._footprints = {}
            return
        y0 = max(min(self.goal.y - REGION_GOAL, start_y - REGION_START), b[2])
        y1 = min(max(self.goal.y + REGION_GOAL, start_y + REGION_START), b[3])
        f = self.field
        if f is None or f.region[2] > y0 or f.region[3] < y1:
            self.field = DistanceField(self.obs, (b[0], b[1], y0, y1), FIELD_REACH)
            self._footprints = {}

    def footprint(self, margin: float) -> Footprint:
        if self.field is None:
            self.prepare(self.goal.y, self.goal.x)
        if margin not in self._footprints:
            self._footprints[margin] = Footprint(self.obs, self.field, self.params, margin,
                                                 compiled=self.fast)
        return self._footprints[margin]

    @staticmethod
    def _key(x, y, th, fine: bool = False):
        res, bins = (FINE_XY_RES, FINE_YAW_BINS) if fine else (XY_RES, YAW_BINS)
        return (fine, int(math.floor(x / res)), int(math.floor(y / res)),
                int(math.floor((th % (2 * math.pi)) / (2 * math.pi) * bins)) % bins)

    def _h(self, x, y, th):
        px, py, pth = self.pre_goal
        return math.hypot(px - x, py - y) + YAW_HEURISTIC * abs(rs.mod2pi(pth - th))

    def _h_rs(self, x, y, th):
        """Obstacle-free Reeds-Shepp distance to the pre-goal (m)."""
        px, py, pth = self.pre_goal
        c, s = math.cos(th), math.sin(th)
        dx, dy = (px - x) / self.radius, (py - y) / self.radius
        length = rs.shortest_length if self.fast else rs.shortest_length_of_words
        return self.radius * length(c * dx + s * dy, -s * dx + c * dy, rs.mod2pi(pth - th))

    def _rs_cost(self, path, last_gear):
        cost, gear = 0.0, last_gear
        for seg in path:
            g = 1 if seg.length > 0 else -1
            cost += abs(seg.length) * self.radius * (1.0 if g > 0 else REVERSE_WEIGHT)
            if gear is not None and g != gear:
                cost += SWITCH_COST
            if seg.kind != "S":
                cost += STEER_WEIGHT * abs(seg.length) * self.radius
            gear = g
        if gear is not None and gear != self.final_gear:
            cost += SWITCH_COST  # the final straight's gear
        return cost

    def _analytic(self, node, fp: Footprint, tries: int, near_start=None):
        x, y, th, gear = node
        if self.fast:
            return self._analytic_fast(node, fp, tries, near_start)
        paths = rs.paths_between((x, y, th), self.pre_goal, self.radius)
        if not paths:
            return None
        paths.sort(key=lambda p: self._rs_cost(p, gear))
        for path in paths[:tries]:
            segs = [(1 if sg.length > 0 else -1,
                     {"L": self.kmax, "R": -self.kmax, "S": 0.0}[sg.kind],
                     abs(sg.length) * self.radius) for sg in path]
            poses = sample_segments((x, y, th), segs, STEP / SAMPLES_PER_STEP)
            if near_start is None:
                hit = fp.collides(poses).any()
            else:
                step_len = np.hypot(*np.diff(np.vstack([[x, y], poses[:, :2]]), axis=0).T)
                dist = near_start[0] + np.cumsum(step_len)
                hit = self._collides_near_start(poses, dist, fp, near_start[1]).any()
            if not hit:
                return segs
        return None

    def _analytic_fast(self, node, fp: Footprint, tries: int, near_start):
        """:meth:`_analytic` on the words as arrays: costs, order and (away from a close
        start) every shot's sampling and test compiled (controls/expert/kernels.py)."""
        x, y, th, gear = node
        kinds, lens, nseg = rs.words_between((x, y, th), self.pre_goal, self.radius)
        if len(nseg) == 0:
            return None
        costs = kernels.word_costs(lens, nseg, kinds, self.radius, gear or 0, self.final_gear,
                                   REVERSE_WEIGHT, SWITCH_COST, STEER_WEIGHT)
        order = np.argsort(costs, kind="stable")
        curv = (self.kmax, -self.kmax, 0.0)

        def segs(i):
            return [(1 if lens[i, j] > 0 else -1, curv[kinds[i, j]],
                     abs(float(lens[i, j])) * self.radius) for j in range(nseg[i])]
        if near_start is None:
            i = kernels.first_free_word(x, y, th, kinds, lens, nseg, order, tries, self.radius,
                                        self.kmax, STEP / SAMPLES_PER_STEP, SHOT_CHUNK,
                                        *fp.shot_args())
            return None if i < 0 else segs(i)
        for i in order[:tries]:
            s = segs(i)
            if not self._shot_hits(sample_path((x, y, th), s, STEP / SAMPLES_PER_STEP),
                                   (x, y), fp, near_start):
                return s
        return None

    def _shot_hits(self, poses: np.ndarray, xy, fp: Footprint, near_start) -> bool:
        """Whether a Reeds-Shepp shot's poses hit, tested from its end (in the slot, where
        shots hit most) back to its start in chunks: the first hit ends the test."""
        if near_start is None:
            return fp.shot_hits(poses, SHOT_CHUNK)
        step_len = np.hypot(*np.diff(np.vstack([xy, poses[:, :2]]), axis=0).T)
        dist = near_start[0] + np.cumsum(step_len)
        hi = len(poses)
        while hi > 0:
            lo = max(hi - SHOT_CHUNK, 0)
            if self._collides_near_start(poses[lo:hi], dist[lo:hi], fp, near_start[1]).any():
                return True
            hi = lo
        return False

    def search(self, start: tuple[float, float, float], margin: float,
               start_clearance: float, steer_change: float = STEER_CHANGE_WEIGHT,
               max_expansions: int = MAX_EXPANSIONS
               ) -> tuple[list[tuple[int, float, float]], int]:
        """Segments (gear, steering curvature, length) from the rear-axle pose ``start`` to
        the goal (the final reverse straight included) and the expansions used.

        A pure function of its arguments, the obstacles, the goal and the distance field's
        region: with the speed-ups on, its answers (a PlanningError too) are kept for the
        process (``_SEARCHES``), so the tasks that share a search (a parallel bay's starts
        share its stagings; the labeller's first plan is the driver's) make it once."""
        self.prepare(start[1], start[0])
        if not self.fast:
            return self._search(start, margin, start_clearance, steer_change, max_expansions)
        key = (self._scene_key, self.field.region, tuple(map(float, start)), margin,
               start_clearance, steer_change, max_expansions)
        if key not in _SEARCHES:
            if len(_SEARCHES) >= SEARCHES_KEPT:
                _SEARCHES.clear()
            try:
                _SEARCHES[key] = self._search(start, margin, start_clearance, steer_change,
                                              max_expansions)
            except PlanningError as e:
                _SEARCHES[key] = e
        found = _SEARCHES[key]
        if isinstance(found, PlanningError):
            raise PlanningError(str(found))
        return list(found[0]), found[1]

    def _search(self, start, margin, start_clearance, steer_change, max_expansions):
        fp = self.footprint(margin)
        final = [(self.final_gear, 0.0, self.pre_len)]
        gx, gy, gth = self.pre_goal
        fin = np.stack(_arc(gx, gy, gth, self.final_gear, 0.0, np.linspace(0, self.pre_len, 9)),
                       axis=1)
        if fp.collides(fin).any():
            raise PlanningError("the straight into the slot is blocked")
        # close to an obstacle: the first metres may use a smaller margin (see check_drive)
        free_after = 0.0 if start_clearance >= margin else (
            PLATEAU + (margin - start_clearance) / SEARCH_GROWTH)  # m driven
        x0, y0, th0 = start
        nodes = [(x0, y0, th0, None, 0.0, -1, None, 0.0)]  # x, y, th, gear, g, parent, prim, s
        heap = [(HEURISTIC_WEIGHT * self._h(x0, y0, th0), 0, 0, False)]
        closed: set = set()
        best_g: dict = {self._key(x0, y0, th0): 0.0}
        counter = 1
        expansions = 0
        while heap and expansions < max_expansions:
            f, _, ni, exact_h = heapq.heappop(heap)
            x, y, th, gear, g, _parent, prim, travelled = nodes[ni]
            key = self._key(x, y, th, prim is not None and prim[2] < STEP)
            if key in closed:
                continue
            if not exact_h:  # lazy: the Reeds-Shepp distance only for nodes that get popped
                f2 = g + HEURISTIC_WEIGHT * max(self._h(x, y, th), self._h_rs(x, y, th))
                if f2 > f + 1e-9:
                    heapq.heappush(heap, (f2, counter, ni, True))
                    counter += 1
                    continue
            closed.add(key)
            expansions += 1
            if (math.hypot(gx - x, gy - y) < RS_RANGE
                    and (expansions <= RS_EARLY or expansions % RS_EVERY == 1)):
                near = None if travelled >= free_after else (travelled, start_clearance)
                tail = self._analytic((x, y, th, gear), fp,
                                      RS_FIRST_TRIES if expansions == 1 else RS_TRIES, near)
                if tail is not None:
                    return self._segments(nodes, ni) + tail + final, expansions
            # children: every primitive from this node, tested in one batch
            children = self._children_fast if self.fast else self._children
            for nkey, ng, nx_, ny_, nth, k in children(nodes[ni], fp, free_after,
                                                       start_clearance, steer_change):
                if nkey in closed or best_g.get(nkey, math.inf) <= ng:
                    continue
                best_g[nkey] = ng
                d, cv, ln = self.prims[k]
                nodes.append((nx_, ny_, nth, d, ng, ni, (d, cv, ln), travelled + ln))
                heapq.heappush(heap, (ng + HEURISTIC_WEIGHT * self._h(nx_, ny_, nth),
                                      counter, len(nodes) - 1, False))
                counter += 1
        raise PlanningError(f"search found no path ({expansions} expansions)")

    def _child_hits(self, poses, travelled, fp, free_after, start_clearance) -> np.ndarray:
        if travelled >= free_after:
            return fp.collides(poses)
        # close start: the margin grows from its clearance with the distance driven
        return self._collides_near_start(poses, (travelled + self.sample_s).ravel(), fp,
                                         start_clearance)

    def _children(self, node, fp, free_after, start_clearance, steer_change):
        """(key, cost so far, x, y, yaw, primitive) of a node's free children, in order."""
        x, y, th, gear, g, _parent, prim, travelled = node
        lx, ly, lth = self.local[:, :, 0], self.local[:, :, 1], self.local[:, :, 2]
        c, s = math.cos(th), math.sin(th)
        wx, wy = x + c * lx - s * ly, y + s * lx + c * ly
        wth = th + lth
        poses = np.stack([wx, wy, wth], axis=2).reshape(-1, 3)
        hit = self._child_hits(poses, travelled, fp, free_after, start_clearance)
        hit = hit.reshape(len(self.prims), -1).any(axis=1)
        n_long = len(self.prims) // 2
        out = []
        for k, (d, cv, ln) in enumerate(self.prims):
            if hit[k] or (k >= n_long and not hit[k - n_long]):
                continue
            nx_, ny_, nth = (float(wx[k, -1]), float(wy[k, -1]), float(wth[k, -1]))
            cost = ln * (1.0 if d > 0 else REVERSE_WEIGHT)
            cost += STEER_WEIGHT * abs(cv) / self.kmax * ln
            if gear is not None and d != gear:
                cost += SWITCH_COST
            if prim is not None and d == prim[0]:
                cost += steer_change * abs(cv - prim[1]) / self.kmax
            out.append((self._key(nx_, ny_, nth, k >= n_long), g + cost, nx_, ny_, nth, k))
        return out

    def _children_fast(self, node, fp, free_after, start_clearance, steer_change):
        """:meth:`_children` with the poses, costs and cells compiled (the same numbers)."""
        x, y, th, gear, g, _parent, prim, travelled = node
        poses = kernels.child_poses(x, y, th, self.local)
        hit = self._child_hits(poses, travelled, fp, free_after, start_clearance)
        free, cost, ix, iy, iyaw = kernels.child_costs(
            poses, hit, self.prim_table, gear or 0, g, prim is not None,
            float(prim[0]) if prim is not None else 0.0, prim[1] if prim is not None else 0.0,
            steer_change, self.kmax, REVERSE_WEIGHT, STEER_WEIGHT, SWITCH_COST,
            XY_RES, YAW_BINS, FINE_XY_RES, FINE_YAW_BINS)
        n_long = len(self.prims) // 2
        ends = poses[self.local.shape[1] - 1::self.local.shape[1]].tolist()
        cost, ix, iy, iyaw = cost.tolist(), ix.tolist(), iy.tolist(), iyaw.tolist()
        return [((k >= n_long, ix[k], iy[k], iyaw[k]), cost[k], *ends[k], k)
                for k in np.flatnonzero(free).tolist()]

    def _collides_near_start(self, poses: np.ndarray, dist: np.ndarray, fp: Footprint,
                             c0: float) -> np.ndarray:
        """Collision of poses whose rear axle has driven ``dist`` m from a close start: the
        margin is the start's clearance for PLATEAU m, then grows; past the zone, the
        footprint's own test."""
        need = np.minimum(fp.margin, c0 + SEARCH_GROWTH * np.maximum(dist - PLATEAU, 0.0))
        out = np.zeros(len(poses), dtype=bool)
        full = need >= fp.margin
        if full.any():
            out[full] = fp.collides(poses[full])
        part = ~full
        if part.any():
            cen = fp.centres(poses[part])
            near = _near(self.obs, cen, fp.reach)
            out[part] = overlap_grown(cen, need[part], self.params, near)
        return out

    def _collides_exact(self, poses: np.ndarray, margin: float) -> np.ndarray:
        p = self.params
        cen = self.footprint(MARGINS[0]).centres(poses)
        near = _near(self.obs, cen, math.hypot(p.length / 2, p.width / 2) + margin)
        return boxes_overlap_many(cen, p.length / 2 + margin, p.width / 2 + margin, near)

    @staticmethod
    def _segments(nodes, ni) -> list[tuple[int, float, float]]:
        segs = []
        while nodes[ni][5] >= 0:
            segs.append(nodes[ni][6])
            ni = nodes[ni][5]
        return segs[::-1]


# --------------------------------------------------------------------------- the replanner
class Replanner:
    """Plans from a state at rest to ``goal``; keeps its rasters between calls."""

    def __init__(self, obstacles: np.ndarray, goal: lot.Pose2D, style: ExpertStyle,
                 params: VehicleParams, speeds: Speeds, config: TrackerConfig = TrackerConfig(),
                 parking: lot.ParkingKind = lot.ParkingKind.REVERSE_IN):
        self.obs = obstacles
        self.goal = goal
        self.style = style
        self.params = params
        self.speeds = speeds
        self.config = config
        # today's manoeuvres (the fast path) are perpendicular reverse-ins only
        self.fast_ok = parking is lot.ParkingKind.REVERSE_IN
        self.search = HybridAStar(obstacles, goal, params, parking)

    def plan(self, state: VehicleState, fast_path: bool = True) -> Plan:
        p = self.params
        pose = (state.x, state.y, state.yaw)
        c0 = clearance(pose, self.obs, p)
        if c0 < 0:
            raise PlanningError(f"the car at ({state.x:.2f}, {state.y:.2f}) overlaps an obstacle")
        reasons = []
        if fast_path and self.fast_ok and abs(math.cos(state.yaw)) <= math.sin(math.radians(30.0)):
            start = lot.Pose2D(state.x, state.y, state.yaw)
            for shape in candidates(self.style):
                try:
                    legs = build_legs(start, self.goal, shape, p)
                except PlanningError:
                    legs = None
                if legs is None:
                    continue
                if reference_collides(legs, self.obs, p, SCREEN_MARGIN):
                    reasons.append("collision")
                    continue
                pre = presteer(legs, state, p)
                poses, why = check_drive(legs, state, self.goal, self.obs, p, self.speeds,
                                         self.config, SAFETY_MARGIN, c0, pre)
                if poses is not None:
                    return Plan(tuple(legs), poses, SAFETY_MARGIN, "fast", presteer=pre)
                reasons.append(why)
        ax = rear_axle(state.x, state.y, state.yaw, p)
        start_axle = (float(ax[0]), float(ax[1]), state.yaw)
        total = 0
        for margin, steer_change in ATTEMPTS:
            try:
                segs, n = self.search.search(start_axle, margin, c0, steer_change)
            except PlanningError as e:
                reasons.append(str(e))
                continue
            total += n
            legs = segments_to_legs(start_axle, segs)
            pre = presteer(legs, state, p)
            poses, why = check_drive(legs, state, self.goal, self.obs, p, self.speeds,
                                     self.config, SAFETY_MARGIN, c0, pre)
            if poses is not None:
                return Plan(tuple(legs), poses, SAFETY_MARGIN, "search", expansions=total,
                            presteer=pre)
            reasons.append(f"search path at margin {margin}, steer change {steer_change}: {why}")
        raise PlanningError(
            f"no recovery from ({state.x:.2f}, {state.y:.2f}, {math.degrees(state.yaw):.0f} deg)"
            f" into ({self.goal.x:.2f}, {self.goal.y:.2f}): {'; '.join(reasons) or 'nothing'}")
