"""The driver's pygame window: a driver's view, a top-down map of the lot and a HUD.

    window = DriverWindow(size=(1280, 720), view="chase")
    window.open()
    for each tick:
        requests = window.handle_window_events(events)   # ["quit"] on window close
        window.draw(world, board.get())
    window.close()

The window holds no collection logic: it draws a :class:`~collector.status.Status` and
the ego of a :class:`~scenarios.sim.world.ParkingWorld`, and turns window events into the
same request names the dashboard posts. The driver's view is rendered by pybullet (the
expensive part: tens of ms with a software renderer), so it is rendered at a reduced
size and at most ``view_hz`` times a second; between renders the last image is reused.
The map is drawn with pygame primitives from the lot geometry and cached per scene.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from collector import viewfmt
from collector.status import Status
from scenarios.core import lot
from scenarios.render.cameras import CAMERAS, CameraSpec, project_points
from scenarios.render.choice import driver_view_rgb, gl_scene, view_renderer
from scenarios.sim.glprobe import apply_sdl_hints
from scenarios.core.goal import HOLD_TIME_S
from scenarios.render.lotmap import (MAP_X, MAP_Y, agent_shapes, box_corners_world, box_polygon,
                              heading_marker, lot_shapes, map_size, rect_to_map, target_box,
                              world_to_map)
from scenarios.core.weather import shadow_polygons
from scenarios.core.weather import weather as get_weather

VIEWS = ("chase", "front")

# A chase camera behind and above the ego (ego frame: x forward, z up; pitch + looks down).
# High enough (5 m) to look over vans, so it never sits inside a parked car.
CHASE_CAMERA = CameraSpec("chase", x=-6.5, y=0.0, z=5.0, pitch_deg=30.0, yaw_deg=0.0,
                          width=480, height=360, hfov_deg=75.0, near=0.1, far=80.0)
# The recorded front camera's mount at the window's reduced size.
FRONT_CAMERA = CameraSpec("front-view", CAMERAS[0].x, CAMERAS[0].y, CAMERAS[0].z,
                          CAMERAS[0].pitch_deg, CAMERAS[0].yaw_deg, width=480, height=360,
                          hfov_deg=CAMERAS[0].hfov_deg, near=0.1, far=80.0)

# Colours (RGB).
BG = (24, 26, 30)
PANEL = (34, 37, 43)
TEXT = (232, 234, 238)
DIM = (150, 156, 166)
ACCENT = (90, 180, 255)
GREEN = (60, 200, 110)
RED = (225, 60, 60)
AMBER = (240, 180, 40)
GRASS = (70, 92, 58)
ASPHALT = (88, 90, 94)
ROAD = (62, 63, 66)
PAINT = (236, 236, 230)
KERB = (175, 175, 170)
SHADOW = (52, 53, 56)
TARGET = (40, 190, 90)
EGO = (40, 140, 220)
CAR_CLASSES = (4, 5)  # scenarios.sim.world.CLASS_NAMES: "vehicle", "ego"
MESSAGE_BAR_H = 44  # px of the driver's next step along the bottom of the view
POLE_GHOST = (200, 204, 210)  # a faded streetlight pole in the chase view
MAP_COLOURS = {"road": ROAD, "lot": ASPHALT, "shadow": SHADOW, "target": TARGET,
               "paint": PAINT, "kerb": KERB, "light": KERB}  # the lot map's layers


@dataclass(frozen=True)
class Layout:
    """Screen rectangles (x, y, w, h) in pixels, derived from the window size."""

    view: tuple[int, int, int, int]
    hud: tuple[int, int, int, int]
    side: tuple[int, int, int, int]
    map: tuple[int, int, int, int]
    px_per_m: float


def make_layout(size: tuple[int, int]) -> Layout:
    """The driver's view on the left (4:3) above the HUD strip; the map and text on the right."""
    w, h = size
    if w < 640 or h < 400:
        raise ValueError(f"window size {w}x{h} is too small: use at least 640x400")
    hud_h = max(110, h // 6)
    view_h = h - hud_h
    view_w = min(int(w * 0.62), view_h * 4 // 3) // 4 * 4  # exactly 4:3
    view_h = view_w * 3 // 4
    hud_h = h - view_h
    side_w = w - view_w
    pad = 12
    px = min((side_w - 2 * pad) / (MAP_Y[1] - MAP_Y[0]), (h * 0.45) / (MAP_X[1] - MAP_X[0]))
    map_w, map_h = (int(v) for v in map_size(px))
    map_rect = (view_w + (side_w - map_w) // 2, 86, map_w, map_h)
    return Layout((0, 0, view_w, view_h), (0, view_h, view_w, hud_h), (view_w, 0, side_w, h),
                  map_rect, px)


def draw_map_shape(surf, sh, px_per_m: float, offset=(0, 0)) -> None:
    """One :class:`scenarios.render.lotmap.Shape` onto a pygame surface holding the map at
    ``offset`` (pixels): the one way the window's map and the review's draw a shape."""
    import pygame

    ox, oy = offset
    if sh.kind == "rect":
        c0, r0, c1, r1 = rect_to_map(sh.points[0], px_per_m)
        pygame.draw.rect(surf, MAP_COLOURS[sh.layer],
                         (c0 + ox, r0 + oy, c1 - c0 + 1, r1 - r0 + 1))
        return
    pts = [(c + ox, r + oy) for c, r in (world_to_map(float(x), float(y), px_per_m)
                                         for x, y in sh.points)]
    if sh.kind == "line":
        pygame.draw.line(surf, MAP_COLOURS[sh.layer], *pts, sh.width)
    elif sh.kind == "circle" and sh.colour is not None:
        # a pedestrian: a dot in its colour, outlined, with a tick where it walks (a lamp
        # post is a small grey dot)
        r = max(5, px_per_m * sh.radius_m)
        _draw_heading(surf, sh, px_per_m, offset)
        pygame.draw.circle(surf, tuple(int(255 * c) for c in sh.colour), pts[0], r)
        pygame.draw.circle(surf, (255, 255, 255), pts[0], r, 1)
    elif sh.kind == "circle":
        pygame.draw.circle(surf, MAP_COLOURS[sh.layer], pts[0], max(2, px_per_m * sh.radius_m))
    elif sh.colour is not None:  # a car in its colour, outlined (a moving one in white)
        pygame.draw.polygon(surf, tuple(int(255 * c) for c in sh.colour), pts)
        edge = (255, 255, 255) if sh.layer == "agent_car" else (20, 20, 20)
        pygame.draw.polygon(surf, edge, pts, 1)
        _draw_heading(surf, sh, px_per_m, offset)  # a moving car: its white nose
    else:
        pygame.draw.polygon(surf, MAP_COLOURS[sh.layer], pts)


def _draw_heading(surf, sh, px_per_m: float, offset) -> None:
    """A moving agent's heading (scenarios.render.lotmap.heading_marker): white, or black on a
    light car (a white moving car keeps a visible nose)."""
    import pygame

    marker = heading_marker(sh)
    if not marker:
        return
    pts = [(c + offset[0], r + offset[1])
           for c, r in (world_to_map(float(x), float(y), px_per_m) for x, y in marker)]
    if len(pts) == 2:
        pygame.draw.line(surf, (255, 255, 255), *pts, 2)
    else:
        light = sh.colour is not None and sum(sh.colour) / 3 > 0.6
        pygame.draw.polygon(surf, (20, 20, 20) if light else (255, 255, 255), pts)


def draw_agents(surf, world, px_per_m: float, offset=(0, 0)) -> None:
    """The world's moving agents where they are now, on the map at ``offset``."""
    agents = getattr(world, "agents", ())
    if agents:
        for sh in agent_shapes(agents, world.agent_poses()):
            draw_map_shape(surf, sh, px_per_m, offset)


class DriverWindow:
    """The pygame window the human driver looks at."""

    def __init__(self, size: tuple[int, int] = (1280, 720), view: str = "chase",
                 view_hz: float | None = None, title: str = "parking-collect") -> None:
        if view not in VIEWS:
            raise ValueError(f"unknown view {view!r}: choose one of {', '.join(VIEWS)}")
        if view_hz is not None and view_hz <= 0:
            raise ValueError("view_hz must be positive")
        self.size = (int(size[0]), int(size[1]))
        self.layout = make_layout(self.size)
        self.view = view
        self.camera = CHASE_CAMERA if view == "chase" else FRONT_CAMERA
        # s between driver-view renders: None = 30 Hz on the GL renderer, 10 Hz on pybullet's
        self.view_hz = view_hz
        self.view_period: float | None = 1.0 / view_hz if view_hz else None
        self.view_renderer: str | None = None  # "gl" | "pybullet", chosen at the first draw
        self.title = title
        self.screen = None
        self._fonts: dict[int, object] = {}
        self._text_cache: dict[tuple, object] = {}
        self._map_cache: tuple[object, object] | None = None  # (scene spec, surface)
        self._view_surface = None
        self._view_time = -math.inf
        self._view_pose = None
        self._still = None  # the last drawn frame, under draw_waiting's frames
        self.view_renders = 0  # driver-view renders so far (for benchmarks and tests)

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> "DriverWindow":
        import pygame

        apply_sdl_hints()  # no GL context of SDL's own beside the EGL renderer (glprobe)
        pygame.display.init()
        pygame.font.init()
        pygame.display.set_caption(self.title)
        self.screen = pygame.display.set_mode(self.size)
        return self

    def close(self) -> None:
        import pygame

        if self.screen is not None:
            self.screen = None
            pygame.display.quit()
        self._text_cache.clear()
        self._fonts.clear()
        self._map_cache = None
        self._view_surface = None

    def __enter__(self) -> "DriverWindow":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    @staticmethod
    def handle_window_events(events) -> list[str]:
        """Requests from window events: closing the window asks to quit."""
        import pygame

        return ["quit" for e in events if e.type == pygame.QUIT]

    def screenshot(self, path) -> None:
        import pygame

        if self.screen is None:
            raise RuntimeError("the window is not open")
        pygame.image.save(self.screen, str(path))

    # ------------------------------------------------------------------ drawing
    def draw(self, world, status: Status, frame: np.ndarray | None = None) -> None:
        """Draw one frame: driver's view (``frame`` if given, else rendered), map, HUD."""
        import pygame

        if self.screen is None:
            raise RuntimeError("open() the window before draw()")
        screen = self.screen
        self._still = None
        screen.fill(BG)
        self._draw_view(world, frame)
        self._draw_banners(status)
        self._draw_hud(status)
        self._draw_side(world, status)
        pygame.display.flip()

    def draw_waiting(self, status: Status) -> bool:
        """One frame while no route is driven (its routes render at the end of a run): the
        last drawn frame under the status's banners and message, with a clock that moves,
        so the window never looks frozen; the window's events are pumped. Cheap (no
        render): call it at 10 Hz or more. Returns True when the window was closed."""
        import pygame

        if self.screen is None:
            return False
        closed = bool(self.handle_window_events(pygame.event.get()))
        if self._still is None:
            self._still = self.screen.copy()
        self.screen.blit(self._still, (0, 0))
        self._draw_banners(status)
        x, y, w, h = self.layout.view
        dots = "." * (1 + int(time.perf_counter() * 2) % 3)
        self._overlay((x + w - 190, y, 190, 26), (0, 0, 0), 140)
        self._blit_text(f"rendering{dots}", (x + w - 180, y + 6), 22, AMBER)
        pygame.display.flip()
        return closed

    def _font(self, size: int):
        import pygame

        if size not in self._fonts:
            self._fonts[size] = pygame.font.Font(None, size)
        return self._fonts[size]

    def _text(self, text: str, size: int, colour=TEXT):
        key = (text, size, colour)
        surf = self._text_cache.get(key)
        if surf is None:
            if len(self._text_cache) > 512:  # numbers change every frame: keep it bounded
                self._text_cache.clear()
            surf = self._font(size).render(text, True, colour)
            self._text_cache[key] = surf
        return surf

    def _blit_text(self, text: str, pos, size: int = 24, colour=TEXT, anchor: str = "topleft"):
        surf = self._text(text, size, colour)
        rect = surf.get_rect(**{anchor: pos})
        self.screen.blit(surf, rect)
        return rect

    def _blit_fit(self, text: str, pos, size: int, width: int, colour=TEXT):
        """``text`` at the largest size up to ``size`` that fits ``width`` pixels."""
        while size > 12 and self._font(size).size(text)[0] > width:
            size -= 2
        return self._blit_text(text, pos, size, colour)

    def _draw_view(self, world, frame) -> None:
        import pygame

        x, y, w, h = self.layout.view
        now = time.perf_counter()
        if frame is not None:
            self._view_surface = self._to_surface(frame, (w, h))
        else:
            pose = (world.state.x, world.state.y, world.state.yaw)
            if self.view_renderer is None:
                self._choose_view_renderer(world)
            # a quarter period of slack: draws paced at the view rate must not skip every other
            stale = now - self._view_time >= 0.75 * self.view_period
            if self._view_surface is None or (stale and pose != self._view_pose):
                ghosts = []
                if self.view == "chase" and self.view_renderer == "gl":
                    from collector.chase import occluders

                    ghosts = occluders(world, self.camera, world.state)
                classes = None
                if self.view_renderer == "gl":
                    rgb, _, classes = gl_scene(world).render_cameras(
                        (self.camera,), world.moment(), False, lens=self.view != "chase",
                        hide=frozenset(b for b, _ in ghosts))[0]
                else:
                    rgb = driver_view_rgb(world, self.camera, renderer=self.view_renderer)
                self._view_surface = self._to_surface(rgb, (w, h))
                self._draw_ghosts([uv for _, uv in ghosts], (w, h))
                self._outline_target(world, (w, h), classes)
                self._view_time, self._view_pose = now, pose
                self.view_renders += 1
        self.screen.blit(self._view_surface, (x, y))
        label = "chase camera" if self.view == "chase" else "front camera"
        self._overlay((x, y, 120, 26), (0, 0, 0), 140)
        self._blit_text(label, (x + 10, y + 6), 22, TEXT)
        pygame.draw.rect(self.screen, PANEL, (x, y, w, h), 1)

    def _choose_view_renderer(self, world) -> None:
        self.view_renderer = view_renderer(world)
        use_gl = self.view_renderer == "gl"
        if self.view_period is None:
            self.view_period = 1.0 / (30.0 if use_gl else 10.0)

    def _draw_ghosts(self, outlines, size: tuple[int, int]) -> None:
        """The faded poles (collector/chase.py): translucent, where they stand."""
        import pygame

        if not outlines:
            return
        scale = size[0] / self.camera.width
        layer = pygame.Surface(size, pygame.SRCALPHA)
        for uv in outlines:
            if len(uv) < 3:
                continue  # the camera stands in that pole: nothing to outline
            poly = [(float(u * scale), float(v * scale)) for u, v in uv]
            pygame.draw.polygon(layer, (*POLE_GHOST, 40), poly)
            pygame.draw.polygon(layer, (*POLE_GHOST, 150), poly, 1)
        self._view_surface.blit(layer, (0, 0))

    def _outline_target(self, world, size: tuple[int, int], classes=None) -> None:
        """Outline the target slot on the driver's view. Over a car (``classes``: the GL
        view's class image) it is drawn faint: seen through the car, where the slot's paint
        is hidden, yet not painted on the roof of the car in front of a parallel bay."""
        import pygame

        corners = box_corners_world(*target_box(world.spec.target_slot))
        pts = np.c_[corners, np.full(4, 0.02)]
        uvz = project_points(pts, self.camera, world.state)
        if (uvz[:, 2] < self.camera.near).any():
            return  # partly behind the camera: nothing sensible to draw
        scale = size[0] / self.camera.width
        poly = [(float(u * scale), float(v * scale)) for u, v, _ in uvz]
        if classes is None:
            pygame.draw.polygon(self._view_surface, TARGET, poly, 3)
            return
        layer = pygame.Surface(size, pygame.SRCALPHA)
        box = pygame.draw.polygon(layer, (*TARGET, 255), poly, 3).clip(layer.get_rect())
        if box.width and box.height:  # only the outline's box: a few ms less a render
            rows = np.minimum((np.arange(box.top, box.bottom) / scale).astype(int),
                              classes.shape[0] - 1)
            cols = np.minimum((np.arange(box.left, box.right) / scale).astype(int),
                              classes.shape[1] - 1)
            on_car = np.isin(classes[rows[:, None], cols[None, :]], CAR_CLASSES)  # (h, w)
            alpha = pygame.surfarray.pixels_alpha(layer)  # (w, h)
            part = alpha[box.left:box.right, box.top:box.bottom]
            part[on_car.T & (part > 0)] = 60
            del alpha, part  # unlock the surface before blitting it
        self._view_surface.blit(layer, (0, 0))

    @staticmethod
    def _to_surface(rgb: np.ndarray, size: tuple[int, int]):
        import pygame

        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        surf = pygame.image.frombuffer(rgb.tobytes(), (rgb.shape[1], rgb.shape[0]), "RGB")
        return pygame.transform.scale(surf, size)

    def _overlay(self, rect, colour, alpha: int = 200) -> None:
        import pygame

        surf = pygame.Surface(rect[2:], pygame.SRCALPHA)
        surf.fill((*colour, alpha))
        self.screen.blit(surf, rect[:2])

    def _draw_banners(self, status: Status) -> None:
        x, y, w, h = self.layout.view
        r = status.route
        message = r.message or ("Finished: all routes done" if status.finished else "")
        if message:
            bar = MESSAGE_BAR_H
            self._overlay((x, y + h - bar, w, bar), (0, 0, 0), 170)
            self._blit_text(message, (x + w // 2, y + h - bar // 2), 30, TEXT, "center")
        text = viewfmt.banner(status)
        if text:
            colour = RED if r.controller_lost else AMBER
            bh = 96
            self._overlay((x, y + h // 2 - bh // 2, w, bh), colour, 225)
            head, _, tail = text.partition(" - ")
            self._blit_text(head, (x + w // 2, y + h // 2 - 18), 48, (255, 255, 255), "center")
            if tail:
                self._blit_text(tail, (x + w // 2, y + h // 2 + 24), 28, (255, 255, 255),
                                "center")
        parked = viewfmt.parked_line(r)
        if parked:
            self._overlay((x + 20, y + 40, w - 40, 74), GREEN, 220)
            head, _, tail = parked.partition(": ")
            self._blit_text(head, (x + w // 2, y + 60), 40, (255, 255, 255), "center")
            self._blit_text(tail, (x + w // 2, y + 94), 28, (255, 255, 255), "center")

    def _bar(self, rect, value: float, lo: float, hi: float, colour, centred: bool = False):
        import pygame

        x, y, w, h = rect
        pygame.draw.rect(self.screen, PANEL, rect)
        f = (min(max(value, lo), hi) - lo) / (hi - lo)
        if centred:
            mid = x + w // 2
            end = x + int(f * w)
            pygame.draw.rect(self.screen, colour, (min(mid, end), y, abs(end - mid), h))
            pygame.draw.line(self.screen, DIM, (mid, y - 3), (mid, y + h + 2), 2)
        else:
            pygame.draw.rect(self.screen, colour, (x, y, int(f * w), h))
        pygame.draw.rect(self.screen, DIM, rect, 1)

    def _draw_hud(self, status: Status) -> None:
        x, y, w, h = self.layout.hud
        r = status.route
        # speed and gear
        self._blit_text(f"{r.speed_kmh:4.1f}", (x + 130, y + h // 2 + 4), 84, TEXT, "midright")
        self._blit_text("km/h", (x + 136, y + h // 2 + 16), 26, DIM, "midleft")
        gear = viewfmt.gear_label(r.gear)
        gear_colour = AMBER if r.gear < 0 else GREEN
        self._blit_text(gear, (x + 225, y + h // 2 + 4), 84, gear_colour, "center")
        self._blit_text("gear", (x + 225, y + h // 2 + 40), 22, DIM, "center")
        if r.driving:  # who drives, and the takeovers (--takeover)
            self._blit_text(viewfmt.driving_line(status), (x + 12, y + 4), 20,
                            AMBER if r.driving == "human" and r.takeovers else DIM)
        if r.labels_pending:  # the labels beside the loop lag behind it
            self._blit_text(viewfmt.labels_line(r), (x + 12, y + h - 24), 20, AMBER)
        # pedal and steer bars
        bx = x + 290
        bw = w - bx - 20
        rows = ((f"throttle {r.throttle:.1f}", r.throttle, 0.0, 0.5, GREEN, False),
                (f"brake {r.brake:.1f}", r.brake, 0.0, 1.0, RED, False),
                (f"steer {r.steer:+.1f}", r.steer, -0.7, 0.7, ACCENT, True))
        step = (h - 20) // 3
        for i, (label, value, lo, hi, colour, centred) in enumerate(rows):
            ry = y + 12 + i * step
            self._blit_text(label, (bx, ry + 2), 24, TEXT)
            self._bar((bx + 120, ry + 2, bw - 120, step - 14), value, lo, hi, colour, centred)

    def _map_surface(self, spec, agents=()):
        """The static map of ``spec``, less a parked car one of ``agents`` replaces (the
        moving agents themselves are drawn on top each frame: :func:`draw_agents`)."""
        key = (spec, tuple(id(a) for a in agents))
        if self._map_cache is None or self._map_cache[0] != key:
            self._map_cache = (key, self._build_map(spec, agents))
        return self._map_cache[1]

    def _build_map(self, spec, agents=()):
        """The static lot: grass, road, asphalt, shadows, paint, kerbs, poles, parked cars."""
        import pygame

        _, _, w, h = self.layout.map
        s = self.layout.px_per_m
        surf = pygame.Surface((w, h))
        surf.fill(GRASS)

        shapes = lot_shapes(spec.parked, spec.target_slot,
                            shadow_polygons(get_weather(spec.weather)), streetlights=True,
                            agents=agents)
        for sh in shapes:
            draw_map_shape(surf, sh, s)
        # row labels at the lot's column-16 end, column numbers along rows 2 and 3
        font = self._font(16)
        for row, rx in lot.ROW_X.items():
            c, r = world_to_map(rx, lot.LOT_Y_MIN - 1.0, s)
            label = font.render(str(row), True, DIM)
            surf.blit(label, label.get_rect(center=(min(c, w - 6), r)))
        for col in (1, 4, 8, 12, 16):
            c, r = world_to_map(lot.AISLE_X, lot.COL_Y[col - 1], s)
            label = font.render(str(col), True, DIM)
            surf.blit(label, label.get_rect(center=(c, r)))
        return surf.convert() if self.screen is not None else surf

    def _draw_side(self, world, status: Status) -> None:
        import pygame

        sx, sy, sw, sh = self.layout.side
        r = status.route
        pygame.draw.rect(self.screen, PANEL, (sx, sy, sw, sh))
        x = sx + 16
        fit = sw - 32  # the panel's text width: no line runs past its right edge
        self._blit_fit(viewfmt.route_title(r), (x, 12), 30, fit, TEXT)
        self._blit_fit(viewfmt.route_details(r), (x, 42), 22, fit, DIM)
        extra = f"scenario {status.scenario or '-'}  driver {status.driver or '-'}"
        if r.discarded:
            extra += f"  discarded {r.discarded}"
        self._blit_fit(extra, (x, 62), 22, fit, DIM)
        # the map with the ego on it
        mx, my, mw, mh = self.layout.map
        agents = getattr(world, "agents", ())
        self.screen.blit(self._map_surface(world.spec, agents), (mx, my))
        s = self.layout.px_per_m
        draw_agents(self.screen, world, s, (mx, my))
        st = world.state
        m = world.ego_model
        target = lot.slot(world.spec.target_slot)
        off = lambda pts: [(px + mx, py + my) for px, py in pts]  # noqa: E731
        ego_pts = off(box_polygon(st.x, st.y, st.yaw, m.length / 2, m.width / 2, s))
        tc, tr = world_to_map(target.x, target.y, s)
        ec, er = world_to_map(st.x, st.y, s)
        pygame.draw.line(self.screen, AMBER, (ec + mx, er + my), (tc + mx, tr + my), 1)
        pygame.draw.polygon(self.screen, EGO, ego_pts)
        pygame.draw.polygon(self.screen, (255, 255, 255), ego_pts, 2)
        nose = off(box_polygon(st.x + math.cos(st.yaw) * m.length * 0.35,
                               st.y + math.sin(st.yaw) * m.length * 0.35, st.yaw,
                               m.length * 0.12, m.width * 0.45, s))
        pygame.draw.polygon(self.screen, (255, 255, 255), nose)
        pygame.draw.rect(self.screen, DIM, (mx - 1, my - 1, mw + 2, mh + 2), 1)
        # goal and progress text under the map
        y = my + mh + 14
        self._blit_text(viewfmt.goal_line(r), (x, y), 34, TEXT)
        y += 34
        if r.in_success_window:
            hold = min(r.hold_s, HOLD_TIME_S)
            self._blit_text(f"in the slot: hold still {hold:.1f} / {HOLD_TIME_S:.0f} s", (x, y),
                            24, GREEN)
            self._bar((x + 300, y + 2, sw - 332, 16), hold, 0.0, HOLD_TIME_S, GREEN)
        else:
            self._blit_text(f"route time {r.sim_time_s:.1f} s", (x, y), 24, DIM)
        y += 30
        for split, done, total in viewfmt.split_progress(status):
            self._blit_text(f"{split} {done}/{total}", (x, y), 24, TEXT)
            self._bar((x + 130, y + 3, sw - 162, 14), viewfmt.fraction(done, total), 0.0, 1.0,
                      ACCENT)
            y += 24
        y += 6
        self._blit_text(f"routes this run {status.routes_this_run}   discarded attempts "
                        f"{status.discarded_attempts}", (x, y), 22, DIM)
        self._blit_text(f"render {viewfmt.render_line(status)}", (x, y + 22), 22, DIM)
        state = viewfmt.state_label(status)
        self._blit_fit(f"{state}   elapsed {viewfmt.format_duration(status.elapsed_s)}   "
                       f"ETA {viewfmt.eta_text(status)}", (x, sh - 30), 22, sw - 32,
                       AMBER if status.quit_requested else DIM)
