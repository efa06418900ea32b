"""Fly a campaign's runs on Dask: an embedded ``distributed.LocalCluster`` or an existing scheduler.

The driver resolves the SPEC into a :class:`~campaign.runner.CampaignPlan`, scatters it to
the workers once, and submits the missing runs in batches (:func:`batch_size`); each finished
batch is stored as a Parquet part at once (:class:`~campaign.store.CampaignStore`). Time
series never leave the workers: the driver holds one row per run. A worker that dies has its
batches re-run elsewhere by Dask's scheduler; Ctrl-C cancels what is in flight and keeps the rest.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from campaign.runner import CampaignPlan, RunTask, make_plan, run_batch, tasks_of
from campaign.spec import CampaignSpec
from campaign.store import CampaignStore
from depthpilot.config import ConfigError


class CampaignError(RuntimeError):
    """The campaign could not run (no scheduler, no workers)."""


@dataclass(frozen=True, slots=True)
class EngineOptions:
    """Where runs execute: ``scheduler`` (tcp://HOST:PORT) or ``workers`` local processes."""

    workers: int | None = None
    """Local worker processes (default: the number of cores); ignored with ``scheduler``."""
    scheduler: str | None = None
    connect_timeout_s: float = 10.0


@dataclass(frozen=True, slots=True)
class Progress:
    """What the driver has after each stored batch."""

    done: int
    total: int
    failed: int
    elapsed_s: float


@dataclass(frozen=True, slots=True)
class CampaignRun:
    """What one invocation did."""

    flown: int
    """Runs flown now (not counting those a resumed campaign already had)."""
    skipped: int
    """Runs already stored (``--resume``)."""
    total: int
    failed: int
    wall_s: float
    workers: int
    batch: int
    interrupted: bool = False


def batch_size(runs: int, workers: int, requested: int = 0) -> int:
    """Runs per task: ``requested``, else about 8 tasks per worker, 1 to 25 runs each (a run is
    0.1-0.5 s; a task costs Dask ~1 ms, so 25 runs keep overhead < 0.1 % and Ctrl-C loses little)."""
    if requested > 0:
        return requested
    return max(1, min(25, math.ceil(runs / max(1, 8 * workers))))


def _batches(tasks: Sequence[RunTask], size: int) -> Iterator[list[RunTask]]:
    for i in range(0, len(tasks), size):
        yield list(tasks[i:i + size])


@contextmanager
def dask_client(options: EngineOptions) -> Iterator[Any]:
    """A ``distributed.Client`` on the scheduler, or on a LocalCluster of worker processes."""
    from distributed import Client, LocalCluster

    if options.scheduler:
        try:
            client = Client(options.scheduler, timeout=options.connect_timeout_s)
        except (OSError, ValueError) as exc:  # ValueError: not an address (e.g. a wrong scheme)
            raise CampaignError(f"no Dask scheduler at {options.scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=options.connect_timeout_s)
        except TimeoutError:
            client.close()
            raise CampaignError(f"the scheduler at {options.scheduler} has no workers") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = options.workers if options.workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise ConfigError("--workers must be >= 1")
    # Loopback, free ports only: the scheduler's HTTP server binds dashboard_address even without a
    # dashboard (8787 by default, which a user's own Dask may hold).
    # Ctrl-C in a terminal signals the whole process group: the worker processes start with SIGINT
    # ignored (inherited through spawn; Python and asyncio leave an ignored SIGINT alone), so only
    # the driver handles it: it stores what finished and closes the cluster cleanly.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                               memory_limit=0)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def worker_count(client: Any) -> int:
    """Threads of the cluster's workers (the parallelism runs get)."""
    info = client.scheduler_info()
    return sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()) or 1


def fly_tasks(client: Any, plan: CampaignPlan, tasks: Sequence[RunTask], size: int,
              on_rows: Callable[[list[dict[str, Any]]], None]) -> None:
    """Fly ``tasks`` on ``client``'s workers in batches of ``size``: ``plan`` is scattered once,
    ``on_rows`` gets each finished batch's rows as it arrives (in completion order). Ctrl-C cancels
    what is in flight and is re-raised."""
    from distributed import as_completed

    if not tasks:
        return
    plan_future = client.scatter(plan, broadcast=True, hash=False)
    tag = f"{os.getpid()}-{time.time_ns()}"
    futures = [client.submit(run_batch, plan_future, batch, pure=False, key=f"campaign-batch-{tag}-{i}")
               for i, batch in enumerate(_batches(tasks, size))]
    try:
        for future in as_completed(futures):
            rows = future.result()
            future.release()
            on_rows(rows)
    except KeyboardInterrupt:
        client.cancel(futures)
        raise
    finally:
        del futures


@contextmanager
def _client_or(client: Any | None, options: EngineOptions) -> Iterator[Any]:
    if client is not None:
        yield client
        return
    with dask_client(options) as own:
        yield own


def run_campaign(spec: CampaignSpec, out_dir: Path, options: EngineOptions, *, resume: bool = False,
                 on_progress: Callable[[Progress], None] | None = None,
                 on_start: Callable[[int, int, int], None] | None = None,
                 on_warning: Callable[[str], None] | None = None, client: Any | None = None) -> CampaignRun:
    """Fly every missing run of ``spec`` into ``out_dir``; merge ``runs.parquet`` at the end (also
    after Ctrl-C, which is re-raised as ``KeyboardInterrupt`` once what finished is stored).

    Nothing is written before the SPEC is resolved and the cluster is up, so a bad SPEC or an
    unreachable scheduler leaves no directory behind. A damaged part found on --resume is set
    aside (``*.damaged``) with a warning and its runs are flown again. ``client``: an open Dask
    client to fly on (``options`` is then unused)."""
    plan = make_plan(spec)
    store = CampaignStore(out_dir, spec)
    store.check(resume=resume)
    t0 = time.perf_counter()
    with _client_or(client, options) as client_:
        store.open(resume=resume)
        stored = store.read_parts()
        for path, why in store.set_aside_damaged():
            if on_warning is not None:
                on_warning(f"{path.name} is damaged ({why}): set aside, its runs are flown again")
        done = set(zip(stored["arm"].to_pylist(), stored["sample"].to_pylist(), strict=True))
        names = [a.name for a in spec.arms]
        tasks = [t for t in tasks_of(spec) if (names[t.arm], t.sample) not in done]
        total = spec.settings.runs * len(spec.arms)
        skipped = total - len(tasks)
        counts = {"flown": 0, "failed": sum(1 for status in stored["status"].to_pylist() if status != "ok")}
        workers = worker_count(client_)
        size = batch_size(len(tasks), workers, spec.settings.batch_size)
        if on_start is not None:
            on_start(skipped, total, workers)
        if not tasks:
            store.merge()
            return CampaignRun(0, skipped, total, counts["failed"], 0.0, workers, size)

        def stored_rows(rows: list[dict[str, Any]]) -> None:
            store.write_part(rows)
            counts["flown"] += len(rows)
            counts["failed"] += sum(1 for r in rows if r["status"] != "ok")
            if on_progress is not None:
                on_progress(Progress(skipped + counts["flown"], total, counts["failed"],
                                     time.perf_counter() - t0))

        try:
            fly_tasks(client_, plan, tasks, size, stored_rows)
        except KeyboardInterrupt:
            store.merge()
            raise
    store.merge()
    return CampaignRun(counts["flown"], skipped, total, counts["failed"], time.perf_counter() - t0, workers,
                       size)
