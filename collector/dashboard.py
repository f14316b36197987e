"""The collector's textual dashboard: progress, slot grid, current route, render queue, log.

    result = run_dashboard(board, requests, lambda: collect(config, board, requests))

The dashboard only reads :class:`~collector.status.Status` snapshots from a
:class:`~collector.status.StatusBoard` (on a 0.2 s timer) and posts requests
(``p`` pause, ``s`` skip route, ``q`` quit after the route; ``ctrl+c`` and ``ctrl+q``
stop now: the attempt in progress is dropped). The collection itself runs in a thread
worker; when it returns the dashboard shows "finished" and exits, and
:func:`run_dashboard` returns its result (or re-raises its exception). The worker never
outlives the dashboard: closed in any way, it posts "stop" and waits for the loop. All
text comes from the pure helpers below and in :mod:`collector.viewfmt`.
"""

from __future__ import annotations

import signal
import threading
from typing import Callable

from rich.table import Table
from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Footer, Header, Log, ProgressBar, Static

from collector import viewfmt
from collector.status import Requests, Status, StatusBoard
from scenarios.core import lot

GRID_ROWS = (2, 3)  # the rows that hold target slots, as the lot lays them out
WORKER_STOP_S = 10.0  # the most the closed dashboard waits for the stopped drive loop


# ---------------------------------------------------------------- pure helpers
def grid_rows(slot_counts: dict) -> tuple:
    """The rows the grid shows: 2 and 3, and "P" (the kerb-side parallel bays P-1 ... P-8,
    under columns 1-8) when any is scheduled."""
    parallel = any(k.startswith("P-") and v[1] > 0 for k, v in slot_counts.items())
    return GRID_ROWS + (("P",) if parallel else ())


def slot_grid(slot_counts: dict, rows=None, columns=lot.COLUMNS) -> list[list[str]]:
    """Cells "done/total" (or "-") for each row of the lot, columns 1..16 left to right
    (the parallel row: its 8 bays, then blanks)."""
    rows = grid_rows(slot_counts) if rows is None else rows
    return [[viewfmt.slot_cell(slot_counts.get(f"{r}-{c}"))
             if r != "P" or c <= lot.PARALLEL_COUNT else "" for c in columns] for r in rows]


def slot_style(counts: tuple[int, int] | None) -> str:
    """Rich style of a slot cell: complete green, started yellow, untouched plain, unused dim."""
    if not counts or counts[1] <= 0:
        return "dim"
    done, total = counts
    if done >= total:
        return "bold green"
    return "yellow" if done > 0 else ""


def slot_table(slot_counts: dict) -> Table:
    table = Table(box=None, pad_edge=False, expand=True, show_edge=False)
    table.add_column("row", justify="right", style="bold")
    for c in lot.COLUMNS:
        table.add_column(str(c), justify="center")
    rows = grid_rows(slot_counts)
    for r, cells in zip(rows, slot_grid(slot_counts, rows)):
        styled = [Text(cell, style=slot_style(slot_counts.get(f"{r}-{c}")))
                  for c, cell in zip(lot.COLUMNS, cells)]
        table.add_row(str(r), *styled)
    return table


def stats_text(status: Status) -> str:
    # keys of 11 characters: every row fits a panel of a 100-column terminal
    rows = (("this run", f"{status.routes_this_run} route(s)"),
            ("discarded", f"{status.discarded_attempts} attempt(s)"),
            ("takeovers", str(status.takeovers)),
            ("failed kept", str(status.kept_failed)),
            ("render", viewfmt.render_line(status)),
            ("disk", viewfmt.format_bytes(status.disk_bytes)),
            ("elapsed", viewfmt.format_duration(status.elapsed_s)),
            ("ETA", viewfmt.eta_text(status)))
    return "\n".join(f"{k:<12}{v}" for k, v in rows)


def driver_stats_text(status: Status) -> str:
    """This driver's mean errors and time on the dataset, beside the expert's."""
    from collector.driverstats import stats_lines

    if status.driver_stats is None:
        return ""
    return "\n".join(["", "this driver on this dataset (means):",
                      *stats_lines(status.driver_stats)])


