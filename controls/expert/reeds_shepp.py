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


def _polar(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y), math.atan2(y, x)


def _tau_omega(u, v, xi, eta, phi):
    delta = mod2pi(u - v)
    a = math.sin(u) - math.sin(delta)
    b = math.cos(u) - math.cos(delta) - 1.0
    t1 = math.atan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (math.cos(delta) - math.cos(v) - math.cos(u)) + 3.0
    tau = mod2pi(t1 + PI) if t2 < 0 else mod2pi(t1)
    omega = mod2pi(tau - u + v - phi)
    return tau, omega


# --- the base words (left, forward first); each returns (t, u, v) or None ---------------------
def _lp_sp_lp(x, y, phi):  # 8.1
    u, t = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if t >= -ZERO:
        v = mod2pi(phi - t)
        if v >= -ZERO:
            return t, u, v
    return None


def _lp_sp_rp(x, y, phi):  # 8.2
    u1, t1 = _polar(x + math.sin(phi), y - 1.0 - math.cos(phi))
    u1 = u1 * u1
    if u1 >= 4.0:
        u = math.sqrt(u1 - 4.0)
        theta = math.atan2(2.0, u)
        t = mod2pi(t1 + theta)
        v = mod2pi(t - phi)
        if t >= -ZERO and v >= -ZERO:
            return t, u, v
    return None


def _lp_rm_l(x, y, phi):  # 8.3 / 8.4
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    u1, theta = _polar(xi, eta)
    if u1 <= 4.0:
        u = -2.0 * math.asin(0.25 * u1)
        t = mod2pi(theta + 0.5 * u + PI)
        v = mod2pi(phi - t + u)
        if t >= -ZERO and u <= ZERO:
            return t, u, v
    return None


def _lp_rup_lum_rm(x, y, phi):  # 8.7
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = 0.25 * (2.0 + math.hypot(xi, eta))
    if rho <= 1.0:
        u = math.acos(rho)
        t, v = _tau_omega(u, -u, xi, eta, phi)
        if t >= -ZERO and v <= ZERO:
            return t, u, v
    return None


def _lp_rum_lum_rp(x, y, phi):  # 8.8
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    if 0.0 <= rho <= 1.0:
        u = -math.acos(rho)
        if u >= -HALF_PI:
            t, v = _tau_omega(u, u, xi, eta, phi)
            if t >= -ZERO and v >= -ZERO:
                return t, u, v
    return None


def _lp_rm_sm_lm(x, y, phi):  # 8.9
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    rho, theta = _polar(xi, eta)
    if rho >= 2.0:
        r = math.sqrt(rho * rho - 4.0)
        u = 2.0 - r
        t = mod2pi(theta + math.atan2(r, -2.0))
        v = mod2pi(phi - HALF_PI - t)
        if t >= -ZERO and u <= ZERO and v <= ZERO:
            return t, u, v
    return None


def _lp_rm_sm_rm(x, y, phi):  # 8.10
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, theta = _polar(-eta, xi)
    if rho >= 2.0:
        t = theta
        u = 2.0 - rho
        v = mod2pi(t + HALF_PI - phi)
        if t >= -ZERO and u <= ZERO and v <= ZERO:
            return t, u, v
    return None


