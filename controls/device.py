"""The device interface every command source implements (keyboard, gamepad, virtual pad).

A device is connected once, read once per control tick, and disconnected in ``finally``
(or used as a context manager). One read gives a :class:`DeviceReading`: the device's raw
command (for recording), the same command quantised to the grid (for driving and for the
dataset) and the discrete events that happened since the last read::

    with Keyboard() as kb:
        while running:
            raw, cmd, events = kb.read(pygame.event.get(), frame_ms=33.3)

``read(events)`` processes a list of pygame events that the caller's loop already took
from the queue (the drive loop owns ``pygame.event.get()``); ``read()`` with no list
pumps the device's own event types from the queue itself, leaving the others there.
"""

from __future__ import annotations

import abc
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from controls.command import PAPER_GRID, Command, ControlEvent, QuantGrid, quantise
from scenarios.core.clock import FRAME_MS

DEFAULT_FRAME_MS = FRAME_MS  # one physics tick (scenarios.core.clock)


class DeviceError(RuntimeError):
    """A device could not be used; the message is one line a user can act on."""


class NoControllerError(DeviceError):
    pass


@dataclass(frozen=True)
class DeviceReading:
    raw: Command  # what the device asked for, before quantisation
    command: Command  # ``raw`` on the quantisation grid: drive and record this
    events: tuple[ControlEvent, ...] = ()

    def __iter__(self) -> Iterator[Any]:  # allows ``raw, cmd, events = dev.read(...)``
        return iter((self.raw, self.command, self.events))


class ControlDevice(abc.ABC):
    """Base class: connect / read / disconnect, usable as a context manager."""

    #: pygame event types this device consumes (used by ``read()`` to pump the queue)
    event_types: tuple[int, ...] = ()

    def __init__(self, grid: QuantGrid = PAPER_GRID) -> None:
        self.grid = grid
        self.connected = False
        self.reverse = False  # current gear, toggled by TOGGLE_REVERSE
        self._events: list[ControlEvent] = []

    # lifecycle -------------------------------------------------------------
    def connect(self) -> None:
        self.connected = True

    def disconnect(self) -> None:
        self.connected = False

    def __enter__(self) -> "ControlDevice":
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    def reset(self) -> None:
        """Back to rest for a new attempt: forward gear, no held ramps."""
        self.reverse = False

    # per tick --------------------------------------------------------------
    def read(self, events: Sequence[Any] | None = None, *,
             frame_ms: float = DEFAULT_FRAME_MS) -> DeviceReading:
        if not self.connected:
            raise DeviceError(f"{type(self).__name__} is not connected; call connect() first")
        if events is None:
            events = self._pump()
        self._events = []
        for ev in events:
            self._handle(ev)
        raw = self._command(frame_ms)
        return DeviceReading(raw, self._quantise(raw), tuple(self._events))

    def _quantise(self, raw: Command) -> Command:
        return quantise(raw, self.grid)

    def _pump(self) -> list[Any]:
        import pygame

        return pygame.event.get(self.event_types) if self.event_types else []

    def _emit(self, event: ControlEvent) -> None:
        if event is ControlEvent.TOGGLE_REVERSE:
            self.reverse = not self.reverse
        self._events.append(event)

    @abc.abstractmethod
    def _handle(self, event: Any) -> None:
        """Update the device state from one pygame event."""

    @abc.abstractmethod
    def _command(self, frame_ms: float) -> Command:
        """The raw command for this tick, after all of its events were handled."""


def emitted(readings: Iterable[DeviceReading]) -> list[ControlEvent]:
    """All events of a sequence of readings, in order (handy for tests and logs)."""
    return [e for r in readings for e in r.events]
