"""One route's life cycle: attempts from the start pose until the car is parked.

Each attempt is one episode of :class:`scenarios.sim.episode.EpisodeRunner` (the loop every
driver shares), paced by :func:`collector.pacing.run_fixed_rate`. A runner hook records
every control tick (10 Hz) into a :class:`RouteWriter` (``<route>.h5.partial``). The
episode judge (:class:`scenarios.core.goal.EpisodeJudge`, the closed-loop test's own) ends it:

- **parked** (TSR: stopped, in reverse, in the target slot's success window for more than
  ``hold_s``) -> the file is finalised (atomic rename, status ``drive_only`` until its
  sensors are rendered); a human driver then reviews it (``review_s``,
  :mod:`collector.review`): kept, or removed and the route driven again (counted as a
  discarded attempt and a review discard);
- **restarted**: a collision, the attempt's time limit, out of the lot for 10 s, parked
  in a wrong slot, or the driver's restart button -> the partial file is removed, the
  attempt counted as discarded, and the car goes back to the start pose (``max_attempts``
  bounds the tries; 0 = no bound). A stop in a failure window does not end an attempt
  here (the driver corrects and goes on); in the closed-loop test it does.
- **skipped** (dashboard key) or **quit** (window closed): discarded, the run moves on or ends.
- **kept failed** (``RouteRules.keep_failed``: a model drives and labels are on): an attempt
  that ends in any failure verdict (collision, time limit, wrong slot, outside the window,
  out of the lot) is finalised too, with the file's ``outcome`` attribute (a DAgger route: the states a policy gets wrong, with the expert's
  labels); the route is done.

Every frame records who drove (human, expert, model), the applied command, the takeover
flag and events, and the expert's label: a labelling :class:`controls.expert.Expert` built
for the attempt answers ``label(state)`` on the true state at every recorded frame, for
every driver (``RouteRules.labels``; off: NaN). A paced loop computes them beside itself,
in a worker process (collector/labels.py), and writes each when it comes; a parked or kept
attempt is finalised only once all its labels are written.

A person's attempt starts at their first input: until then the world stands still (no
physics, no frames, the attempt's clock at 0), and the wait is reported (the file's
``idle_s``, a log line), not recorded. The expert and a model start at once.

Stops: the "stop" request (Ctrl-C, SIGTERM, the dashboard closed) sets
``Requests.stopped``; the paced loop and the review screen wake on it, the attempt in
progress is dropped and the run ends.

Pauses: the pause key or request freezes the world (no physics, no frames). A lost
controller gives FULL_BRAKE; the car brakes to a stop (those braking frames are recorded,
they are real driving) and then the route pauses until ``CONTROLLER_BACK``.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from collector.labels import NO_LABEL, make_labels
from collector.pacing import PacingConfig, PacingStats, run_fixed_rate
from collector.dataset.routefile import DRIVER_CODES, TAKEOVER_END, TAKEOVER_START
from collector.dataset.routewriter import RouteWriter
from collector import viewfmt
from collector.status import Requests, StatusBoard
from controls.command import ControlEvent, is_input
from controls.drivers import DeviceDriver, driver_role
from scenarios.core import goal, lot
from scenarios.core.clock import TICKS_PER_CONTROL
from scenarios.sim.episode import START_HOLD_S, EndedBy, EpisodeRules, EpisodeRunner
from scenarios.core.types import CannotDrive, Decision
from scenarios.core.geometry import pose_in_frame
from scenarios.core.goal import Outcome
from scenarios.tasks.taskspec import TaskSpec
from scenarios.core.scene import SceneSpec
from scenarios.core.vehicle import VehicleParams
from scenarios.sim.world import ParkingWorld


@dataclass(frozen=True)
class RouteRules:
    time_limit_s: float = 60.0  # sim seconds per attempt
    max_attempts: int = 0  # give the route up after this many attempts; 0 = never
    hold_s: float = goal.HOLD_TIME_S  # s stopped in the success window to count as parked
    review_s: float = 0.0  # s of the review screen after a parked route (humans); 0 = none
    labels: bool = True  # record the expert's label at every frame (off: NaN)
    labels_beside: bool | None = None  # labels in a worker process; None: when paced
    keep_failed: bool = False  # keep an attempt ending in a collision / the time limit
    test_protocol: bool = False  # the closed-loop test's start hold and stall boost (model)

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError("time limit must be positive (seconds)")
        if self.max_attempts < 0:
            raise ValueError("max attempts must be >= 0 (0 = no bound)")
        if self.hold_s < 0:
            raise ValueError("hold time must be >= 0")
        if self.review_s < 0:
            raise ValueError("review time must be >= 0 (0 = no review)")


class RouteEnd(enum.Enum):
    """How a route's session ended (not the judge's :class:`~scenarios.core.goal.Outcome` of an
    attempt: a parked route is a TSR attempt, a kept failed one any other verdict)."""

    PARKED = "parked"
    SKIPPED = "skipped"  # skip request
    GAVE_UP = "gave_up"  # max_attempts reached, or the expert has no plan
    KEPT_FAILED = "kept_failed"  # a failed attempt kept (keep_failed): any verdict but TSR
    QUIT = "quit"  # window closed: stop now


@dataclass
class RouteResult:
    end: RouteEnd
    path: Path | None = None  # the finished (drive_only) file when parked
    n_frames: int = 0
    attempts: int = 0
    discarded: int = 0
    review_discards: int = 0  # parked attempts discarded at the review screen
    reasons: list[str] = field(default_factory=list)  # why each discarded attempt ended
    position_error_m: float | None = None
    orientation_error_deg: float | None = None
    park_time_s: float | None = None  # sim time when the car came to rest in the slot
    idle_s: float = 0.0  # s the parked attempt waited for the driver's first input
    failed_as: Outcome | None = None  # KEPT_FAILED: the judge's verdict (CR, TR, NTSR, ...)
    quit_after: bool = False  # the driver asked to stop after this route
    loop: PacingStats = field(default_factory=PacingStats)


def target_frames(spec: TaskSpec, x: float, y: float, yaw: float):
    """The target slot's goal pose in the world and in the ego frame."""
    g = spec.goal  # the slot's centre, headed as the route's manoeuvre ends
    return (g.x, g.y, g.yaw), pose_in_frame(g.x, g.y, g.yaw, x, y, yaw)


