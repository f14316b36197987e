"""Controller rumble: short patterns on collector events, through SDL's rumble.

    rumbler = Rumbler(lambda: pad_device)      # the SDL Controller or Joystick (or None)
    rumbler.play("parked")                      # first pulse now
    rumbler.poll()                              # every tick: later pulses when due

Patterns (pulses of low / high frequency motor strength 0..1 for a duration):

- ``collision``: one short pulse (150 ms);
- ``parked``: a double pulse (2 x 120 ms, 120 ms apart);
- ``discarded``: one long pulse (700 ms), a route discarded at review.

The device boundary is one call, ``device.rumble(low, high, duration_ms)`` (pygame's
``_sdl2.controller.Controller.rumble`` and ``Joystick.rumble``); it returns False on a
pad without rumble motors. No device, a device without the method, a False or an SDL
error: the rumble is silently absent (it is a nicety, never a failure). The gamepad
config's ``rumble = false`` turns it off.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

# name -> pulses (start offset ms, low, high, duration ms)
PATTERNS: dict[str, tuple[tuple[int, float, float, int], ...]] = {
    "collision": ((0, 0.7, 1.0, 150),),
    "parked": ((0, 0.5, 0.6, 120), (240, 0.5, 0.6, 120)),
    "discarded": ((0, 1.0, 1.0, 700),),
}


class Rumbler:
    def __init__(self, device: Callable[[], Any], enabled: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._device = device
        self.enabled = enabled
        self._clock = clock
        self._pending: list[tuple[float, float, float, int]] = []  # (due s, low, high, ms)
        self.supported: bool | None = None  # None until the first try

    def play(self, name: str) -> None:
        if name not in PATTERNS:
            raise ValueError(f"unknown rumble pattern {name!r}: {', '.join(PATTERNS)}")
        if not self.enabled or self.supported is False:
            return
        now = self._clock()
        self._pending = [(now + off / 1000.0, lo, hi, ms) for off, lo, hi, ms in PATTERNS[name]]
        self.poll()

    def poll(self) -> None:
        """Send the pulses that are due."""
        if not self._pending:
            return
        now = self._clock()
        due = [p for p in self._pending if p[0] <= now + 1e-9]
        self._pending = [p for p in self._pending if p[0] > now + 1e-9]
        for _, lo, hi, ms in due:
            self._send(lo, hi, ms)

    @property
    def busy(self) -> bool:
        return bool(self._pending)

    def _send(self, low: float, high: float, ms: int) -> None:
        dev = self._device()
        fn = getattr(dev, "rumble", None)
        if fn is None:
            return
        try:
            ok = fn(low, high, ms)
        except Exception:  # pygame.error and friends: a pad that cannot rumble
            ok = False
        if ok is False:
            self.supported = False
            self._pending = []
        else:
            self.supported = True
