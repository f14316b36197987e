"""Compiled inner loops of the expert's search (numba, cached on disk beside this module).

The footprint test of :class:`controls.expert.collision.Footprint` (the two rasters, then the
exact separating-axis test on the obstacle rows near the flagged poses) and the sampling and
testing of a Reeds-Shepp shot, as loops over poses instead of array expressions: a search
makes tens of thousands of these calls on 20-80 poses each, where numpy's cost per call, not
per pose, dominated. Each kernel does the numpy version's arithmetic in its order (the same
answers; tests/test_search_speedups.py compares them), and the obstacle rows tested are the
ones ``collision._near`` picks from the bounding box of the flagged poses.

Compiled once per machine (``cache=True``: numba keeps the machine code in ``__pycache__``),
loaded once per process; :func:`warm` runs each kernel once, so that a process can pay the
load (or, on a fresh clone, the compile: a few seconds) before its first plan.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from controls.expert import reeds_shepp as rs


@njit(cache=True)
def _cell(blocked, px, py, x0, y0, res):
    """A raster's cell of the point (``collision.Raster.hits`` for one point)."""
    i = math.floor((px - x0) / res)
    j = math.floor((py - y0) / res)
    i = max(min(i + 1.0, blocked.shape[0] - 1.0), 0.0)
    j = max(min(j + 1.0, blocked.shape[1] - 1.0), 0.0)
    return blocked[int(i), int(j)]


@njit(cache=True)
def _overlaps(cx, cy, cyaw, hl, hw, obs, rows, n_rows):
    """Separating-axis test of one box against the obstacle rows ``rows[:n_rows]``
    (``scenarios.core.geometry.boxes_overlap_many`` for one pose, margin 0)."""
    pc, ps = math.cos(cyaw), math.sin(cyaw)
    for r in range(n_rows):
        m = rows[r]
        dx, dy = obs[m, 0] - cx, obs[m, 1] - cy
        oc, os_ = math.cos(obs[m, 2]), math.sin(obs[m, 2])
        ohl, ohw = obs[m, 3], obs[m, 4]
        sep = False
        for a in range(4):
            if a == 0:
                nx, ny = pc, ps
            elif a == 1:
                nx, ny = -ps, pc
            elif a == 2:
                nx, ny = oc, os_
            else:
                nx, ny = -os_, oc
            ra = hl * abs(pc * nx + ps * ny) + hw * abs(-ps * nx + pc * ny)
            rb = ohl * abs(oc * nx + os_ * ny) + ohw * abs(-os_ * nx + oc * ny)
            if abs(dx * nx + dy * ny) > ra + rb:
                sep = True
                break
        if not sep:
            return True
    return False


@njit(cache=True)
def footprint_hits(poses, lo, hi, out, cover_x, cover_y, raster, spine, inner, x0, y0, res,
                   mode, off, hl, hw, obs, reach):
    """``Footprint.collides`` of rear-axle poses ``poses[lo:hi]`` into ``out[lo:hi]``; True
    if any hits. ``mode``: 2 both rasters (the footprint's own margin), 1 the outer raster
    only (a smaller margin), 0 none (a larger one: every pose gets the exact test).
    ``hl``, ``hw``: the grown half sizes; ``reach``: ``_near``'s reach."""
    n = hi - lo
    flagged = np.zeros(n, np.bool_)
    n_flag = 0
    for q in range(n):
        x, y, th = poses[lo + q, 0], poses[lo + q, 1], poses[lo + q, 2]
        out[lo + q] = False
        f = mode == 0
        if not f:
            c, s = math.cos(th), math.sin(th)
            for k in range(cover_x.shape[0]):
                if _cell(raster, x + c * cover_x[k] - s * cover_y[k],
                         y + s * cover_x[k] + c * cover_y[k], x0, y0, res):
                    f = True
                    break
            if f and mode == 2:
                for k in range(spine.shape[0]):
                    if _cell(inner, x + c * spine[k], y + s * spine[k], x0, y0, res):
                        out[lo + q] = True
                        f = False
                        break
        flagged[q] = f
        n_flag += f
    if n_flag == 0:
        return _any(out, lo, hi)
    cen = np.empty((n_flag, 3))
    j = 0
    for q in range(n):
        if flagged[q]:
            th = poses[lo + q, 2]
            cen[j, 0] = poses[lo + q, 0] + off * math.cos(th)
            cen[j, 1] = poses[lo + q, 1] + off * math.sin(th)
            cen[j, 2] = th
            j += 1
    rows, n_rows = _near_rows(obs, cen, reach)
    j = 0
    for q in range(n):
        if flagged[q]:
            out[lo + q] = _overlaps(cen[j, 0], cen[j, 1], cen[j, 2], hl, hw, obs, rows, n_rows)
            j += 1
    return _any(out, lo, hi)


@njit(cache=True)
def _any(out, lo, hi):
    for q in range(lo, hi):
        if out[q]:
            return True
    return False


