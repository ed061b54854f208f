"""Mutation testing of the core modules with cosmic-ray: which single-line breaks the tests catch.

For each module, cosmic-ray makes every mutant its operators can (a flipped comparison, a changed
constant, a removed ``not``, ...), runs the module's tests against each and records whether they
failed (killed) or passed (survived: a behaviour no test pins down). Mutants are made in a scratch
copy of the repository (cosmic-ray edits files in place), and each module's session is kept in
``.mutation/``, so an interrupted run resumes where it stopped (``make mutate`` reruns only what is
left). Not part of CI: a whole module takes up to hours on this 2-core machine, so by default each
module is measured on a seeded random sample of its mutants (``--sample 0``: all of them), and the
score comes with a 95% Wilson interval for the whole module.

    python tools/mutation.py [--modules labels,compare.stats] [--sample 80] [--timeout 120]
    python tools/mutation.py --retry-survivors   # after new tests: rerun only the survivors
    python tools/mutation.py --held-out 25 --held-out-seed 2   # then 25 mutants no test was aimed at

Writes benchmarks/results/mutation.json: per module, killed / survived / incompetent (the mutant did
not import or run) / equivalent / skipped (not in the sample) and the score killed / (killed +
survived - equivalent), with every other survivor's diff. Equivalent survivors are the ones no test
can kill, for two reasons only: a change to a type annotation (every core module has ``from
__future__ import annotations``, so no code evaluates them), or a change listed with its reason in
``tools/mutation_equivalent.json`` after reading it (``x is not 0`` for a small int, ...).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import re
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "mutation.json"
SCRATCH = ROOT / ".mutation"
EQUIVALENT = ROOT / "tools" / "mutation_equivalent.json"

MODULES: dict[str, list[str]] = {
    "labels": ["tests/test_labels.py"],
    "buffers": ["tests/test_buffers.py", "tests/test_save_load.py", "tests/test_value.py"],
    "evaluation": ["tests/test_evaluation.py"],
    **dict.fromkeys(
        ["planning.scores", "planning.rule", "planning.samplers", "planning.cem", "planning.planners"],
        [
            "tests/test_planning.py",
            "tests/test_value.py",
            "tests/test_reward_aware.py",
            "tests/test_shield.py",
            "tests/test_contract.py",
            "tests/test_actions.py",
            "tests/test_models.py",
            "tests/test_agent.py",
            "tests/test_callbacks.py",
        ],
    ),
    "callbacks": [
        "tests/test_callbacks.py",
        "tests/test_cli_faults.py",
        "tests/test_agent.py",
        "tests/test_contract.py",
        "tests/test_planning.py",
        "tests/test_models.py",
    ],
    "serialization": ["tests/test_save_load.py", "tests/test_whole_saves.py", "tests/test_run_folders.py"],
    "folder_lock": ["tests/test_whole_saves.py", "tests/test_cli_faults.py"],
    "diagnostics.bodies": ["tests/test_diagnostics.py"],
    "diagnostics.worlds": ["tests/test_diagnostics.py"],
    "diagnostics.perfect_models": ["tests/test_diagnostics.py"],
    "agent": [
        "tests/test_agent.py",
        "tests/test_sb3_names.py",
        "tests/test_contract.py",
        "tests/test_save_load.py",
        "tests/test_actions.py",
        "tests/test_models.py",
        "tests/test_planning.py",
        "tests/test_callbacks.py",
    ],
    "compare.stats": ["tests/test_compare.py"],
    "compare.report": ["tests/test_compare.py"],
    "compare.summary": ["tests/test_compare.py"],
    "compare.results": ["tests/test_compare.py"],
    "compare.runs": ["tests/test_compare.py"],
    "shield": ["tests/test_shield.py", "tests/test_value.py"],
    "models.world": [
        "tests/test_value.py",
        "tests/test_amortized.py",
        "tests/test_models.py",
        "tests/test_save_load.py",
        "tests/test_contract.py",
    ],
    "policy": ["tests/test_contract.py", "tests/test_agent.py", "tests/test_planning.py", "tests/test_amortized.py"],
    "episodes": ["tests/test_agent.py", "tests/test_value.py", "tests/test_shield.py", "tests/test_reward_aware.py"],
    "state_dicts": ["tests/test_save_load.py", "tests/test_contract.py"],
    "experience": [
        "tests/test_experience.py",
        "tests/test_agent.py",
        "tests/test_amortized.py",
        "tests/test_failure.py",
        "tests/test_failure_events.py",
        "tests/test_value.py",
        "tests/test_vec_env.py",
    ],
    "vec_env": [
        "tests/test_vec_env.py",
        "tests/test_agent.py",
        "tests/test_failure_events.py",
        "tests/test_callbacks.py",
    ],
    "seeding": [
        "tests/test_seeding.py",
        "tests/test_sb3_names.py",
        "tests/test_agent.py",
        "tests/test_contract.py",
        "tests/test_save_load.py",
    ],
    "config": ["tests/test_config.py", "tests/test_cli.py"],
    "envs": ["tests/test_envs.py", "tests/test_save_load.py", "tests/test_agent.py", "tests/test_vec_env.py"],
}
"""Core module (under survive/) -> the test files that run against each of its mutants (the learning
test is left out: 100 s a mutant, and what it checks end to end the faster tests check in parts)."""


def run_module(
    module: str,
    timeout: float,
    scratch: Path,
    run: bool = True,
    sample: int = 0,
    retry: bool = False,
    held_out: int = 0,
    held_out_seed: int = 1,
) -> dict:
    """Mutate ``survive/<module>.py`` in the scratch copy, run its tests per mutant; returns its counts.

    ``sample`` > 0 marks all but that many mutants (a seeded draw) as skipped when the session is made;
    ``retry`` makes the survivors pending again, so only they run against the current tests;
    ``held_out`` > 0 measures instead another draw of that many (seed ``held_out_seed``), from the mutants
    that no kept session of the module (in any ``.mutation*/`` folder) has run: tests written against a
    draw's survivors flatter its score, and no test was aimed at these."""
    copy = scratch / "repo"
    source = Path("survive", *module.split(".")).with_suffix(".py")
    tests = " ".join(MODULES[module])
    config = scratch / f"{module}.toml"
    session = scratch / (f"{module}.held_out{held_out_seed}.sqlite" if held_out else f"{module}.sqlite")
    config.write_text(
        "[cosmic-ray]\n"
        f'module-path = "{source}"\n'
        f"timeout = {timeout}\n"
        "excluded-modules = []\n"
        f'test-command = "{sys.executable} -m pytest -x -q -p no:cacheprovider -m \\"not compare\\" {tests}"\n'
        '[cosmic-ray.distributor]\nname = "local"\n'
    )
    cosmic = [sys.executable, "-m", "cosmic_ray.cli"]
    if not session.exists():
        subprocess.run([*cosmic, "init", str(config), str(session)], cwd=copy, check=True)
        if held_out:  # none of the mutants any kept session of this module ran: no test was aimed at them
            _keep_sample(session, held_out, seed=held_out_seed, exclude=_seen(module, session))
        elif sample:
            _keep_sample(session, sample, seed=0)
    if retry:
        _forget_survivors(session, module)
    if run:  # else: what the session holds so far, the rest counted as pending
        subprocess.run([*cosmic, "exec", str(config), str(session)], cwd=copy, check=True)
    dump = subprocess.run([*cosmic, "dump", str(session)], cwd=copy, check=True, capture_output=True, text=True)
    counts = {"killed": 0, "survived": 0, "incompetent": 0, "pending": 0, "equivalent": 0, "skipped": 0}
    judged_by_hand = _judged_equivalent(module)
    survivors, judged = [], []
    for line in dump.stdout.splitlines():
        item, result = json.loads(line)
        if (result or {}).get("worker_outcome") == "skipped":
            counts["skipped"] += 1
            continue
        outcome = (result or {}).get("test_outcome") or "pending"
        counts[outcome] += 1
        if outcome == "survived":
            diff = result.get("diff") or ""
            reason = _why_equivalent(diff, judged_by_hand)
            counts["equivalent"] += reason is not None
            if reason is None:
                survivors.append(diff)
            elif reason != ANNOTATION:
                judged.append({"change": " -> ".join(changed_lines(diff)), "why": reason})
    not_equivalent = counts["killed"] + counts["survived"] - counts["equivalent"]
    score, low, high = _score(counts["killed"], not_equivalent)
    return {**counts, "score": score, "score_95ci": [low, high], "survivors": survivors, "judged_equivalent": judged}