class _Seat:
    """The collector's side of the driver's seat: pause (the driver's button or the
    dashboard), quit-after-route, the controller lost / back lines, and the wait for a
    person's first input, around any driver.

    A person's device (pad, keyboard, the virtual pad: a :class:`DeviceDriver`) holds the
    world still until its first input (:func:`controls.command.is_input`): no physics, no
    frames, the attempt's clock at 0; the wait is reported (``idle_s``), not recorded.
    The expert and a model start at once."""

    def __init__(self, session: "RouteSession", driver) -> None:
        self.session = session
        self.driver = driver
        self.name = driver.name
        self.ticks_per_act = driver.ticks_per_act
        self.paused = False
        self.lost = False
        self.decision: Decision | None = None
        self.waiting = False  # for a person's first input
        self.idle_s = 0.0  # s waited for it in this attempt (loop ticks: wall s when paced)

    def reset(self, task, world) -> None:
        self.driver.reset(task, world)
        self.waiting = isinstance(self.driver, DeviceDriver)
        self.idle_s = 0.0

    def act(self, obs):
        d = self.driver.act(obs)
        if self.waiting and not d.end and not d.freeze:
            if is_input(d.command):
                self.waiting = False
                self.session.on_first_input(self.idle_s)
            else:
                self.idle_s += self.ticks_per_act * self.session.dt
                d = replace(d, freeze=True)
        route_id = self.session.spec.route_id
        for ev in d.events:
            if ev is ControlEvent.PAUSE:
                self.paused = not self.paused
            elif ev is ControlEvent.QUIT_AFTER_ROUTE:  # Esc: both views say so
                self.session.quit_after = True
                self.session.board.update(quit_requested=True)
            elif ev is ControlEvent.CONTROLLER_LOST:
                self.lost = True
                self.session.on_event(f"{route_id}: controller lost, braking; plug it back in")
            elif ev is ControlEvent.CONTROLLER_BACK:
                self.lost = False
                self.session.on_event(f"{route_id}: controller back, driving on")
        if self.paused and not d.end:
            d = replace(d, freeze=True)
        self.decision = d
        return d


