"""``parking-data view ROUTE.h5 [--save FILE.rrd]``: one route in Rerun.

Everything is on the ``frame`` timeline (the route's frame index; ``time`` holds the
route's seconds beside it). The entities (docs/interop.md, "The Rerun view"):

    cameras                        static: the camera classes' annotation context
    cameras/<cam>/rgb              per frame: the camera image (JPEG, quality 90)
    cameras/<cam>/depth            per frame: depth, metres (float16 as recorded)
    cameras/<cam>/classes          per frame: the class of every pixel (segmentation)
    bev                            static: the BEV classes' annotation context
    bev/classes                    per frame: the BEV ground truth
    top/lot                        static: road, lot, slot lines, kerbs, parked cars
    top/target                     static: the target slot
    top/path                       static: the car's whole path
    top/car                        per frame: the car's footprint
    top/agents                     per frame: the moving agents in the lot (routes with agents)
    plots/command/<c>              per frame: throttle, brake, steer, reverse as applied
    plots/label/<c>                the expert's label, on the frames that have one
    plots/speed_kmh, plots/driver  per frame: speed; who drove (0 human, 1 expert, 2 model)

The top view uses the window's map projection (:func:`scenarios.render.lotmap.world_to_map` at
1 px per metre): the aisle runs across, column 1 of the lot on the left, row 1 on top.
A drive-only route (no sensors) has the top view and the plots only.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from collector.dataset.routefile import (BEV_CLASSES, CAMERA_NAMES, DEPTH_CLIP_M,
                                         RouteFile, RouteFileError)
from scenarios.render.lotmap import box_corners_world, lot_shapes, route_agents, target_box, world_to_map

APP_ID = "parking-route"
TIMELINE = "frame"
JPEG_QUALITY = 90
COMMANDS = ("throttle", "brake", "steer", "reverse")
EGO_HALF = (4.69 / 2, 1.85 / 2)  # the ego car's half length and width (m), as the video draws it
CLASS_COLOURS = {  # scenarios.sim.world.CLASS_NAMES, in order
    "sky": (135, 185, 235), "ground": (95, 120, 70), "road": (70, 70, 75),
    "marking": (240, 240, 230), "vehicle": (40, 90, 220), "ego": (230, 150, 40),
    "static": (150, 150, 150), "target_slot": (60, 200, 60), "pedestrian": (220, 40, 160)}
BEV_COLOURS = {"background": (20, 20, 20), "vehicle": (40, 90, 220),
               "target_slot": (60, 200, 60)}
LAYER_COLOURS = {"road": (66, 63, 62), "lot": (94, 90, 88), "target": (60, 200, 60),
                 "paint": (230, 236, 236), "kerb": (170, 175, 175), "car": (120, 140, 190),
                 "shadow": (40, 40, 40), "light": (200, 200, 120),
                 "agent_car": (230, 80, 40), "pedestrian": (220, 40, 160)}


class ViewError(RuntimeError):
    """The route cannot be shown (one line)."""


def _m(points) -> np.ndarray:
    """World (x, y) points -> the top view's (column, row) in metres."""
    return np.array([world_to_map(float(x), float(y), 1.0) for x, y in points])


def _closed(points) -> np.ndarray:
    p = _m(points)
    return np.vstack([p, p[:1]])