def _score(killed: int, n: int) -> tuple[float | None, float | None, float | None]:
    """killed / n (the non-equivalent mutants) with its 95% Wilson interval, for the whole module."""
    if not n:
        return None, None, None
    z, p = 1.96, killed / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return round(p, 3), round(max(0.0, centre - half), 3), round(min(1.0, centre + half), 3)


SPEC_COLUMNS = "module_path, operator_name, operator_args, occurrence, start_pos_row, start_pos_col"
"""What names one mutant in every session of a module (cosmic-ray's job ids are new at each init)."""


def _specs(session: Path, where: str = "") -> dict[tuple, str]:
    """A session's mutants: spec -> job id (``where`` filters on work_results, e.g. the ones not skipped)."""
    with sqlite3.connect(session) as db:
        query = f"SELECT {SPEC_COLUMNS}, job_id FROM mutation_specs"
        if where:
            query += f" WHERE job_id NOT IN (SELECT job_id FROM work_results WHERE {where})"
        return {tuple(row[:-1]): row[-1] for row in db.execute(query)}


def _seen(module: str, besides: Path) -> set[tuple]:
    """The mutants of ``module`` that any kept session under the repository ran or will run."""
    sessions = [*ROOT.glob(f".mutation*/{module}.sqlite"), *ROOT.glob(f".mutation*/{module}.held_out*.sqlite")]
    seen: set[tuple] = set()
    for session in sessions:
        if session.resolve() != besides.resolve():
            seen |= set(_specs(session, "worker_outcome = 'SKIPPED'"))
    return seen


