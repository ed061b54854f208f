"""Running the algorithm x seed tasks of a comparison: in this process, in local processes, or on Ray.

Whatever the backend, the tasks are plain :class:`RunTask` data run by :func:`run_task`, and this
process alone writes the results folder, each run as soon as it comes back. :func:`run_comparison` is
the whole of ``survive compare`` short of its report: plan, open the folder, run what is not finished.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from survive.compare.algos import REWARD_AWARE, AlgoSpec
from survive.compare.results import EVAL_PROTOCOL, ResultsDir
from survive.compare.runs import runs_to_make
from survive.compare.schedule import AUTO
from survive.compare.task import RunTask, failed_result, run_task
from survive.evaluation import EVAL_SEED_OFFSET

BACKENDS = ("local", "ray")


def run_comparison(
    out: str | Path,
    env_id: str,
    algos: list[AlgoSpec],
    seeds: list[int],
    budget: int | None,
    eval_every: int | None,
    eval_episodes: int,
    survive_config: dict[str, Any],
    eval_stateless: bool = False,
    keep_agents: bool = False,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    command: str | None = None,
    stop_at_return: float | None = None,
    decide_at: float | None = None,
    survive_config_source: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> tuple[ResultsDir, list[dict[str, Any]]]:
    """Run every (algorithm, seed) of a comparison into the results folder ``out``, resuming it.

    Settings as for :func:`survive.compare.runs.runs_to_make` (``eval_every=None``: the default schedule);
    survive_config: Survive's SurviveConfig as a dict (:meth:`SurviveConfig.to_dict`); keep_agents: save
    every run's final agent in ``out/agents/``; command: how to rerun it, noted in the folder's manifest;
    stop_at_return: end each run once solved (benchmarks of steps-to-solve), None to train every budget.
    decide_at: stop each evaluation once its mean cannot reach this return (the threshold of solved;
    :class:`~survive.compare.recorder.CurveRecorder`), None to evaluate in full. survive_config_source:
    where Survive's config came from (``survive compare``: the zoo's entry or the library default), for the
    report to say. env_kwargs: ``gym.make``'s keyword arguments for every run's envs (each run's
    ``env_kwargs`` setting, rl-zoo's key).
    A folder that holds a comparison with other settings raises a ValueError before anything runs.
    Returns the folder and the runs made now (finished ones are skipped).
    """
    results = ResultsDir(out)
    agent_dir = str(results.agents_path) if keep_agents else None
    # Survive's config for both objectives: the reward-aware one is the same config, objective changed
    overrides = {
        "survive": {"config": survive_config},
        REWARD_AWARE: {"config": {**survive_config, "objective": "reward"}},
    }
    if env_kwargs:  # every algorithm's env made alike
        for spec in algos:
            overrides[spec.name] = {**overrides.get(spec.name, {}), "env_kwargs": dict(env_kwargs)}
    if any(spec.name == REWARD_AWARE for spec in algos):  # before any run starts, not in each of them
        from survive.config import SurviveConfig

        try:
            SurviveConfig.from_dict(overrides[REWARD_AWARE]["config"])
        except ValueError as error:
            raise ValueError(f"{REWARD_AWARE} needs a Survive config that plans a return: {error}") from None
    tasks = runs_to_make(
        env_id,
        algos,
        seeds,
        budget,
        eval_every,
        eval_episodes,
        EVAL_SEED_OFFSET,
        overrides,
        eval_stateless,
        agent_dir,
        stop_at_return,
        decide_at,
    )
    results.open(
        {
            "env": env_id,
            "budget": budget,
            "eval_every": AUTO if eval_every is None else str(eval_every),
            "eval_episodes": eval_episodes,
            "eval_stateless": eval_stateless,
            "stop_at_return": stop_at_return,
            "decide_at": decide_at,
            "eval_seed_offset": EVAL_SEED_OFFSET,
            "eval_protocol": EVAL_PROTOCOL,
            "survive_config": survive_config,
            "survive_config_source": survive_config_source,
            **({"env_kwargs": env_kwargs} if env_kwargs else {}),  # a folder made before they were taken has none
            "algos": [spec.name for spec in algos],
            "seeds": seeds,
            "commands": [command] if command else [],
        }
    )
    return results, run_all(tasks, results, workers, backend, ray_address, progress)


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
    """Each run in a process of its own, ``workers`` at a time, yielded as they finish.

    One process per run (not a pool): a worker that dies (kill -9, out of memory) fails its own run only,
    the others go on and the runs not started yet still start. Each worker ends itself if this process
    dies (:func:`_end_with_parent`), so a killed comparison leaves no orphaned workers.
    """
    import multiprocessing
    from multiprocessing.connection import wait

    context = multiprocessing.get_context("spawn")  # a fresh interpreter, never a fork of one holding torch threads
    waiting = list(tasks)
    running: dict[Any, tuple[RunTask, Any]] = {}  # the result's pipe -> (its task, its process)
    try:
        while waiting or running:
            while waiting and len(running) < workers:
                task = waiting.pop(0)
                receiver, sender = context.Pipe(duplex=False)
                process = context.Process(target=_run_in_worker, args=(task, sender, os.getpid()), daemon=True)
                with _sigint_ignored_by_children():
                    process.start()
                sender.close()  # the worker holds the only sending end: its death closes the pipe
                running[receiver] = (task, process)
            for ready in wait(list(running)):
                task, process = running.pop(ready)
                pipe: Any = ready
                try:
                    result = pipe.recv()
                except EOFError:  # closed without a result: the worker died
                    process.join()
                    yield failed_result(task, RuntimeError(f"its worker died (exit code {process.exitcode})"))
                else:
                    process.join()
                    yield result
                finally:
                    pipe.close()
    finally:
        # stopped early (Ctrl-C, SIGTERM, or the caller's error): end the runs in flight too
        for _, process in running.values():
            process.terminate()
        for _, process in running.values():
            process.join(timeout=10)


@contextlib.contextmanager
def _sigint_ignored_by_children() -> Iterator[None]:
    """Inside, processes started cannot be stopped by Ctrl-C from their first instruction: a worker still
    importing when a terminal's Ctrl-C reaches the whole command would otherwise die with a traceback
    (a worker then ignores it, :func:`_worker_setup`). Where signal masks exist, this thread blocks it,
    and a started process inherits the mask across exec; a Ctrl-C meant for this process still arrives,
    through another thread or once unblocked (round 18: ignoring it here, as before, lost one that
    landed while a worker started, and the comparison ran on to the end). Elsewhere it is ignored, which
    a started process inherits too. Signal handlers and masks are changed from the main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        return
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


def _run_in_worker(task: RunTask, sender: Any, parent: int) -> None:
    """A worker: one run, its result sent back through ``sender``."""
    _worker_setup()
    _end_with_parent(parent)
    sender.send(run_task(task))
    sender.close()


def _worker_setup() -> None:
    """Each worker leaves stopping to this process, which ends it: it ignores Ctrl-C (a terminal sends it to
    every process of the command, and a worker waiting for a run would die with a traceback). Its progress
    bars (never shown) lock with a thread lock: tqdm's own is a multiprocessing lock, a semaphore, which a
    terminated worker cannot release ("resource_tracker: There appear to be 2 leaked semaphore objects")."""
    from tqdm import tqdm

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tqdm.set_lock(threading.RLock())


def _end_with_parent(parent: int, every_s: float = 1.0) -> None:
    """End this process (at once, as kill -9 would) once ``parent`` is no longer its parent: the comparison
    was killed, and nobody would read this run's result."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="end-with-parent").start()


def _run_ray(tasks: list[RunTask], workers: int, address: str | None) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError as error:
        raise ValueError("--backend ray needs Ray: pip install 'survive[ray]'") from error
    with contextlib.ExitStack() as stack:
        started_here = not ray.is_initialized()
        if started_here:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:  # a local instance sized by --workers, reachable from this machine only
                stack.enter_context(_loopback_ray())
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, _node_ip_address=LOOPBACK)
        remote: Any = ray.remote(num_cpus=1, max_retries=0)(_run_on_node)
        pending = {remote.remote(task): task for task in tasks}
        nodes: set[str] = set()
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                task = pending.pop(ready[0])
                try:
                    result, node = ray.get(ready[0])
                except Exception as error:  # the worker or its node died
                    yield failed_result(task, error)
                else:
                    nodes.add(node)
                    yield result
            print(f"Ray ran the {len(tasks)} runs on {len(nodes)} node{'s' * (len(nodes) != 1)}", file=sys.stderr)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
            if started_here:
                ray.shutdown()


def _run_on_node(task: RunTask) -> tuple[dict[str, Any], str]:
    """:func:`run_task` on a Ray worker, and the id of the node it ran on."""
    import ray

    return run_task(task), ray.get_runtime_context().get_node_id()


LOOPBACK = "127.0.0.1"
RAY_LOOPBACK_FLAG = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""Ray's switch for multi-node clusters: 0 keeps a node on 127.0.0.1 (read when Ray is imported)."""


@contextlib.contextmanager
def _loopback_ray() -> Iterator[None]:
    """Inside, a Ray instance started here has its node on 127.0.0.1 and binds every server there.

    ``ray.init(_node_ip_address="127.0.0.1")`` alone is not enough: while Ray's multi-node clusters are
    on, it swaps 127.0.0.1 for the machine's network address (``ray._private.services.resolve_ip_for_localhost``)
    and its servers listen on every interface. ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` turns them off (a
    local instance is one node); Ray reads it into ``ray_constants.ENABLE_RAY_CLUSTER`` when it is first
    imported, so that is set too. Both are put back after.
    """
    constants: Any = None
    try:
        import ray._private.ray_constants as constants
    except ImportError:  # a Ray without the module: the variable alone, read by the Ray processes started here
        pass
    before_env = os.environ.get(RAY_LOOPBACK_FLAG)
    before_flag = getattr(constants, "ENABLE_RAY_CLUSTER", None)
    os.environ[RAY_LOOPBACK_FLAG] = "0"
    if constants is not None:
        constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        if before_env is None:
            os.environ.pop(RAY_LOOPBACK_FLAG, None)
        else:
            os.environ[RAY_LOOPBACK_FLAG] = before_env
        if constants is not None and before_flag is not None:
            constants.ENABLE_RAY_CLUSTER = before_flag
