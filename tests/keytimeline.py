"""A scripted key sequence driven offline: the same held keys, the real keyboard, the real
vehicle model and the real judge, without a window.

A *timeline* is the list of actions ``tests.xdisplay.XServer.keys`` sends to a window:
``("sleep", s)``, ``("down", key)``, ``("up", key)``, ``("key", key)`` (a tap), with xdotool's
key names. :func:`drive` turns it into pygame KEYDOWN / KEYUP events at the physics tick each
edge falls in (30 Hz, the collector loop's rate: a human device is read every tick), feeds
them to :class:`controls.Keyboard` through the collector's :class:`controls.drivers.
DeviceDriver`, and runs the episode in the kinematic world (the vehicle model, the scene's
boxes as obstacles) under :class:`scenarios.core.goal.EpisodeJudge` with the collector's rules
(no failure window). So a sequence for the X test is designed and checked here first, and
:func:`jittered` moves every edge to show it does not hang on one exact timing.
"""

from __future__ import annotations

import random

import pygame

from controls import Keyboard
from controls.drivers import DeviceDriver
from scenarios.core import goal
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.sim.kinematic import KinematicWorld
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams

KEYS = {"q": pygame.K_q, "w": pygame.K_w, "s": pygame.K_s, "a": pygame.K_a, "d": pygame.K_d,
        "Left": pygame.K_LEFT, "Right": pygame.K_RIGHT, "Up": pygame.K_UP,
        "Down": pygame.K_DOWN, "space": pygame.K_SPACE}
HZ = 30


def edges(timeline) -> list[tuple[float, str, str]]:
    """(time s, "down" | "up", key) of every key edge; a tap is a down and an up at once."""
    t, out = 0.0, []
    for act, arg in timeline:
        if act == "sleep":
            t += float(arg)
        elif act == "key":
            out += [(t, "down", arg), (t, "up", arg)]
        else:
            out.append((t, act, arg))
    return out


def jittered(timeline, rng: random.Random, amount: float):
    """The timeline with every key edge moved by its own draw in +-``amount`` s (a loaded
    machine's xdotool and loop); a key's release stays after its press."""
    out, down_at = [], {}
    for t, act, key in edges(timeline):
        t = max(0.0, t + rng.uniform(-amount, amount))
        if act == "down":
            down_at[key] = t
        else:
            t = max(t, down_at.get(key, 0.0) + 1.0 / HZ)
        out.append((t, act, key))
    return from_edges(out)


def from_edges(edge_list) -> list[tuple[str, object]]:
    """The timeline (sleeps, downs and ups) of (time, act, key) edges in time order."""
    out, now = [], 0.0
    for t, act, key in sorted(edge_list, key=lambda e: e[0]):
        if t > now:
            out.append(("sleep", round(t - now, 4)))
            now = t
        out.append((act, key))
    return out


class _Timed:
    """The collector's keyboard driver, fed this tick's events from the timeline."""

    def __init__(self, timeline) -> None:
        self.inner = DeviceDriver(Keyboard(), "keyboard")
        self.name = self.inner.name
        self.ticks_per_act = 1
        self.ticks = {}
        for t, act, key in edges(timeline):
            kind = pygame.KEYDOWN if act == "down" else pygame.KEYUP
            self.ticks.setdefault(int(t * HZ), []).append(
                pygame.event.Event(kind, key=KEYS[key], mod=0))
        self.k = 0

    def reset(self, task, world) -> None:
        self.inner.reset(task, world)

    def act(self, obs):
        self.inner.feed(self.ticks.get(self.k, []))
        self.k += 1
        return self.inner.act(obs)


def drive(route, timeline, time_limit_s: float = 30.0):
    """The judge's verdict and the final state of ``route`` driven by ``timeline``."""
    pygame.display.init()  # the keyboard's event types live in the video subsystem
    scene = generate_scene(route.seed, route.target_slot, route.weather)
    world = KinematicWorld(scene, VehicleParams(speed_limit_kmh=route.speed_limit_kmh))
    driver = _Timed(timeline)
    driver.inner.device.connect()
    rules = EpisodeRules(time_limit_s=time_limit_s, hold_s=goal.HOLD_TIME_S,
                         failure_window=False)
    runner = EpisodeRunner(world, route, driver, rules)
    while runner.tick():
        pass
    return runner.verdict, world.state


# A human's parallel park of bay P-4 from the lane start "ahead" (the car in the road lane
# beside the parked car in P-3, one bay ahead of the target, heading -x; the kerb is on its
# right), at the schedule's 3 km/h governor. Designed with drive() (docs/collecting.md,
# "Parallel parking with the keyboard"): every steering phase ends at full lock.
PARALLEL_PARK_SCHEDULE = """name = "kerb"
speed_limit_kmh = 3.0
[[block]]
kind = "parallel"
slots = ["P-4"]
seeds = [0]
train = ["ahead"]
"""
PARALLEL_PARK = (
    ("key", "q"), ("sleep", 0.3),  # reverse gear
    ("down", "w"), ("sleep", 0.5),  # back straight along the lane, 0.4 m
    ("down", "d"), ("sleep", 2.75), ("up", "d"),  # right lock: the tail swings to the kerb
    ("sleep", 3.5),  # straight back at about 50 deg into the gap
    ("down", "a"), ("sleep", 2.75),  # left lock: the nose swings in, the car straightens
    ("up", "w"), ("down", "s"), ("sleep", 1.0), ("up", "a"),  # brake to a stop
    ("sleep", 1.0), ("up", "s"),
)
