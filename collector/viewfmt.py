"""Pure formatting of a :class:`~collector.status.Status` for the views.

The pygame HUD (:mod:`collector.window`) and the textual dashboard
(:mod:`collector.dashboard`) both show the same numbers; the text is made here, once,
so the views only lay it out and the wording is tested without a window or a terminal.
"""

from __future__ import annotations

import math

from collector.status import RouteStatus, Status
from scenarios.core.weather import WEATHERS

CONTROLLER_LOST = "Controller lost - car braking, route paused: reconnect to resume"
PAUSED = "Paused - press p in the dashboard to resume"


def format_duration(seconds: float | None) -> str:
    """``None`` -> "--"; 75 -> "1:15"; 3725 -> "1:02:05"."""
    if seconds is None or not math.isfinite(seconds):
        return "--"
    s = int(round(max(0.0, seconds)))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


def eta_text(status: Status) -> str:
    """The ETA, or what it waits for: it is measured from the routes driven in this run."""
    if status.eta_s is None and not status.finished and status.routes_this_run == 0 \
            and sum(status.total.values()) > sum(status.done.values()):
        return "after route 1"
    return format_duration(status.eta_s)


def format_bytes(n: int) -> str:
    """Binary units, three significant figures: 0 -> "0 B", 1536 -> "1.50 KiB"."""
    n = int(n)
    if n < 1024:
        return f"{n} B"
    value = float(n)
    for unit in ("KiB", "MiB", "GiB", "TiB"):
        value /= 1024.0
        if value < 1024 or unit == "TiB":
            break
    digits = 2 if value < 10 else 1 if value < 100 else 0
    return f"{value:.{digits}f} {unit}"


def gear_label(gear: int) -> str:
    return "R" if gear < 0 else "D"


def weather_label(weather_id: int) -> str:
    w = WEATHERS.get(int(weather_id))
    return f"{weather_id} ({w.name})" if w else str(weather_id)


def fraction(done: int, total: int) -> float:
    """done / total clamped to [0, 1]; an empty total counts as complete only when done."""
    if total <= 0:
        return 1.0 if done > 0 else 0.0
    return min(1.0, max(0.0, done / total))


def route_title(r: RouteStatus) -> str:
    if not r.route_id:
        return "no route yet"
    return f"{r.route_id}  slot {r.target_slot}  split {r.split or '-'}"


def route_details(r: RouteStatus) -> str:
    agents = f"  {r.agents} agents" if getattr(r, "agents", 0) else ""
    return (f"seed {r.seed}  weather {weather_label(r.weather)}  {r.condition}{agents}  "
            f"start {r.start or '-'}  attempt {r.attempt}")


def driving_line(status) -> str:
    """Who drives now and the takeovers ("" before a route starts)."""
    r = status.route
    if not r.driving:
        return ""
    line = f"driving: {r.driving}"
    if status.takeovers or r.takeovers:
        line += f"   takeovers {r.takeovers} this attempt, {status.takeovers} this run"
    return line


def speed_line(r: RouteStatus) -> str:
    return f"{r.speed_kmh:5.1f} km/h  {gear_label(r.gear)}"


def pedal_line(r: RouteStatus) -> str:
    return f"throttle {r.throttle:.1f}  brake {r.brake:.1f}  steer {r.steer:+.1f}"


def labels_line(r: RouteStatus) -> str:
    """How far the labels beside the drive loop lag behind it ("" when they keep up)."""
    return f"labels: {r.labels_pending} frames to label" if r.labels_pending > 0 else ""


def command_line(r: RouteStatus) -> str:
    return f"{speed_line(r)}  {pedal_line(r)}"


STEER_HINT = 0.15  # |steer| below this is "straight" for the next-step hint


def next_step(label, gear: int, steer: float) -> str:
    """The driver's next step, named as a manoeuvre, from the expert's label for the state
    (its command there: throttle, brake, steer, reverse, ...): "stop" when it brakes; the
    gear it drives in ("reverse", "forward") when the car is in the other one; which way
    to steer, or "straighten" when the driver steers and it does not. "drive" without a
    label (labels off)."""
    if label is None or any(math.isnan(float(v)) for v in label[:4]):
        return "drive"
    throttle, brake, want_steer, reverse = (float(v) for v in label[:4])
    if brake > 0 and throttle <= 0:
        return "stop"
    parts = []
    direction = "reverse" if reverse >= 0.5 else "forward"
    if (gear < 0) != (reverse >= 0.5):
        parts.append(direction)
    if want_steer >= STEER_HINT:
        parts.append("steer left")
    elif want_steer <= -STEER_HINT:
        parts.append("steer right")
    elif abs(steer) >= STEER_HINT:
        parts.append("straighten")
    return ", ".join(parts) or direction


def goal_line(r: RouteStatus) -> str:
    return f"goal {r.goal_distance_m:.1f} m  {r.goal_angle_deg:+.0f} deg"


def parked_line(r: RouteStatus) -> str | None:
    """The parking's result once the route is parked, else ``None``."""
    if r.final_position_error_m is None:
        return None
    parts = [f"position error {r.final_position_error_m:.2f} m"]
    if r.final_orientation_error_deg is not None:
        parts.append(f"orientation error {r.final_orientation_error_deg:.2f} deg")
    if r.final_park_time_s is not None:
        parts.append(f"time {r.final_park_time_s:.1f} s")
    return "Parked: " + ", ".join(parts)


def banner(status: Status) -> str | None:
    """The one banner a view must show over everything else, if any."""
    if status.route.controller_lost:
        return CONTROLLER_LOST
    if status.paused or status.route.paused:
        return PAUSED
    return None


def state_label(status: Status) -> str:
    if status.finished:
        return "finished"
    if status.route.controller_lost:
        return "controller lost"
    if status.paused or status.route.paused:
        return "paused"
    if status.quit_requested:
        return "quitting after this route"
    return "collecting"


def split_progress(status: Status) -> list[tuple[str, int, int]]:
    """(split, done, total) for every split in the schedule, train and val first."""
    splits = sorted(set(status.total) | set(status.done),
                    key=lambda s: ({"train": 0, "val": 1}.get(s, 2), s))
    return [(s, int(status.done.get(s, 0)), int(status.total.get(s, 0))) for s in splits]


def slot_cell(counts: tuple[int, int] | None) -> str:
    """A slot grid cell: "3/6", or "-" for a slot with nothing scheduled."""
    if not counts or counts[1] <= 0:
        return "-"
    return f"{counts[0]}/{counts[1]}"


def render_line(status: Status) -> str:
    return (f"queue {status.render_queue}  {status.render_fps:.1f} frames/s  "
            f"rendered {status.rendered_routes}")
