"""Reeds-Shepp paths: the shortest paths of a car that drives forward and backward on circles
of one radius and straight lines (Reeds and Shepp, 1990, formulas 8.1-8.11).

Written for the recovery search (:mod:`controls.expert.search`), which uses them as analytic
expansions to the goal. Every candidate is integrated and kept only if it ends on the target
(to 1e-6), so a wrong word can never reach the planner.

Units: a path is a tuple of :class:`Segment` in *normalised* units (turning radius 1): a turn's
length is its angle in radians, a straight's its length over the radius. The sign of a
length is the gear (+ forward, - reverse). ``kind`` is "L" (turn left while driving forward),
"R" or "S".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

PI = math.pi
HALF_PI = PI / 2
ZERO = 1e-10
END_TOL = 1e-6


@dataclass(frozen=True)
class Segment:
    kind: str  # "L", "R" or "S"
    length: float  # signed, normalised (radians for turns)


def mod2pi(a: float) -> float:
    """Wrap to [-pi, pi)."""
    return (a + PI) % (2 * PI) - PI


_mod2pi = njit(cache=True)(mod2pi)  # the same, for the compiled words
NO_WORD = (math.nan, math.nan, math.nan)  # a base word's answer where it has none


@njit(cache=True)
def _polar(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y), math.atan2(y, x)


@njit(cache=True)
def _tau_omega(u, v, xi, eta, phi):
    delta = _mod2pi(u - v)
    a = math.sin(u) - math.sin(delta)
    b = math.cos(u) - math.cos(delta) - 1.0
    t1 = math.atan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (math.cos(delta) - math.cos(v) - math.cos(u)) + 3.0
    tau = _mod2pi(t1 + PI) if t2 < 0 else _mod2pi(t1)
    omega = _mod2pi(tau - u + v - phi)
    return tau, omega


# --- the base words (left, forward first, compiled); each returns (t, u, v) or NO_WORD ----
@njit(cache=True)
def _lp_sp_lp(x, y, phi):  # 8.1
    u, t = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if t >= -ZERO:
        v = _mod2pi(phi - t)
        if v >= -ZERO:
            return t, u, v
    return NO_WORD


@njit(cache=True)
def _lp_sp_rp(x, y, phi):  # 8.2
    u1, t1 = _polar(x + math.sin(phi), y - 1.0 - math.cos(phi))
    u1 = u1 * u1
    if u1 >= 4.0:
        u = math.sqrt(u1 - 4.0)
        theta = math.atan2(2.0, u)
        t = _mod2pi(t1 + theta)
        v = _mod2pi(t - phi)
        if t >= -ZERO and v >= -ZERO:
            return t, u, v
    return NO_WORD


@njit(cache=True)
def _lp_rm_l(x, y, phi):  # 8.3 / 8.4
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    u1, theta = _polar(xi, eta)
    if u1 <= 4.0:
        u = -2.0 * math.asin(0.25 * u1)
        t = _mod2pi(theta + 0.5 * u + PI)
        v = _mod2pi(phi - t + u)
        if t >= -ZERO and u <= ZERO:
            return t, u, v
    return NO_WORD


@njit(cache=True)
def _lp_rup_lum_rm(x, y, phi):  # 8.7
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = 0.25 * (2.0 + math.hypot(xi, eta))
    if rho <= 1.0:
        u = math.acos(rho)
        t, v = _tau_omega(u, -u, xi, eta, phi)
        if t >= -ZERO and v <= ZERO:
            return t, u, v
    return NO_WORD


@njit(cache=True)
def _lp_rum_lum_rp(x, y, phi):  # 8.8
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    if 0.0 <= rho <= 1.0:
        u = -math.acos(rho)
        if u >= -HALF_PI:
            t, v = _tau_omega(u, u, xi, eta, phi)
            if t >= -ZERO and v >= -ZERO:
                return t, u, v
    return NO_WORD


@njit(cache=True)
def _lp_rm_sm_lm(x, y, phi):  # 8.9
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    rho, theta = _polar(xi, eta)
    if rho >= 2.0:
        r = math.sqrt(rho * rho - 4.0)
        u = 2.0 - r
        t = _mod2pi(theta + math.atan2(r, -2.0))
        v = _mod2pi(phi - HALF_PI - t)
        if t >= -ZERO and u <= ZERO and v <= ZERO:
            return t, u, v
    return NO_WORD


@njit(cache=True)
def _lp_rm_sm_rm(x, y, phi):  # 8.10
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, theta = _polar(-eta, xi)
    if rho >= 2.0:
        t = theta
        u = 2.0 - rho
        v = _mod2pi(t + HALF_PI - phi)
        if t >= -ZERO and u <= ZERO and v <= ZERO:
            return t, u, v
    return NO_WORD


@njit(cache=True)
def _lp_rm_s_lm_rp(x, y, phi):  # 8.11
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, _ = _polar(xi, eta)
    if rho >= 2.0:
        u = 4.0 - math.sqrt(rho * rho - 4.0)
        if u <= ZERO:
            t = _mod2pi(math.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
            v = _mod2pi(t - phi)
            if t >= -ZERO and v >= -ZERO:
                return t, u, v
    return NO_WORD


# the base words, in candidates()' order: their segments' kinds (L, R, S as 0, 1, 2), and
# the ones used on the time-flipped and reflected pose (xb, yb)
_WORD_KINDS = ("LSL", "LSR", "LRL", "LRL", "LRLR", "LRLR", "LRSL", "LRSR", "LSRL", "RSRL",
               "LRSLR")
_KIND_CODES = np.array([["LRS".index(k) for k in w] + [-1] * (5 - len(w)) for w in _WORD_KINDS])
N_WORDS = len(_WORD_KINDS)


@njit(cache=True)
def _base(w: int, x: float, y: float, phi: float):
    """Base word ``w`` at a pose: (t, u, v) or NO_WORD."""
    if w == 0:
        return _lp_sp_lp(x, y, phi)
    if w == 1:
        return _lp_sp_rp(x, y, phi)
    if w == 2 or w == 3:
        return _lp_rm_l(x, y, phi)
    if w == 4:
        return _lp_rup_lum_rm(x, y, phi)
    if w == 5:
        return _lp_rum_lum_rp(x, y, phi)
    if w == 6 or w == 8:
        return _lp_rm_sm_lm(x, y, phi)
    if w == 7 or w == 9:
        return _lp_rm_sm_rm(x, y, phi)
    return _lp_rm_s_lm_rp(x, y, phi)


@njit(cache=True)
def _segment_lengths(w: int, t: float, u: float, v: float, out) -> int:
    """Word ``w``'s segment lengths from its (t, u, v), in order, into ``out``; how many."""
    if w == 3:
        out[0], out[1], out[2] = v, u, t
        return 3
    if w == 4 or w == 5:
        out[0], out[1], out[2], out[3] = t, u, -u if w == 4 else u, v
        return 4
    if w == 6 or w == 7:
        out[0], out[1], out[2], out[3] = t, -HALF_PI, u, v
        return 4
    if w == 8 or w == 9:
        out[0], out[1], out[2], out[3] = v, u, -HALF_PI, t
        return 4
    if w == 10:
        out[0], out[1], out[2], out[3], out[4] = t, -HALF_PI, u, -HALF_PI, v
        return 5
    out[0], out[1], out[2] = t, u, v
    return 3


