"""Reference paths for the rear axle: legs of one driving direction, built from curvature.

A :class:`Leg` is a dense polyline of the rear-axle point (the bicycle's reference, about
which the car turns) with its *travel* heading (the direction the axle moves: the car's yaw
forward, yaw + pi in reverse) and travel curvature, at ``DS`` spacing. In the travel frame a
rear axle moves like a unicycle whichever the gear, so one tracking law serves both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenarios.core.vehicle import VehicleParams

DS = 0.02  # m between reference points


@dataclass(frozen=True)
class Leg:
    direction: int  # +1 forward gear, -1 reverse
    xy: np.ndarray  # (N, 2) rear-axle points, m
    heading: np.ndarray  # (N,) travel heading, rad
    curvature: np.ndarray  # (N,) travel curvature, 1/m (+ = turning left along travel)
    s: np.ndarray  # (N,) arc length from the leg start, m

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def car_poses(self, params: VehicleParams) -> np.ndarray:
        """(N, 3) footprint-centre poses (x, y, yaw) along the leg."""
        yaw = self.heading if self.direction > 0 else self.heading + math.pi
        cx = self.xy[:, 0] + params.rear_axle_offset * np.cos(yaw)
        cy = self.xy[:, 1] + params.rear_axle_offset * np.sin(yaw)
        return np.stack([cx, cy, np.arctan2(np.sin(yaw), np.cos(yaw))], axis=1)


def integrate(x: float, y: float, heading: float, curvature: np.ndarray,
              ds: float = DS) -> tuple[np.ndarray, np.ndarray]:
    """Points and headings along a curvature profile sampled every ``ds`` (exact arcs)."""
    k = np.asarray(curvature, dtype=float)
    dh = k[:-1] * ds
    h = heading + np.concatenate([[0.0], np.cumsum(dh)])
    # chord of each arc piece: length ds * sinc(dh/2), direction the mid heading
    chord = ds * np.sinc(dh / (2 * math.pi))
    mid = h[:-1] + dh / 2
    px = x + np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    py = y + np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    return np.stack([px, py], axis=1), h


def make_leg(direction: int, x: float, y: float, heading: float,
             curvature: np.ndarray) -> Leg:
    xy, h = integrate(x, y, heading, curvature)
    s = np.arange(len(curvature)) * DS
    return Leg(int(direction), xy, h, np.asarray(curvature, dtype=float), s)


def samples(length: float) -> int:
    return max(int(round(length / DS)), 0)


def turn_profile(kappa: float, pre: float, ramp_in: float, arc: float, ramp_out: float,
                 post: float) -> np.ndarray:
    """Curvature samples: straight, linear ramp 0 -> kappa, arc, ramp kappa -> 0, straight."""
    parts = [np.zeros(samples(pre)),
             kappa * (np.arange(samples(ramp_in)) + 0.5) / max(samples(ramp_in), 1),
             np.full(samples(arc), kappa),
             kappa * (1 - (np.arange(samples(ramp_out)) + 0.5) / max(samples(ramp_out), 1)),
             np.zeros(samples(post) + 1)]
    return np.concatenate(parts)


def lane_change_profile(shift: float, length: float, blend: float) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths and lateral offsets (m, + = left of travel) along a straight of exactly
    ``length``: a smooth step of ``shift`` over the first ``blend`` metres."""
    n = max(int(math.ceil(length / DS)), 1) + 1
    s = np.linspace(0.0, length, n)
    b = min(blend, length)
    u = np.clip(s / b, 0, 1) if b > 0 else np.ones(n)
    return s, shift * (u * u * (3 - 2 * u))


def offset_line_leg(direction: int, x: float, y: float, heading: float, s: np.ndarray,
                    offsets: np.ndarray) -> Leg:
    """A leg along a straight line with a lateral offset profile (heading, curvature numeric)."""
    ux, uy = math.cos(heading), math.sin(heading)
    xy = np.stack([x + s * ux - offsets * uy, y + s * uy + offsets * ux], axis=1)
    d = np.gradient(offsets, s, edge_order=2)
    dd = np.gradient(d, s, edge_order=2)
    h = heading + np.arctan(d)
    k = dd / (1 + d * d) ** 1.5
    seg = np.hypot(*np.diff(xy, axis=0).T)
    return Leg(int(direction), xy, h, k, np.concatenate([[0.0], np.cumsum(seg)]))
