"""The one box-overlap test in its three forms agrees with itself, and the scene's boxes.

``boxes_overlap`` (two boxes) is the reference; ``boxes_overlap_many`` (poses against a set
of boxes: the planner, the route check, the kinematic world) and ``boxes_overlap_pairs``
(element-wise: the agents' scripts, the expert's yield) must give its answer on every pair
that is not within a rounding error of touching.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from scenarios.core.geometry import boxes_overlap, boxes_overlap_many, boxes_overlap_pairs
from scenarios.core.scene import generate_scene, obstacle_boxes, obstacles

_coord = st.floats(-6.0, 6.0, allow_nan=False)
_yaw = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)
_half = st.floats(0.05, 3.0, allow_nan=False)
_box = st.tuples(_coord, _coord, _yaw, _half, _half)
_margin = st.sampled_from([0.0, 0.15, 0.4])
EPS = 1e-7  # m: pairs this near to touching may go either way by rounding


def _clear_cut(a, b, margin) -> bool:
    return boxes_overlap(a, b, margin - EPS) == boxes_overlap(a, b, margin + EPS)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_box, _box), min_size=1, max_size=8), _margin)
def test_pairs_form_agrees_with_the_scalar_form(pairs, margin):
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    got = boxes_overlap_pairs(a, b, margin)
    assert got.shape == (len(pairs),)
    for k, (pa, pb) in enumerate(pairs):
        if _clear_cut(pa, pb, margin):
            assert bool(got[k]) == boxes_overlap(pa, pb, margin), (pa, pb, margin)


@settings(max_examples=200, deadline=None)
@given(st.lists(_box, min_size=1, max_size=5), st.lists(_box, min_size=1, max_size=5))
def test_pairs_form_broadcasts_to_every_pair(left, right):
    a, b = np.array(left), np.array(right)
    got = boxes_overlap_pairs(a[:, None, :], b[None, :, :])
    assert got.shape == (len(left), len(right))
    for i, pa in enumerate(left):
        for j, pb in enumerate(right):
            if _clear_cut(pa, pb, 0.0):
                assert bool(got[i, j]) == boxes_overlap(pa, pb)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(_coord, _coord, _yaw), min_size=1, max_size=6),
       st.lists(_box, min_size=1, max_size=6), _half, _half, _margin)
def test_many_form_agrees_with_the_scalar_form(poses, obs, hl, hw, margin):
    got = boxes_overlap_many(np.array(poses), hl, hw, np.array(obs), margin)
    for k, (x, y, yaw) in enumerate(poses):
        me = (x, y, yaw, hl, hw)
        if all(_clear_cut(me, o, margin) for o in obs):
            assert bool(got[k]) == any(boxes_overlap(me, o, margin) for o in obs)


def test_known_pairs():
    unit = (0.0, 0.0, 0.0, 1.0, 1.0)
    far = (2.5, 0.0, 0.0, 1.0, 1.0)
    assert not boxes_overlap(unit, far)
    assert boxes_overlap(unit, far, margin=0.3)
    # a diamond whose corner reaches into the square only when rotated 45 degrees
    diamond = (2.2, 0.0, math.pi / 4, 1.0, 1.0)
    assert boxes_overlap(unit, diamond)
    assert not boxes_overlap(unit, (2.2, 0.0, 0.0, 1.0, 1.0))
    got = boxes_overlap_pairs(np.array([unit, unit, unit]), np.array([far, diamond, unit]))
    assert got.tolist() == [False, True, True]


def test_obstacle_boxes_are_the_scenes_obstacles_in_order():
    spec = generate_scene(seed=3, target_slot="2-4")
    obs = obstacles(spec)
    boxes = obstacle_boxes(obs)
    assert boxes.shape == (len(obs), 5)
    for o, row in zip(obs, boxes):
        assert row.tolist() == [o.x, o.y, o.yaw, o.half_length, o.half_width]
    assert obstacle_boxes([]).shape == (0, 5)
