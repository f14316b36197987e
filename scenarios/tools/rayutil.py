"""Ray as an optional backend: the one place that imports ``ray`` (lazily) and runs our work
as Ray tasks, for ``parking-eval --ray``, ``parking-collect --ray`` and ``parking-pipeline
--ray`` (docs/scaling.md).

Why one helper in the world package: the collector and the trainer both farm work out, the
collector must not import the trainer, and every package may import ``scenarios``. Ray
itself is an extra (``pip install -e '.[ray]'``); without it ``--ray`` is one line and
exit 2 (:func:`require_ray`), and nothing here imports it at module level.

What every Ray run shares:

- ``--ray`` alone starts a local Ray instance (``ray.init(num_cpus=N)``, N the command's
  worker count) and stops it at the end; ``--ray ADDRESS`` joins a running cluster
  (``ray start --head`` on one node, ``ray start --address HEAD:6379`` on the others) and
  leaves it running;
- a task whose worker process dies (SIGKILL, out of memory, a lost node) is run again once
  (``max_retries=1``); an exception raised by our code is not retried: it is the result;
- joining a cluster never hangs: an address that does not answer a TCP connection, or a
  Ray there that does not let us in within :data:`CONNECT_TIMEOUT_S`, is one line
  (:class:`RayError`, exit 1);
- the run never hangs: when no task finishes for :func:`stall_timeout` seconds (a hung
  worker, a cluster with no free CPU), the rest are cancelled and :class:`RayError` says so.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, suppress

from scenarios.tools.cliutil import UsageError

INSTALL_HINT = "pip install -e '.[ray]'"
LOCAL = "local"  # --ray without an address: a Ray instance of this run's own
MAX_RETRIES = 1  # a task whose worker died is run once more
STALL_ENV = "PARKING_RAY_STALL_S"  # seconds without a finished task before the run gives up
DEFAULT_STALL_S = 1800.0  # a scene's six model tasks on a slow core take minutes, not half hours
OBJECT_STORE_BYTES = 256 * 1024 * 1024  # local instance: results are small dicts
PROBE_S = 10.0  # s a refused address is tried again before it is one line
CONNECT_TIMEOUT_S = 20.0  # an address that does not answer fails within this (one line)


class RayError(RuntimeError):
    """A Ray run cannot start or go on (one line for the user, exit 1)."""


def add_ray_option(p, what: str = "tasks") -> None:
    """``--ray [ADDRESS]``: run ``what`` as Ray tasks (a local instance without ADDRESS)."""
    p.add_argument("--ray", nargs="?", const=LOCAL, default=None, metavar="ADDRESS",
                   help=f"run the {what} as Ray tasks: on a local Ray instance, or on the "
                        f"cluster at ADDRESS (host:port of `ray start --head`); needs "
                        f"{INSTALL_HINT}")


def require_ray():
    """The ``ray`` module, or a :class:`UsageError` that says how to install it."""
    try:
        import ray
    except ImportError:
        raise UsageError(f"--ray needs Ray, which is not installed here: {INSTALL_HINT}") \
            from None
    return ray


def stall_timeout(environ=None) -> float:
    """Seconds a run waits for the next task to finish (``PARKING_RAY_STALL_S``)."""
    text = (os.environ if environ is None else environ).get(STALL_ENV, "").strip()
    if not text:
        return DEFAULT_STALL_S
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not v > 0:
        raise UsageError(f"{STALL_ENV}={text!r}: give a positive number of seconds")
    return v


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of ``host:port`` or ``ray://host:port``; None for ``auto``; a
    :class:`UsageError` for anything else."""
    text = address.strip()
    if text == "auto":
        return None
    bare = text.split("://", 1)[1] if "://" in text else text
    host, sep, port = bare.rpartition(":")
    try:
        n = int(port) if sep else -1
    except ValueError:
        n = -1
    if not host or not 0 < n < 65536:
        raise UsageError(f"--ray {address}: not an address: give HOST:PORT of `ray start "
                       "--head` (port 1..65535), or --ray alone for a local instance")
    return host.strip("[]"), n


