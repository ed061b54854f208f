"""Fault injection (issue 33): kill -9 `survive train` and `survive compare` at random moments, and check what
is left.

Each train trial starts ``survive train --steps STEPS --checkpoint-every EVERY`` (small planner settings,
CartPole-v1) in a fresh folder and kills it with SIGKILL at a moment drawn uniformly over the run's
measured length. Then: does the folder load (every file matching agent.json's sizes and hashes: no mix of
two saves), at which step, does ``survive eval`` read it, and does ``survive train --resume`` finish the
run, at exactly STEPS? Each compare trial starts ``survive compare`` (Survive, two seeds, two workers),
kills its main process, checks that no worker outlives it by more than five seconds, then reruns the
same command and checks that it finishes every run.

    python benchmarks/faults.py [--train-trials 20] [--compare-trials 10] [--seed 0]

Writes ``results/faults.json`` (each trial, and the counts) and prints a summary. Takes about 15 minutes
here; trials already in the file are kept, so an interrupted run resumes.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "faults.json"
SMALL = [
    "--plan-sequences",
    "16",
    "--plan-horizon",
    "4",
    "--transition-gradient-steps",
    "5",
    "--danger-gradient-steps",
    "5",
]
SURVIVE = [sys.executable, "-m", "survive.cli"]


def _environment() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}


def _run(command: list[str], timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command, env=_environment(), capture_output=True, text=True, timeout=timeout)


def live_children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (Linux's /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (neither gone nor a zombie)."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def train_trial(folder: Path, steps: int, every: int, kill_at: float) -> dict[str, Any]:
    """One kill -9 of `survive train` at ``kill_at`` seconds, and what the folder holds after."""
    from survive import Survive
    from survive.serialization import AgentFileError

    command = [*SURVIVE, "train", "--steps", str(steps), "--checkpoint-every", str(every), "--eval-episodes", "2",
               "--no-progress", "--out", str(folder), *SMALL]  # fmt: skip
    process = subprocess.Popen(command, env=_environment(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(kill_at)
    finished_first = process.poll() is not None
    process.send_signal(signal.SIGKILL)
    process.wait()
    trial: dict[str, Any] = {"kill_at_s": round(kill_at, 2), "finished_before_the_kill": finished_first}
    summary = folder / "summary.json"
    trial["status_after_kill"] = json.loads(summary.read_text())["status"] if summary.exists() else None
    try:
        trial["loaded_at_step"] = Survive.load(folder / "agent", open_env=False).num_timesteps
        trial["loads"] = True
    except AgentFileError as error:
        trial.update(loads=False, load_error=str(error), loaded_at_step=None)
    if not (folder / "agent" / "agent.json").exists():  # killed before step 0's checkpoint: start it again
        trial["written_before_the_kill"] = sorted(p.name for p in folder.iterdir()) if folder.exists() else []
        again = _run(command)
        trial["restart_exit"] = again.returncode
        final = json.loads(summary.read_text()) if summary.exists() else {}
        trial["final_status"], trial["final_timesteps"] = final.get("status"), final.get("timesteps")
        trial["outcome"] = "started again to the end" if final.get("timesteps") == steps else "did not reach the end"
        return trial
    trial["eval_reads_it"] = _run([*SURVIVE, "eval", str(folder), "--episodes", "1"]).returncode == 0
    left = steps - (trial["loaded_at_step"] or 0)
    if left > 0:
        resumed = _run([*SURVIVE, "train", "--resume", "--steps", str(left), "--eval-episodes", "2", "--no-progress",
                        "--out", str(folder)])  # fmt: skip
        trial["resume_exit"] = resumed.returncode
        if resumed.returncode:
            trial["resume_error"] = resumed.stderr[-500:]
    final = json.loads(summary.read_text())
    trial["final_status"], trial["final_timesteps"] = final["status"], final.get("timesteps")
    trial["outcome"] = "resumed to the end" if final.get("timesteps") == steps else "did not reach the end"
    return trial


def compare_trial(folder: Path, config: Path, kill_at: float | None) -> dict[str, Any]:
    """One kill -9 of `survive compare`'s main process, the workers' fate, and a rerun (``kill_at`` None:
    the comparison runs whole, unkilled)."""
    command = [*SURVIVE, "compare", "--env", "CartPole-v1", "--algos", "survive", "--seeds", "2", "--budget", "1000",
               "--eval-episodes", "2", "--workers", "2", "--no-report", "--no-progress",
               "--survive-config", str(config), "--out", str(folder)]  # fmt: skip
    if kill_at is None:
        _run(command)
        return {}
    main = subprocess.Popen(command, env=_environment(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(kill_at)
    workers = live_children(main.pid)
    main.send_signal(signal.SIGKILL)
    main.wait()
    deadline = time.monotonic() + 5
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    orphans = [pid for pid in workers if alive(pid)]
    for pid in orphans:
        os.kill(pid, signal.SIGKILL)
    rerun = _run(command)
    runs = [json.loads(f.read_text()) for f in (folder / "runs").glob("*.json")] if (folder / "runs").is_dir() else []
    return {
        "kill_at_s": round(kill_at, 2),
        "children_at_kill": len(workers),
        "orphans_after_5_s": len(orphans),
        "rerun_exit": rerun.returncode,
        "runs_ok_after_rerun": sum(run.get("status") == "ok" for run in runs),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-trials", type=int, default=20)
    parser.add_argument("--compare-trials", type=int, default=10)
    parser.add_argument("--steps", type=int, default=800, help="each killed train's steps (default: 800)")
    parser.add_argument("--every", type=int, default=100, help="its --checkpoint-every (default: 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill moments (default: 0)")
    args = parser.parse_args()
    draw = random.Random(args.seed)
    record: dict[str, Any] = json.loads(OUT.read_text()) if OUT.exists() else {}
    record.setdefault("train", [])
    record.setdefault("compare", [])
    with tempfile.TemporaryDirectory() as scratch:
        base = Path(scratch)
        began = time.perf_counter()  # one whole run, to draw kill moments over its length
        _run([*SURVIVE, "train", "--steps", str(args.steps), "--checkpoint-every", str(args.every), "--eval-episodes",
              "2", "--no-progress", "--out", str(base / "timed"), *SMALL])  # fmt: skip
        length = time.perf_counter() - began
        minutes = (2 * args.train_trials + 3 * args.compare_trials) * length / 60
        print(f"a whole train takes {length:.0f} s here; {args.train_trials} train and {args.compare_trials} compare "
              f"trials take about {minutes:.0f} min", flush=True)  # fmt: skip
        moments = [draw.uniform(0.2, 1.0) * length for _ in range(args.train_trials)]
        for i, moment in enumerate(moments[len(record["train"]) :], start=len(record["train"])):
            trial = train_trial(base / f"train_{i}", args.steps, args.every, moment)
            record["train"].append(trial)
            OUT.write_text(json.dumps(record, indent=1) + "\n")
            print(f"train {i}: killed at {moment:.1f} s -> {trial['outcome']}", flush=True)
        config = base / "small.json"
        config.write_text(json.dumps({"plan_sequences": 16, "plan_horizon": 4, "transition_gradient_steps": 5,
                                      "danger_gradient_steps": 5}))  # fmt: skip
        began = time.perf_counter()  # one whole comparison, to draw its kill moments over its length
        compare_trial(base / "compare_timed", config, None)
        compare_length = time.perf_counter() - began
        print(f"a whole comparison takes {compare_length:.0f} s here", flush=True)
        compare_moments = [draw.uniform(0.1, 0.9) * compare_length for _ in range(args.compare_trials)]
        for i, moment in enumerate(compare_moments[len(record["compare"]) :], start=len(record["compare"])):
            trial = compare_trial(base / f"compare_{i}", config, moment)
            record["compare"].append(trial)
            OUT.write_text(json.dumps(record, indent=1) + "\n")
            print(f"compare {i}: killed at {moment:.1f} s -> {trial}", flush=True)
    train, compare = record["train"], record["compare"]
    record["counts"] = {
        "train_trials": len(train),
        "train_folder_loads": sum(t["loads"] for t in train),
        "train_killed_before_step_0s_checkpoint": sum(t["outcome"] == "started again to the end" for t in train),
        "train_reached_the_end": sum(t["outcome"] in ("resumed to the end", "started again to the end") for t in train),
        "train_eval_reads_it": sum(bool(t.get("eval_reads_it")) for t in train),
        "compare_trials": len(compare),
        "compare_killed_with_workers_running": sum(t["children_at_kill"] > 0 for t in compare),
        "compare_without_orphans": sum(t["orphans_after_5_s"] == 0 for t in compare),
        "compare_rerun_finished_every_run": sum(
            t["rerun_exit"] == 0 and t["runs_ok_after_rerun"] == 2 for t in compare
        ),
    }
    OUT.write_text(json.dumps(record, indent=1) + "\n")
    print(json.dumps(record["counts"], indent=1))


if __name__ == "__main__":
    main()
