"""The schema check of a route file (:func:`validate_route_file`): root attributes,
frame fields and their shapes, the moving agents, the sensors; one line per problem.
``parking-data verify`` adds the checksum and the content checks on top."""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from collector.dataset.routefile import (AGENTS, BEV_RES_M, BEV_SIZE, CAMERA_FIELDS,
                                         CAMERA_NAMES, DRIVER_CODES, DRIVER_NAMES,
                                         FRAME_FIELDS, NAN_OK_FIELDS, PARTIAL_SUFFIX,
                                         READABLE_VERSIONS, RENDERING_SUFFIX, STATUS_COMPLETE,
                                         STATUSES, TAKEOVER_END, TAKEOVER_START, V1_FIELDS)
from scenarios.core.goal import Outcome

# --------------------------------------------------------------------------------------
# validation and listing
# --------------------------------------------------------------------------------------
ROOT_ATTRS = ("schema_version", "route_id", "preset", "split", "driver", "status",
              "scene_spec", "route_spec", "hz", "n_frames", "created", "camera_names")


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def validate_route_file(path: str | os.PathLike, require_complete: bool = False) -> list[str]:
    """Problems with a route file, one line each; empty when the file follows the schema."""
    path = Path(path)
    if path.name.endswith((PARTIAL_SUFFIX, RENDERING_SUFFIX)):
        return [f"unfinished file ({path.suffix}), not a route"]
    if not path.is_file():
        return ["file does not exist"]
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        return [f"not a readable HDF5 file ({exc})"]
    problems: list[str] = []
    with h5:
        a = h5.attrs
        for k in ROOT_ATTRS:
            if k not in a:
                problems.append(f"root attribute {k} missing")
        if problems:
            return problems
        version = int(a["schema_version"])
        if version not in READABLE_VERSIONS:
            problems.append(f"schema_version {a['schema_version']} not one of "
                            f"{READABLE_VERSIONS}")
            return problems
        outcome = str(a.get("outcome", Outcome.TSR))
        if outcome not in set(Outcome):
            problems.append(f"outcome {outcome!r} not one of {', '.join(Outcome)}")
        status = str(a["status"])
        if status not in STATUSES:
            problems.append(f"status {status!r} not one of {STATUSES}")
        for k in ("scene_spec", "route_spec"):
            try:
                json.loads(a[k])
            except (TypeError, json.JSONDecodeError):
                problems.append(f"{k} is not JSON")
        n = int(a["n_frames"])
        if "frames" not in h5:
            return problems + ["group /frames missing"]
        g = h5["frames"]
        fields = {k: v for k, v in FRAME_FIELDS.items() if version > 1 or k in V1_FIELDS}
        for name, (dtype, shape) in fields.items():
            if name not in g:
                problems.append(f"/frames/{name} missing")
                continue
            ds = g[name]
            if ds.shape != (n, *shape):
                problems.append(f"/frames/{name} shape {ds.shape} != {(n, *shape)}")
            elif np.dtype(ds.dtype) != np.dtype(dtype):
                problems.append(f"/frames/{name} dtype {ds.dtype} != {dtype}")
        if problems:
            return problems
        if n:
            t = g["time"][()]
            if np.any(np.diff(t) <= 0):
                problems.append("/frames/time is not strictly increasing")
            for name in fields:
                v = g[name][()]
                if name in NAN_OK_FIELDS:
                    v = v[~np.isnan(v)]
                if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
                    problems.append(f"/frames/{name} holds NaN or inf")
            pose, tw, te = g["pose"][()], g["target_world"][()], g["target_ego"][()]
            c, s = np.cos(pose[:, 5]), np.sin(pose[:, 5])
            dx, dy = tw[:, 0] - pose[:, 0], tw[:, 1] - pose[:, 1]
            ex, ey = c * dx + s * dy, -s * dx + c * dy
            eyaw = _wrap(tw[:, 2] - pose[:, 5])
            err = max(np.abs(ex - te[:, 0]).max(), np.abs(ey - te[:, 1]).max())
            if err > 0.01 or np.abs(_wrap(eyaw - te[:, 2])).max() > 1e-3:
                problems.append("/frames/target_ego disagrees with target_world and pose")
            if version > 1:
                problems += _v2_frame_problems(g)
        problems += _agent_problems(h5, n)
        if status == STATUS_COMPLETE or require_complete:
            problems += _validate_sensors(h5, n)
    return problems


AGENT_KEYS = ("name", "kind", "half_length", "half_width", "height")
AGENT_LIMIT_M = 1000.0  # |x|, |y| of a visible agent: the lot is some 60 m across