def _keep_sample(session: Path, size: int, seed: int, exclude: set[tuple] | None = None) -> None:
    """Mark all but ``size`` mutants of a new session as skipped: a draw fixed by ``seed`` and the mutants'
    specs (stable from one init to the next), from those not in ``exclude``."""
    from cosmic_ray.work_db import use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    specs = _specs(session)
    candidates = sorted(spec for spec in specs if spec not in (exclude or set()))
    kept = {specs[spec] for spec in random.Random(seed).sample(candidates, min(size, len(candidates)))}
    with use_db(str(session)) as db:
        skipped = [job for job in specs.values() if job not in kept]
        db.set_multiple_results(skipped, WorkResult(output="not in the sample", worker_outcome=WorkerOutcome.SKIPPED))


def _forget_survivors(session: Path, module: str) -> None:
    """Drop the results of the survivors that a test could kill (not the equivalent ones), so the next
    exec runs them, and only them, against today's tests."""
    from cosmic_ray.work_db import use_db

    judged_by_hand = _judged_equivalent(module)
    with use_db(str(session)) as db:
        again = [
            item.job_id
            for item, result in db.completed_work_items
            if result.test_outcome == "survived" and _why_equivalent(result.diff or "", judged_by_hand) is None
        ]
    with sqlite3.connect(session) as connection:
        connection.executemany("DELETE FROM work_results WHERE job_id = ?", [(job,) for job in again])


def changed_lines(diff: str) -> tuple[str, str]:
    """The one line a mutant removes and the one it adds, stripped ("" where there is not exactly one)."""
    removed = [line[1:] for line in diff.splitlines() if line.startswith("-") and not line.startswith("---")]
    added = [line[1:] for line in diff.splitlines() if line.startswith("+") and not line.startswith("+++")]
    if len(removed) != 1 or len(added) != 1:
        return "", ""
    return removed[0].strip(), added[0].strip()


ANNOTATION = "a type annotation"


def _why_equivalent(diff: str, judged_by_hand: dict[tuple[str, str], str]) -> str | None:
    """Why no test can kill this surviving mutant (:data:`ANNOTATION` or a reason read by hand), or None."""
    return ANNOTATION if annotation_only(diff) else judged_by_hand.get(changed_lines(diff))


def _judged_equivalent(module: str) -> dict[tuple[str, str], str]:
    """(removed line, added line) -> why no test can tell them apart, for ``module``, as read by hand."""
    if not EQUIVALENT.exists():
        return {}
    entries = json.loads(EQUIVALENT.read_text()).get(module, [])
    return {(entry["before"], entry["after"]): entry["why"] for entry in entries}


ANNOTATED = re.compile(r"\s*(def |[\w.]+\s*:|[\w\[\], |.]*\) ->|(\w+, )*\w+: )")
"""A line that holds annotations: a def, an annotated name, a signature's tail or a parameter."""


def annotation_only(diff: str) -> bool:
    """Whether a mutant only replaces the ``|`` between two types of an annotation (``str | Path`` -> ``str * Path``).

    With postponed annotations no code evaluates them, so no test can tell the mutant apart."""
    before, after = changed_lines(diff)
    if not before:
        return False
    start = 0
    while start < min(len(before), len(after)) and before[start] == after[start]:
        start += 1
    end = 0
    while end < min(len(before), len(after)) - start and before[-1 - end] == after[-1 - end]:
        end += 1
    changed, left, right = before[start : len(before) - end].strip(), before[:start], before[len(before) - end :]
    # the annotation the operator sits in: after the last ":" or "->" before it, with no "=" (a default) between
    opening = max(left.rfind(": "), left.rfind("-> "))
    in_annotation = opening >= 0 and "=" not in left[opening:] and ANNOTATED.match(before)
    between_types = re.search(r"[\w\]]\s*$", left) is not None and re.match(r"\s*[A-Za-z_]", right) is not None
    return changed == "|" and bool(in_annotation) and between_types


