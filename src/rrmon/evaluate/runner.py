"""Running sessions in parallel: local worker processes or an existing Dask cluster.

Each session is one task calling ``rrmon.session.analysis.analyze``, the engine behind
``rrmon analyze``. A task never raises: a session that fails becomes a result with its
error message, so one bad recording never stops the others. Results reach the caller
(``on_result``, in the calling process) as they finish, which is where they are cached.

Ctrl-C, SIGTERM or SIGHUP during a local run: the workers ignore SIGINT and SIGHUP (a
terminal sends Ctrl-C to every process of the job; the parent decides), the parent
stops waiting, terminates the workers, waits until they are gone and only then raises
``KeyboardInterrupt`` — no worker traceback, no orphaned process, and every session
finished so far already cached.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from rrmon.errors import RrmonError, UsageError
from rrmon.session.analysis import Request, analyze
from rrmon.workers import held_signals

Result = dict[str, Any]
POLL_S = 0.2  # how often a local run looks for a stop signal while sessions run


@dataclass(frozen=True)
class Job:
    """One session to analyse: its cache key, the request and a label for messages."""

    key: str
    request: Request
    label: str


def run_session(req: Request) -> Result:
    """Analyse one session; never raises (errors come back as ``ok: False``).

    The result holds the report and, per window, the strongest band-passed signal
    (``traces``: [t, y] at 10 Hz) that the signal figure draws.
    """
    t0 = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        report, run = analyze(req)
    except RrmonError as exc:
        return {"ok": False, "error": str(exc), "worker": worker}
    except Exception as exc:  # a session must not take the study down with it
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "worker": worker}
    traces = [[w.trace_t.tolist(), w.trace_y.tolist()] for w in run.log.windows]
    elapsed = round(time.perf_counter() - t0, 3)
    return {"ok": True, "report": report, "traces": traces, "elapsed_s": elapsed, "worker": worker}


class _Stopped(BaseException):
    """SIGTERM in a pool worker, raised so that the task's ``finally`` blocks run."""


_in_task = False  # in a worker: whether a task is running (else SIGTERM exits at once)


def _stop_worker(signum: int, _frame: object) -> None:
    if not _in_task:
        os._exit(128 + signum)
    raise _Stopped


def leave_stop_to_parent() -> None:
    """A pool worker ignores Ctrl-C and SIGHUP (the parent decides, ``as_finished``);
    SIGTERM from the parent ends it once the running task has cleaned up after itself
    (a simulated video's temporaries)."""
    import signal

    for name in ("SIGINT", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_worker)


def _call(fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    """Run one task in a worker; a SIGTERM during it exits the worker after its cleanup."""
    global _in_task
    _in_task = True
    try:
        return fn(*args)
    except _Stopped:
        os._exit(143)  # not back into the pool's loop: the parent is stopping it
    finally:
        _in_task = False


def _init_worker(threads: int) -> None:
    """Share the machine's cores between workers; leave Ctrl-C to the parent."""
    import cv2

    leave_stop_to_parent()
    cv2.setNumThreads(threads)
    if importlib.util.find_spec("torch") is not None:  # the gpu extra's ultralytics path
        import torch

        torch.set_num_threads(threads)


def mp_context() -> multiprocessing.context.BaseContext:
    """forkserver where available: workers fork from a server that imported rrmon once."""
    if sys.platform.startswith("linux"):
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["rrmon.session.analysis"])
        return ctx
    return multiprocessing.get_context("spawn")


def as_finished(
    calls: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]],
    workers: int,
    initializer: Callable[..., None] = leave_stop_to_parent,
    initargs: tuple[Any, ...] = (),
) -> Iterator[tuple[int, Future]]:
    """Run ``fn(*args)`` for each of ``calls`` on local worker processes; yield (index,
    future) as each finishes.

    A stop signal (Ctrl-C, SIGTERM, SIGHUP) ends the wait, not the pool's locks: the
    workers still running are terminated and joined, then ``KeyboardInterrupt`` is
    raised (see the module docstring). So does a caller that stops iterating early.
    """
    with held_signals() as stop:
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=mp_context(),
            initializer=initializer,
            initargs=initargs,
        )
        pending = {pool.submit(_call, fn, args): i for i, (fn, args) in enumerate(calls)}
        try:
            while pending and not stop:
                done, _ = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield pending.pop(fut), fut
        finally:
            if pending:  # interrupted, or the caller gave up: the running calls go
                _terminate(pool)
            pool.shutdown(wait=True, cancel_futures=True)


def _local(jobs: Sequence[Job], workers: int) -> Iterator[tuple[Job, Result]]:
    threads = max(1, (os.cpu_count() or 1) // workers)
    calls = [(run_session, (j.request,)) for j in jobs]
    for i, fut in as_finished(calls, workers, _init_worker, (threads,)):
        yield jobs[i], _outcome(fut.result)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the pool's worker processes now (SIGTERM), and wait until they have gone."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=10)


def _dask(jobs: Sequence[Job], address: str) -> Iterator[tuple[Job, Result]]:
    from dask.distributed import Client, as_completed

    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise UsageError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        futures = {
            client.submit(run_session, j.request, key=f"rrmon-session-{j.key}", pure=False): j
            for j in jobs
        }
        for fut in as_completed(futures):
            job = futures[fut]
            yield job, _outcome(fut.result)
    finally:
        client.close()


def _outcome(get: Callable[[], Result]) -> Result:
    """A task's result; a worker that died becomes an error result (not cached)."""
    try:
        return get()
    except Exception as exc:
        return {
            "ok": False,
            "error": f"worker failed: {type(exc).__name__}: {exc}",
            "transient": True,
        }


@contextmanager
def _progress(total: int, cached: int, console: Console | None) -> Iterator[Callable[..., None]]:
    """A progress bar with done / failed / remaining and ETA; yields its update function."""
    progress = Progress(
        TextColumn("[bold]evaluate[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(
            "done {task.fields[done]} · failed {task.fields[failed]} · "
            "remaining {task.fields[remaining]} · cached {task.fields[cached]}"
        ),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console or Console(stderr=True, emoji=False),
        disable=console is None and not sys.stderr.isatty(),
    )
    counts = {"done": 0, "failed": 0}
    with progress:
        task: TaskID = progress.add_task(
            "sessions", total=total, cached=cached, remaining=total, **counts
        )

        def update(ok: bool) -> None:
            counts["done" if ok else "failed"] += 1
            finished = counts["done"] + counts["failed"]
            progress.update(task, completed=finished, remaining=total - finished, **counts)

        yield update


def run_jobs(
    jobs: Sequence[Job],
    on_result: Callable[[Job, Result], None],
    *,
    workers: int = 2,
    scheduler: str | None = None,
    cached: int = 0,
    console: Console | None = None,
) -> None:
    """Run ``jobs`` locally (``workers`` processes) or on the Dask cluster at ``scheduler``.

    ``on_result`` is called in this process for each finished job, in completion order.
    """
    if not jobs:
        return
    stream = _dask(jobs, scheduler) if scheduler else _local(jobs, min(workers, len(jobs)))
    with _progress(len(jobs), cached, console) as update:
        for job, result in stream:
            on_result(job, result)
            update(bool(result.get("ok")))
