"""Real route files for the data-tool tests, recorded the way ``parking-collect`` records them.

:func:`record_route` runs the collector's own code path, not a copy of it: one
:class:`collector.session.RouteSession` (the episode runner, its judge and the collector's
recorder hook, expert labels on) driven by the automatic expert
(:class:`controls.expert.driver.ExpertDriver`) in the real pybullet world, then, for the sensors,
:func:`collector.dataset.rerender.render_route`, which is what the collector's render queue
runs on a ``drive_only`` file. A parked route is ``drive_only`` until rendered, ``complete``
after.

A route cut short (``max_frames``) is one the collector itself keeps: an attempt with a
time limit of ``max_frames`` control ticks and ``keep_failed`` on ends on the time limit
and is finalised with the outcome ``"TR"`` (as ``--keep-failed`` keeps a failed drive).

    from tests.routes_fixture import record_route
    record_route(tmp_path / "r.h5", seed=1, slot_id="2-4", max_frames=17)

The session-wide routes most tests share are in tests/conftest.py (``recorded_routes``).
"""

from __future__ import annotations

from pathlib import Path

from collector.dataset.rerender import render_route
from collector.pacing import PacingConfig
from collector.session import RouteEnd, RouteResult, RouteRules, RouteSession
from collector.status import Requests, StatusBoard
from controls.expert.driver import ExpertDriver
from scenarios.core import lot
from scenarios.core.clock import CONTROL_HZ, PHYSICS_HZ
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.scene import generate_scene

SMALL_SIZE = (64, 48)  # px of every camera: small and fast; the schema allows any H x W


class RecordError(RuntimeError):
    """The collector did not keep the route (the expert gave up): the test cannot go on."""


def record_route(path: Path, seed: int = 1, slot_id: str = "2-4", offset: float = -8.0,
                 max_frames: int | None = None, sensors: bool = True, split: str = "train",
                 preset: str = "fixture", image_size: tuple[int, int] = SMALL_SIZE,
                 renderer: str = "auto", weather: int = 0, agents: int = 0) -> Path:
    """Drive and record one route at ``path`` with the collector; returns ``path``.

    ``max_frames`` None drives until the judge says parked (the collector's default
    route); else the route is the first ``max_frames`` frames, kept as a failed ("TR")
    route. ``sensors`` False leaves the file ``drive_only``, as the collector does before
    its render worker has run. ``agents``: how many moving agents the task asks for
    (scenarios.core.agents.for_task).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    spec = TaskSpec(f"{preset}-{seed}-{slot_id}", preset, split, seed, slot_id, weather,
                     "flexible", lot.start_pose(slot_id, offset), agents=agents)
    if max_frames is None:
        rules = RouteRules(max_attempts=1)
    else:
        rules = RouteRules(time_limit_s=(max_frames - 1) / CONTROL_HZ, max_attempts=1,
                           keep_failed=True)
    meta = {"route_id": spec.route_id, "preset": preset, "split": split, "driver": "auto",
            "driver_name": "auto", "image_size": "x".join(map(str, image_size)),
            "shard": "1/1"}
    session = RouteSession(spec, generate_scene(seed, slot_id, weather), path, ExpertDriver(),
                           rules=rules, loop=PacingConfig(PHYSICS_HZ, paced=False),
                           board=StatusBoard(), requests=Requests(), meta=meta,
                           renderer=renderer)
    result: RouteResult = session.run()
    want = RouteEnd.PARKED if max_frames is None else RouteEnd.KEPT_FAILED
    if result.end is not want or result.path is None:
        raise RecordError(f"{spec.route_id}: the collector did not keep the route "
                          f"({result.end.value}: {'; '.join(result.reasons)})")
    if sensors:
        render_route(path, renderer=renderer)
    return path


def collect(out: Path, schedule_path: Path, limit: int, image_size=(48, 36),
            renderer: str = "tiny"):
    """One :class:`collector.collect.Collection` run of the schedule file with the expert
    (flat out, sensors rendered inline): what ``parking-collect --driver expert`` does."""
    from collector.collect import Collection, CollectionConfig
    from scenarios.tasks.custom import load_custom_schedule

    cfg = CollectionConfig(out=out, driver_name="auto", paced=False, limit=limit,
                           render_workers=0, image_size=image_size, renderer=renderer)
    c = Collection(load_custom_schedule(schedule_path), cfg)
    c.prepare()
    return c.run(ExpertDriver())
