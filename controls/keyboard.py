"""Keyboard driving with the original pipeline's semantics (docs/original-pipeline.md,
"Controls").

Per frame (one ``read``):

- W / Up held: throttle += 0.05 up to 0.5; not held: throttle = 0.
- S / Down / Space held: brake += 0.2 up to 1; not held: brake = 0.
- A / Left (steer left, positive in our world) or D / Right: the steer cache moves by
  5e-4 x frame ms; pressing the opposite side while the cache points the other way resets
  it to 0 for that frame; no steer key: cache = 0. Cache clamped to +/-0.7; the command's
  steer is the cache rounded to 0.1 (as the original did).
- Q toggles reverse; Backspace restarts the route; P pauses / resumes; Esc quits after
  this route; H hands the car back (``--takeover``).

Held keys come from KEYDOWN / KEYUP events (not ``pygame.key.get_pressed``, which ignores
posted events), so a key pressed and released between two frames still counts for one
frame instead of being lost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from controls.command import PAPER_GRID, Command, ControlEvent, QuantGrid
from controls.device import ControlDevice


@dataclass(frozen=True)
class KeyboardConfig:
    throttle_step: float = 0.05  # per frame while held
    throttle_max: float = 0.5
    brake_step: float = 0.2  # per frame while held
    brake_max: float = 1.0
    steer_rate: float = 5e-4  # steer units per millisecond of frame time
    steer_max: float = 0.7
    steer_round: int = 1  # decimals of the reported steer

    def __post_init__(self) -> None:
        for name in ("throttle_step", "throttle_max", "brake_step", "brake_max",
                     "steer_rate", "steer_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"KeyboardConfig.{name} must be > 0")


class Keyboard(ControlDevice):
    def __init__(self, config: KeyboardConfig = KeyboardConfig(),
                 grid: QuantGrid = PAPER_GRID) -> None:
        super().__init__(grid)
        import pygame

        self.config = config
        self._pg = pygame
        self.event_types = (pygame.KEYDOWN, pygame.KEYUP)
        self._throttle_keys = frozenset((pygame.K_w, pygame.K_UP))
        self._brake_keys = frozenset((pygame.K_s, pygame.K_DOWN, pygame.K_SPACE))
        self._left_keys = frozenset((pygame.K_a, pygame.K_LEFT))
        self._right_keys = frozenset((pygame.K_d, pygame.K_RIGHT))
        self._event_keys = {
            pygame.K_q: ControlEvent.TOGGLE_REVERSE,
            pygame.K_BACKSPACE: ControlEvent.RESTART_ROUTE,
            pygame.K_p: ControlEvent.PAUSE,
            pygame.K_ESCAPE: ControlEvent.QUIT_AFTER_ROUTE,
            pygame.K_h: ControlEvent.HAND_BACK,
        }
        self._held: set[int] = set()
        self._tapped: set[int] = set()  # went down during this frame
        self.throttle = 0.0
        self.brake = 0.0
        self.steer_cache = 0.0

    def connect(self) -> None:
        if not self._pg.display.get_init():
            self._pg.display.init()  # the event queue lives in the video subsystem
        super().connect()

    def reset(self) -> None:
        # keys physically held stay held (their KEYUP is still to come); only the ramps restart
        super().reset()
        self.throttle = self.brake = self.steer_cache = 0.0

    def _handle(self, event: Any) -> None:
        if event.type == self._pg.KEYDOWN:
            self._held.add(event.key)
            self._tapped.add(event.key)
            if event.key in self._event_keys:
                self._emit(self._event_keys[event.key])
        elif event.type == self._pg.KEYUP:
            self._held.discard(event.key)

    def _down(self, keys: frozenset[int]) -> bool:
        return not keys.isdisjoint(self._held) or not keys.isdisjoint(self._tapped)

    def _command(self, frame_ms: float) -> Command:
        c = self.config
        if self._down(self._throttle_keys):
            self.throttle = min(self.throttle + c.throttle_step, c.throttle_max)
        else:
            self.throttle = 0.0
        if self._down(self._brake_keys):
            self.brake = min(self.brake + c.brake_step, c.brake_max)
        else:
            self.brake = 0.0
        step = c.steer_rate * float(frame_ms)
        if self._down(self._left_keys):
            self.steer_cache = 0.0 if self.steer_cache < 0 else self.steer_cache + step
        elif self._down(self._right_keys):
            self.steer_cache = 0.0 if self.steer_cache > 0 else self.steer_cache - step
        else:
            self.steer_cache = 0.0
        self.steer_cache = min(c.steer_max, max(-c.steer_max, self.steer_cache))
        self._tapped.clear()
        return Command(self.throttle, self.brake, round(self.steer_cache, c.steer_round) + 0.0,
                       self.reverse, False)
