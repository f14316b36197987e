"""The textual dashboard driven for real under App.run_test(): progress, keys, worker."""

import asyncio
import signal
import threading
import time

import pytest
from textual.widgets import Log, ProgressBar, Static

from collector.dashboard import CollectorDashboard, run_dashboard
from collector.status import Requests, RouteStatus, Status, StatusBoard


def filled_board() -> StatusBoard:
    return StatusBoard(Status(
        scenario="gen2b", driver="auto", total={"train": 248, "val": 104},
        done={"train": 62, "val": 26}, slot_counts={"2-2": (3, 6), "3-16": (6, 6)},
        route=RouteStatus(route_id="train-0063", split="train", seed=15, target_slot="3-16",
                          weather=2, start="near-right", attempt=2, speed_kmh=3.4, gear=-1,
                          throttle=0.1, steer=0.4),
        render_queue=5, render_fps=9.5, disk_bytes=5 * 1024 ** 3, eta_s=3600.0,
        log=("route train-0062 parked",)))


def text_of(app, selector: str) -> str:
    return str(app.query_one(selector, Static).content)


def run(coro):
    return asyncio.run(coro)


def test_shows_progress_slots_route_and_log():
    board = filled_board()

    async def go():
        app = CollectorDashboard(board, Requests(), refresh_s=0.05)
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            train = app.query_one("#bar-train", ProgressBar)
            val = app.query_one("#bar-val", ProgressBar)
            assert (train.progress, train.total) == (62, 248)
            assert (val.progress, val.total) == (26, 104)
            route = text_of(app, "#route-text")
            assert "train-0063" in route and "weather 2 (shadow on 3-8)" in route
            assert "3.4 km/h  R" in route
            assert "queue 5  9.5 frames/s" in text_of(app, "#stats")
            assert "5.00 GiB" in text_of(app, "#stats")
            log = app.query_one("#log", Log)
            assert list(log.lines) == ["route train-0062 parked"]
            grid = app.query_one("#slot-grid", Static).content
            rows = [list(col.cells) for col in grid.columns]
            assert [str(c) for c in rows[2]] == ["3/6", "-"]  # column 2: rows 2 and 3
            assert [str(c) for c in rows[16]] == ["-", "6/6"]
            # the loop moves on: the timer picks the new snapshot up
            board.update(done={"train": 63, "val": 26})
            board.update_route(route_id="train-0064")
            board.log("route train-0063 parked")
            await pilot.pause(0.2)
            assert train.progress == 63
            assert "train-0064" in text_of(app, "#route-text")
            assert list(log.lines)[-1] == "route train-0063 parked"

    run(go())


def test_keys_post_requests():
    requests = Requests()

    async def go():
        app = CollectorDashboard(filled_board(), requests)
        async with app.run_test() as pilot:
            await pilot.press("p")
            assert requests.take() == ["pause"]
            await pilot.press("s", "q")
            assert requests.take() == ["skip", "quit"]
            await pilot.press("x")
            assert requests.take() == []

    run(go())


def test_worker_runs_in_a_thread_and_the_app_exits_after_finished():
    board = filled_board()
    release = threading.Event()
    seen = {}

    def worker():
        seen["thread"] = threading.current_thread() is not threading.main_thread()
        release.wait(5)
        board.update(finished=True)
        return "done"

    async def go():
        app = CollectorDashboard(board, Requests(), worker=worker, finish_delay_s=0.3)
        async with app.run_test() as pilot:
            await pilot.pause(0.1)
            assert "collecting" in text_of(app, "#state")
            release.set()
            for _ in range(50):
                await pilot.pause(0.05)
                if app.finished_text:
                    break
            assert text_of(app, "#state") == "finished"
            assert app.is_running
            await pilot.pause(0.5)
            assert not app.is_running  # exited on its own after showing "finished"
        return app

    app = run(go())
    assert seen["thread"] and app.worker_result.result == "done"


def test_run_dashboard_returns_the_workers_result():
    board = StatusBoard()

    def worker():
        board.update(routes_this_run=2)
        return {"routes": 2}

    assert run_dashboard(board, Requests(), worker, finish_delay_s=0,
                         headless=True) == {"routes": 2}


def test_run_dashboard_reraises_the_workers_exception():
    def worker():
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        run_dashboard(StatusBoard(), Requests(), worker, finish_delay_s=0, headless=True)


def paced_worker(requests: Requests, ticks: list):
    """A drive loop as the collector runs it: real-time ticks until the stop event."""
    from collector.pacing import PacingConfig, run_fixed_rate

    def work():
        return run_fixed_rate(lambda k: ticks.append(k) is None, PacingConfig(100.0),
                              stop=requests.stopped)
    return work


@pytest.mark.parametrize("key", ["ctrl+c", "ctrl+q"])
def test_ctrl_c_and_ctrl_q_stop_the_running_loop_and_close(key):
    requests, ticks, said = Requests(), [], []

    async def go():
        app = CollectorDashboard(StatusBoard(), requests, worker=paced_worker(requests, ticks),
                                 finish_delay_s=5.0, on_interrupt=said.append)
        async with app.run_test() as pilot:
            await pilot.pause(0.3)
            assert ticks and not requests.stopped.is_set()
            await pilot.press(key)
            assert said == [2]  # the run's stop, as SIGINT's (signal.SIGINT == 2)
            requests.post("stop")  # what Collection.interrupt posts
            t0 = asyncio.get_running_loop().time()
            while app.is_running and asyncio.get_running_loop().time() - t0 < 3:
                await pilot.pause(0.05)
            assert not app.is_running  # no finish delay after a stop
        return app

    app = run(go())
    assert app.worker_result.done.is_set() and app.worker_result.result.stopped


def test_a_second_ctrl_c_in_the_dashboard_never_leaves_the_loop_driving():
    """parking-collect's handler (scenarios/tools/runfolder.py graceful_sigint): a second SIGINT
    raises KeyboardInterrupt in the main thread, inside the dashboard; the worker still
    pacing ticks is stopped and waited for before it goes on up."""
    from scenarios.tools.runfolder import graceful_sigint as _ctrl_c

    requests, ticks, first = Requests(), [], []
    work = paced_worker(requests, ticks)
    main = threading.main_thread().ident

    def press_twice():
        signal.pthread_kill(main, signal.SIGINT)
        time.sleep(0.2)
        signal.pthread_kill(main, signal.SIGINT)

    def worker():
        threading.Timer(0.5, press_twice).start()
        return work()

    with pytest.raises(KeyboardInterrupt), _ctrl_c(first.append):
        run_dashboard(StatusBoard(), requests, worker, headless=True)
    assert first == [signal.SIGINT] and requests.stopped.is_set()
    n = len(ticks)
    time.sleep(0.1)
    assert n and len(ticks) == n  # nothing ticks any more