def probe(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """A TCP connection to the cluster's address, within ``timeout_s``: RayError (one line)
    when nothing answers, before Ray's own retries (minutes) begin; UsageError for an
    address that is not ``HOST:PORT``. Needs no Ray (it runs before Ray is imported)."""
    import socket

    if address == LOCAL:
        return
    hp = _host_port(address)
    if hp is None:
        return
    import time

    end = time.monotonic() + min(timeout_s, PROBE_S)
    while True:  # a head that has just started may not listen yet: retried until PROBE_S
        try:
            socket.create_connection(hp, timeout=max(0.1, end - time.monotonic())).close()
            return
        except OSError as e:
            if isinstance(e, TimeoutError) or time.monotonic() + 0.5 >= end:
                why = "no answer" if isinstance(e, TimeoutError) else (e.strerror or str(e))
                raise RayError(f"cannot reach Ray at {address}: {why}; start the cluster "
                               "there (`ray start --head`), or give --ray alone for a local "
                               "instance") from None
            time.sleep(0.5)


@contextmanager
def _deadline(seconds: float, what: str):
    """RayError when the block takes longer than ``seconds`` (SIGALRM, main thread only:
    elsewhere the block runs unbounded)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def expired(signum, frame):
        raise RayError(f"{what} did not answer in {seconds:.0f} s; check the address and "
                       "`ray status` there")

    old = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@contextmanager
def ray_session(address: str, num_cpus: int):
    """Ray, connected: a local instance of ``num_cpus`` CPUs (``address`` is :data:`LOCAL`)
    that ends with the block, or the running cluster at ``address`` (left running). A Ray
    already initialised in this process (a test's, a notebook's) is used as it is."""
    import signal
    import threading

    ray = require_ray()
    started = False
    # ray.init replaces SIGTERM with sys.exit(15): the command's own handlers (the record
    # says "interrupted", exit 143 with one line) are put back once it has connected
    main = threading.current_thread() is threading.main_thread()
    stops = (signal.SIGINT, signal.SIGTERM)
    handlers = {s: signal.getsignal(s) for s in stops} if main else {}
    # ... and its core worker's C++ handler aborts the process on a SIGTERM (exit -6, no
    # line): the signals are held back while it joins a cluster, and arrive once ours are
    # back. Not for a local instance: the processes it starts would inherit the blocked
    # signals (and ignore ray.shutdown's SIGTERM)
    hold = main and address != LOCAL and not ray.is_initialized()
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, stops) if hold else None
    if not ray.is_initialized():
        try:
            _connect(ray, address, num_cpus)
        except BaseException:
            _put_back(handlers, mask)
            raise
        started = True
    try:
        _put_back(handlers, mask)  # a signal held back arrives here: the command's own
        yield ray
    finally:
        if started:
            ray.shutdown()


def _connect(ray, address: str, num_cpus: int) -> None:
    """ray.init on a local instance or the cluster at ``address``, bounded; every way it
    fails is a :class:`RayError` (one line), a SIGTERM Ray's handler turned into
    sys.exit(15) an Interrupted."""
    import signal

    kw = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING}
    try:
        if address == LOCAL:
            ray.init(num_cpus=max(1, num_cpus), object_store_memory=OBJECT_STORE_BYTES,
                     **kw)
        else:  # bounded: an address that does not answer is one line, not a hang
            probe(address)
            with _deadline(CONNECT_TIMEOUT_S, f"Ray at {address}"):
                ray.init(address=address, **kw)
    except RayError:
        with suppress(Exception):
            ray.shutdown()
        raise
    except SystemExit as e:  # Ray's own SIGTERM handler, in force while it connects
        if e.code != signal.SIGTERM:
            raise
        with suppress(Exception):
            ray.shutdown()
        from scenarios.tools.runfolder import Interrupted

        raise Interrupted(signal.SIGTERM) from None
    except Exception as e:  # noqa: BLE001 - Ray's many ways to fail to connect
        where = "a local Ray instance" if address == LOCAL else f"Ray at {address}"
        line = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise RayError(f"cannot start {where}: {line}") from None


def _put_back(handlers: dict, mask) -> None:
    """The command's signal handlers back in, then the signals let through again."""
    import signal

    for sig, h in handlers.items():
        if h is not None:
            signal.signal(sig, h)
    if mask is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def run_tasks(ray, fn: Callable, jobs: Iterable[tuple], *, num_cpus: float = 1,
              stall_s: float | None = None, name: str = "task") -> Iterator:
    """Run ``fn(*job)`` for every job as a Ray task; yield each task's return value as it
    finishes (in finishing order). A dead worker's task runs once more
    (:data:`MAX_RETRIES`); when nothing finishes for ``stall_s`` seconds, or a task fails
    for good, the remaining tasks are cancelled and :class:`RayError` is raised. Closing the
    generator early (the caller stops) cancels the rest as well."""
    from ray.exceptions import RayTaskError

    stall_s = stall_timeout() if stall_s is None else stall_s
    remote = ray.remote(num_cpus=num_cpus, max_retries=MAX_RETRIES,
                        retry_exceptions=False)(fn)
    pending = [remote.remote(*job) for job in jobs]
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=stall_s)
            if not ready:
                raise RayError(f"no Ray {name} finished in {stall_s:.0f} s ({len(pending)} "
                               f"left): a hung worker, or a cluster without a free CPU; "
                               f"see `ray status` (the wait is {STALL_ENV})")
            try:
                value = ray.get(ready[0])
            except RayTaskError as e:  # our code raised in the worker: its own error
                cause = e.cause if isinstance(e.cause, BaseException) else None
                if cause is not None:
                    raise cause from None
                raise RayError(f"a Ray {name} failed: {str(e).splitlines()[0]}") from None
            except Exception as e:  # noqa: BLE001 - worker died twice, node lost, ...
                line = str(e).strip().splitlines()[0] if str(e).strip() else ""
                raise RayError(f"a Ray {name} failed after {MAX_RETRIES} retry: "
                               f"{type(e).__name__}{': ' + line if line else ''}") from None
            yield value
    finally:
        for ref in pending:
            with suppress(Exception):  # already finished, or its worker gone
                ray.cancel(ref, force=True)


__all__ = ["CONNECT_TIMEOUT_S", "INSTALL_HINT", "LOCAL", "probe", "MAX_RETRIES", "RayError", "add_ray_option",
           "ray_session", "require_ray", "run_tasks", "stall_timeout"]
