"""`survive compare` under faults (issue 33, item 8): a killed worker fails its own run only, a killed
comparison leaves no worker behind, and a run file cut short is a failed run to make again, named."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from survive.compare.results import ResultsDir
from survive.compare.runner import _run_processes
from survive.compare.task import RunTask
from survive.evaluation import EVAL_SEED_OFFSET
from tests.helpers import TINY
from tests.test_benchmarks import load
from tests.test_cli_signals import command_env, wait_for
from tests.test_compare import _made_up_run

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="kill -9, /proc")
FAULTS = load("faults")  # its /proc readers: which processes a process has, and whether one still runs


def _task(seed: int, budget: int = 200) -> RunTask:
    return RunTask("survive", seed, "CartPole-v1", budget, (budget,), 1, EVAL_SEED_OFFSET, {"config": TINY})


def test_a_killed_worker_fails_its_own_run_and_the_others_finish_and_start(monkeypatch):
    killed: list[int] = []

    def kill_the_first_worker() -> None:
        import multiprocessing

        wait_for(lambda: len(multiprocessing.active_children()) >= 2, 60, "two workers")
        victim = min(process.pid for process in multiprocessing.active_children())
        os.kill(victim, signal.SIGKILL)
        killed.append(victim)

    killer = threading.Thread(target=kill_the_first_worker)
    killer.start()
    results = list(_run_processes([_task(0), _task(1), _task(2)], workers=2))
    killer.join()
    assert killed
    by_status = sorted(result["status"] for result in results)
    assert by_status == ["error", "ok", "ok"]  # the third run started after the death, and finished
    (dead,) = [result for result in results if result["status"] == "error"]
    assert "its worker died (exit code -9)" in dead["error"]


HOLDER = textwrap.dedent(
    """
    import sys
    from survive.compare.runner import _run_processes
    from survive.compare.task import RunTask
    from survive.evaluation import EVAL_SEED_OFFSET
    from tests.helpers import TINY
    task = RunTask("survive", 0, "CartPole-v1", 10**7, (10**7,), 1, EVAL_SEED_OFFSET, {"config": TINY})
    for _ in _run_processes([task, task], workers=2):
        pass
    """
)


def test_a_killed_comparison_leaves_no_worker_running():
    main = subprocess.Popen([sys.executable, "-c", HOLDER], env=command_env())
    try:
        wait_for(lambda: len(FAULTS.live_children(main.pid)) >= 2, 60, "two workers")
        time.sleep(1.0)
        workers = FAULTS.live_children(main.pid)
        main.send_signal(signal.SIGKILL)
        main.wait()
        wait_for(lambda: not any(FAULTS.alive(pid) for pid in workers), 15, "the orphaned workers to end")
    finally:
        main.kill()
        for pid in FAULTS.live_children(main.pid):
            os.kill(pid, signal.SIGKILL)


def test_a_run_file_cut_short_is_a_failed_run_named_and_made_again(tmp_path):
    from survive.compare.report import make_report

    results = ResultsDir(tmp_path)
    results.open({"env": "CartPole-v1", "budget": 750, "eval_every": "250", "eval_episodes": 20,
                  "survive_config": {}, "algos": ["survive"], "commands": ["made up"]})  # fmt: skip
    for seed in (0, 1):
        results.save(_made_up_run("survive", seed, (100, 480, 490), (20,)))
    cut = results.run_path("survive__seed1")
    cut.write_text(cut.read_text()[:50])  # killed while writing, on a file system that allows it
    with pytest.warns(UserWarning, match=r"survive__seed1.json: unreadable run file"):
        assert results.finished() == {"survive__seed0"}  # the cut one is made again by a rerun
    with pytest.warns(UserWarning, match="unreadable run file"):
        text = make_report(tmp_path, reps=50).read_text()
    assert "survive__seed1" in text  # named among the failed runs
    assert "| survive | 1 (+1 failed) |" in text


def _report_sigint(sender):
    # Ctrl-C cannot stop this process: ignored, or blocked (where masks exist the comparison blocks it, so
    # that one meant for the comparison is not lost while a worker starts)
    blocked = hasattr(signal, "pthread_sigmask") and signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
    sender.send(signal.getsignal(signal.SIGINT) == signal.SIG_IGN or blocked)


def test_workers_ignore_ctrl_c_from_their_first_instruction_not_only_once_set_up():
    # a terminal's Ctrl-C reaches every process of the command; a worker still importing must not die of it
    import multiprocessing

    from survive.compare.runner import _sigint_ignored_by_children

    context = multiprocessing.get_context("spawn")
    own = signal.getsignal(signal.SIGINT)
    seen = {}
    for shielded in (True, False):
        receiver, sender = context.Pipe(duplex=False)
        process = context.Process(target=_report_sigint, args=(sender,))
        if shielded:
            with _sigint_ignored_by_children():
                process.start()
        else:
            process.start()
        seen[shielded] = receiver.recv()
        process.join()
    assert seen[True]
    if own is not signal.SIG_IGN:  # (a test runner that ignores Ctrl-C itself passes it on regardless)
        assert not seen[False]
    assert signal.getsignal(signal.SIGINT) is own  # this process's own is back