def _shape_strip(sh) -> np.ndarray | None:
    if sh.kind == "rect":
        x0, x1, y0, y1 = sh.points[0]
        return _closed([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    if sh.kind == "polygon":
        return _closed(sh.points)
    if sh.kind == "line":
        return _m(sh.points)
    if sh.kind == "circle":
        (cx, cy), r = sh.points[0], sh.radius_m
        a = np.linspace(0, 2 * np.pi, 13)
        return _m(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
    return None


def _annotation(rr, names, colours):
    return rr.AnnotationContext([(i, n, colours.get(n, (200, 200, 200)))
                                 for i, n in enumerate(names)])


def _agent_strips(agents, poses) -> tuple[list[np.ndarray], list[str]]:
    strips, labels = [], []
    for a, (x, y, yaw, vis) in zip(agents, poses):
        if vis <= 0.5:
            continue
        hl, hw = float(a.get("half_length", 0.3)), float(a.get("half_width", 0.3))
        strips.append(_closed(box_corners_world(x, y, yaw, hl, hw)))
        labels.append(str(a.get("name", a.get("kind", "agent"))))
    return strips, labels


class _Log:
    """The recording stream with the entity paths logged so far (as Rerun names them:
    with a leading slash) and the route's frame and time indexes."""

    def __init__(self, rec, frames: np.ndarray, times: np.ndarray):
        self.rec, self.frames, self.times = rec, frames, times
        self.entities: set[str] = set()

    def static(self, path: str, value) -> None:
        self.rec.log(path, value, static=True)
        self.entities.add("/" + path)

    def at(self, i: int) -> None:
        self.rec.set_time(TIMELINE, sequence=i)
        self.rec.set_time("time", duration=float(self.times[i]))

    def columns(self, path: str, values, idx=None) -> None:
        import rerun as rr

        idx = self.frames if idx is None else idx
        self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=idx),
                                             rr.TimeColumn("time", duration=self.times[idx])],
                              columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
        self.entities.add("/" + path)


def log_route(rec, rf: RouteFile) -> dict:
    """Log the whole route into the recording stream ``rec``; returns what was logged:
    ``frames`` and ``entities`` (paths, as Rerun names them: with a leading slash)."""
    fr = rf.load_frames()
    n = rf.n_frames
    log = _Log(rec, np.arange(n), np.asarray(fr["time"], float))
    agents, poses = route_agents(rf)
    _log_top_view(log, rf, fr["pose"], agents)
    _log_frames(log, rf, fr["pose"], agents, poses)
    if n:
        _log_plots(log, fr)
    return {"frames": n, "entities": sorted(log.entities), "agents": len(agents)}


def _log_top_view(log: _Log, rf: RouteFile, pose: np.ndarray, agents) -> None:
    """The static top view: the lot, the target and the car's path."""
    import rerun as rr

    slot = str(rf.route_spec.get("target_slot", ""))
    try:
        from scenarios.core.scene import SceneSpec

        parked = SceneSpec.from_dict(rf.scene_spec).parked
    except (KeyError, TypeError, ValueError):
        parked = ()
    strips, colours = [], []
    for sh in lot_shapes(parked, slot or None, agents=agents):
        if sh.layer == "target":
            continue
        s = _shape_strip(sh)
        if s is not None:
            strips.append(s)
            colours.append(LAYER_COLOURS.get(sh.layer, (200, 200, 200)))
    log.static("top/lot", rr.LineStrips2D(strips, colors=colours, radii=0.15, draw_order=1.0))
    if slot:
        try:
            log.static("top/target", rr.LineStrips2D(
                [_closed(box_corners_world(*target_box(slot)))],
                colors=[LAYER_COLOURS["target"]], radii=0.3, labels=[f"target {slot}"],
                draw_order=2.0))
        except ValueError:
            pass
    if len(pose):
        log.static("top/path", rr.LineStrips2D([_m(pose[:, :2])], colors=[(40, 180, 240)],
                                               radii=0.25, draw_order=3.0))


def _log_frames(log: _Log, rf: RouteFile, pose: np.ndarray, agents, poses) -> None:
    """Per frame: the car and the agents on the top view, the cameras and the BEV."""
    import rerun as rr

    rec = log.rec
    cams = {c: rf.camera(c) for c in CAMERA_NAMES} if rf.has_sensors else {}
    bev = rf.bev if rf.has_sensors else None
    if cams:
        log.static("cameras", _annotation(rr, _class_names(), CLASS_COLOURS))
        log.static("bev", _annotation(rr, BEV_CLASSES, BEV_COLOURS))
    for i in range(len(log.frames)):
        log.at(i)
        x, y, yaw = float(pose[i, 0]), float(pose[i, 1]), float(pose[i, 5])
        rec.log("top/car", rr.LineStrips2D([_closed(box_corners_world(x, y, yaw, *EGO_HALF))],
                                           colors=[(230, 150, 40)], radii=0.25,
                                           draw_order=5.0))
        if len(agents):
            s, labels = _agent_strips(agents, poses[i])
            rec.log("top/agents", rr.LineStrips2D(s, labels=labels, radii=0.08,
                                                  colors=[LAYER_COLOURS["agent_car"]] * len(s),
                                                  draw_order=4.0))
        for cam, data in cams.items():
            rec.log(f"cameras/{cam}/rgb", rr.Image(data.rgb[i]).compress(JPEG_QUALITY))
            rec.log(f"cameras/{cam}/depth", rr.DepthImage(data.depth[i], meter=1.0,
                                                          depth_range=(0.0, DEPTH_CLIP_M)))
            rec.log(f"cameras/{cam}/classes", rr.SegmentationImage(data.classes[i]))
        if bev is not None:
            rec.log("bev/classes", rr.SegmentationImage(bev[i]))
    log.entities.add("/top/car")
    if len(agents):
        log.entities.add("/top/agents")
    for cam in cams:
        log.entities |= {f"/cameras/{cam}/rgb", f"/cameras/{cam}/depth",
                         f"/cameras/{cam}/classes"}
    if bev is not None:
        log.entities.add("/bev/classes")


def _log_plots(log: _Log, fr: dict) -> None:
    """The commands, the known labels, the speed and who drove, as plots."""
    for k, name in enumerate(COMMANDS):
        log.columns(f"plots/command/{name}", fr["command"][:, k])
    known = np.flatnonzero(~np.isnan(fr["label"][:, :4]).any(axis=1))
    if known.size:
        for k, name in enumerate(COMMANDS):
            log.columns(f"plots/label/{name}", fr["label"][known, k], known)
    log.columns("plots/speed_kmh", fr["speed_kmh"])
    log.columns("plots/driver", fr["driver"])


def _class_names() -> tuple[str, ...]:
    from scenarios.sim.world import CLASS_NAMES

    return CLASS_NAMES


def view_route(path: str | os.PathLike, save: str | os.PathLike | None = None) -> dict:
    """Show the route in a spawned Rerun viewer, or write it to ``save`` (.rrd)."""
    from collector.dataset.lerobot_format import require

    require("rerun")
    import rerun as rr

    path = Path(path)
    try:
        rf = RouteFile(path)
    except RouteFileError as exc:
        raise ViewError(str(exc)) from None
    with rf:
        rec = rr.RecordingStream(APP_ID, recording_id=str(rf.attrs.get("route_id", path.stem)))
        if save is not None:
            Path(save).parent.mkdir(parents=True, exist_ok=True)
            rec.save(str(save))
        else:
            try:
                rec.spawn()
            except Exception as exc:  # noqa: BLE001 - no viewer binary or no display
                raise ViewError(f"cannot open Rerun's viewer ({exc}); write a recording "
                                "with --save FILE.rrd and open it with `rerun FILE.rrd`") from None
        try:
            rec.send_blueprint(layout(rf.has_sensors))
            summary = log_route(rec, rf)
        except (KeyError, OSError) as exc:
            raise ViewError(f"{path}: {exc}") from None
        finally:
            rec.flush()
            if save is not None:
                rec.disconnect()
    return summary


def layout(has_sensors: bool):
    """The viewer's default layout: the four cameras over the top view and the BEV on the
    left, the commands and labels, and the speed, on the right (a drive-only route: the top
    view and the plots)."""
    import rerun.blueprint as rrb

    top = rrb.Spatial2DView(origin="/top", name="top view", background=[30, 30, 30])
    plots = rrb.Vertical(rrb.TimeSeriesView(origin="/plots/command", name="commands"),
                         rrb.TimeSeriesView(origin="/plots/label", name="expert labels"),
                         rrb.TimeSeriesView(origin="/plots/speed_kmh", name="speed km/h"))
    if not has_sensors:
        return rrb.Blueprint(rrb.Horizontal(top, plots, column_shares=[3, 2]),
                             collapse_panels=True)
    cams = rrb.Grid(*[rrb.Spatial2DView(origin=f"/cameras/{c}", contents=["$origin/rgb"],
                                        name=c) for c in CAMERA_NAMES], grid_columns=2)
    below = rrb.Horizontal(top, rrb.Spatial2DView(origin="/bev", name="BEV"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(cams, below, row_shares=[3, 2]), plots,
                                        column_shares=[3, 2]), collapse_panels=True)


def read_recording(path: str | os.PathLike) -> dict[str, set[int]]:
    """Entity path -> the ``frame`` values logged to it (static entities: an empty set),
    read back with Rerun's own RRD reader (``rerun.chunk.RrdReader``)."""
    from rerun.chunk import RrdReader

    out: dict[str, set[int]] = {}
    for ch in RrdReader(path).store().stream():
        frames = out.setdefault(ch.entity_path, set())
        if TIMELINE in ch.timeline_names:
            col = ch.to_record_batch().column(TIMELINE)
            frames.update(int(v) for v in col.to_pylist() if v is not None)
    return out