IGNORED = shutil.ignore_patterns(".venv", ".git", ".mutation*", "runs", "__pycache__", "*.egg-info")
"""Left out of the scratch copy; the committed results stay in (some tests read them)."""


def _refresh_copy(scratch: Path) -> None:
    """The scratch copy of the working tree that cosmic-ray may edit (fresh unless sessions are pending)."""
    copy = scratch / "repo"
    if copy.exists():
        shutil.rmtree(copy)
    shutil.copytree(ROOT, copy, ignore=IGNORED)


def _update_copy(scratch: Path) -> None:
    """Bring today's code, tests and benchmarks into a kept copy, for a retry; refused if a mutated module changed.

    A session's mutants are positions in the module as it was when the session was made, so every
    module with a session here must be unchanged; everything else (tests, other modules, tools) may move on."""
    copy = scratch / "repo"
    for module in sorted(
        {session.name.split(".held_out")[0].removesuffix(".sqlite") for session in scratch.glob("*.sqlite")}
    ):
        source = Path("survive", *module.split(".")).with_suffix(".py")
        if (copy / source).exists() and (copy / source).read_bytes() != (ROOT / source).read_bytes():
            raise SystemExit(f"{source} changed since its session was made: rerun it with --fresh, not --retry")
    if not copy.exists():  # sessions brought from another scratch folder, to retry beside its running stream
        _refresh_copy(scratch)
        return
    for folder in ("survive", "tests", "benchmarks", "tools"):
        shutil.rmtree(copy / folder, ignore_errors=True)
        shutil.copytree(ROOT / folder, copy / folder, ignore=IGNORED)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--modules", default=",".join(MODULES), help="comma-separated, of " + ", ".join(MODULES))
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds one mutant's tests may take")
    parser.add_argument("--fresh", action="store_true", help="drop the kept sessions and start again")
    parser.add_argument(
        "--record-only", action="store_true", help="record what the kept sessions hold so far; run nothing"
    )
    parser.add_argument(
        "--sample", type=int, default=80, help="mutants per module, a seeded draw (0: all), fixed with the session"
    )
    parser.add_argument(
        "--held-out",
        type=int,
        default=0,
        help="also measure this many other mutants per module, outside the sample (a check no test was aimed at)",
    )
    parser.add_argument(
        "--held-out-seed", type=int, default=1, help="the held-out draw's seed (every draw leaves out what was run)"
    )
    parser.add_argument(
        "--retry-survivors", action="store_true", help="rerun the kept sessions' survivors against today's tests"
    )
    parser.add_argument(
        "--scratch", type=Path, default=SCRATCH, help="folder of the copy and sessions (one per parallel run)"
    )
    args = parser.parse_args()
    modules = [m.strip() for m in args.modules.split(",") if m.strip()]
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        parser.error(f"unknown modules {unknown}; choose from {', '.join(MODULES)}")
    if args.held_out_seed < 1:
        parser.error(f"--held-out-seed must be >= 1, got {args.held_out_seed}")
    if args.sample < 0:
        parser.error(f"--sample must be >= 0 (0: every mutant), got {args.sample}")
    if args.retry_survivors and (args.fresh or args.record_only):
        parser.error("--retry-survivors reruns kept sessions: it cannot go with --fresh or --record-only")
    try:
        import cosmic_ray  # noqa: F401
    except ImportError:
        parser.error("needs cosmic-ray: pip install -e '.[mutation]' (or make mutate)")
    scratch: Path = args.scratch.resolve()  # cosmic-ray runs inside the copy
    if args.fresh and scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir(exist_ok=True)
    if not any(scratch.glob("*.sqlite")):
        _refresh_copy(scratch)  # sessions in progress keep the copy they were made on
    elif args.retry_survivors:
        _update_copy(scratch)
    for module in modules:
        measured = run_module(
            module,
            args.timeout,
            scratch,
            not args.record_only,
            args.sample,
            args.retry_survivors,
            args.held_out,
            args.held_out_seed,
        )
        results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"modules": {}}  # another run may add
        if args.held_out:  # per draw: {"1": ..., "2": ...}
            entry = results["modules"].setdefault(module, {"tests": MODULES[module]})
            entry.setdefault("held_out", {})[str(args.held_out_seed)] = measured
        else:
            held = results["modules"].get(module, {}).get("held_out")
            results["modules"][module] = {"tests": MODULES[module], **measured, **({"held_out": held} if held else {})}
        summary = {k: v for k, v in measured.items() if k not in ("survivors", "judged_equivalent")}
        print(module, summary, file=sys.stderr, flush=True)
        RESULTS.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