def _as_tuple(c) -> tuple[float, ...]:
    return (float(c.throttle), float(c.brake), float(c.steer), float(c.reverse),
            float(c.hand_brake))


class _Recorder:
    """Runner hook: one route-file frame at every control tick (10 Hz), before the step:
    the state, the applied command (after the start hold and the stall boost), who drove,
    the takeover flag and events, and the labelling expert's label for the true state (it
    sees the world's moving agents and yields to them as the driving expert does)."""

    def __init__(self, writer: RouteWriter, spec: TaskSpec, on_frame=None, driver=None,
                 world=None, labels=None) -> None:
        self.writer = writer
        self.spec = spec
        self.on_frame = on_frame
        self.driver = driver
        self.labels = labels  # collector.labels: inline or beside the loop; None: off
        if labels is not None:
            labels.start(world.spec, spec, world.params, getattr(world, "agents", ()) or ())
        self._seen = (0, 0)  # the driver's (takeovers, handbacks) at the last frame
        self.agents = tuple(getattr(world, "agents", ()) or ())
        writer.set_agents([a.to_dict() for a in self.agents])

    def on_control(self, runner: EpisodeRunner, d: Decision) -> None:
        world = runner.world
        s = world.state
        m = world.ego_measurements()
        tw, te = target_frames(self.spec, s.x, s.y, s.yaw)
        cmd = _as_tuple(runner.command)  # applied; the decision's unless held or boosted
        raw = _as_tuple(d.raw if d.raw is not None else d.command)
        drv = self.driver if self.driver is not None else runner.driver
        label = None if self.labels is None else self.labels.feed(self.writer.n_frames, s, world)
        label = NO_LABEL if label is None else label  # beside the loop: written when it comes
        counts = (getattr(drv, "takeovers", 0), getattr(drv, "handbacks", 0))
        event = ((TAKEOVER_START if counts[0] > self._seen[0] else 0)
                 | (TAKEOVER_END if counts[1] > self._seen[1] else 0))
        self._seen = counts
        frame = dict(time=world.time, pose=m["pose"], velocity=m["velocity"],
                     speed_kmh=m["speed_kmh"], accel=m["accel"], yaw_rate=m["yaw_rate"],
                     raw_input=raw, command=cmd, gear=-1 if cmd[3] >= 0.5 else 1,
                     target_world=tw, target_ego=te, collision=False,
                     driver=DRIVER_CODES[driver_role(drv)], label=label,
                     takeover=bool(getattr(drv, "human_in", False)), takeover_event=event)
        agents = {"agents": world.agent_poses()} if self.agents else {}
        self.writer.add_frame(**frame, **agents)
        if self.on_frame is not None:
            self.on_frame(frame)


def end_reason(verdict, rules: RouteRules) -> str:
    """The attempt's end in the collector's words ("parked", "collision with ...")."""
    if isinstance(verdict, EndedBy):
        return verdict.reason
    if verdict.outcome is Outcome.TSR:
        return "parked"
    if verdict.outcome is Outcome.CR:
        return f"collision with {verdict.collided_with}"
    if verdict.outcome is Outcome.TR:
        return f"time limit {rules.time_limit_s:g} s"
    if verdict.outcome is Outcome.NTSR:
        return f"parked in the wrong slot {verdict.slot}"
    return verdict.outcome.words


