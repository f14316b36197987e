"""The collector's live status: one snapshot type shared by the drive loop, the pygame
window's HUD, the textual dashboard and the plain progress lines.

The drive loop owns a :class:`StatusBoard`, updates it, and views read immutable
:class:`Status` snapshots from it (thread-safe), so no view holds logic of its own.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class RouteStatus:
    route_id: str = ""
    split: str = ""
    seed: int = 0
    target_slot: str = ""
    weather: int = 0
    condition: str = "noon"  # light and sky (scenarios.core.conditions)
    agents: int = 0  # moving people and cars asked for (scenarios.core.agents)
    start: str = ""
    attempt: int = 1  # 1 = first try; restarts count up
    discarded: int = 0  # attempts discarded on this route
    sim_time_s: float = 0.0
    speed_kmh: float = 0.0
    gear: int = 1  # +1 forward, -1 reverse
    throttle: float = 0.0  # quantised command
    brake: float = 0.0
    steer: float = 0.0
    goal_distance_m: float = 0.0
    goal_angle_deg: float = 0.0
    in_success_window: bool = False
    hold_s: float = 0.0  # time held stopped in the success window
    paused: bool = False
    controller_lost: bool = False
    message: str = ""  # what the driver should do next
    frames: int = 0  # 10 Hz frames recorded in this attempt
    driving: str = ""  # who holds the car now: human | expert | model
    takeovers: int = 0  # takeovers in this attempt (--takeover)
    labels_pending: int = 0  # frames recorded whose label is still being computed
    # filled when the route is parked
    final_position_error_m: float | None = None
    final_orientation_error_deg: float | None = None
    final_park_time_s: float | None = None


@dataclass(frozen=True)
class Status:
    scenario: str = ""
    driver: str = ""
    driver_stats: object = None  # collector.driverstats.DriverStats of this driver, or None
    total: dict = field(default_factory=dict)  # split -> routes in this run's schedule
    done: dict = field(default_factory=dict)  # split -> completed routes
    slot_counts: dict = field(default_factory=dict)  # slot id -> (done, total)
    route: RouteStatus = field(default_factory=RouteStatus)
    routes_this_run: int = 0
    discarded_attempts: int = 0
    render_queue: int = 0  # routes waiting for sensor rendering
    render_fps: float = 0.0  # camera frames (4 cameras) rendered per second
    rendered_routes: int = 0
    disk_bytes: int = 0
    eta_s: float | None = None
    elapsed_s: float = 0.0
    run_started: float | None = None  # time.perf_counter() at the run's start: the drive
    #                                   loop keeps elapsed_s running during a route
    paused: bool = False
    quit_requested: bool = False
    finished: bool = False
    log: tuple[str, ...] = ()  # recent events, newest last
    frames_this_run: int = 0  # 10 Hz frames of the routes parked in this run
    loop_overruns: int = 0  # paced physics ticks that ended after their deadline
    takeovers: int = 0  # takeovers in this run (--takeover)
    kept_failed: int = 0  # failed model routes kept for their labels in this run


class StatusBoard:
    """Thread-safe holder of the current :class:`Status`."""

    LOG_LINES = 50

    def __init__(self, status: Status | None = None) -> None:
        # re-entrant: a signal handler (Ctrl-C's line to the log) may run in the main
        # thread while it holds the lock (the dashboard's refresh)
        self._lock = threading.RLock()
        self._status = status or Status()

    def get(self) -> Status:
        with self._lock:
            return self._status

    def update(self, **changes) -> Status:
        with self._lock:
            self._status = replace(self._status, **changes)
            return self._status

    def update_route(self, **changes) -> Status:
        with self._lock:
            self._status = replace(self._status, route=replace(self._status.route, **changes))
            return self._status

    def log(self, line: str) -> None:
        with self._lock:
            log = (self._status.log + (line,))[-self.LOG_LINES:]
            self._status = replace(self._status, log=log)


class Requests:
    """Requests from a view to the drive loop (dashboard keys): pause, skip, quit, stop.

    "stop" also sets :attr:`stopped`, the event every wait of the run honours (the paced
    loop, the review screen, the render wait), so a stop is never left in the queue."""

    def __init__(self) -> None:
        self._lock = threading.RLock()  # re-entrant: posted from a signal handler too
        self._pending: list[str] = []
        self.stopped = threading.Event()

    def post(self, request: str) -> None:
        # stop: end the attempt now (dropped) and stop the run (the first Ctrl-C, expert)
        if request not in ("pause", "skip", "quit", "stop"):
            raise ValueError(f"unknown request {request!r}")
        with self._lock:
            self._pending.append(request)
        if request == "stop":
            self.stopped.set()

    def take(self) -> list[str]:
        with self._lock:
            out, self._pending = self._pending, []
            return out
