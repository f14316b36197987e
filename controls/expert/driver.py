"""The automatic expert driver: plans once, then tracks at 10 Hz with the true ego state.

:class:`Expert` is the planner and tracker; :class:`ExpertDriver` puts it behind the episode
runner's driver interface (scenarios.sim.episode). Both live here so that the expert's own
kinematic check (controls/expert/simulate.py) needs nothing of controls.drivers, which
imports this module only when the expert is chosen.
"""

from __future__ import annotations

import numpy as np

from controls.command import Command
from controls.expert.planner import Plan, PlanningError, plan_route
from controls.expert.styles import ExpertStyle, get_style
from controls.expert.tracker import Speeds, Tracker, TrackerConfig
from scenarios.core import lot
from scenarios.core.clock import TICKS_PER_CONTROL
from scenarios.core.types import CannotDrive, Decision, Observation
from scenarios.core.scene import SceneSpec, obstacle_boxes, obstacles
from scenarios.core.vehicle import VehicleParams, VehicleState

SPEED_MARGIN = 0.97  # stay this fraction under the route's speed limit


def style_speeds(style: ExpertStyle, speed_limit_kmh: float | None) -> Speeds:
    cap = float("inf") if speed_limit_kmh is None else speed_limit_kmh * SPEED_MARGIN
    return Speeds(*(min(v, cap) / 3.6 for v in (style.forward_speed_kmh, style.turn_speed_kmh,
                                                style.straight_speed_kmh,
                                                style.creep_speed_kmh)))


class Expert:
    """Parks ``target_slot`` from ``start_pose`` reversing in, nose to the aisle (or as
    ``manoeuvre`` says: nose-in, forwards).

    A perpendicular reverse-in is planned by :func:`plan_route` (the paper's manoeuvre in the
    style's shapes); a nose-in and a parallel slot by the re-planner's search from the start
    (controls/expert/search.py: hybrid A* with Reeds-Shepp, its gear changes are the
    multi-point corrections of a tight gap), with its last straight driven forwards for a
    nose-in and a short reverse one into a parallel bay.

    ``act(state, t)`` must be called every 0.1 s with the true ego state; it returns a command
    already on the paper's grid. ``done`` turns True once the car stands in the slot; from
    then on it holds the brake in reverse gear. Same inputs -> same commands (no clock, no RNG:
    ``t`` is accepted for the driver interface and not used).
    """

    def __init__(self, scene_spec: SceneSpec, target_slot: str, start_pose: lot.Pose2D,
                 style: str = "gen2", speed_limit_kmh: float | None = 7.5,
                 params: VehicleParams = VehicleParams(), config: TrackerConfig = TrackerConfig(),
                 manoeuvre: str = lot.REVERSE_IN):
        if speed_limit_kmh is not None and speed_limit_kmh <= 0:
            raise ValueError("speed_limit_kmh must be positive or None")
        self.scene = scene_spec
        self.slot = lot.slot(target_slot)
        self.manoeuvre = manoeuvre
        self.goal = self.slot.goal_for(manoeuvre)
        self.parking = lot.ParkingKind.for_slot(target_slot, manoeuvre)
        self.start = start_pose
        self.style = get_style(style)
        self.speed_limit_kmh = speed_limit_kmh
        self.params = params
        self.config = config
        self.speeds = style_speeds(self.style, speed_limit_kmh)
        self._plan: Plan | None = None
        self._tracker: Tracker | None = None
        self._presteer: list[Command] = []
        self._labeller = None
        self._yielder = None  # controls.expert.yielding.Yielder, once agents are seen

    def plan(self) -> Plan:
        """The checked manoeuvre (computed once). Raises PlanningError if none fits."""
        if self._plan is None and self.parking.is_parallel:
            from controls.expert.parallel import plan_parallel

            self._plan = plan_parallel(self.replanner(), VehicleState(
                self.start.x, self.start.y, self.start.yaw))
        if self._plan is None and self.parking is lot.ParkingKind.NOSE_IN:
            self._plan = self.replanner().plan(
                VehicleState(self.start.x, self.start.y, self.start.yaw), fast_path=False)
        if self._plan is None:
            self._plan = plan_route(obstacle_boxes(obstacles(self.scene)), self.start,
                                    self.slot.goal, self.style, self.params, self.speeds,
                                    self.config)
        return self._plan

    def replanner(self):
        """A re-planner to this expert's goal (its rasters are kept between plans)."""
        from controls.expert.search import Replanner

        return Replanner(obstacle_boxes(obstacles(self.scene)), self.goal, self.style,
                         self.params, self.speeds, self.config, self.parking)

    def act(self, state: VehicleState, t: float = 0.0, world=None) -> Command:
        """The tracker's command; with a ``world`` that has moving agents, held back (a
        brake) while one will enter the car's corridor (controls/expert/yielding.py)."""
        if self._tracker is None:
            self._tracker = Tracker(list(self.plan().legs), self.params, self.speeds,
                                    self.config)
            # a searched plan (nose-in, parallel) may first turn the standing car's wheels,
            # as its check drove it; the paper's start plans have none
            self._presteer = list(self.plan().presteer)
        if self._presteer:
            return self._presteer.pop(0)
        cmd = self._tracker.command(state)
        agents = getattr(world, "agents", ()) if world is not None else ()
        if not agents:
            return cmd
        if self._yielder is None:
            from controls.expert.yielding import Yielder

            self._yielder = Yielder(self.params, self.speeds)
        cmd = self._yielder.hold(state, self._tracker, cmd, agents, world.time)
        route = self.replan_around(self._yielder, state, agents, world.time)
        if route is not None:
            self._tracker = Tracker(list(route.legs), self.params, self.speeds, self.config)
            self._presteer = list(route.presteer)
        return cmd

    def replan_around(self, yielder, state: VehicleState, agents, t: float):
        """A plan from ``state`` around the agents that have blocked the standing car for
        long (``yielder.blockers``), or None (none due, or none found: tried again later)."""
        boxes = yielder.blockers(agents, t)
        if boxes is None:
            return None
        from controls.expert.search import Replanner

        obs = np.vstack([obstacle_boxes(obstacles(self.scene)), boxes])
        try:
            route = Replanner(obs, self.goal, self.style, self.params, self.speeds,
                              self.config, self.parking).plan(state)
        except PlanningError:
            yielder.replanned(False, t)
            return None
        yielder.replanned(True, t)
        return route

    @property
    def yields(self) -> int:
        """How many times ``act`` held back for an agent (a stretch of held decisions)."""
        return 0 if self._yielder is None else self._yielder.yields

    @property
    def yielded_to(self) -> list[str]:
        """The agent each of ``act``'s yields was for, in order."""
        return [] if self._yielder is None else list(self._yielder.yielded_to)

    def label(self, state: VehicleState, world=None) -> Command:
        """The command the expert would give now from ``state`` (any pose, any driver).

        Keeps its own plan and tracker (``act`` is not disturbed); re-plans once the state has
        left the plan's tube (see controls/expert/label.py for the tolerances). Call it every
        0.1 s. On the expert's own route it equals ``act``. With a ``world`` that has moving
        agents it yields as ``act`` does (its own observer).
        """
        if self._labeller is None:
            from controls.expert.label import Labeller

            self._labeller = Labeller(self)
        return self._labeller.label(state, world)

    @property
    def replans(self) -> list:
        """The label's re-plans so far (controls.expert.label.Replan: time, source, pose)."""
        return [] if self._labeller is None else list(self._labeller.replans)

    @property
    def done(self) -> bool:
        return self._tracker is not None and self._tracker.done

    def reset(self) -> None:
        """Back to the start of the route (the plan is kept)."""
        self._tracker = None
        self._labeller = None
        self._yielder = None