class RouteSession:
    """Drives one route until it is parked, skipped, given up or quit."""

    def __init__(self, spec: TaskSpec, scene: SceneSpec, path: Path, driver, *,
                 rules: RouteRules, loop: PacingConfig, board: StatusBoard, requests: Requests,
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
        self.pump_events = (pump_events or getattr(driver, "uses_pygame", False)
                            or window is not None)
        self.on_event = on_event or (lambda line: None)
        self.on_frame = on_frame  # callable(dict of the recorded fields), for tests and tools
        self.renderer = renderer  # the driver's view's renderer (the window's world)
        self.params = VehicleParams(speed_limit_kmh=spec.speed_limit_kmh)
        self.dt = self.params.dt
        self.quit_after = False
        self.quit_now = False
        self.skip = False
        self.seat = _Seat(self, driver)
        self._label = None  # the expert's label of the last recorded frame
        self.review_discards = 0
        self.labels = None  # collector.labels, made at the first attempt with labels on

    def _frame_recorded(self, frame: dict) -> None:
        if not math.isnan(frame["label"][0]):  # labelled in the loop: the next-step hint
            self._label = frame["label"]
        if self.on_frame is not None:
            self.on_frame(frame)

    def on_first_input(self, idle_s: float) -> None:
        """A person's first input of the attempt: the recording starts here."""
        if idle_s > 0:
            self.on_event(f"{self.spec.route_id}: first input after {idle_s:.1f} s idle; "
                          "recording from here")

    def _rumble(self, pattern: str) -> None:
        fn = getattr(self.driver, "rumble", None)
        if fn is not None:
            fn(pattern)

    def _review(self, world, attempt: int, verdict) -> str:
        """The review screen of a parked attempt (human drivers with ``review_s``)."""
        from collector import review

        if not (self.rules.review_s > 0 and getattr(self.driver, "uses_pygame", False)):
            return review.KEEP
        info = review.review_info(self.path, attempt, verdict, self.spec.target_slot)
        self.board.update_route(message="review: A keep, B discard")
        choice = review.run_review(info, self.rules.review_s, driver=self.driver,
                                   window=self.window, world=world, status=self.board.get(),
                                   paced=self.loop.paced, script_t0=world.time,
                                   stop=self.requests.stopped)
        if choice == review.QUIT:  # window closed: keep the route, stop after it
            self.quit_after = True
            return review.KEEP
        return choice

    # -------------------------------------------------------------- the route
    def run(self) -> RouteResult:
        result = RouteResult(RouteEnd.GAVE_UP)
        # headless: no renders, unless the driver looks through the cameras (a model)
        model = getattr(self.driver, "base_role", driver_role(self.driver)) == "model"
        renderer = self.renderer if self.window is not None or model else "tiny"
        with ParkingWorld(self.scene, self.params, renderer=renderer) as world:
            while True:
                result.attempts += 1
                self.board.update_route(attempt=result.attempts, discarded=result.discarded,
                                        paused=False, controller_lost=False, message="drive",
                                        final_position_error_m=None,
                                        final_orientation_error_deg=None, final_park_time_s=None)
                try:
                    end, writer_frames, verdict, stats = self._attempt(world, result.attempts)
                except CannotDrive as e:
                    result.reasons.append(f"no plan: {e}")
                    result.discarded += 1
                    break
                result.loop.merge(stats)
                if end.startswith("collision"):
                    self._rumble("collision")
                if end == "kept":
                    result.end = RouteEnd.KEPT_FAILED
                    result.path = self.path
                    result.n_frames = writer_frames
                    result.failed_as = verdict.outcome
                    result.reasons.append(end_reason(verdict, self.rules))
                    self.board.update_route(message="failed route kept")
                    break
                if end == "parked":
                    self._rumble("parked")
                    if self._review(world, result.attempts, verdict) == "discard":
                        self.path.unlink(missing_ok=True)  # final file: one unlink
                        self._rumble("discarded")
                        self.review_discards += 1
                        result.review_discards += 1
                        end = "discarded at review"
                        result.discarded += 1
                        result.reasons.append(end)
                        self.board.update(
                            discarded_attempts=self.board.get().discarded_attempts + 1)
                        self.board.update_route(discarded=result.discarded)
                        self.on_event(f"{self.spec.route_id}: attempt {result.attempts} "
                                      "discarded at review; driving it again")
                        if self.rules.max_attempts and result.attempts >= self.rules.max_attempts:
                            result.end = RouteEnd.GAVE_UP
                            break
                        continue
                    result.end = RouteEnd.PARKED
                    result.path = self.path
                    result.n_frames = writer_frames
                    result.position_error_m = verdict.position_error_m
                    result.orientation_error_deg = verdict.orientation_error_deg
                    result.park_time_s = verdict.park_time_s
                    result.idle_s = self.seat.idle_s
                    self.board.update_route(
                        final_position_error_m=verdict.position_error_m,
                        final_orientation_error_deg=verdict.orientation_error_deg,
                        final_park_time_s=verdict.park_time_s, message="parked")
                    break
                if end in ("skip", "quit"):  # dropped, not a discarded attempt
                    result.end = RouteEnd.SKIPPED if end == "skip" else RouteEnd.QUIT
                    break
                result.discarded += 1
                result.reasons.append(end)
                self.board.update(discarded_attempts=self.board.get().discarded_attempts + 1)
                self.board.update_route(discarded=result.discarded)
                self.on_event(f"{self.spec.route_id}: attempt {result.attempts} discarded "
                              f"({end})")
                if self.rules.max_attempts and result.attempts >= self.rules.max_attempts:
                    result.end = RouteEnd.GAVE_UP
                    break
        result.quit_after = self.quit_after
        return result

    # -------------------------------------------------------------- one attempt
    def _attempt(self, world: ParkingWorld, attempt: int):
        spec, rules = self.spec, self.rules
        runner_rules = EpisodeRules(time_limit_s=rules.time_limit_s, hold_s=rules.hold_s,
                                    failure_window=False,
                                    start_hold_s=START_HOLD_S if rules.test_protocol else 0.0,
                                    stall_boost=rules.test_protocol)
        self.seat.paused = self.seat.lost = False
        meta = {**self.meta, "attempt": attempt, "discarded_attempts": attempt - 1,
                "review_discards": self.review_discards}
        writer = None
        try:
            runner = EpisodeRunner(world, spec, self.seat, runner_rules)  # CannotDrive
            writer = RouteWriter(self.path, self.scene.to_json(), spec.to_json(), meta)
            if rules.labels and self.labels is None:  # a paced loop labels beside itself
                beside = rules.labels_beside
                self.labels = make_labels(self.loop.paced if beside is None else beside)
            labels = self.labels if rules.labels else None
            runner.hooks.append(_Recorder(writer, spec, self._frame_recorded, self.driver,
                                          world, labels=labels))
            pg = None
            if self.pump_events:
                import pygame as pg
            feed = getattr(self.driver, "feed", None)

            def tick(k: int) -> bool:
                events = pg.event.get() if pg is not None else []
                if self.window is not None and self.window.handle_window_events(events):
                    runner.stop("quit")
                    self.quit_now = True
                    return False
                self._take_requests(runner)
                if runner.done:
                    return False
                if feed is not None:
                    feed(events)
                going = runner.tick()
                if labels is not None and labels.beside and k % TICKS_PER_CONTROL == 0:
                    self._store_labels(writer, labels.ready())
                # the window draws on the tick after the control tick (the driver's act,
                # the frame written, the label sent): neither tick holds both, so a draw
                # never pushes the control tick past its deadline
                if k % TICKS_PER_CONTROL == 1 or not going:
                    self._show(world, runner, writer.n_frames)
                return going

            if self.window is not None and self.loop.paced:
                # the first frame (its GL scene is built then: 0.5-0.9 s) is on the screen
                # before the paced loop's clock starts, so no tick waits for it
                self._show(world, runner, writer.n_frames)
            stats = run_fixed_rate(tick, self.loop, stop=self.requests.stopped)
            if stats.stopped and not runner.done:  # Ctrl-C, SIGTERM: the run ends now
                runner.stop("quit")
                self.quit_now = True
            end = end_reason(runner.verdict, rules) if runner.verdict else "stopped"
            if end == "parked" and writer.n_frames > 0:
                v = runner.verdict  # the driver's figures travel with the route
                writer.h5.attrs["position_error_m"] = float(v.position_error_m)
                writer.h5.attrs["orientation_error_deg"] = float(v.orientation_error_deg)
                writer.h5.attrs["park_time_s"] = float(v.park_time_s)
                writer.h5.attrs["idle_s"] = float(self.seat.idle_s)  # before the first input
                self._finish_labels(writer, labels, world)
                writer.finalize()
                return "parked", writer.n_frames, runner.verdict, stats
            outcome = runner.verdict.outcome if runner.verdict else None  # EndedBy: None
            if rules.keep_failed and outcome is not None and outcome.kept_failed \
                    and writer.n_frames > 0:
                writer.set_outcome(outcome)
                self._finish_labels(writer, labels, world)
                writer.finalize()
                return "kept", writer.n_frames, runner.verdict, stats
            writer.discard()
            return end, 0, runner.verdict, stats
        except BaseException:
            if writer is not None:
                writer.discard()
            raise

    def _store_labels(self, writer: RouteWriter, done) -> None:
        for index, label in done:
            writer.set_label(index, label)
        if done:  # labelled beside the loop: the newest is the next-step hint
            self._label = max(done)[1]
        self.board.update_route(labels_pending=self.labels.pending)

    def _finish_labels(self, writer: RouteWriter, labels, world: ParkingWorld) -> None:
        """Wait for the labels still to come (beside the loop) and write them: the route is
        not finalised before. The window and the dashboard count the frames left."""
        if labels is None or not labels.beside:
            return
        self._store_labels(writer, labels.ready())
        pg = None
        if self.window is not None:
            import pygame as pg
        while labels.pending:
            status = self.board.update_route(message=f"labelling: {labels.pending} frames left")
            if self.window is not None:
                pg.event.pump()
                self.window.draw(world, status)
            self._store_labels(writer, labels.wait(0.1))
        self.board.update_route(message="")

    def _take_requests(self, runner: EpisodeRunner) -> None:
        for req in self.requests.take():
            if req == "pause":
                self.seat.paused = not self.seat.paused
                self.board.update(paused=self.seat.paused)
            elif req == "skip":
                runner.stop("skip")
            elif req == "quit":
                self.quit_after = True
                self.board.update(quit_requested=True)
            elif req == "stop":  # end this attempt now (dropped) and the run
                runner.stop("quit")
                self.quit_now = True

    def _show(self, world: ParkingWorld, runner: EpisodeRunner, n_frames: int) -> None:
        s = world.state
        d = self.seat.decision
        cmd = d.command if d is not None else None
        g = self.spec.goal
        holding = runner.judge.holding
        in_window = holding is not None and holding[0] == "success"
        frozen = d is not None and d.freeze
        message = ("controller lost: plug it back in" if self.seat.lost else
                   "paused" if self.seat.paused else
                   "waiting for your first input (not recorded)" if self.seat.waiting else
                   "hold still" if in_window else
                   viewfmt.next_step(self._label,
                                     -1 if (cmd is not None and cmd.reverse) else 1,
                                     cmd.steer if cmd else 0.0))
        status = self.board.update_route(
            sim_time_s=world.time, speed_kmh=s.speed_kmh,
            gear=-1 if (cmd is not None and cmd.reverse) else 1,
            throttle=cmd.throttle if cmd else 0.0, brake=cmd.brake if cmd else 0.0,
            steer=cmd.steer if cmd else 0.0,
            goal_distance_m=math.hypot(g.x - s.x, g.y - s.y),
            goal_angle_deg=math.degrees(lot.wrap_angle(s.yaw - g.yaw)),
            in_success_window=in_window,
            hold_s=(world.time - holding[2]) if in_window else 0.0,
            paused=frozen and not self.seat.waiting, controller_lost=self.seat.lost,
            message=message, frames=n_frames,
            driving=driver_role(self.driver), takeovers=getattr(self.driver, "takeovers", 0))
        if hasattr(self.driver, "total_takeovers"):
            status = self.board.update(takeovers=self.driver.total_takeovers)
        if status.run_started is not None:  # elapsed runs on through the route
            status = self.board.update(elapsed_s=time.perf_counter() - status.run_started)
        if self.window is not None:
            self.window.draw(world, status)
