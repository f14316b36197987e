"""Drive a route from an arbitrary state in the kinematic model, judged like the closed-loop
test: the one episode runner (:class:`scenarios.sim.episode.EpisodeRunner`) in a
:class:`scenarios.sim.kinematic.KinematicWorld`, as :func:`simulate_route`.

``driver="label"`` drives with :meth:`Expert.label` (re-plans from wherever the car is);
``driver="act"`` with today's :meth:`Expert.act` (one plan from the start pose, made as if
the car stood there), the recovery benchmark's baseline.
"""

from __future__ import annotations

import time

import numpy as np

from controls.expert.driver import Expert, ExpertDriver
from controls.expert.planner import PlanningError
from controls.expert.simulate import (OUT_OF_LOT_S, SimulatedRoute, _Record, _Task,
                                      judged_route)
from scenarios.core import lot
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.sim.kinematic import KinematicWorld
from scenarios.core.scene import SceneSpec
from scenarios.core.vehicle import VehicleParams, VehicleState

RECOVERY_TIME_S = 45.0  # s, episode limit from a recovery start


def simulate_from_state(scene_spec: SceneSpec, target_slot: str, state: VehicleState,
                        style: str = "gen2", speed_limit_kmh: float | None = 7.5,
                        params: VehicleParams = VehicleParams(),
                        max_time: float = RECOVERY_TIME_S, driver: str = "label",
                        expert: Expert | None = None, world=None,
                        manoeuvre: str = lot.REVERSE_IN) -> tuple[SimulatedRoute, Expert, float]:
    """Run one episode from ``state``; returns (result, expert, plan seconds).

    ``world``: None drives in a fresh :class:`KinematicWorld` (box collisions); a
    :class:`scenarios.sim.world.ParkingWorld` of the same scene drives in pybullet (its
    collisions by object), reused across calls.

    ``expert`` defaults to one whose route starts at ``state``'s pose. Plan seconds:
    ``label``: its first re-plan (0 if the car never left the expert's own plan);
    ``act``: ``Expert.plan()``.
    """
    if driver not in ("label", "act"):
        raise ValueError(f"driver must be 'label' or 'act', got {driver!r}")
    start = lot.Pose2D(state.x, state.y, state.yaw)
    if expert is None:
        expert = Expert(scene_spec, target_slot, start, style, speed_limit_kmh, params,
                        manoeuvre=manoeuvre)
    plan_s = 0.0
    if driver == "act":
        t0 = time.perf_counter()
        try:
            expert.plan()
        except PlanningError as e:
            traj = np.array([(0.0, state.x, state.y, state.yaw, state.v)])
            return SimulatedRoute(None, traj, message=str(e)), expert, \
                time.perf_counter() - t0
        plan_s = time.perf_counter() - t0
    if world is None:
        world = KinematicWorld(scene_spec, params)
    if hasattr(world, "set_state"):
        world.set_state(state)  # the runner starts from this state, not a start pose
    else:
        world.state = state
    rec = _Record(state)
    task = _Task(target_slot, start, style, speed_limit_kmh, expert.manoeuvre)
    runner = EpisodeRunner(world, task, ExpertDriver(expert=expert, label=driver == "label"),
                           EpisodeRules(time_limit_s=max_time, out_of_lot_s=OUT_OF_LOT_S),
                           hooks=[rec], reset_world=False)
    result = judged_route(runner.run(), rec)
    if driver == "label" and expert.replans:
        plan_s = expert.replans[0].seconds
    return result, expert, plan_s