def route_text(status: Status) -> str:
    # lines of at most 46 characters: the panel's width in a 100-column terminal
    r = status.route
    lines = [r.route_id or viewfmt.route_title(r),
             f"slot {r.target_slot or '-'}   split {r.split or '-'}   seed {r.seed}",
             f"weather {viewfmt.weather_label(r.weather)}   {r.condition}",
             f"start {r.start or '-'}   attempt {r.attempt}",
             f"discarded on this route {r.discarded}   route time {r.sim_time_s:.1f} s",
             f"{viewfmt.speed_line(r)}   {viewfmt.goal_line(r)}", viewfmt.pedal_line(r)]
    if viewfmt.driving_line(status):
        lines.append(viewfmt.driving_line(status))
    parked = viewfmt.parked_line(r)
    if parked:
        lines.append(parked)
    if viewfmt.labels_line(r):
        lines.append(viewfmt.labels_line(r))
    if r.message:
        lines.append(f"> {r.message}")
    return "\n".join(lines)


def header_text(status: Status) -> str:
    scenario = status.scenario or "-"
    driver = status.driver or "-"
    return f"scenario {scenario}   driver {driver}   {viewfmt.state_label(status)}"


# ---------------------------------------------------------------- the app
class _WorkerResult:
    """What the worker returned or raised, kept outside textual's worker bookkeeping."""

    def __init__(self) -> None:
        self.done = threading.Event()
        self.result: object = None
        self.error: BaseException | None = None


