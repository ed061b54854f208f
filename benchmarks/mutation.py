"""Mutation testing of the core modules with cosmic-ray: which single-line breaks the tests catch.

For each module, cosmic-ray makes every mutant its operators can (a flipped comparison, a changed
constant, a removed ``not``, ...), runs the module's tests against each and records whether they
failed (killed) or passed (survived: a behaviour no test pins down). Mutants are made in a scratch
copy of the repository (cosmic-ray edits files in place), and each module's session is kept in
``.mutation/``, so an interrupted run resumes where it stopped (``make mutate`` reruns only what is
left). Not part of CI: a module takes minutes to an hour on this 2-core machine.

    python benchmarks/mutation.py [--modules labels,compare.stats] [--timeout 120]

Writes benchmarks/results/mutation.json: per module, killed / survived / incompetent (the mutant did
not import or run) / equivalent (survivors that only change a type annotation: every core module has
``from __future__ import annotations``, so no code ever evaluates them) and the score killed /
(killed + survived - equivalent), with every other survivor's diff.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "mutation.json"
SCRATCH = ROOT / ".mutation"

MODULES: dict[str, list[str]] = {
    "labels": ["tests/test_labels.py"],
    "buffers": ["tests/test_buffers.py"],
    "evaluation": ["tests/test_evaluation.py"],
    "planning": ["tests/test_planning.py"],
    "callbacks": ["tests/test_agent.py"],
    "serialization": ["tests/test_save_load.py"],
    "agent": ["tests/test_agent.py", "tests/test_learning.py"],
    "compare.stats": ["tests/test_compare.py"],
    "compare.report": ["tests/test_compare.py"],
    "compare.results": ["tests/test_compare.py"],
    "compare.plan": ["tests/test_compare.py"],
}
"""Core module (under survive/) -> the test files that run against each of its mutants."""


def run_module(module: str, timeout: float, scratch: Path, run: bool = True) -> dict:
    """Mutate ``survive/<module>.py`` in the scratch copy, run its tests per mutant; returns its counts."""
    copy = scratch / "repo"
    source = Path("survive", *module.split(".")).with_suffix(".py")
    tests = " ".join(MODULES[module])
    config = scratch / f"{module}.toml"
    session = scratch / f"{module}.sqlite"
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
    if run:  # else: what the session holds so far, the rest counted as pending
        subprocess.run([*cosmic, "exec", str(config), str(session)], cwd=copy, check=True)
    dump = subprocess.run([*cosmic, "dump", str(session)], cwd=copy, check=True, capture_output=True, text=True)
    counts = {"killed": 0, "survived": 0, "incompetent": 0, "pending": 0, "equivalent": 0}
    survivors = []
    for line in dump.stdout.splitlines():
        item, result = json.loads(line)
        outcome = (result or {}).get("test_outcome") or "pending"
        counts[outcome] += 1
        if outcome == "survived":
            if annotation_only(result.get("diff") or ""):
                counts["equivalent"] += 1
            else:
                survivors.append(result.get("diff"))
    judged = counts["killed"] + counts["survived"] - counts["equivalent"]
    return {**counts, "score": round(counts["killed"] / judged, 3) if judged else None, "survivors": survivors}


def annotation_only(diff: str) -> bool:
    """Whether a mutant only replaces the ``|`` of an optional type annotation (``int | None`` -> ``int - None``)."""
    removed = [line[1:] for line in diff.splitlines() if line.startswith("-") and not line.startswith("---")]
    added = [line[1:] for line in diff.splitlines() if line.startswith("+") and not line.startswith("+++")]
    if len(removed) != 1 or len(added) != 1:
        return False
    before, after = removed[0], added[0]
    start = 0
    while start < min(len(before), len(after)) and before[start] == after[start]:
        start += 1
    end = 0
    while end < min(len(before), len(after)) - start and before[-1 - end] == after[-1 - end]:
        end += 1
    changed = before[start : len(before) - end].strip()
    annotated = re.match(r"\s*(def |\w+\s*:|[\w\[\], ]*\) ->)", before) is not None or ": " in before[:start]
    optional = before[len(before) - end :].lstrip().startswith("None")  # the "X | None" of an annotation
    parameter = re.fullmatch(r"\s*\w+: [^=]*,\s*", before) is not None  # "    env: A | B," in a signature
    return changed == "|" and (annotated and optional or parameter)


def _refresh_copy(scratch: Path) -> None:
    """The scratch copy of the working tree that cosmic-ray may edit (fresh unless sessions are pending)."""
    copy = scratch / "repo"
    if copy.exists():
        shutil.rmtree(copy)
    ignore = shutil.ignore_patterns(".venv", ".git", ".mutation*", "runs", "__pycache__", "*.egg-info", "results")
    shutil.copytree(ROOT, copy, ignore=ignore)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--modules", default=",".join(MODULES), help="comma-separated, of " + ", ".join(MODULES))
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds one mutant's tests may take")
    parser.add_argument("--fresh", action="store_true", help="drop the kept sessions and start again")
    parser.add_argument(
        "--record-only", action="store_true", help="record what the kept sessions hold so far; run nothing"
    )
    parser.add_argument(
        "--scratch", type=Path, default=SCRATCH, help="folder of the copy and sessions (one per parallel run)"
    )
    args = parser.parse_args()
    modules = [m.strip() for m in args.modules.split(",") if m.strip()]
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        parser.error(f"unknown modules {unknown}; choose from {', '.join(MODULES)}")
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
    for module in modules:
        measured = {"tests": MODULES[module], **run_module(module, args.timeout, scratch, not args.record_only)}
        results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"modules": {}}  # another run may add
        results["modules"][module] = measured
        summary = {k: v for k, v in results["modules"][module].items() if k != "survivors"}
        print(module, summary, file=sys.stderr, flush=True)
        RESULTS.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
