"""Helpers for the collector tests: small schedules, and the expert's drive of a route
written as a virtual-controller script (so the virtual pad, through the real pygame event
queue, drives the same manoeuvre the expert plans)."""

from __future__ import annotations

import math

from controls.command import Command
from controls.mapping import GamepadConfig

TINY_SCHEDULE = """\
name = "tiny"
[[block]]
slots = ["2-4"]
seeds = [1]
train = ["near-left", "near-right"]
val = ["flexible"]
"""

FAST_ARGS = ["--headless", "--no-tui", "--image-size", "48x36", "--renderer", "tiny"]


def write_schedule(tmp_path, text: str = TINY_SCHEDULE, name: str = "tiny.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _travel(value: float, scale: float, zone: float) -> float:
    """Trigger / stick travel that the gamepad maps to ``value`` (inverse of curves.pedal)."""
    if value == 0:
        return 0.0
    return min(zone + abs(value) / scale * (1.0 - zone) + 1e-4, 1.0)


def commands_to_script(commands: list[Command], dt: float = 0.1,
                       config: GamepadConfig = GamepadConfig(), extra: dict | None = None,
                       name: str = "replay") -> str:
    """A TOML script that holds ``commands[k]`` from t = k * dt. ``extra`` maps a step
    index to additional TOML lines (e.g. ``unplug = true``)."""
    lines = [f'name = "{name}"']
    reverse = False
    for k, c in enumerate(commands):
        lines.append("[[step]]")
        lines.append(f"t = {k * dt:.6f}")
        lines.append(f"righttrigger = {_travel(c.throttle, config.throttle_scale, config.trigger_dead_zone):.6f}")
        lines.append(f"lefttrigger = {_travel(c.brake, config.brake_scale, config.trigger_dead_zone):.6f}")
        x = _travel(c.steer, config.steer_scale, config.stick_dead_zone)
        lines.append(f"leftx = {-math.copysign(x, c.steer) if c.steer else 0.0:.6f}")
        if c.reverse != reverse:
            lines.append('tap = ["a"]')
            reverse = c.reverse
        for extra_line in (extra or {}).get(k, ()):
            lines.append(extra_line)
    return "\n".join(lines) + "\n"
