"""Test-wide environment: no screen, no sound, EGL without a display."""
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("EGL_PLATFORM", "surfaceless")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _private_cache_home(tmp_path_factory, monkeypatch):
    """Caches (the trainer's training cache) go to a per-test folder, never to ~/.cache."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg-cache")))


@pytest.fixture
def pygame_queue():
    """A clean, real pygame event queue (dummy video driver) around a test."""
    import pygame

    pygame.display.init()
    pygame.event.clear()
    yield pygame
    pygame.event.clear()


class RecordedRoutes:
    """Real routes recorded once per test session with the collector's own code path
    (tests/routes_fixture.py, :class:`collector.collect.Collection`), each made the first
    time a test asks for it. The files are shared: a test that changes one copies it into
    its own ``tmp_path`` first."""

    def __init__(self, root) -> None:
        self.root = root
        self._made: dict = {}

    def _once(self, key, make):
        if key not in self._made:
            self._made[key] = make()
        return self._made[key]

    @property
    def short(self):
        """17 frames of the expert's drive (seed 1, slot 2-4, train), sensors at 64 x 48:
        ``complete``, kept by the time limit (outcome "TR")."""
        from tests.routes_fixture import record_route

        return self._once("short", lambda: record_route(
            self.root / "short" / "short.h5", seed=1, slot_id="2-4", max_frames=17))

    @property
    def parked_drive_only(self):
        """A whole expert route that parks (seed 1, slot 2-4, val), before its sensors
        are rendered: ``drive_only``."""
        from tests.routes_fixture import record_route

        return self._once("parked", lambda: record_route(
            self.root / "parked" / "parked.h5", seed=1, slot_id="2-4", sensors=False,
            split="val"))

    @property
    def collected(self):
        """(root, schedule file, dataset folder): two routes of the tiny schedule
        (tests/collector_helpers.py) collected by :class:`Collection` with the expert,
        sensors at 48 x 36 (tiny renderer), with the collector's manifest."""
        return self._once("collected", self._collect)

    @property
    def parked(self):
        """A whole parked expert route, ``complete``: the first file of :attr:`collected`."""
        return sorted(self.collected[2].glob("*.h5"))[0]

    def _collect(self):
        from collector_helpers import write_schedule
        from tests.routes_fixture import collect

        root = self.root / "collected"
        root.mkdir()
        sched = write_schedule(root)
        collect(root / "out", sched, limit=2)
        return root, sched, root / "out" / "tiny"


@pytest.fixture(scope="session")
def recorded_routes(tmp_path_factory):
    """The session's shared real routes (see :class:`RecordedRoutes`)."""
    return RecordedRoutes(tmp_path_factory.mktemp("recorded-routes"))
