"""``parking-data video``: one MP4 per route to watch a recorded drive.

Each video frame is one recorded frame (10 Hz, so the video plays in real time at 10 fps):

    +-----------+-----------+----------------+
    |  front    |  left     |                |
    +-----------+-----------+   top view:    |
    |  right    |  rear     |   trajectory   |
    +-----------+-----------+   so far, ego  |
    | HUD: time, speed, gear, throttle / brake / steer, target distance |
    +------------------------------------------------------------------+

Written with OpenCV's ``VideoWriter`` (``mp4v``). A drive-only route (no sensors yet) gets
grey camera tiles that say so. The top view is the window's map: the
same projection and shapes (:mod:`scenarios.render.lotmap`: column 1 left, row 1 at the top).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from collector.dataset.routefile import CAMERA_NAMES, RouteFile, RouteFileError, list_routes
from scenarios.tools.cliutil import atomic_write
from scenarios.render.lotmap import (MAP_X, agent_shapes, box_corners_world, heading_marker,
                              lot_shapes, map_size, rect_to_map, route_agents, world_to_map)

FPS = 10.0
FOURCC = "mp4v"
TILE_W, TILE_H = 320, 240  # each camera tile
HUD_H = 64
MAP_H = 2 * TILE_H  # the top view is as tall as the camera grid

# BGR colours (OpenCV)
BG = (30, 26, 24)
ASPHALT = (94, 90, 88)
ROAD = (66, 63, 62)
GRASS = (58, 92, 70)
PAINT = (230, 236, 236)
KERB = (170, 175, 175)
TARGET = (90, 190, 40)
TRAIL = (40, 180, 240)
EGO = (220, 140, 40)
TEXT = (238, 234, 232)
DIM = (166, 156, 150)
RED = (60, 60, 225)
GREEN = (110, 200, 60)
MAP_COLOURS = {"road": ROAD, "lot": ASPHALT, "target": TARGET, "paint": PAINT, "kerb": KERB}


class VideoError(RuntimeError):
    """A route cannot be made into a video (one line)."""


@dataclass
class VideoResult:
    written: list[Path] = field(default_factory=list)
    failed: list[tuple[Path, str]] = field(default_factory=list)
    n_frames: int = 0


def _map_geometry():
    """(px per m, even width) of the video's map: the window's map, MAP_H pixels high."""
    px = MAP_H / (MAP_X[1] - MAP_X[0])
    w = int(round(map_size(px)[0])) // 2 * 2
    return px, w


def _to_map(x, y, px):
    c, r = world_to_map(x, y, px)
    return int(round(c)), int(round(r))


def _poly(points, px) -> np.ndarray:
    return np.array([_to_map(cx, cy, px) for cx, cy in points], np.int32)


def _box(x, y, yaw, hl, hw, px) -> np.ndarray:
    return _poly(box_corners_world(x, y, yaw, hl, hw), px)


def top_view_background(scene: dict, target_slot: str, agents=()) -> np.ndarray:
    """The static lot (BGR): grass, road, asphalt, slot paint, kerbs, parked cars, target
    (less a parked car one of the route's moving ``agents`` replaces: it is drawn moving)."""
    px, w = _map_geometry()
    img = np.full((MAP_H, w, 3), GRASS, np.uint8)
    try:
        from scenarios.core.scene import SceneSpec

        parked = SceneSpec.from_dict(scene).parked
    except (KeyError, TypeError, ValueError):
        parked = ()
    for sh in lot_shapes(parked, target_slot, agents=agents):
        _draw_shape(img, sh, px)
    return img


def _draw_shape(img: np.ndarray, sh, px: float) -> None:
    """One lotmap Shape into the BGR map ``img``."""
    import cv2

    if sh.kind == "rect":
        c0, r0, c1, r1 = (int(round(v)) for v in rect_to_map(sh.points[0], px))
        cv2.rectangle(img, (c0, r0), (c1, r1), MAP_COLOURS[sh.layer], -1)
    elif sh.kind == "line":
        a, b = (_to_map(x, y, px) for x, y in sh.points)
        cv2.line(img, a, b, MAP_COLOURS[sh.layer], sh.width)
    elif sh.kind == "circle":  # a pedestrian in its colour (a streetlight is not drawn)
        if sh.colour is not None:
            c = _to_map(*sh.points[0], px)
            r = max(4, int(round(sh.radius_m * px)))
            _heading(img, sh, px)
            cv2.circle(img, c, r, tuple(int(255 * v) for v in reversed(sh.colour)), -1,
                       cv2.LINE_AA)
            cv2.circle(img, c, r, (255, 255, 255), 1, cv2.LINE_AA)
    elif sh.colour is not None:  # a car, in its colour (BGR), outlined
        pts = _poly(sh.points, px)
        cv2.fillPoly(img, [pts], tuple(int(255 * c) for c in reversed(sh.colour)))
        edge = (255, 255, 255) if sh.layer == "agent_car" else (20, 20, 20)
        cv2.polylines(img, [pts], True, edge, 1)
        _heading(img, sh, px)
    else:
        cv2.fillPoly(img, [_poly(sh.points, px)], MAP_COLOURS[sh.layer])


def _heading(img, sh, px: float) -> None:
    """A moving agent's heading (scenarios.render.lotmap.heading_marker), in white."""
    import cv2

    marker = heading_marker(sh)
    if len(marker) == 2:
        cv2.line(img, *(_to_map(x, y, px) for x, y in marker), (255, 255, 255), 2,
                 cv2.LINE_AA)
    elif marker:  # black on a light car, so a white moving car keeps a visible nose
        light = sh.colour is not None and sum(sh.colour) / 3 > 0.6
        cv2.fillPoly(img, [_poly(marker, px)], (20, 20, 20) if light else (255, 255, 255))


def draw_top_view(bg: np.ndarray, poses: np.ndarray, k: int, agents=(),
                  agent_poses=None) -> np.ndarray:
    """``bg`` with the trajectory up to frame ``k``, the moving ``agents`` at
    ``agent_poses[k]`` (the route file's ``agents``, if it has any) and the ego at frame k."""
    import cv2

    px, _ = _map_geometry()
    img = bg.copy()
    if len(agents) and agent_poses is not None:
        for sh in agent_shapes(agents, agent_poses[k]):
            _draw_shape(img, sh, px)
    pts = np.array([_to_map(x, y, px) for x, y in poses[:k + 1, :2]], np.int32)
    if len(pts) > 1:
        cv2.polylines(img, [pts], False, TRAIL, 2, cv2.LINE_AA)
    x, y, yaw = poses[k, 0], poses[k, 1], poses[k, 5]
    ego = _box(x, y, yaw, 4.69 / 2, 1.85 / 2, px)
    cv2.fillPoly(img, [ego], EGO)
    cv2.polylines(img, [ego], True, (255, 255, 255), 1, cv2.LINE_AA)
    nose = _box(x + math.cos(yaw) * 1.6, y + math.sin(yaw) * 1.6, yaw, 0.5, 0.8, px)
    cv2.fillPoly(img, [nose], (255, 255, 255))
    return img


def _label(img, text, org, scale=0.55, colour=TEXT, thick=1, box=False):
    """``text`` with a dark halo (``box``: on a dark box, for labels over camera images).

    The halo is the same text at the same thickness, shifted a pixel each way: OpenCV's
    glyph advance grows with the thickness, so a thicker dark copy drifts right of the
    light text along the string and shows as ghost glyphs beside it."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    if box:
        (w, h), base = cv2.getTextSize(text, font, scale, thick)
        x, y = org
        cv2.rectangle(img, (x - 4, y - h - 4), (x + w + 4, y + base + 2), (20, 20, 20), -1)
    for dx, dy in ((-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)):
        cv2.putText(img, text, (org[0] + dx, org[1] + dy), font, scale, (0, 0, 0), thick,
                    cv2.LINE_AA)
    cv2.putText(img, text, org, font, scale, colour, thick, cv2.LINE_AA)


def _bar(img, x, y, w, h, value, lo, hi, colour, centred=False):
    import cv2

    cv2.rectangle(img, (x, y), (x + w, y + h), (60, 56, 52), -1)
    f = (min(max(value, lo), hi) - lo) / (hi - lo)
    end = x + int(f * w)
    if centred:
        mid = x + w // 2
        cv2.rectangle(img, (min(mid, end), y), (max(mid, end), y + h), colour, -1)
        cv2.line(img, (mid, y - 2), (mid, y + h + 2), DIM, 1)
    else:
        cv2.rectangle(img, (x, y), (end, y + h), colour, -1)
    cv2.rectangle(img, (x, y), (x + w, y + h), DIM, 1)


def draw_hud(width: int, fr: dict, k: int, route_id: str, n: int) -> np.ndarray:
    img = np.full((HUD_H, width, 3), BG, np.uint8)
    speed = float(fr["speed_kmh"][k])
    gear = int(fr["gear"][k])
    thr, brk, steer = (float(v) for v in fr["command"][k, :3])
    tx, ty = fr["target_world"][k, :2]
    dist = math.hypot(tx - fr["pose"][k, 0], ty - fr["pose"][k, 1])
    _label(img, f"{speed:4.1f} km/h", (12, 42), 1.0, TEXT, 2)
    _label(img, "R" if gear < 0 else "D", (190, 42), 1.1, (40, 180, 240) if gear < 0 else GREEN, 2)
    x = 240
    bw = max(80, (width - x - 350) // 3 - 20)
    for i, (name, v, lo, hi, col, c) in enumerate((("throttle", thr, 0, 0.5, GREEN, False),
                                                   ("brake", brk, 0, 1, RED, False),
                                                   ("steer", steer, -0.7, 0.7, EGO, True))):
        bx = x + i * (bw + 20)
        _label(img, f"{name} {v:+.1f}" if c else f"{name} {v:.1f}", (bx, 22), 0.5)
        _bar(img, bx, 32, bw, 14, v, lo, hi, col, c)
    _label(img, f"{route_id}", (width - 320, 22), 0.5, DIM)
    _label(img, f"t {float(fr['time'][k]):5.1f} s  frame {k + 1}/{n}  goal {dist:4.1f} m",
           (width - 320, 48), 0.5, TEXT)
    return img


def route_frames(path: str | os.PathLike):
    """Yield the video's BGR frames of one route (one per recorded frame)."""
    import cv2

    with RouteFile(path) as rf:
        fr = rf.load_frames()
        n = rf.n_frames
        if n == 0:
            raise VideoError(f"{path}: the route has no frames")
        a = rf.attrs
        route_id = str(a.get("route_id", Path(path).stem))
        rs = rf.route_spec
        slot = str(rs.get("target_slot") or rf.scene_spec.get("target_slot"))
        agents, agent_poses = route_agents(rf)
        bg = top_view_background(rf.scene_spec, slot, agents)
        cams = [rf.camera(c).rgb for c in CAMERA_NAMES] if rf.has_sensors else None
        blank = np.full((TILE_H, TILE_W, 3), (70, 70, 70), np.uint8)
        _label(blank, "no sensors (drive_only)", (40, TILE_H // 2), 0.6, DIM)
        for k in range(n):
            tiles = []
            for i, name in enumerate(CAMERA_NAMES):
                if cams is None:
                    t = blank.copy()
                else:
                    t = cv2.resize(cams[i][k], (TILE_W, TILE_H), interpolation=cv2.INTER_AREA)
                    t = np.ascontiguousarray(t[..., ::-1])  # RGB -> BGR
                _label(t, name, (8, 20), box=True)  # readable on a pale sky
                tiles.append(t)
            grid = np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])])
            top = draw_top_view(bg, fr["pose"], k, agents, agent_poses)
            upper = np.hstack([grid, top])
            yield np.vstack([upper, draw_hud(upper.shape[1], fr, k, route_id, n)])


