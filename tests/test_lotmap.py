"""The lot's one top-view map (scenarios.render.lotmap): what the window, the video and the plots
draw, in which order, and the projection the window and the video share."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.core import lot
from scenarios.render.lotmap import (box_corners_world, lot_shapes, map_size, rect_to_map,
                              target_box, world_to_map)
from scenarios.core.scene import generate_scene
from scenarios.core.weather import shadow_polygons, weather


def test_the_shapes_come_bottom_layer_first():
    spec = generate_scene(4, "2-10", 1)
    shapes = lot_shapes(spec.parked, spec.target_slot, shadow_polygons(weather(1)),
                        streetlights=True)
    layers = [s.layer for s in shapes]
    order = ["road", "lot", "shadow", "target", "paint", "kerb", "light", "car"]
    assert [layer for layer in order if layer in layers] == order
    assert layers == sorted(layers, key=order.index)
    assert layers.count("paint") == len(lot.slot_lines())
    assert layers.count("car") == len(spec.parked)
    target = next(s for s in shapes if s.layer == "target")
    assert np.allclose(target.points, box_corners_world(*target_box("2-10")))
    assert [s.layer for s in lot_shapes()] == ["road", "lot"] + ["paint"] * layers.count(
        "paint") + ["kerb"] * layers.count("kerb")


def test_the_projection_turns_the_lot_and_keeps_the_map_in_view():
    s = 10.0
    w, h = map_size(s)
    for x, y in (lot.slot("1-1").centre, lot.slot("4-16").centre):
        c, r = world_to_map(x, y, s)
        assert 0 <= c <= w and 0 <= r <= h
    c1, _ = world_to_map(*lot.slot("2-1").centre, s)
    c16, _ = world_to_map(*lot.slot("2-16").centre, s)
    assert c1 < c16  # column 1 on the left
    c0, r0, c1, r1 = rect_to_map((lot.LOT_X_MIN, lot.LOT_X_MAX, lot.LOT_Y_MIN, lot.LOT_Y_MAX), s)
    assert c0 < c1 and r0 < r1  # top-left first


def test_a_moving_agent_shows_where_it_heads():
    import math

    from scenarios.render.lotmap import PEDESTRIAN_TICK_M, Shape, agent_shapes, heading_marker

    car = {"kind": "car", "colour": (1, 1, 1), "half_length": 2.3, "half_width": 0.9}
    walker = {"kind": "pedestrian", "colour": (1, 0, 0), "half_length": 0.25,
              "half_width": 0.25}
    yaw = math.radians(30)
    shapes = agent_shapes([car, walker], [[10.0, 20.0, yaw, 1.0], [5.0, 5.0, -yaw, 1.0]])
    nose = np.asarray(heading_marker(shapes[0]))
    ahead = (nose - (10.0, 20.0)) @ (math.cos(yaw), math.sin(yaw))
    assert len(nose) == 4 and ahead.min() > 1.0 and ahead.max() <= 2.3 + 1e-9  # its front
    (x0, y0), (x1, y1) = heading_marker(shapes[1])
    assert (x0, y0) == (5.0, 5.0)
    assert (x1 - 5.0, y1 - 5.0) == pytest.approx(
        (PEDESTRIAN_TICK_M * math.cos(-yaw), PEDESTRIAN_TICK_M * math.sin(-yaw)))
    assert heading_marker(Shape("circle", "light", ((0.0, 0.0),), radius_m=0.15)) == ()
