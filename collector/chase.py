"""The chase view's line of sight: the streetlight poles that stand between the window's
chase camera and the car, faded out of the view.

The chase camera sits behind and above the car (collector/window.py, ``CHASE_CAMERA``).
A streetlight pole between the two hides a band of the car, full height, exactly at the
end of a park beside a lamp. As chase cameras in games and simulators do (they pull in or
fade what is in the way), every frame the poles nearer the camera than the car whose image
overlaps the car's are left out of the render (``GLScene.render_cameras(hide=...)``) and
the window draws a translucent ghost in their place, so the driver still sees where the
pole stands. Only poles: a parked car between camera and car stays drawn (the camera at
5 m looks over it, and the driver must see it), and nothing is faded out of the recorded
cameras.

:func:`hidden_fraction` is the measure the tests hold the view to: the share of the car's
pixels (the renderer's class image, class ``ego``) that the scene hides, against the car
drawn alone at the same pose.
"""

from __future__ import annotations

import math

import numpy as np

from scenarios.render.cameras import CameraSpec, project_points

EGO_CLASS = 5  # scenarios.sim.world.CLASS_NAMES.index("ego")
CAMERA_CLEARANCE_M = 0.5  # m: a pole this close to the camera is faded (it fills the view)
GHOST_MARGIN_M = 0.05  # m added to a pole's radius for the overlap test (the lamp's bracket)


def _ego_box(world, pose) -> np.ndarray:
    """The 8 corners (world frame) of the ego's box at ``pose``."""
    m = world.ego_model
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    pts = []
    for lx in (-m.length / 2, m.length / 2):
        for ly in (-m.width / 2, m.width / 2):
            for z in (0.0, m.height):
                pts.append((pose.x + c * lx - s * ly, pose.y + s * lx + c * ly, z))
    return np.array(pts)


def _pole_outline(x: float, y: float, radius: float, height: float, eye) -> np.ndarray:
    """The 4 corners (world frame) of a pole's silhouette seen from ``eye``: its axis from
    the ground to the top, widened by ``radius`` across the line of sight."""
    dx, dy = x - eye[0], y - eye[1]
    d = math.hypot(dx, dy) or 1.0
    lx, ly = -dy / d * radius, dx / d * radius
    return np.array([(x - lx, y - ly, 0.0), (x + lx, y + ly, 0.0),
                     (x + lx, y + ly, height), (x - lx, y - ly, height)])


def occluders(world, cam: CameraSpec, pose) -> list[tuple[int, np.ndarray]]:
    """The poles between ``cam`` (on the ego at ``pose``) and the car whose image overlaps
    the car's: [(body, (4, 2) image outline in ``cam``'s pixels)]."""
    box = project_points(_ego_box(world, pose), cam, pose)
    if (box[:, 2] <= cam.near).any():
        return []
    u0, v0 = box[:, :2].min(axis=0)
    u1, v1 = box[:, :2].max(axis=0)
    car_depth = float(box[:, 2].min())
    eye = project_eye(cam, pose)
    out = []
    for body, ob in getattr(world, "body_obstacle", {}).items():
        if ob.kind != "pole":
            continue
        if math.hypot(ob.x - eye[0], ob.y - eye[1]) < ob.half_width + CAMERA_CLEARANCE_M:
            out.append((body, np.zeros((0, 2))))  # the camera stands in it: no ghost
            continue
        outline = project_points(_pole_outline(ob.x, ob.y, ob.half_width + GHOST_MARGIN_M,
                                               ob.height, eye), cam, pose)
        near = outline[:, 2] > cam.near
        if not near.any():
            continue  # behind the camera
        mid = project_points(np.array([[ob.x, ob.y, world.ego_model.height / 2]]), cam, pose)
        if mid[0, 2] >= car_depth:
            continue  # as far as the car or farther: it hides nothing of it
        uv = outline[near, :2] if near.all() else _clip_outline(ob, eye, cam, pose)
        if uv is None:
            continue
        pu0, pv0 = uv.min(axis=0)
        pu1, pv1 = uv.max(axis=0)
        if pu1 >= u0 and pu0 <= u1 and pv1 >= v0 and pv0 <= v1:
            out.append((body, uv))
    return out


def _clip_outline(ob, eye, cam: CameraSpec, pose) -> np.ndarray | None:
    """A pole's outline cut to the part of its height in front of the camera."""
    for h in np.linspace(ob.height, 0.5, 24):
        o = project_points(_pole_outline(ob.x, ob.y, ob.half_width + GHOST_MARGIN_M, float(h),
                                         eye), cam, pose)
        if (o[:, 2] > cam.near).all():
            return o[:, :2]
    return None


def project_eye(cam: CameraSpec, pose) -> tuple[float, float, float]:
    """The camera's position in the world frame."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return (pose.x + c * cam.x - s * cam.y, pose.y + s * cam.x + c * cam.y, cam.z)


def hidden_fraction(scene, world, cam: CameraSpec, pose, hide=()) -> tuple[float, int]:
    """(share of the car's pixels hidden, the car's pixels drawn alone) in ``cam`` at
    ``pose``, from the GL renderer's class image: the scene drawn with ``hide`` left out
    against the car drawn with every other body left out. (0.0, 0) when the car is not in
    the view at all."""
    everything = frozenset(int(b) for b in scene.chunk_body)
    moment = world.moment(pose)
    _, _, alone = scene.render_cameras((cam,), moment, False, lens=False, hide=everything)[0]
    _, _, seen = scene.render_cameras((cam,), moment, False, lens=False, hide=hide)[0]
    ref = int((alone == EGO_CLASS).sum())
    if ref == 0:
        return 0.0, 0
    return 1.0 - int((seen == EGO_CLASS).sum()) / ref, ref
