"""``parking-collect --ray``: one route per Ray task, on a folder every node can see.

The process that runs ``parking-collect`` keeps what it keeps without Ray: the dataset lock
(with ``--shard K/N`` the shard's), the resume rules, the manifest and the summary
(:class:`collector.collect.Collection`). Each Ray task builds the driver (once per worker
process), drives one route through :func:`collector.collect.drive_route` into
``<route>.h5`` (written as ``.partial`` and renamed, as always), renders its sensors in the
same worker and returns the session's result; the manifest entry is written here as each
task returns. A route whose worker dies is driven again from the start (the
expert's routes are deterministic: the same file). Routes left ``drive_only`` by an earlier
run are rendered as tasks of their own first.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from collector.collect import Collection, Summary, drive_route, route_path
from collector.dataset.routefile import STATUS_DRIVE_ONLY
from collector.pacing import PacingConfig
from scenarios.core.clock import PHYSICS_HZ

_DRIVERS: dict = {}  # per worker process: the driver of a config, built once


def _driver(dcfg):
    key = repr(dcfg)
    if key not in _DRIVERS:
        from controls.drivers import make_driver

        for old in _DRIVERS.values():
            getattr(old, "close", lambda: None)()
        _DRIVERS.clear()
        driver = make_driver(dcfg)
        getattr(driver, "connect", lambda: None)()
        _DRIVERS[key] = driver
    return _DRIVERS[key]


def _render(path: str, renderer: str):
    """The sensors of a recorded route: (RenderResult, None) or (None, why it failed)."""
    from collector.dataset.rerender import render_route

    try:
        return render_route(path, renderer=renderer), None
    except Exception as e:  # noqa: BLE001 - the route stays drive_only, as in the pool
        return None, f"{type(e).__name__}: {e}"


def ray_route(kind: str, payload: str, folder: str, preset: str, cfg, dcfg) -> tuple:
    """Ray task: ``kind`` "drive" (payload: the task spec's JSON) drives and renders one
    route; "render" (payload: a drive_only file) renders one. Returns ``(kind, payload,
    RouteResult | None, RenderResult | None, render error | None)``."""
    from collector.session import RouteEnd
    from scenarios.tasks.taskspec import TaskSpec

    if kind == "render":
        return (kind, payload, None, *_render(payload, cfg.renderer))
    spec = TaskSpec.from_json(payload)
    result = drive_route(spec, Path(folder), preset, cfg, _driver(dcfg),
                         PacingConfig(PHYSICS_HZ, False))
    if result.end in (RouteEnd.PARKED, RouteEnd.KEPT_FAILED):
        return (kind, payload, result,
                *_render(str(route_path(Path(folder), spec)), cfg.renderer))
    return kind, payload, result, None, None


def run_on_ray(col: Collection, dcfg, address: str, num_cpus: int | None = None) -> Summary:
    """Collect ``col``'s routes (prepared: the lock is held) as Ray tasks; the summary of
    the run, as :meth:`Collection.run` gives it. The lock is released at the end."""
    from scenarios.tools.rayutil import ray_session, run_tasks

    folder = str(col.folder.resolve())
    renders = [str(route_path(col.folder.resolve(), r)) for r in col.routes
               if (e := col.manifest.routes.get(r.route_id)) is not None
               and e.status == STATUS_DRIVE_ONLY]
    todo = [r for r in col.routes if r.route_id not in col.manifest.routes]
    if col.cfg.limit is not None:
        todo = todo[:col.cfg.limit]
    by_json = {r.to_json(): r for r in todo}
    position = {r.route_id: i for i, r in enumerate(col.routes, start=1)}
    jobs = [("render", p, folder, col.schedule.name, col.cfg, dcfg) for p in renders]
    jobs += [("drive", j, folder, col.schedule.name, col.cfg, dcfg) for j in by_json]
    failures: list[tuple[str, str]] = []
    col.board.update(scenario=col.schedule.name, driver=col.cfg.driver_name)
    for p in renders:
        col.emit(f"{Path(p).stem}: drive recorded earlier, rendering its sensors (Ray)")
    col.emit(f"{len(todo)} route(s) to drive as Ray tasks")
    try:
        with ray_session(address, num_cpus or os.cpu_count() or 1) as ray:
            results = run_tasks(ray, ray_route, jobs, name="route")
            try:
                for kind, payload, result, rendered, error in results:
                    if kind == "drive":
                        r = by_json[payload]
                        col.emit(f"[{position[r.route_id]}/{len(col.routes)}] {r.route_id} "
                                 f"(slot {r.target_slot}, seed {r.seed}): {result.end.value}")
                        col._record(r, result, submit=lambda path: None)
                    if rendered is not None:
                        col._rendered(rendered)
                    elif error is not None:
                        path = payload if kind == "render" else str(
                            route_path(col.folder, by_json[payload]))
                        failures.append((path, error))
                        col._render_failed(path, RuntimeError(error))
                    if col.interrupted:
                        break
            finally:
                results.close()
    finally:
        col.summary.interrupted = col.interrupted
        col.summary.render_failures = failures
        col.summary.seconds = time.perf_counter() - col._t0
        col.summary.disk_bytes = sum(p.stat().st_size for p in col.folder.iterdir()
                                     if p.is_file())
        col._save_manifest()
        col._publish(finished=True)
        col.close()
    return col.summary


__all__ = ["ray_route", "run_on_ray"]