class CollectorDashboard(App):
    """Live view of a collection run; keys post requests to the drive loop."""

    CSS_PATH = "dashboard.tcss"
    TITLE = "parking-collect"
    BINDINGS = [
        ("p", "request_pause", "Pause / resume"),
        ("s", "request_skip", "Skip route"),
        ("q", "request_quit", "Quit after route"),
        # the terminal's Ctrl-C is a key here (textual's raw mode): the same stop as SIGINT
        Binding("ctrl+c", "interrupt", "Stop now", priority=True),
        Binding("ctrl+q", "interrupt", "Stop now", show=False, priority=True),
    ]

    def __init__(self, board: StatusBoard, requests: Requests,
                 worker: Callable[[], object] | None = None, refresh_s: float = 0.2,
                 finish_delay_s: float = 1.0,
                 on_interrupt: Callable[[int], object] | None = None) -> None:
        super().__init__()
        self.on_interrupt = on_interrupt  # the run's stop (Collection.interrupt), by signum
        self.board = board
        self.requests = requests
        self.refresh_s = refresh_s
        self.finish_delay_s = finish_delay_s
        self._work = worker
        self.worker_result = _WorkerResult()
        self._shown: Status | None = None
        self._bars: dict[str, tuple[Static, ProgressBar]] = {}
        self._log_lines: tuple[str, ...] = ()
        self.finished_text = ""

    def compose(self) -> ComposeResult:
        yield Header()
        yield Static("", id="state")
        with Horizontal(id="top"):
            with Vertical(id="progress", classes="panel"):
                yield Static("Schedule", classes="title")
                yield Vertical(id="bars")
                yield Static("", id="stats")
                yield Static("", id="driver-stats")
            with Vertical(id="route", classes="panel"):
                yield Static("Current route", classes="title")
                yield Static("", id="route-text")
        with Vertical(id="slots", classes="panel"):
            yield Static("Slots (done / total)", classes="title")
            yield Static("", id="slot-grid")
        yield Log(id="log", classes="panel", max_lines=200)
        yield Footer()

    def on_mount(self) -> None:
        self.query_one("#log", Log).border_title = "Log"
        self.refresh_status()
        self.set_interval(self.refresh_s, self.refresh_status)
        if self._work is not None:
            self.run_worker(self._run_work, thread=True, exit_on_error=False, name="collector")

    def on_unmount(self) -> None:
        if self._work is not None and not self.worker_result.done.is_set():
            # closed while collecting: the loop stops now (run_dashboard waits for it)
            self.requests.post("stop")

    # -------------------------------------------------------------- the worker
    def _run_work(self) -> None:
        try:
            self.worker_result.result = self._work()
        except BaseException as error:  # noqa: BLE001 - handed to run_dashboard
            self.worker_result.error = error
        finally:
            self.worker_result.done.set()
            try:
                self.call_from_thread(self._work_done)
            except RuntimeError:  # the app already closed
                pass

    def _work_done(self) -> None:
        self.refresh_status()
        if self.worker_result.error is None:
            self.finished_text = "finished"
        else:
            self.finished_text = f"failed: {self.worker_result.error}"
        self.query_one("#state", Static).update(self.finished_text)
        if self.finish_delay_s > 0 and not self.requests.stopped.is_set():
            self.set_timer(self.finish_delay_s, self.exit)
        else:
            self.exit()

    # -------------------------------------------------------------- keys
    def action_request_pause(self) -> None:
        self.requests.post("pause")
        self.notify("pause / resume requested", timeout=2)

    def action_request_skip(self) -> None:
        self.requests.post("skip")
        self.notify("skipping this route", timeout=2)

    def action_interrupt(self) -> None:
        """Ctrl-C / ctrl+q: stop the run now (as SIGINT does); without a run, close."""
        if self._work is None or self.worker_result.done.is_set():
            self.exit()
            return
        if self.requests.stopped.is_set():
            return
        if self.on_interrupt is not None:
            self.on_interrupt(signal.SIGINT)
        else:
            self.requests.post("stop")
        self.query_one("#state", Static).update("stopping now: the attempt in progress is "
                                                "dropped")

    def action_request_quit(self) -> None:
        self.requests.post("quit")
        self.notify("quitting after this route", timeout=3)

    # -------------------------------------------------------------- refresh
    def refresh_status(self) -> None:
        status = self.board.get()
        if status is self._shown:  # snapshots are immutable: same object, nothing new
            return
        self._shown = status
        if not self.finished_text:
            self.query_one("#state", Static).update(header_text(status))
        self._update_bars(status)
        self.query_one("#stats", Static).update(stats_text(status))
        self.query_one("#driver-stats", Static).update(driver_stats_text(status))
        self.query_one("#route-text", Static).update(route_text(status))
        self.query_one("#slot-grid", Static).update(slot_table(status.slot_counts))
        if status.log != self._log_lines:
            log = self.query_one("#log", Log)
            log.clear()
            log.write_lines(status.log)
            self._log_lines = status.log

    def _update_bars(self, status: Status) -> None:
        holder = self.query_one("#bars", Vertical)
        for split, done, total in viewfmt.split_progress(status):
            if split not in self._bars:
                label = Static("", classes="split-label")
                bar = ProgressBar(total=max(total, 1), show_eta=False, id=f"bar-{split}")
                holder.mount(Horizontal(label, bar, classes="split"))
                self._bars[split] = (label, bar)
            label, bar = self._bars[split]
            label.update(f"{split:<6} {done:>4} / {total:<4}")
            bar.update(total=max(total, 1), progress=min(done, max(total, 1)))


def run_dashboard(board: StatusBoard, requests: Requests, worker: Callable[[], object],
                  finish_delay_s: float = 1.0, headless: bool = False,
                  on_interrupt: Callable[[int], object] | None = None) -> object:
    """Run the dashboard in this thread and ``worker`` in a thread; return its result.

    Ctrl-C / ctrl+q in the dashboard call ``on_interrupt(SIGINT)`` (else post "stop").
    However the dashboard ends (a key, a KeyboardInterrupt), a worker still running is
    stopped ("stop") and waited for (at most WORKER_STOP_S), so the process never exits
    with the loop still driving. The worker's exception, if any, is re-raised here.
    """
    app = CollectorDashboard(board, requests, worker, finish_delay_s=finish_delay_s,
                             on_interrupt=on_interrupt)
    try:
        app.run(headless=headless)
    finally:
        if not app.worker_result.done.is_set():
            requests.post("stop")
            if not app.worker_result.done.wait(WORKER_STOP_S):
                raise RuntimeError(f"the drive loop did not stop in {WORKER_STOP_S:g} s")
    if app.worker_result.error is not None:
        raise app.worker_result.error
    return app.worker_result.result