def _agent_problems(h5, n: int) -> list[str]:
    """The moving agents: the attribute and the dataset together, one pose row per frame
    and agent, finite where the agent is visible, visible 0 or 1."""
    has_attr, has_ds = "agents_json" in h5.attrs, AGENTS in h5
    if not has_attr and not has_ds:
        return []
    if has_attr != has_ds:
        return ["/agents and the agents_json attribute come together: one is missing"]
    try:
        agents = json.loads(h5.attrs["agents_json"])
    except (TypeError, json.JSONDecodeError):
        return ["agents_json is not JSON"]
    if not isinstance(agents, list) or not all(
            isinstance(a, dict) and all(k in a for k in AGENT_KEYS) for a in agents):
        return [f"agents_json must be a list of agents with {', '.join(AGENT_KEYS)}"]
    ds = h5[AGENTS]
    if not isinstance(ds, h5py.Dataset):
        return ["/agents is a group, not the (frames, agents, 4) dataset of agent poses"]
    if np.dtype(ds.dtype) != np.dtype("f8"):  # an int16 yaw of -1.5708 reads back as -1
        return [f"/agents dtype {ds.dtype} != f8"]
    if ds.shape != (n, len(agents), 4):
        return [f"/agents shape {ds.shape} != {(n, len(agents), 4)} (frames, agents, "
                "x y yaw visible): an agent pose is missing"]
    v = ds[()]
    vis = v[..., 3]
    out = []
    if not np.all(np.isin(vis, (0.0, 1.0))):
        out.append("/agents visible column holds values other than 0 and 1")
    bad = ~np.isfinite(v[..., :3]).all(axis=-1) & (vis == 1.0)
    if bad.any():
        out.append(f"/agents holds NaN or inf for a visible agent at "
                   f"{int(bad.any(axis=1).sum())} frame(s)")
    with np.errstate(invalid="ignore"):
        far = (np.abs(v[..., :2]) > AGENT_LIMIT_M).any(axis=-1) & (vis == 1.0)
        yaw = (np.abs(v[..., 2]) > 2 * np.pi + 1e-6) & (vis == 1.0)
    if far.any():
        out.append(f"/agents puts a visible agent more than {AGENT_LIMIT_M:g} m from the lot "
                   f"at {int(far.any(axis=1).sum())} frame(s)")
    if yaw.any():
        out.append(f"/agents yaw outside [-2 pi, 2 pi] rad at {int(yaw.any(axis=1).sum())} "
                   "frame(s)")
    return out


def _v2_frame_problems(g) -> list[str]:
    """Checks of the version-2 frame fields (codes known, whole label rows or none)."""
    out = []
    drv = g["driver"][()]
    bad = np.flatnonzero(~np.isin(drv, list(DRIVER_NAMES)))
    if bad.size:
        out.append(f"/frames/driver holds unknown codes at {bad.size} frame(s), first frame "
                   f"{int(bad[0])}: {int(drv[bad[0]])} (known: {DRIVER_CODES})")
    ev = g["takeover_event"][()]
    bad = np.flatnonzero((ev < 0) | (ev > TAKEOVER_START | TAKEOVER_END))
    if bad.size:
        out.append(f"/frames/takeover_event outside 0..3 at {bad.size} frame(s)")
    take = g["takeover"][()]
    bad = np.flatnonzero(take & (drv != DRIVER_CODES["human"]))
    if bad.size:
        out.append(f"/frames/takeover set on a frame the human did not drive at {bad.size} "
                   f"frame(s), first frame {int(bad[0])}")
    lab = np.isnan(g["label"][()])
    bad = np.flatnonzero(lab.any(axis=1) != lab.all(axis=1))
    if bad.size:
        out.append(f"/frames/label partly NaN at {bad.size} frame(s), first frame {int(bad[0])}")
    return out


def _validate_sensors(h5: h5py.File, n: int) -> list[str]:
    if "sensors" not in h5:
        return ["/sensors missing for a complete route"]
    g = h5["sensors"]
    out = []
    for name, shape in (("intrinsics", (4, 3, 3)), ("extrinsics", (4, 4, 4))):
        if name not in g or not isinstance(g[name], h5py.Dataset) or g[name].shape != shape:
            out.append(f"/sensors/{name} missing or not {shape}")
        elif not np.isfinite(g[name][()]).all():  # a camera pose of inf renders nothing
            out.append(f"/sensors/{name} holds NaN or inf: the camera geometry is not finite")
    hw = None
    for cam in CAMERA_NAMES:
        if cam not in g:
            out.append(f"/sensors/{cam} missing")
            continue
        for f, dtype in CAMERA_FIELDS.items():
            if f not in g[cam]:
                out.append(f"/sensors/{cam}/{f} missing")
                continue
            ds = g[cam][f]
            if ds.shape[0] != n:
                out.append(f"/sensors/{cam}/{f} has {ds.shape[0]} frames, route has {n}")
            if np.dtype(ds.dtype) != np.dtype(dtype):
                out.append(f"/sensors/{cam}/{f} dtype {ds.dtype} != {dtype}")
            hw = hw or ds.shape[1:3]
            if ds.shape[1:3] != hw:
                out.append(f"/sensors/{cam}/{f} image size {ds.shape[1:3]} != {hw}")
    res = float(g.attrs.get("bev_res_m", BEV_RES_M))
    side = int(round(BEV_SIZE * BEV_RES_M / res)) if res > 0 else BEV_SIZE
    if "bev" not in g or g["bev"].shape != (n, side, side):
        out.append(f"/sensors/bev missing or not {(n, side, side)} (cells of {res:g} m)")
    return out
