"""The review screen after a parked route: keep it, or discard it and drive it again.

For a few seconds (``--review S``, default 4 for human drivers; the expert is not
reviewed) the window shows the route's result over the driver's view: position and
orientation error, the time to park, the attempt, and a small top view of the trajectory.

- keep: **A** on the pad, **Enter**, **Space** or **K** on the keyboard, or let the time run
  out (the default: a driver who does nothing keeps the route);
- discard and drive it again: **B** on the pad, **R**, **B** or **Backspace** on the keyboard.
  (A raw joystick: button 0 keeps, button 1 discards.)

The route file is already final when the review starts (``<route>.h5``, renamed
atomically), and the manifest learns of it only after the review, so a run killed during
the review keeps the route (the next run finds the file), which is the same as the
default choice. A discard removes the file (one ``unlink``) before the attempt is driven
again; discards are counted in the route's ``discarded_attempts`` and ``review_discards``
(file attributes and manifest entry).

Without a window (``--headless`` with a pad) the choice is still read from the pad, the
result is not drawn. A scripted virtual pad keeps playing its script during the review
(script time goes on from the end of the drive), so tests press A or B like a driver.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

KEEP = "keep"
DISCARD = "discard"
QUIT = "quit"  # the window was closed during the review: keep the route and stop
DEFAULT_REVIEW_S = 4.0
REVIEW_HZ = 30.0


@dataclass(frozen=True)
class ReviewInfo:
    route_id: str
    attempt: int
    position_error_m: float
    orientation_error_deg: float
    park_time_s: float
    n_frames: int
    poses: np.ndarray  # (N, 3) x, y, yaw of every recorded frame
    target_slot: str


def review_info(path: str | Path, attempt: int, verdict, target_slot: str) -> ReviewInfo:
    """The review's figures: the verdict's errors and the trajectory read back from the file."""
    from collector.dataset.routefile import RouteFile

    with RouteFile(path) as rf:
        pose = rf.frames["pose"][()]
        rid = str(rf.attrs["route_id"])
    return ReviewInfo(rid, attempt, float(verdict.position_error_m),
                      float(verdict.orientation_error_deg), float(verdict.park_time_s),
                      len(pose), pose[:, [0, 1, 5]], target_slot)


def review_choice(events) -> str | None:
    """KEEP, DISCARD or None from pygame events (pad buttons, raw joystick, keys)."""
    import pygame as pg

    keep_keys = (pg.K_RETURN, pg.K_KP_ENTER, pg.K_SPACE, pg.K_k)
    discard_keys = (pg.K_r, pg.K_b, pg.K_BACKSPACE)
    for ev in events:
        if ev.type == pg.CONTROLLERBUTTONDOWN:
            if ev.button == pg.CONTROLLER_BUTTON_A:
                return KEEP
            if ev.button == pg.CONTROLLER_BUTTON_B:
                return DISCARD
        elif ev.type == pg.JOYBUTTONDOWN:
            if ev.button == 0:
                return KEEP
            if ev.button == 1:
                return DISCARD
        elif ev.type == pg.KEYDOWN:
            if ev.key in keep_keys:
                return KEEP
            if ev.key in discard_keys:
                return DISCARD
    return None


def run_review(info: ReviewInfo, seconds: float, *, driver=None, window=None, world=None,
               status=None, paced: bool = True, script_t0: float = 0.0,
               stop=None) -> str:
    """Show the review until a choice or ``seconds`` (KEEP). Returns KEEP, DISCARD or QUIT
    (the window closed, or the ``stop`` event set: Ctrl-C, SIGTERM).

    ``paced`` False (scripted runs, tests) steps the review clock without sleeping and
    draws only its first frame."""
    import pygame

    step = 1.0 / REVIEW_HZ
    poll = getattr(driver, "poll", None)
    t, drawn = 0.0, False
    start = time.perf_counter()
    pygame.event.clear()  # what was pressed while driving is not a review answer
    while t < seconds:
        if stop is not None and stop.is_set():
            return QUIT
        if poll is not None:
            poll(script_t0 + t)
        events = pygame.event.get()
        if window is not None and window.handle_window_events(events):
            return QUIT
        choice = review_choice(events)
        if choice is not None:
            return choice
        if window is not None and world is not None and (paced or not drawn):
            draw_review(window, world, status, info, seconds - t, seconds)
            drawn = True
        t += step
        if paced:
            delay = start + t - time.perf_counter()
            if delay > 0:
                (stop.wait if stop is not None else time.sleep)(delay)
    return KEEP


# ---------------------------------------------------------------------- drawing
def _trajectory_map(window, world, info: ReviewInfo, scale: float):
    """The window's lot map with the trajectory, start dot and final footprint, scaled."""
    import pygame

    from collector.window import AMBER, EGO, draw_agents
    from scenarios.render.lotmap import box_polygon, world_to_map

    surf = window._map_surface(world.spec, getattr(world, "agents", ())).copy()
    s = window.layout.px_per_m
    draw_agents(surf, world, s)  # where the moving agents are as the drive ends
    pts = [world_to_map(float(x), float(y), s) for x, y, _ in info.poses]
    if len(pts) > 1:
        pygame.draw.lines(surf, AMBER, False, pts, 3)
    if pts:
        pygame.draw.circle(surf, (255, 255, 255), pts[0], 5)
        x, y, yaw = info.poses[-1]
        m = world.ego_model
        poly = box_polygon(float(x), float(y), float(yaw), m.length / 2, m.width / 2, s)
        pygame.draw.polygon(surf, EGO, poly)
        pygame.draw.polygon(surf, (255, 255, 255), poly, 2)
    w, h = surf.get_size()
    return pygame.transform.smoothscale(surf, (int(w * scale), int(h * scale)))