@njit(cache=True)
def _symmetry(sym: int):
    """The four uses of a base word: as is, time-flipped (driven backwards), reflected
    (left <-> right), both: the signs of x, y, phi, and whether flipped / reflected."""
    sx = 1.0 if sym == 0 or sym == 2 else -1.0
    sy = 1.0 if sym < 2 else -1.0
    sphi = 1.0 if sym == 0 or sym == 3 else -1.0
    return sx, sy, sphi, sym == 1 or sym == 3, sym >= 2


@njit(cache=True)
def _step(x: float, y: float, phi: float, kind: int, t: float):
    """End of one segment (kind 0 L, 1 R, 2 S; signed length t) from (x, y, phi)."""
    if kind == 2:
        return x + t * math.cos(phi), y + t * math.sin(phi), phi
    if kind == 0:
        return x + math.sin(phi + t) - math.sin(phi), y - math.cos(phi + t) + math.cos(phi), phi + t
    return x + math.sin(phi) - math.sin(phi - t), y + math.cos(phi - t) - math.cos(phi), phi - t


@njit(cache=True)
def words(x: float, y: float, phi: float, verify: bool):
    """All Reeds-Shepp words from the origin (heading 0) to (x, y, phi) as arrays: kinds
    (K, 5) codes, signed lengths (K, 5), segment counts (K,), in candidates()' order. With
    ``verify``: zero-length segments dropped, and only the words that end on the target."""
    kinds = np.empty((4 * N_WORDS, 5), np.int64)
    lens = np.zeros((4 * N_WORDS, 5))
    nseg = np.empty(4 * N_WORDS, np.int64)
    xb = x * math.cos(phi) + y * math.sin(phi)
    yb = x * math.sin(phi) - y * math.cos(phi)
    buf = np.empty(5)
    k = 0
    for w in range(N_WORDS):
        px, py = (xb, yb) if w == 3 or w == 8 or w == 9 else (x, y)
        for sym in range(4):
            sx, sy, sphi, flip, reflect = _symmetry(sym)
            t, u, v = _base(w, sx * px, sy * py, sphi * phi)
            if math.isnan(t):
                continue
            n = _segment_lengths(w, t, u, v, buf)
            m = 0
            ex = ey = ephi = 0.0
            for i in range(n):
                ln = -buf[i] if flip else buf[i]
                kd = _KIND_CODES[w, i]
                if reflect and kd < 2:
                    kd = 1 - kd
                if verify and abs(ln) <= ZERO:
                    continue
                kinds[k, m], lens[k, m] = kd, ln
                m += 1
                if verify:
                    ex, ey, ephi = _step(ex, ey, ephi, kd, ln)
            if verify and not (abs(ex - x) < END_TOL and abs(ey - y) < END_TOL
                               and abs(_mod2pi(ephi - phi)) < END_TOL):
                continue
            nseg[k] = m
            k += 1
    return kinds[:k], lens[:k], nseg[:k]


