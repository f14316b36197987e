"""The automatic expert driver: plans once, then tracks at 10 Hz with the true ego state.

:class:`Expert` is the planner and tracker; :class:`ExpertDriver` puts it behind the episode
runner's driver interface (scenarios.episode). Both live here so that the expert's own
kinematic check (controls/expert/simulate.py) needs nothing of controls.drivers, which
imports this module only when the expert is chosen.
"""

from __future__ import annotations

from controls.command import Command
from controls.expert.planner import Plan, PlanningError, plan_route
from controls.expert.styles import ExpertStyle, get_style
from controls.expert.tracker import Speeds, Tracker, TrackerConfig
from scenarios import lot
from scenarios.clock import TICKS_PER_CONTROL
from scenarios.episode import CannotDrive, Decision, Observation
from scenarios.kinematic import obstacle_array
from scenarios.scene import SceneSpec, obstacles
from scenarios.vehicle import VehicleParams, VehicleState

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
        self.final_gear = lot.final_gear(manoeuvre)
        self.parallel = self.slot.kind == lot.PARALLEL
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

    def plan(self) -> Plan:
        """The checked manoeuvre (computed once). Raises PlanningError if none fits."""
        if self._plan is None and self.parallel:
            from controls.expert.search import plan_parallel

            self._plan = plan_parallel(self.replanner(), VehicleState(
                self.start.x, self.start.y, self.start.yaw))
        if self._plan is None and self.manoeuvre != lot.REVERSE_IN:
            self._plan = self.replanner().plan(
                VehicleState(self.start.x, self.start.y, self.start.yaw), fast_path=False)
        if self._plan is None:
            self._plan = plan_route(obstacle_array(obstacles(self.scene)), self.start,
                                    self.slot.goal, self.style, self.params, self.speeds,
                                    self.config)
        return self._plan

    def replanner(self):
        """A re-planner to this expert's goal (its rasters are kept between plans)."""
        from controls.expert.search import Replanner

        return Replanner(obstacle_array(obstacles(self.scene)), self.goal, self.style,
                         self.params, self.speeds, self.config, self.final_gear, self.parallel)

    def act(self, state: VehicleState, t: float = 0.0) -> Command:
        if self._tracker is None:
            self._tracker = Tracker(list(self.plan().legs), self.params, self.speeds,
                                    self.config)
            # a searched plan (nose-in, parallel) may first turn the standing car's wheels,
            # as its check drove it; the paper's start plans have none
            self._presteer = list(self.plan().presteer)
        if self._presteer:
            return self._presteer.pop(0)
        return self._tracker.command(state)

    def label(self, state: VehicleState) -> Command:
        """The command the expert would give now from ``state`` (any pose, any driver).

        Keeps its own plan and tracker (``act`` is not disturbed); re-plans once the state has
        left the plan's tube (see controls/expert/label.py for the tolerances). Call it every
        0.1 s. On the expert's own route it equals ``act``.
        """
        if self._labeller is None:
            from controls.expert.label import Labeller

            self._labeller = Labeller(self)
        return self._labeller.label(state)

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
            cmd = self.expert.label(obs.state)
        else:
            cmd = self.expert.act(obs.state, obs.t)
        return Decision(cmd, cmd)  # the expert's command is already on the grid
