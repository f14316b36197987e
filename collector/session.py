"""One route's life cycle: attempts from the start pose until the car is parked.

An attempt records every third physics tick (10 Hz) into a :class:`RouteWriter`
(``<route>.h5.partial``). It ends

- **parked**: stopped (:func:`scenarios.goal.is_stopped`: no throttle, ~0 speed, reverse
  gear) inside the target slot's success window for more than ``HOLD_TIME_S`` -> the file
  is finalised (atomic rename, status ``drive_only`` until its sensors are rendered);
- **restarted**: collision, the driver's restart button, or the attempt's time limit -> the
  partial file is removed, the attempt counted as discarded, and the car goes back to the
  start pose (``max_attempts`` bounds the tries; 0 = no bound);
- **skipped** (dashboard key) or **quit** (window closed): discarded, the run moves on or ends.

Pauses: the pause key or request freezes the world (no physics, no frames). A lost
controller gives FULL_BRAKE; the car brakes to a stop (those braking frames are recorded,
they are real driving) and then the route pauses until ``CONTROLLER_BACK``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from collector.drivers import Driver, ExpertDriver
from collector.loop import LoopConfig, LoopStats, run_fixed_rate
from collector.routefile import RouteWriter
from collector.status import Requests, StatusBoard
from controls.command import ControlEvent
from controls.device import DeviceReading
from scenarios import goal, lot
from scenarios.geometry import pose_in_frame
from scenarios.routes import RouteSpec
from scenarios.scene import SceneSpec
from scenarios.vehicle import VehicleParams
from scenarios.world import ParkingWorld

PHYSICS_HZ = 30
RECORD_EVERY = 3  # physics ticks per recorded frame (10 Hz)


@dataclass(frozen=True)
class RouteRules:
    time_limit_s: float = 60.0  # sim seconds per attempt
    max_attempts: int = 0  # give the route up after this many attempts; 0 = never
    hold_s: float = goal.HOLD_TIME_S  # s stopped in the success window to count as parked

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError("time limit must be positive (seconds)")
        if self.max_attempts < 0:
            raise ValueError("max attempts must be >= 0 (0 = no bound)")
        if self.hold_s < 0:
            raise ValueError("hold time must be >= 0")


class Outcome(enum.Enum):
    PARKED = "parked"
    SKIPPED = "skipped"  # skip request
    GAVE_UP = "gave_up"  # max_attempts reached, or the expert has no plan
    QUIT = "quit"  # window closed: stop now


@dataclass
class RouteResult:
    outcome: Outcome
    path: Path | None = None  # the finished (drive_only) file when parked
    n_frames: int = 0
    attempts: int = 0
    discarded: int = 0
    reasons: list[str] = field(default_factory=list)  # why each discarded attempt ended
    position_error_m: float | None = None
    orientation_error_deg: float | None = None
    park_time_s: float | None = None  # sim time when the car came to rest in the slot
    quit_after: bool = False  # the driver asked to stop after this route
    loop: LoopStats = field(default_factory=LoopStats)


def target_frames(spec: RouteSpec, x: float, y: float, yaw: float):
    """The target slot's goal pose in the world and in the ego frame."""
    g = lot.slot(spec.target_slot).goal
    return (g.x, g.y, g.yaw), pose_in_frame(g.x, g.y, g.yaw, x, y, yaw)


class _Attempt:
    """Mutable per-attempt state of the tick function."""

    def __init__(self) -> None:
        self.physics_ticks = 0
        self.end: str | None = None  # "parked" | "collision ..." | "restart" | ...
        self.hold_since: float | None = None
        self.user_paused = False
        self.lost = False
        self.just_back = False
        self.reading: DeviceReading | None = None
        self.error: goal.ParkingError | None = None