def candidates(x: float, y: float, phi: float, verify: bool = True
               ) -> list[tuple[Segment, ...]]:
    """All Reeds-Shepp words from the origin (heading 0) to (x, y, phi), normalised units,
    each verified by integration (unless ``verify`` is False: then only as a distance
    estimate, e.g. a search heuristic). Unsorted (:func:`words` as segments)."""
    return _as_segments(*words(x, y, phi, verify))


def _as_segments(kinds, lens, nseg) -> list[tuple[Segment, ...]]:
    return [tuple(Segment("LRS"[kinds[i, j]], float(lens[i, j])) for j in range(nseg[i]))
            for i in range(len(nseg))]


def step_segment(x: float, y: float, phi: float, seg: Segment) -> tuple[float, float, float]:
    """End of one segment from (x, y, phi), normalised units."""
    return _step(x, y, phi, "LRS".index(seg.kind), seg.length)


def end_pose(path) -> tuple[float, float, float]:
    x = y = phi = 0.0
    for seg in path:
        x, y, phi = step_segment(x, y, phi, seg)
    return x, y, phi


def length(path) -> float:
    return sum(abs(s.length) for s in path)


@njit(cache=True)
def shortest_length(x: float, y: float, phi: float) -> float:
    """Length (normalised) of the shortest word, unverified: a distance estimate. The same
    words and sums as :func:`shortest_length_of_words` (in its order), without building them."""
    best = math.inf
    xb = x * math.cos(phi) + y * math.sin(phi)
    yb = x * math.sin(phi) - y * math.cos(phi)
    buf = np.empty(5)
    for w in range(N_WORDS):
        px, py = (xb, yb) if w == 3 or w == 8 or w == 9 else (x, y)
        for sym in range(4):
            sx, sy, sphi, _, _ = _symmetry(sym)
            t, u, v = _base(w, sx * px, sy * py, sphi * phi)
            if math.isnan(t):
                continue
            total = 0.0
            for i in range(_segment_lengths(w, t, u, v, buf)):
                total += abs(buf[i])
            if total < best:
                best = total
    return best


def shortest_length_of_words(x: float, y: float, phi: float) -> float:
    """:func:`shortest_length` from the words themselves (the search's reference)."""
    return min((length(p) for p in candidates(x, y, phi, verify=False)), default=math.inf)


def words_between(start: tuple[float, float, float], goal: tuple[float, float, float],
                  radius: float):
    """:func:`words` (verified) from ``start`` to ``goal`` (world x, y, yaw of the rear
    axle) for a turning radius in metres; lengths stay normalised (multiply by ``radius``)."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    c, s = math.cos(start[2]), math.sin(start[2])
    x = (c * dx + s * dy) / radius
    y = (-s * dx + c * dy) / radius
    return words(x, y, mod2pi(goal[2] - start[2]), True)


def paths_between(start: tuple[float, float, float], goal: tuple[float, float, float],
                  radius: float) -> list[tuple[Segment, ...]]:
    """:func:`words_between` as segments (the verified words from ``start`` to ``goal``)."""
    return _as_segments(*words_between(start, goal, radius))


def sample(start: tuple[float, float, float], path, radius: float,
           step: float) -> tuple[np.ndarray, np.ndarray]:
    """Rear-axle poses (N, 3) every ``step`` metres (plus every segment end) along ``path``,
    and the gear (+1/-1) of the motion arriving at each pose (the first takes the first's)."""
    x, y, phi = start
    poses = [(x, y, phi)]
    gears = []
    for seg in path:
        n = max(int(math.ceil(abs(seg.length) * radius / step)), 1)
        g = 1 if seg.length > 0 else -1
        for k in range(1, n + 1):
            part = Segment(seg.kind, seg.length * k / n)
            ux, uy, uphi = step_segment(0.0, 0.0, 0.0, part)
            c, s = math.cos(phi), math.sin(phi)
            poses.append((x + radius * (c * ux - s * uy), y + radius * (s * ux + c * uy),
                          phi + uphi))
            gears.append(g)
        x, y, phi = poses[-1]
    gears = [gears[0] if gears else 1] + gears
    return np.array(poses), np.array(gears)
