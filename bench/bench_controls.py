"""Mapping cost per control tick (target: under 50 microseconds per device read).

    python bench/bench_controls.py            # ~10 s on 2 cores
    python bench/bench_controls.py --ticks 20000

Each case hands a device the pygame events one tick would bring (already taken from the
queue, as the drive loop does) and times ``read``: event handling, the curves, the Command
and its quantisation. The baseline, measured in the same run, is the least a mapping can
cost: the original's inline arithmetic (trigger / 32767, stick x 0.7) plus ``quantise``,
with no device object and no events.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame  # noqa: E402

from controls import Command, Gamepad, Keyboard, VirtualGamepad, quantise  # noqa: E402
from controls.gamepad import JOYSTICK, PadHandle  # noqa: E402
from controls.virtual import parse_script  # noqa: E402

TARGET_US = 50.0


def best_us(fn, ticks: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean time per call, in microseconds."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(ticks):
            fn()
        best = min(best, (time.perf_counter() - t0) / ticks)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=20000)
    args = ap.parse_args()
    pygame.display.init()
    E = pygame.event.Event
    iid = 1

    def baseline():
        rt, lt, lx = 20000, 0, -12000
        return quantise(Command(rt / 32767 * 0.5, lt / 32767, -lx / 32768 * 0.7))

    pad = Gamepad(handle=PadHandle(iid, "bench pad"))
    pad.connect()
    pad_events = [E(pygame.CONTROLLERAXISMOTION, instance_id=iid, axis=a, value=v) for a, v in (
        (pygame.CONTROLLER_AXIS_TRIGGERRIGHT, 20000), (pygame.CONTROLLER_AXIS_LEFTX, -12000),
        (pygame.CONTROLLER_AXIS_LEFTY, 300))]
    pad_buttons = pad_events + [E(pygame.CONTROLLERBUTTONDOWN, instance_id=iid, button=0),
                                E(pygame.CONTROLLERBUTTONUP, instance_id=iid, button=0)]
    wheel = Gamepad(handle=PadHandle(iid, "bench wheel", kind=JOYSTICK))
    wheel.connect()
    wheel_events = [E(pygame.JOYAXISMOTION, instance_id=iid, axis=a, value=v)
                    for a, v in ((0, -0.3), (5, 0.2), (2, -1.0))]
    kb = Keyboard()
    kb.connect()
    kb_events = [E(pygame.KEYDOWN, key=pygame.K_w, mod=0), E(pygame.KEYUP, key=pygame.K_a, mod=0)]
    # a script with a step every tick, so every read posts and pumps real queue events
    n = args.ticks * 6
    script = parse_script({"step": [{"t": k / 30, "righttrigger": (k % 10) / 10,
                                     "leftx": ((k % 7) - 3) / 3} for k in range(n)]})
    vg = VirtualGamepad(script)
    vg.connect()

    cases = [
        ("gamepad, no events", lambda: pad.read([])),
        ("gamepad, 3 axis events", lambda: pad.read(pad_events)),
        ("gamepad, 3 axes + button down/up", lambda: pad.read(pad_buttons)),
        ("wheel (raw joystick), 3 axis events", lambda: wheel.read(wheel_events)),
        ("keyboard, 2 key events", lambda: kb.read(kb_events, frame_ms=33.3)),
        ("virtual pad: post + pump queue + map", lambda: vg.read()),
    ]
    base = best_us(baseline, args.ticks)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, pygame {pygame.version.ver}")
    print(f"baseline (inline arithmetic + quantise, no device): {base:7.2f} us/tick")
    worst = 0.0
    for name, fn in cases:
        us = best_us(fn, args.ticks)
        worst = max(worst, us)
        print(f"{name:40s} {us:7.2f} us/tick  x{us / base:5.1f} baseline  "
              f"{'ok' if us < TARGET_US else 'OVER'} (target {TARGET_US:.0f} us)")
    print(f"worst case {worst:.2f} us = {worst / TARGET_US:.0%} of the {TARGET_US:.0f} us target")


if __name__ == "__main__":
    main()