def frame_size() -> tuple[int, int]:
    """(width, height) of every video frame."""
    _, w = _map_geometry()
    return 2 * TILE_W + w, 2 * TILE_H + HUD_H


def write_video(path: str | os.PathLike, out: str | os.PathLike | None = None) -> tuple[Path, int]:
    """Write one route's MP4; returns (path written, frames). Raises VideoError."""
    import cv2

    path = Path(path)
    out = Path(out) if out else path.with_suffix(".mp4")
    if out.suffix.lower() != ".mp4":
        raise VideoError(f"{out}: the output must be a .mp4 file")
    out.parent.mkdir(parents=True, exist_ok=True)
    size = frame_size()
    n = 0

    def write(tmp: Path) -> None:
        nonlocal n
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*FOURCC), FPS, size)
        if not writer.isOpened():
            raise VideoError(f"{out}: OpenCV cannot open an {FOURCC} video writer here")
        try:
            for img in route_frames(path):
                assert (img.shape[1], img.shape[0]) == size
                writer.write(img)
                n += 1
        except RouteFileError as exc:
            raise VideoError(str(exc)) from None
        finally:
            writer.release()
        if n == 0:
            raise VideoError(f"{path}: no frames to write")

    atomic_write(out, write, suffix=".partial.mp4")  # the writer takes the format from it
    return out, n


def _progress(i: int, total: int, name: str, stream=None) -> None:
    stream = stream or sys.stderr
    width = 30
    filled = int(width * i / max(total, 1))
    stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {i}/{total} {name[:40]:40s}")
    if i == total:
        stream.write("\n")
    stream.flush()


def video_dataset(folder: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                  progress=_progress) -> VideoResult:
    folder = Path(folder)
    out_dir = Path(out_dir) if out_dir else folder / "videos"
    bad: list = []
    paths = list_routes(folder, include_drive_only=True, unreadable=bad)
    res = VideoResult()
    res.failed += [(p, f"not a readable route file ({why})") for p, why in bad]
    if not paths and not bad:
        raise VideoError(f"{folder}: no route files (*.h5) found")
    for i, p in enumerate(paths):
        progress(i, len(paths), p.name)
        try:
            out, n = write_video(p, out_dir / (p.stem + ".mp4"))
            res.written.append(out)
            res.n_frames += n
        except (VideoError, RouteFileError, OSError) as exc:
            res.failed.append((p, str(exc)))
    progress(len(paths), len(paths), "done")
    return res
