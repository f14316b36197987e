"""The driver window on a real pybullet world and a real pygame display (SDL dummy driver)."""

import math

import numpy as np
import pygame
import pytest

from collector import window as W
from collector.status import RouteStatus, Status
from collector.window import DriverWindow, make_layout
from scenarios.render.lotmap import world_to_map
from scenarios.core import lot
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleState
from scenarios.sim.world import ParkingWorld

TARGET = "2-10"


@pytest.fixture(scope="module")
def world():
    w = ParkingWorld(generate_scene(4, TARGET, 0))
    w.reset(lot.start_pose(TARGET, -4.8))
    yield w
    w.close()


@pytest.fixture
def win():
    w = DriverWindow(size=(1280, 720), view="chase").open()
    yield w
    w.close()


def status(**route) -> Status:
    return Status(scenario="gen2b", driver="keyboard", total={"train": 10}, done={"train": 3},
                  route=RouteStatus(route_id="train-0001", target_slot=TARGET, **route))


def pixel(win, pos) -> tuple[int, int, int]:
    return tuple(win.screen.get_at((int(pos[0]), int(pos[1]))))[:3]


def map_pixel(win, x, y):
    mx, my, _, _ = win.layout.map
    c, r = world_to_map(x, y, win.layout.px_per_m)
    return pixel(win, (mx + c, my + r))


def close_to(a, b, tol=40):
    return all(abs(int(p) - int(q)) <= tol for p, q in zip(a, b))


# ------------------------------------------------------------------ pure geometry
def test_map_is_a_rotation_of_the_world_not_a_mirror():
    s = 5.0
    o = np.array(world_to_map(280.0, 200.0, s))
    ex = np.array(world_to_map(281.0, 200.0, s)) - o
    ey = np.array(world_to_map(280.0, 201.0, s)) - o
    # screen rows grow downwards: flip them to get a right-handed screen frame
    det = ex[0] * -ey[1] - (-ex[1]) * ey[0]
    assert det == pytest.approx(s * s)
    c1, _ = world_to_map(*lot.slot("2-1").centre, s)
    c16, _ = world_to_map(*lot.slot("2-16").centre, s)
    _, r1 = world_to_map(*lot.slot("1-5").centre, s)
    _, r4 = world_to_map(*lot.slot("4-5").centre, s)
    assert c1 < c16 and r1 < r4  # columns left to right, row 1 on top


def test_layout_fits_the_window_and_rejects_tiny_sizes():
    for size in ((1280, 720), (1920, 1080), (800, 600)):
        L = make_layout(size)
        vx, vy, vw, vh = L.view
        assert vw * 3 == vh * 4 and vh + L.hud[3] == size[1]
        mx, my, mw, mh = L.map
        assert mx >= vw and mx + mw <= size[0] and my + mh <= size[1]
    with pytest.raises(ValueError, match="too small"):
        make_layout((320, 200))


def test_bad_view_name():
    with pytest.raises(ValueError, match="unknown view 'top'"):
        DriverWindow(view="top")


# ------------------------------------------------------------------ drawing
def test_map_shows_target_parked_cars_and_ego(world, win):
    win.draw(world, status())
    t = lot.slot(TARGET)
    # off the centre: the goal line from the ego ends there
    assert close_to(map_pixel(win, t.x + 1.8, t.y + 0.8), W.TARGET)
    car = world.spec.parked[0]
    colour = tuple(int(255 * c) for c in car.colour)
    assert close_to(map_pixel(win, car.pose.x, car.pose.y), colour)
    st = world.state
    rear = (st.x - math.cos(st.yaw) * 1.5, st.y - math.sin(st.yaw) * 1.5)
    assert close_to(map_pixel(win, *rear), W.EGO)
    # the ego moves on the map (the static map is cached, the ego is not)
    world.set_state(VehicleState(x=st.x, y=st.y - 6.0, yaw=st.yaw))
    try:
        win.draw(world, status())
        assert not close_to(map_pixel(win, *rear), W.EGO)
        assert close_to(map_pixel(win, rear[0], rear[1] - 6.0), W.EGO)
    finally:
        world.set_state(st)


def test_driver_view_is_rendered_from_the_world_and_throttled(world, win):
    win.draw(world, status())
    assert win.view_renders == 1
    x, y, w, h = win.layout.view
    view = pygame.surfarray.array3d(win.screen.subsurface((x, y, w, h)))
    assert view.std() > 20  # a real image, not a flat fill
    win.draw(world, status())  # same pose, within the period: reuses the image
    assert win.view_renders == 1
    win.view_period = 0.0
    st = world.state
    world.set_state(VehicleState(x=st.x, y=st.y - 1.0, yaw=st.yaw))
    try:
        win.draw(world, status())
        assert win.view_renders == 2
    finally:
        world.set_state(st)


def test_front_view_and_a_given_frame(world):
    with DriverWindow(view="front") as win:
        frame = np.zeros((90, 120, 3), np.uint8)
        frame[:] = (200, 30, 160)
        win.draw(world, status(), frame=frame)
        assert win.view_renders == 0
        x, y, w, h = win.layout.view
        assert pixel(win, (x + w // 2, y + h // 3)) == (200, 30, 160)
        win.draw(world, status())
        assert win.view_renders == 1


def test_banners_and_parked_result(world, win):
    x, y, w, h = win.layout.view
    centre = (x + w // 2 - 250, y + h // 2 + 40)  # inside the banner band, off its text
    win.draw(world, status(controller_lost=True, paused=True))
    lost = pixel(win, centre)
    assert lost[0] > 180 and lost[1] < 90
    win.draw(world, Status(paused=True, route=RouteStatus(target_slot=TARGET)))
    paused = pixel(win, centre)
    assert paused[0] > 180 and paused[1] > 130 and paused[2] < 90
    win.draw(world, status())
    assert pixel(win, centre) not in (lost, paused)
    win.draw(world, status(final_position_error_m=0.21, final_orientation_error_deg=1.5,
                           final_park_time_s=16.0))
    parked = pixel(win, (x + 30, y + 50))
    assert parked[1] > 150 and parked[0] < 120


def test_screenshot_writes_the_window(world, win, tmp_path):
    win.draw(world, status(message="Reverse into the slot"))
    path = tmp_path / "w.png"
    win.screenshot(path)
    img = pygame.image.load(str(path))
    assert img.get_size() == (1280, 720)
    assert tuple(img.get_at((5, 700)))[:3] == pixel(win, (5, 700))


def test_draw_before_open_is_an_error(world):
    with pytest.raises(RuntimeError, match="open"):
        DriverWindow().draw(world, Status())


# ------------------------------------------------------------------ events
def test_window_close_event_asks_to_quit(win):
    pygame.event.clear()
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_w))
    assert win.handle_window_events(pygame.event.get()) == []
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    assert win.handle_window_events(pygame.event.get()) == ["quit"]