class ExpertDriver:
    """The automatic expert: plans at reset, decides at 10 Hz on the true state."""

    name = "expert"
    ticks_per_act = TICKS_PER_CONTROL
    uses_pygame = False

    def __init__(self, style: str | None = None, expert: Expert | None = None,
                 label: bool = False) -> None:
        self.style = style  # None: the route's own style
        self.expert = expert  # a prebuilt Expert (kept across resets), or None
        self._prebuilt = expert is not None
        # label: drive by Expert.label (re-plans from wherever the car is) instead of act
        # (tracks the plan made at the start pose)
        self.label = label

    def connect(self) -> None: ...

    def close(self) -> None: ...

    def reset(self, task, world) -> None:
        if not self._prebuilt:
            self.expert = Expert(world.spec, task.target_slot, task.start_pose,
                                 style=self.style or task.style,
                                 speed_limit_kmh=task.speed_limit_kmh, params=world.params,
                                 manoeuvre=getattr(task, "manoeuvre", lot.REVERSE_IN))

        if self.label:
            return  # label plans from the state it is asked about
        try:
            self.expert.plan()
        except PlanningError as e:
            raise CannotDrive(str(e)) from None

    def act(self, obs: Observation) -> Decision:
        if self.label:
            cmd = self.expert.label(obs.state, obs.world)
        else:
            cmd = self.expert.act(obs.state, obs.t, obs.world)
        return Decision(cmd, cmd)  # the expert's command is already on the grid

    @property
    def yields(self) -> int:
        """Yields to moving agents this episode (the label's when driving by the label)."""
        if self.expert is None:
            return 0
        if self.label:
            lab = self.expert._labeller
            return 0 if lab is None or lab.yielder is None else lab.yielder.yields
        return self.expert.yields

    @property
    def yielded_to(self) -> list[str]:
        if self.expert is None:
            return []
        if self.label:
            lab = self.expert._labeller
            return [] if lab is None or lab.yielder is None else list(lab.yielder.yielded_to)
        return self.expert.yielded_to