def draw_review(window, world, status, info: ReviewInfo, remaining_s: float,
                seconds: float) -> None:
    """One review frame: the normal window, then the result panel over the driver's view."""
    import pygame

    from collector.window import ACCENT, AMBER, DIM, GREEN, MESSAGE_BAR_H, PANEL, RED, TEXT

    if status is not None:
        window.draw(world, status)  # flips; the panel is drawn over it and flipped again
    x, y, w, h = window.layout.view
    pad = 24
    # the panel ends above the message bar (collector/window.py: its 44 px along the
    # view's bottom), so its border never runs through the message's text
    px, py, pw, ph = x + pad, y + pad, w - 2 * pad, h - pad - MESSAGE_BAR_H - 8
    window._overlay((px, py, pw, ph), (16, 18, 22), 252)
    pygame.draw.rect(window.screen, GREEN, (px, py, pw, ph), 2)
    cx = px + 20
    window._blit_text("Parked - keep this route?", (cx, py + 16), 44, (255, 255, 255))
    window._blit_text(f"{info.route_id}   attempt {info.attempt}", (cx, py + 58), 24, DIM)
    ok_pos, ok_yaw = info.position_error_m <= 0.5, info.orientation_error_deg <= 10.0
    rows = (("position error", f"{info.position_error_m:.3f} m", GREEN if ok_pos else AMBER),
            ("orientation error", f"{abs(info.orientation_error_deg):.2f} deg",
             GREEN if ok_yaw else AMBER),
            ("time to park", f"{info.park_time_s:.1f} s", TEXT),
            ("frames", f"{info.n_frames} (10 Hz)", TEXT))
    ry = py + 98
    for label, value, colour in rows:
        window._blit_text(label, (cx, ry), 28, DIM)
        window._blit_text(value, (cx + 210, ry), 32, colour)
        ry += 38
    # the small top view, right of the figures
    top = _trajectory_map(window, world, info, 1.0)
    avail_w, avail_h = pw - 420, ph - 170
    f = min(avail_w / top.get_width(), avail_h / top.get_height(), 1.0)
    if f < 1.0:
        top = pygame.transform.smoothscale(top, (int(top.get_width() * f),
                                                 int(top.get_height() * f)))
    tx, ty = px + pw - top.get_width() - 20, py + 98
    window.screen.blit(top, (tx, ty))
    pygame.draw.rect(window.screen, PANEL, (tx - 1, ty - 1, top.get_width() + 2,
                                            top.get_height() + 2), 1)
    window._blit_text("trajectory (white dot: start)", (tx, ty + top.get_height() + 6), 20, DIM)
    # the choice and the countdown
    by = py + ph - 62
    window._blit_text("A / Enter: keep", (cx, by), 30, GREEN)
    window._blit_text("B / R: discard and drive again", (cx + 230, by), 30, RED)
    frac = max(0.0, min(1.0, remaining_s / seconds)) if seconds > 0 else 0.0
    bar = (cx, by + 34, pw - 40, 12)
    pygame.draw.rect(window.screen, PANEL, bar)
    pygame.draw.rect(window.screen, ACCENT, (bar[0], bar[1], int(bar[2] * frac), bar[3]))
    window._blit_text(f"kept in {math.ceil(max(remaining_s, 0.0) * 10) / 10:.1f} s",
                      (px + pw - 20, by + 6), 24, TEXT, "topright")
    pygame.display.flip()
