"""Pure text of the views (collector.viewfmt and the dashboard's helpers): no window, no terminal."""

import math

import pytest

from collector import viewfmt
from collector.dashboard import header_text, route_text, slot_grid, slot_style, stats_text
from collector.status import RouteStatus, Status
from scenarios.core import lot


@pytest.mark.parametrize("seconds, text", [(None, "--"), (math.inf, "--"), (0, "0:00"),
                                           (75, "1:15"), (3725, "1:02:05"), (-4, "0:00")])
def test_format_duration(seconds, text):
    assert viewfmt.format_duration(seconds) == text


@pytest.mark.parametrize("n, text", [(0, "0 B"), (1023, "1023 B"), (1536, "1.50 KiB"),
                                     (50 * 1024 ** 2, "50.0 MiB"), (3 * 1024 ** 3, "3.00 GiB"),
                                     (700 * 1024 ** 3, "700 GiB"), (2000 * 1024 ** 4, "2000 TiB")])
def test_format_bytes(n, text):
    assert viewfmt.format_bytes(n) == text


def test_fraction_clamps_and_handles_empty_totals():
    assert viewfmt.fraction(3, 4) == 0.75
    assert viewfmt.fraction(5, 4) == 1.0
    assert viewfmt.fraction(0, 0) == 0.0
    assert viewfmt.fraction(1, 0) == 1.0


def test_banner_priority_controller_lost_over_paused():
    lost = Status(paused=True, route=RouteStatus(controller_lost=True, paused=True))
    assert viewfmt.banner(lost) == viewfmt.CONTROLLER_LOST
    assert viewfmt.banner(Status(paused=True)) == viewfmt.PAUSED
    assert viewfmt.banner(Status(route=RouteStatus(paused=True))) == viewfmt.PAUSED
    assert viewfmt.banner(Status()) is None
    assert "reconnect" in viewfmt.CONTROLLER_LOST


def test_state_label():
    assert viewfmt.state_label(Status()) == "collecting"
    assert viewfmt.state_label(Status(quit_requested=True)) == "quitting after this route"
    assert viewfmt.state_label(Status(finished=True, paused=True)) == "finished"


def test_parked_line_only_when_parked():
    assert viewfmt.parked_line(RouteStatus()) is None
    r = RouteStatus(final_position_error_m=0.234, final_orientation_error_deg=1.26,
                    final_park_time_s=17.04)
    assert viewfmt.parked_line(r) == ("Parked: position error 0.23 m, orientation error "
                                      "1.26 deg, time 17.0 s")


def test_split_progress_orders_train_val_then_others():
    s = Status(total={"val": 4, "extra": 2, "train": 10}, done={"train": 3, "test": 1})
    assert viewfmt.split_progress(s) == [("train", 3, 10), ("val", 0, 4), ("extra", 0, 2),
                                         ("test", 1, 0)]


def test_route_lines():
    r = RouteStatus(route_id="train-0007", split="train", seed=7, target_slot="2-16", weather=1,
                    start="far-left", attempt=3, speed_kmh=5.25, gear=-1, throttle=0.2,
                    brake=0.4, steer=-0.3, goal_distance_m=3.25, goal_angle_deg=-12.4)
    assert viewfmt.route_title(r) == "train-0007  slot 2-16  split train"
    assert viewfmt.route_details(r) == ("seed 7  weather 1 (shadow on 3-10)  noon  "
                                        "start far-left  attempt 3")
    assert "  night  " in viewfmt.route_details(RouteStatus(condition="night"))
    assert viewfmt.command_line(r) == ("  5.2 km/h  R  throttle 0.2  brake 0.4  steer -0.3")
    assert viewfmt.goal_line(r) == "goal 3.2 m  -12 deg"
    assert viewfmt.route_title(RouteStatus()) == "no route yet"
    text = route_text(Status(route=r))
    assert "train-0007" in text and "start far-left   attempt 3" in text


