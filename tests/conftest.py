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