def _lp_rm_s_lm_rp(x, y, phi):  # 8.11
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho, _ = _polar(xi, eta)
    if rho >= 2.0:
        u = 4.0 - math.sqrt(rho * rho - 4.0)
        if u <= ZERO:
            t = mod2pi(math.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
            v = mod2pi(t - phi)
            if t >= -ZERO and v >= -ZERO:
                return t, u, v
    return None


_FLIP = {"L": "R", "R": "L", "S": "S"}


def _variants(word_fn, kinds: str, lengths, x, y, phi, out: list, backwards: bool = False):
    """The four symmetric uses of a base word: as is, time-flipped (drive it backwards),
    reflected (left <-> right) and both. ``lengths(t, u, v)`` orders the segment lengths."""
    for sx, sy, sphi, flip_time, reflect in ((1, 1, 1, False, False), (-1, 1, -1, True, False),
                                             (1, -1, -1, False, True), (-1, -1, 1, True, True)):
        r = word_fn(sx * x, sy * y, sphi * phi)
        if r is None:
            continue
        ls = lengths(*r)
        if flip_time:
            ls = [-v for v in ls]
        ks = [_FLIP[k] for k in kinds] if reflect else list(kinds)
        out.append(tuple(Segment(k, float(v)) for k, v in zip(ks, ls)))


def candidates(x: float, y: float, phi: float, verify: bool = True
               ) -> list[tuple[Segment, ...]]:
    """All Reeds-Shepp words from the origin (heading 0) to (x, y, phi), normalised units,
    each verified by integration (unless ``verify`` is False: then only as a distance
    estimate, e.g. a search heuristic). Unsorted."""
    out: list = []
    # CSC
    _variants(_lp_sp_lp, "LSL", lambda t, u, v: (t, u, v), x, y, phi, out)
    _variants(_lp_sp_rp, "LSR", lambda t, u, v: (t, u, v), x, y, phi, out)
    # CCC, forwards and backwards
    _variants(_lp_rm_l, "LRL", lambda t, u, v: (t, u, v), x, y, phi, out)
    xb = x * math.cos(phi) + y * math.sin(phi)
    yb = x * math.sin(phi) - y * math.cos(phi)
    _variants(_lp_rm_l, "LRL", lambda t, u, v: (v, u, t), xb, yb, phi, out)
    # CCCC
    _variants(_lp_rup_lum_rm, "LRLR", lambda t, u, v: (t, u, -u, v), x, y, phi, out)
    _variants(_lp_rum_lum_rp, "LRLR", lambda t, u, v: (t, u, u, v), x, y, phi, out)
    # CCSC and CSCC
    _variants(_lp_rm_sm_lm, "LRSL", lambda t, u, v: (t, -HALF_PI, u, v), x, y, phi, out)
    _variants(_lp_rm_sm_rm, "LRSR", lambda t, u, v: (t, -HALF_PI, u, v), x, y, phi, out)
    _variants(_lp_rm_sm_lm, "LSRL", lambda t, u, v: (v, u, -HALF_PI, t), xb, yb, phi, out)
    _variants(_lp_rm_sm_rm, "RSRL", lambda t, u, v: (v, u, -HALF_PI, t), xb, yb, phi, out)
    # CCSCC
    _variants(_lp_rm_s_lm_rp, "LRSLR", lambda t, u, v: (t, -HALF_PI, u, -HALF_PI, v),
              x, y, phi, out)
    if not verify:
        return out
    good = []
    for path in out:
        path = tuple(s for s in path if abs(s.length) > ZERO)
        ex, ey, ephi = end_pose(path)
        if (abs(ex - x) < END_TOL and abs(ey - y) < END_TOL
                and abs(mod2pi(ephi - phi)) < END_TOL):
            good.append(path)
    return good


def step_segment(x: float, y: float, phi: float, seg: Segment) -> tuple[float, float, float]:
    """End of one segment from (x, y, phi), normalised units."""
    t = seg.length
    if seg.kind == "S":
        return x + t * math.cos(phi), y + t * math.sin(phi), phi
    if seg.kind == "L":
        return x + math.sin(phi + t) - math.sin(phi), y - math.cos(phi + t) + math.cos(phi), phi + t
    return x + math.sin(phi) - math.sin(phi - t), y + math.cos(phi - t) - math.cos(phi), phi - t


def end_pose(path) -> tuple[float, float, float]:
    x = y = phi = 0.0
    for seg in path:
        x, y, phi = step_segment(x, y, phi, seg)
    return x, y, phi


def length(path) -> float:
    return sum(abs(s.length) for s in path)


def shortest_length(x: float, y: float, phi: float) -> float:
    """Length (normalised) of the shortest word, unverified: a distance estimate. The same
    words and sums as :func:`shortest_length_of_words`, without building them."""
    best = math.inf
    xb = x * math.cos(phi) + y * math.sin(phi)
    yb = x * math.sin(phi) - y * math.cos(phi)
    for fn, order, back in _LENGTH_WORDS:
        px, py = (xb, yb) if back else (x, y)
        for sx, sy, sphi in _SYMMETRIES:
            r = fn(sx * px, sy * py, sphi * phi)
            if r is not None:
                total = sum(abs(v) for v in order(*r))
                if total < best:
                    best = total
    return best


def shortest_length_of_words(x: float, y: float, phi: float) -> float:
    """:func:`shortest_length` from the words themselves (the search's reference)."""
    return min((length(p) for p in candidates(x, y, phi, verify=False)), default=math.inf)


# the words of candidates(), in its order: (base word, segment lengths, on the time-flipped
# and reflected pose), and the four symmetric uses of each (signs of x, y, phi)
_SYMMETRIES = ((1, 1, 1), (-1, 1, -1), (1, -1, -1), (-1, -1, 1))
_LENGTH_WORDS = (
    (_lp_sp_lp, lambda t, u, v: (t, u, v), False),
    (_lp_sp_rp, lambda t, u, v: (t, u, v), False),
    (_lp_rm_l, lambda t, u, v: (t, u, v), False),
    (_lp_rm_l, lambda t, u, v: (v, u, t), True),
    (_lp_rup_lum_rm, lambda t, u, v: (t, u, -u, v), False),
    (_lp_rum_lum_rp, lambda t, u, v: (t, u, u, v), False),
    (_lp_rm_sm_lm, lambda t, u, v: (t, -HALF_PI, u, v), False),
    (_lp_rm_sm_rm, lambda t, u, v: (t, -HALF_PI, u, v), False),
    (_lp_rm_sm_lm, lambda t, u, v: (v, u, -HALF_PI, t), True),
    (_lp_rm_sm_rm, lambda t, u, v: (v, u, -HALF_PI, t), True),
    (_lp_rm_s_lm_rp, lambda t, u, v: (t, -HALF_PI, u, -HALF_PI, v), False),
)


def paths_between(start: tuple[float, float, float], goal: tuple[float, float, float],
                  radius: float) -> list[tuple[Segment, ...]]:
    """Verified words from ``start`` to ``goal`` (world x, y, yaw of the rear axle) for a
    turning radius in metres; segment lengths stay normalised (multiply by ``radius``)."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    c, s = math.cos(start[2]), math.sin(start[2])
    x = (c * dx + s * dy) / radius
    y = (-s * dx + c * dy) / radius
    return candidates(x, y, mod2pi(goal[2] - start[2]))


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