def test_slot_grid_follows_the_lot_layout():
    counts = {"2-1": (1, 2), "2-16": (6, 6), "3-5": (0, 2), "1-3": (9, 9)}
    grid = slot_grid(counts)
    assert len(grid) == 2 and all(len(row) == len(lot.COLUMNS) for row in grid)
    assert grid[0][0] == "1/2" and grid[0][15] == "6/6"
    assert grid[1][4] == "0/2"
    assert grid[1][0] == "-"  # nothing scheduled on 3-1
    assert sum(cell != "-" for row in grid for cell in row) == 3  # row 1 is not shown
    parallel = slot_grid({**counts, "P-3": (1, 4)})  # the kerb-side bays: a row of 8
    assert len(parallel) == 3 and parallel[2][2] == "1/4" and parallel[2][0] == "-"
    assert parallel[2][8:] == [""] * 8


def test_slot_style():
    assert slot_style(None) == "dim"
    assert slot_style((0, 0)) == "dim"
    assert slot_style((6, 6)) == "bold green"
    assert slot_style((2, 6)) == "yellow"
    assert slot_style((0, 6)) == ""


def test_stats_and_header_text():
    s = Status(scenario="gen2b", driver="auto", routes_this_run=4, discarded_attempts=2,
               render_queue=3, render_fps=12.5, rendered_routes=1, disk_bytes=2048,
               elapsed_s=61, eta_s=None)
    text = stats_text(s)
    assert "queue 3  12.5 frames/s  rendered 1" in text
    assert "2.00 KiB" in text and "1:01" in text and "ETA         --" in text
    assert header_text(s) == "scenario gen2b   driver auto   collecting"


def test_next_step_names_the_manoeuvre_from_the_experts_label():
    nan = float("nan")
    # label: the expert's (throttle, brake, steer, reverse, hand brake) for the state
    assert viewfmt.next_step((0.2, 0.0, -0.5, 1.0, 0.0), gear=1, steer=0.0) == \
        "reverse, steer right"
    assert viewfmt.next_step((0.2, 0.0, 0.0, 1.0, 0.0), gear=-1, steer=0.4) == "straighten"
    assert viewfmt.next_step((0.0, 0.6, 0.0, 1.0, 0.0), gear=-1, steer=0.0) == "stop"
    assert viewfmt.next_step((0.3, 0.0, 0.4, 0.0, 0.0), gear=1, steer=0.4) == "steer left"
    assert viewfmt.next_step((0.3, 0.0, 0.0, 0.0, 0.0), gear=-1, steer=0.0) == "forward"
    assert viewfmt.next_step((0.3, 0.0, 0.0, 1.0, 0.0), gear=-1, steer=0.0) == "reverse"
    assert viewfmt.next_step((nan,) * 5, gear=1, steer=0.0) == "drive"  # labels off
    assert viewfmt.next_step(None, gear=1, steer=0.0) == "drive"


def test_eta_waits_for_the_first_route_and_the_driver_is_named():
    from collector.collect import shown_driver

    s = Status(total={"train": 3}, done={"train": 0})
    assert viewfmt.eta_text(s) == "after route 1"
    assert viewfmt.eta_text(Status(total={"train": 3}, routes_this_run=1, eta_s=75)) == "1:15"
    assert (shown_driver("auto"), shown_driver("auto+takeover"), shown_driver("keyboard")) == \
        ("expert", "expert+takeover", "keyboard")


def test_video_labels_have_no_ghost_glyphs():
    """The dark halo lies under the light text: it ends where the text ends (a thicker
    dark copy used to drift right along the string, "76/155" + a dark "5")."""
    import numpy as np

    from collector.dataset.video import _label

    img = np.full((40, 400, 3), 90, np.uint8)
    _label(img, "t  12.3 s  frame 76/155  goal 4.2 m", (10, 28), 0.5, (240, 240, 240))
    light = np.flatnonzero((img > 200).all(axis=2).any(axis=0))
    dark = np.flatnonzero((img < 40).all(axis=2).any(axis=0))
    assert dark.max() <= light.max() + 3 and dark.min() >= light.min() - 3