@njit(cache=True)
def _near_rows(obs, cen, reach):
    """``collision._near``: the obstacle rows within reach of the centres' bounding box."""
    lo_x, lo_y = cen[:, 0].min(), cen[:, 1].min()
    hi_x, hi_y = cen[:, 0].max(), cen[:, 1].max()
    rows = np.empty(obs.shape[0], np.intp)
    n_rows = 0
    for m in range(obs.shape[0]):
        dx = max(max(lo_x - obs[m, 0], obs[m, 0] - hi_x), 0.0)
        dy = max(max(lo_y - obs[m, 1], obs[m, 1] - hi_y), 0.0)
        if math.hypot(dx, dy) <= math.hypot(obs[m, 3], obs[m, 4]) + reach:
            rows[n_rows] = m
            n_rows += 1
    return rows, n_rows


@njit(cache=True)
def sample_path(x, y, th, segments, spacing):
    """``search.sample_path``: rear-axle poses every <= ``spacing`` m along ``segments``
    (rows: gear, steering curvature, length) from (x, y, th), the start excluded."""
    total = 0
    for r in range(segments.shape[0]):
        total += max(int(math.ceil(segments[r, 2] / spacing)), 1)
    poses = np.empty((total, 3))
    j = 0
    for r in range(segments.shape[0]):
        d, c, length = segments[r, 0], segments[r, 1], segments[r, 2]
        n = max(int(math.ceil(length / spacing)), 1)
        ct, st = math.cos(th), math.sin(th)
        straight = abs(c) < 1e-12
        for k in range(1, n + 1):
            s = k * (length / n)
            if straight:
                dth, lx, ly = 0.0, d * s, 0.0
            else:
                dth = d * c * s
                lx, ly = math.sin(dth) / c, (1 - math.cos(dth)) / c
            poses[j, 0] = x + ct * lx - st * ly
            poses[j, 1] = y + st * lx + ct * ly
            poses[j, 2] = th + dth
            j += 1
        # the next segment starts at this one's closed-form end
        if straight:
            x, y = x + d * length * ct, y + d * length * st
        else:
            dth = d * c * length
            lx, ly = math.sin(dth) / c, (1 - math.cos(dth)) / c
            x, y = x + ct * lx - st * ly, y + st * lx + ct * ly
            th = th + dth
    return poses


@njit(cache=True)
def shot_hits(poses, chunk, cover_x, cover_y, raster, spine, inner, x0, y0, res, off, hl,
              hw, obs, reach):
    """Whether a shot's poses hit at the footprint's own margin, tested from the end in
    chunks of ``chunk`` poses (``HybridAStar._shot_hits``): the first hit ends the test."""
    out = np.empty(poses.shape[0], np.bool_)
    hi = poses.shape[0]
    while hi > 0:
        lo = max(hi - chunk, 0)
        if footprint_hits(poses, lo, hi, out, cover_x, cover_y, raster, spine, inner, x0, y0,
                          res, 2, off, hl, hw, obs, reach):
            return True
        hi = lo
    return False


@njit(cache=True)
def word_costs(lens, nseg, kinds, radius, last_gear, final_gear, reverse_weight, switch_cost,
               steer_weight):
    """``HybridAStar._rs_cost`` of each Reeds-Shepp word (rows of reeds_shepp.words);
    ``last_gear`` 0: none yet."""
    costs = np.empty(nseg.shape[0])
    for i in range(nseg.shape[0]):
        cost, gear = 0.0, last_gear
        for j in range(nseg[i]):
            ln = lens[i, j]
            g = 1 if ln > 0 else -1
            cost += abs(ln) * radius * (1.0 if g > 0 else reverse_weight)
            if gear != 0 and g != gear:
                cost += switch_cost
            if kinds[i, j] != 2:
                cost += steer_weight * abs(ln) * radius
            gear = g
        if gear != 0 and gear != final_gear:
            cost += switch_cost
        costs[i] = cost
    return costs


@njit(cache=True)
def first_free_word(x, y, th, kinds, lens, nseg, order, tries, radius, kmax, spacing, chunk,
                    cover_x, cover_y, raster, spine, inner, x0, y0, res, off, hl, hw, obs,
                    reach):
    """The first of the words ``order[:tries]`` whose shot from (x, y, th) is free (sampled
    every ``spacing`` m, tested as :func:`shot_hits`), or -1."""
    segs = np.empty((5, 3))
    for r in range(min(tries, order.shape[0])):
        i = order[r]
        for j in range(nseg[i]):
            ln = lens[i, j]
            segs[j, 0] = 1.0 if ln > 0 else -1.0
            segs[j, 1] = kmax if kinds[i, j] == 0 else (-kmax if kinds[i, j] == 1 else 0.0)
            segs[j, 2] = abs(ln) * radius
        poses = sample_path(x, y, th, segs[:nseg[i]], spacing)
        if not shot_hits(poses, chunk, cover_x, cover_y, raster, spine, inner, x0, y0, res,
                         off, hl, hw, obs, reach):
            return i
    return -1


