"""Running the algorithm x seed tasks of a comparison: in this process, in local processes, or on Ray.

Whatever the backend, the tasks are plain :class:`RunTask` data run by :func:`run_task`, and this
process alone writes the results folder, each run as soon as it comes back.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from typing import Any

from survive.compare.results import ResultsDir
from survive.compare.task import RunTask, failed_result, run_task

BACKENDS = ("local", "ray")


def run_all(
    tasks: list[RunTask],
    results: ResultsDir,
    workers: int,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run the ``tasks`` whose runs are not finished in ``results`` yet; returns the new results.

    ``workers`` local processes (1: this process), or Ray tasks of one CPU each. Ctrl-C stops the
    runs in flight; every run that had finished is already saved, and a rerun resumes from there.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    finished = results.finished()
    pending = [task for task in tasks if task.name not in finished]
    skipped = len(tasks) - len(pending)
    if skipped:
        print(f"{skipped} of {len(tasks)} runs already finished in {results.path}; skipping them", file=sys.stderr)
    if not pending:
        return []
    if backend == "ray":
        stream = _run_ray(pending, workers, ray_address)
    elif workers == 1:
        stream = (run_task(task) for task in pending)
    else:
        stream = _run_processes(pending, workers)
    return _collect(stream, len(pending), results, progress)


def _collect(stream: Iterator[dict[str, Any]], total: int, results: ResultsDir, progress: bool) -> list[dict[str, Any]]:
    from tqdm.auto import tqdm

    done: list[dict[str, Any]] = []
    with tqdm(total=total, unit="run", desc="compare", disable=not progress, file=sys.stderr) as bar:
        for result in stream:
            results.save(result)
            done.append(result)
            failed = sum(r["status"] != "ok" for r in done)
            bar.set_postfix_str(f"last {result['name']}" + (f", {failed} failed" if failed else ""), refresh=False)
            bar.update(1)
            if result["status"] != "ok":
                tqdm.write(f"run {result['name']} failed: {result['error']}", file=sys.stderr)
    return done


def _run_processes(tasks: list[RunTask], workers: int) -> Iterator[dict[str, Any]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: a fresh interpreter per worker, never a fork of a process that holds torch threads
    pool = ProcessPoolExecutor(min(workers, len(tasks)), mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = {pool.submit(run_task, task): task for task in tasks}
        for future in as_completed(futures):
            try:
                yield future.result()
            except Exception as error:  # the worker died (run_task itself never raises)
                yield failed_result(futures[future], error)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _run_ray(tasks: list[RunTask], workers: int, address: str | None) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError as error:
        raise ValueError("--backend ray needs Ray: pip install 'survive[ray]'") from error
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:  # a local instance sized by --workers
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote: Any = ray.remote(num_cpus=1, max_retries=0)(run_task)
    pending = {remote.remote(task): task for task in tasks}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            task = pending.pop(ready[0])
            try:
                yield ray.get(ready[0])
            except Exception as error:  # the worker or its node died
                yield failed_result(task, error)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
