"""A recorded route's sensors drawn again from its states alone (scenarios/render/replay.py):
no world, no pybullet imported, equal to the sensors the collector recorded with it.

The route is a real expert drive with moving agents (the leaving car among them, so a
parked car is hidden), recorded by the real collector and rendered by its render step
(collector.dataset.rerender.render_route, a pybullet world and its camera rig); the
replay runs in a fresh process that must never import pybullet.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

gl = pytest.importorskip("scenarios.render.gl")
if not gl.gl_available():
    pytest.skip(f"no GL context here: {gl.gl_error()}", allow_module_level=True)

REPLAY = """
import dataclasses
import sys
import numpy as np
from collector.dataset.rerender import REPLAY_GRID_S, replay_agents
from collector.dataset.routefile import CAMERA_NAMES, RouteFile
from scenarios.core.agents import poses_at
from scenarios.core.drawing import EgoPose
from scenarios.core.scene import SceneSpec
from scenarios.render.profiles import profile_of
from scenarios.render.replay import StateRenderer

with RouteFile(sys.argv[1]) as rf:
    spec = SceneSpec.from_dict(rf.scene_spec)
    pose = rf.frames["pose"][()]
    agents = replay_agents(rf.agents, rf.agent_poses())
    profile = profile_of(rf.attrs)
    if profile.crop == 0:  # the full rig at the file's image size
        w, h = (int(v) for v in str(rf.attrs["image_size"]).split("x"))
        profile = dataclasses.replace(profile, width=w, height=h)
    rec = {name: rf.camera(name) for name in CAMERA_NAMES}
    bev_rec = rf.bev[()]
    n, differ, checked = len(pose), [], 0
    with StateRenderer(spec, profile.render_cameras(), agents) as r:
        for i in range(n):
            ego = EgoPose(float(pose[i, 0]), float(pose[i, 1]), float(pose[i, 5]))
            at = poses_at(agents, i * REPLAY_GRID_S)  # what the render step's world held
            views = r.render(ego, at)
            arrays = [np.stack([getattr(views[c], f) for c in CAMERA_NAMES])
                      for f in ("rgb", "depth", "classes")]
            rgb, depth, classes = profile.reduce(*arrays)
            for k, c in enumerate(CAMERA_NAMES):
                for f, mine in (("rgb", rgb[k]), ("depth", depth[k]), ("classes", classes[k])):
                    got = getattr(rec[c], f)[i]
                    if not np.array_equal(mine.astype(got.dtype), got):
                        differ.append(f"frame {i} {c} {f}")
                    checked += 1
            if not np.array_equal(r.bev(ego, at, block=profile.bev_block), bev_rec[i]):
                differ.append(f"frame {i} bev")
            checked += 1
        hidden = len(r.moment(ego, at).hidden)
print("RESULT", n, checked, hidden, len(agents), "pybullet" in sys.modules, differ[:5])
"""


@pytest.fixture(scope="module")
def agents_route(tmp_path_factory):
    """12 frames of a real expert drive with 4 moving agents, rendered by the collector."""
    from tests.routes_fixture import record_route

    return record_route(tmp_path_factory.mktemp("replay") / "agents.h5", seed=1,
                        slot_id="2-4", max_frames=12, agents=4)


def test_a_recorded_route_renders_again_from_its_states_with_no_pybullet(agents_route):
    env = dict(os.environ, PYTHONPATH=str(ROOT), EGL_PLATFORM="surfaceless")
    out = subprocess.run([sys.executable, "-c", REPLAY, str(agents_route)], env=env,
                         capture_output=True, text=True, timeout=300)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT")]
    assert line, out.stderr[-3000:]
    n, checked, hidden, n_agents, pybullet, differ = line[0].split(maxsplit=6)[1:]
    assert int(n) == 12 and int(checked) == 12 * 13
    assert int(n_agents) == 4 and int(hidden) == 1  # the leaving car's parked twin
    assert pybullet == "False", "the replay imported pybullet"
    assert differ == "[]", f"replayed sensors differ from the recorded ones: {differ}"


def test_the_replay_draws_what_it_is_told(agents_route):
    """Not a copy of the file: another pose draws another image, and without the agents
    the leaving car's parked twin is drawn again."""
    import numpy as np

    from collector.dataset.rerender import replay_agents
    from collector.dataset.routefile import RouteFile
    from scenarios.core.drawing import VEHICLE, EgoPose
    from scenarios.core.scene import SceneSpec
    from scenarios.render.cameras import CAMERAS
    from scenarios.render.replay import StateRenderer

    with RouteFile(agents_route) as rf:
        spec = SceneSpec.from_dict(rf.scene_spec)
        p = rf.frames["pose"][0]
        agents = replay_agents(rf.agents, rf.agent_poses())
    ego = EgoPose(float(p[0]), float(p[1]), float(p[5]))
    with StateRenderer(spec, CAMERAS[:1]) as r:
        a = r.render(ego)["front"]
        b = r.render(EgoPose(ego.x, ego.y, ego.yaw + 0.3))["front"]
        assert not np.array_equal(a.rgb, b.rgb)
        plain = int((a.classes == VEHICLE).sum())
        r.set_agents(agents)
        assert len(r.moment(ego).hidden) == 1
        assert r.bev(ego).shape == (200, 200)
    assert plain > 0