class RouteSession:
    """Drives one route until it is parked, skipped, given up or quit."""

    def __init__(self, spec: RouteSpec, scene: SceneSpec, path: Path, driver: Driver, *,
                 rules: RouteRules, loop: LoopConfig, board: StatusBoard, requests: Requests,
                 meta: dict[str, Any], window=None, pump_events: bool = False,
                 on_event=None, on_frame=None, renderer: str = "auto") -> None:
        self.spec = spec
        self.scene = scene
        self.path = Path(path)
        self.driver = driver
        self.rules = rules
        self.loop = loop
        self.board = board
        self.requests = requests
        self.meta = meta
        self.window = window
        self.pump_events = pump_events or driver.uses_pygame or window is not None
        self.on_event = on_event or (lambda line: None)
        self.on_frame = on_frame  # callable(dict of the recorded fields), for tests and tools
        self.renderer = renderer  # the driver's view's renderer (the window's world)
        self.params = VehicleParams(speed_limit_kmh=spec.speed_limit_kmh)
        self.dt = self.params.dt
        self.quit_after = False
        self.quit_now = False
        self.skip = False

    # -------------------------------------------------------------- the route
    def run(self) -> RouteResult:
        result = RouteResult(Outcome.GAVE_UP)
        renderer = self.renderer if self.window is not None else "tiny"  # headless: no renders
        with ParkingWorld(self.scene, self.params, renderer=renderer) as world:
            while True:
                result.attempts += 1
                self.driver.begin_attempt(self.spec, self.scene, self.params)
                if isinstance(self.driver, ExpertDriver):
                    problem = self.driver.plan_problem()
                    if problem:
                        result.reasons.append(f"no plan: {problem}")
                        result.discarded += 1
                        break
                self.board.update_route(attempt=result.attempts, discarded=result.discarded,
                                        paused=False, controller_lost=False, message="drive",
                                        final_position_error_m=None,
                                        final_orientation_error_deg=None, final_time_s=None)
                end, writer_frames, att, stats = self._attempt(world, result.attempts)
                result.loop.merge(stats)
                if end == "parked":
                    result.outcome = Outcome.PARKED
                    result.path = self.path
                    result.n_frames = writer_frames
                    e = att.error
                    result.position_error_m = e.distance
                    result.orientation_error_deg = e.yaw_deg
                    result.park_time_s = att.hold_since
                    self.board.update_route(final_position_error_m=e.distance,
                                            final_orientation_error_deg=e.yaw_deg,
                                            final_time_s=att.hold_since, message="parked")
                    break
                result.discarded += 1
                result.reasons.append(end)
                self.board.update(discarded_attempts=self.board.get().discarded_attempts + 1)
                self.board.update_route(discarded=result.discarded)
                if end in ("skip", "quit"):
                    result.outcome = Outcome.SKIPPED if end == "skip" else Outcome.QUIT
                    break
                self.on_event(f"{self.spec.route_id}: attempt {result.attempts} discarded "
                              f"({end})")
                if self.rules.max_attempts and result.attempts >= self.rules.max_attempts:
                    result.outcome = Outcome.GAVE_UP
                    break
        result.quit_after = self.quit_after
        return result

    # -------------------------------------------------------------- one attempt
    def _attempt(self, world: ParkingWorld, attempt: int):
        spec, rules = self.spec, self.rules
        world.reset(spec.start_pose)
        att = _Attempt()
        meta = {**self.meta, "attempt": attempt, "discarded_attempts": attempt - 1}
        writer = RouteWriter(self.path, self.scene.to_json(), spec.to_json(), meta)
        pg = None
        if self.pump_events:
            import pygame as pg

        def tick(k: int) -> bool:
            events = pg.event.get() if pg is not None else []
            if self.window is not None and self.window.handle_window_events(events):
                att.end = "quit"
                self.quit_now = True
                return False
            self._take_requests(att)
            if att.end:
                return False
            state = world.state
            reading = self.driver.read(events, att.physics_ticks, k * self.dt, state)
            att.reading = reading
            for ev in reading.events:
                if ev is ControlEvent.RESTART_ROUTE:
                    att.end = "restart"
                elif ev is ControlEvent.PAUSE:
                    att.user_paused = not att.user_paused
                elif ev is ControlEvent.QUIT_AFTER_ROUTE:
                    self.quit_after = True
                elif ev is ControlEvent.CONTROLLER_LOST:
                    att.lost = True
                    self.on_event(f"{spec.route_id}: controller lost, braking; plug it back in")
                elif ev is ControlEvent.CONTROLLER_BACK:
                    att.lost = False
                    att.just_back = True
                    self.on_event(f"{spec.route_id}: controller back, driving on")
            if att.end:
                return False
            # a reconnected pad reads "at rest" until its first input: resume a tick later,
            # with the first command read from the pad's fresh state
            frozen = (att.user_paused or att.just_back
                      or (att.lost and state.speed_kmh < goal.STOPPED_SPEED_KMH))
            att.just_back = False
            if not frozen:
                cmd = reading.command
                if att.physics_ticks % RECORD_EVERY == 0:
                    self._record(writer, world, reading)
                res = world.step(cmd)
                att.physics_ticks += 1
                s = res.state
                if res.collided:
                    att.end = f"collision with {res.collisions[0].name}"
                    return False
                err = goal.parking_error(s.x, s.y, s.yaw, spec.target_slot)
                if (goal.is_stopped(s.speed_kmh, cmd.throttle, cmd.reverse)
                        and goal.SUCCESS_WINDOW.contains(err)):
                    if att.hold_since is None:
                        att.hold_since = world.time
                    att.error = err
                    if world.time - att.hold_since > rules.hold_s:
                        att.end = "parked"
                else:
                    att.hold_since = None
                if att.end is None and world.time >= rules.time_limit_s:
                    att.end = f"time limit {rules.time_limit_s:g} s"
            if k % RECORD_EVERY == 0 or att.end:
                self._show(world, att, frozen, writer.n_frames)
            return att.end is None

        try:
            stats = run_fixed_rate(tick, self.loop)
            if att.end == "parked" and writer.n_frames > 0:
                writer.finalize()
                return "parked", writer.n_frames, att, stats
            writer.discard()
            return att.end or "stopped", 0, att, stats
        except BaseException:
            writer.discard()
            raise

    def _take_requests(self, att: _Attempt) -> None:
        for req in self.requests.take():
            if req == "pause":
                att.user_paused = not att.user_paused
                self.board.update(paused=att.user_paused)
            elif req == "skip":
                att.end = "skip"
            elif req == "quit":
                self.quit_after = True
                self.board.update(quit_requested=True)

    def _record(self, writer: RouteWriter, world: ParkingWorld, reading: DeviceReading) -> None:
        s = world.state
        m = world.ego_measurements()
        tw, te = target_frames(self.spec, s.x, s.y, s.yaw)
        frame = dict(time=world.time, pose=m["pose"], velocity=m["velocity"],
                     speed_kmh=m["speed_kmh"], accel=m["accel"], yaw_rate=m["yaw_rate"],
                     raw_input=reading.raw.as_tuple(), command=reading.command.as_tuple(),
                     gear=-1 if reading.command.reverse else 1, target_world=tw,
                     target_ego=te, collision=False)
        writer.add_frame(**frame)
        if self.on_frame is not None:
            self.on_frame(frame)

    def _show(self, world: ParkingWorld, att: _Attempt, frozen: bool, n_frames: int) -> None:
        s = world.state
        cmd = att.reading.command if att.reading is not None else None
        g = lot.slot(self.spec.target_slot).goal
        _, (ex, ey, eyaw) = target_frames(self.spec, s.x, s.y, s.yaw)
        message = ("controller lost: plug it back in" if att.lost else
                   "paused" if att.user_paused else
                   "hold still" if att.hold_since is not None else "drive")
        status = self.board.update_route(
            sim_time_s=world.time, speed_kmh=s.speed_kmh,
            gear=-1 if (cmd is not None and cmd.reverse) else 1,
            throttle=cmd.throttle if cmd else 0.0, brake=cmd.brake if cmd else 0.0,
            steer=cmd.steer if cmd else 0.0,
            goal_distance_m=math.hypot(g.x - s.x, g.y - s.y),
            goal_angle_deg=math.degrees(lot.wrap_angle(s.yaw - g.yaw)),
            in_success_window=att.hold_since is not None,
            hold_s=(world.time - att.hold_since) if att.hold_since is not None else 0.0,
            paused=frozen, controller_lost=att.lost, message=message, frames=n_frames)
        if self.window is not None:
            self.window.draw(world, status)
