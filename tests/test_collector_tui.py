"""Collection under the real textual dashboard: the world and the render workers start
while textual has replaced sys.stdout / sys.stderr (two crashes found by running the TUI)."""

from collector.dashboard import run_dashboard
from collector.render_queue import RenderQueue
from collector.status import Requests, StatusBoard
from scenarios.core.scene import SceneSpec
from scenarios.sim.world import ParkingWorld


def test_world_and_render_pool_start_inside_the_dashboard(tmp_path):
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()  # what parking-collect does before the dashboard

    def work():
        with ParkingWorld(SceneSpec(0, 0, "2-1")) as w:  # silences pybullet's C stdout
            w.step(throttle=0.2)
        queue = RenderQueue(1, "auto")
        queue.submit(tmp_path / "missing.h5")  # starts the worker pool (the failure point)
        queue.close(wait=True)
        return "ok"

    assert run_dashboard(StatusBoard(), Requests(), work, finish_delay_s=0,
                         headless=True) == "ok"


def test_window_without_a_display_is_one_clear_line(tmp_path, monkeypatch, capsys):
    from collector.cli import main
    from collector_helpers import write_schedule

    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    out = tmp_path / "out"
    rc = main(["--schedule", str(write_schedule(tmp_path)), "--driver", "keyboard",
               "--no-tui", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "no display" in err and "--headless" in err
    assert not out.exists()  # nothing written