@njit(cache=True)
def child_poses(x, y, th, local):
    """The search's primitives (``local``: (P, S, 3) poses from the origin) from (x, y, th):
    (P * S, 3) world poses, as ``HybridAStar._children`` computes them."""
    n_p, n_s = local.shape[0], local.shape[1]
    c, s = math.cos(th), math.sin(th)
    out = np.empty((n_p * n_s, 3))
    for k in range(n_p):
        for j in range(n_s):
            lx, ly = local[k, j, 0], local[k, j, 1]
            out[k * n_s + j, 0] = x + c * lx - s * ly
            out[k * n_s + j, 1] = y + s * lx + c * ly
            out[k * n_s + j, 2] = th + local[k, j, 2]
    return out


@njit(cache=True)
def _cell_key(v, res):
    return int(math.floor(v / res))


@njit(cache=True)
def child_costs(poses, hit, prims, gear, g, has_prev, prev_d, prev_c, steer_change, kmax,
                reverse_weight, steer_weight, switch_cost, xy_res, yaw_bins, fine_xy_res,
                fine_yaw_bins):
    """``HybridAStar._children`` on the poses of :func:`child_poses` and their hits: which
    children are free (a short arc only where the long one of its gear and curvature hits),
    their cost so far and closed-set cells (x, y, yaw bin; fine cells for short arcs)."""
    n_p = prims.shape[0]
    n_s = poses.shape[0] // n_p
    n_long = n_p // 2
    hits = np.zeros(n_p, np.bool_)
    for k in range(n_p):
        for j in range(n_s):
            if hit[k * n_s + j]:
                hits[k] = True
                break
    free = np.zeros(n_p, np.bool_)
    cost = np.zeros(n_p)
    ix = np.zeros(n_p, np.int64)
    iy = np.zeros(n_p, np.int64)
    iyaw = np.zeros(n_p, np.int64)
    two_pi = 2 * math.pi
    for k in range(n_p):
        if hits[k] or (k >= n_long and not hits[k - n_long]):
            continue
        free[k] = True
        d, cv, ln = prims[k, 0], prims[k, 1], prims[k, 2]
        c = ln * (1.0 if d > 0 else reverse_weight)
        c += steer_weight * abs(cv) / kmax * ln
        if gear != 0 and d != gear:
            c += switch_cost
        if has_prev and d == prev_d:
            c += steer_change * abs(cv - prev_c) / kmax
        cost[k] = g + c
        res, bins = (fine_xy_res, fine_yaw_bins) if k >= n_long else (xy_res, yaw_bins)
        last = k * n_s + n_s - 1
        ix[k] = _cell_key(poses[last, 0], res)
        iy[k] = _cell_key(poses[last, 1], res)
        iyaw[k] = int(math.floor((poses[last, 2] % two_pi) / two_pi * bins)) % bins
    return free, cost, ix, iy, iyaw


def warm() -> float:
    """Run every kernel once (loading it from the cache, or compiling it); seconds taken."""
    t0 = time.perf_counter()
    obs = np.array([[1.0, 0.0, 0.1, 1.0, 0.5]])
    blocked = np.zeros((4, 4), dtype=bool)
    xs = np.zeros(2)
    segs = np.array([[1.0, 0.2, 1.0], [-1.0, 0.0, 0.5]])
    poses = sample_path(0.0, 0.0, 0.0, segs, 0.25)
    out = np.empty(len(poses), dtype=bool)
    footprint_hits(poses, 0, len(poses), out, xs, xs, blocked, xs, blocked, 0.0, 0.0, 0.1, 2,
                   0.0, 1.0, 0.5, obs, 2.0)
    fp = (xs, xs, blocked, xs, blocked, 0.0, 0.0, 0.1, 0.0, 1.0, 0.5, obs, 2.0)
    shot_hits(poses, 4, *fp)
    rs.shortest_length(1.0, 1.0, 0.5)
    rs.words(1.0, 1.0, 0.5, False)
    kinds, lens, nseg = rs.words_between((0.0, 0.0, 0.0), (2.0, 1.0, 0.5), 3.0)
    costs = word_costs(lens, nseg, kinds, 3.0, 0, -1, 1.2, 3.0, 0.15)
    first_free_word(0.0, 0.0, 0.0, kinds, lens, nseg, np.argsort(costs, kind="stable"), 4, 3.0,
                    0.3, 0.25, 4, *fp)
    local = np.zeros((4, 2, 3))
    local[:, :, 0] = 0.5
    children = child_poses(0.0, 0.0, 0.0, local)
    child_costs(children, np.zeros(len(children), dtype=bool),
                np.array([[1.0, 0.0, 0.75], [-1.0, 0.1, 0.75], [1.0, 0.0, 0.3],
                          [-1.0, 0.1, 0.3]]), 0, 0.0, False, 0.0, 0.0, 0.3, 0.3, 1.2, 0.15,
                3.0, 0.4, 36, 0.2, 72)
    return time.perf_counter() - t0
