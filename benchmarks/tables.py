"""The README's and benchmarks/README.md's result tables, printed as Markdown from the committed JSON files.

    python benchmarks/tables.py [planners|tuning|variants|sample_efficiency|after_3000|suite|comparisons|screens
                                 |shield|mutation|choice|warm_start|experiments ...]

Every number in those tables comes from here, so a rerun of a benchmark followed by this script is all it
takes to update them.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def _steps(entry: dict, key: str = "median_steps_to_solve", digits: int = 0) -> str:
    median = entry[key]
    bound = "≥ " if median["lower_bound"] else ""
    return f"{bound}{median['value']:,.{digits}f} [{median['low']:,.{digits}f}, {median['high']:,.{digits}f}]"


def planners() -> str:
    data = json.loads((RESULTS / "planners.json").read_text())
    p = data["protocol"]
    lines = [
        f"Agents trained {p['train_steps']:,} steps with {p['trained_with']}, seeds {p['seeds']}; "
        f"{p['episodes']} greedy episodes per planner and calling pattern (medians over the seeds).",
        "",
        "| planner | return, state passed back | return, stateless | per seed (passed / stateless) | predict ms |",
        "|---|---|---|---|---|",
    ]
    for name, v in data["variants"].items():
        per_seed = ", ".join(f"{r['return_mean_state']:.0f}/{r['return_mean_stateless']:.0f}" for r in v["runs"])
        lines.append(
            f"| `{name}` | {v['return_mean_state']:.0f} | {v['return_mean_stateless']:.0f} | {per_seed} "
            f"| {v['predict_ms']:.2f} |"
        )
    return "\n".join(lines)


def tuning(file: str = "tuning.json") -> str:
    data = json.loads((RESULTS / file).read_text())
    lines = [
        f"{data['protocol']['env']}: solved = {data['protocol']['eval_episodes']} greedy episodes averaging "
        f"≥ {data['protocol']['solved_at']:.0f}, evaluated every {data['protocol']['eval_every']} steps; "
        "medians with 95% bootstrap CIs, unsolved seeds at the budget (≥: a lower bound); paired: against "
        "the baseline on the same seeds, wins/ties/losses and the median difference in steps [95% CI]; "
        "stateless / passed return: mean return over every evaluation point of every run, stateless over "
        "state passed back.",
        "",
        "| variant | seeds | solved, state passed | median steps | solved, stateless | median steps "
        "| failures before solving, stateless (median) | stateless / passed return | paired, state passed "
        "| paired, stateless |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, v in data["variants"].items():
        passed, stateless = v["patterns"]["state_passed"], v["patterns"]["stateless"]
        n = len(v["seeds"])
        lines.append(
            f"| `{name}` | {n} | {passed['solved']}/{n} | {_steps(passed)} | {stateless['solved']}/{n} "
            f"| {_steps(stateless)} | {stateless['median_failures_before_solving']:.0f} "
            f"| {v['stateless_to_passed_return']:.3f} | {_paired(v, 'state_passed')} | {_paired(v, 'stateless')} |"
        )
    return "\n".join(lines)


def _paired(variant: dict, pattern: str) -> str:
    paired = variant.get("vs_baseline", {}).get(pattern)
    if not paired:
        return "baseline" if "vs_baseline" not in variant else "–"
    d = paired["median_difference"]
    return (
        f"{paired['wins']}/{paired['ties']}/{paired['losses']}, "
        f"{d['value']:+,.0f} [{d['low']:+,.0f}, {d['high']:+,.0f}]"
    )


def variants() -> str:
    files = sorted(RESULTS.glob("tuning_*.json"))
    return "\n\n".join(tuning(f.name) for f in files)


def sample_efficiency() -> str:
    data = json.loads((RESULTS / "sample_efficiency.json").read_text())
    lines = ["| measure | state passed back | stateless |", "|---|---|---|"]
    passed, stateless = data["patterns"]["state_passed"], data["patterns"]["stateless"]
    n = len(passed["steps_to_solve"])
    lines.append(f"| median steps-to-solve, {n} seeds | {_steps(passed)} | {_steps(stateless)} |")
    lines.append(f"| seeds solved within {data['protocol']['budget']:,} steps | {passed['solved']}/{n} "
                 f"| {stateless['solved']}/{n} |")  # fmt: skip
    lines.append(
        f"| training failures before solving (median) | {_steps(passed, 'median_failures_before_solve', 1)} "
        f"| {_steps(stateless, 'median_failures_before_solve', 1)} |"
    )
    seconds = [p["median_train_s_to_solve"] for p in (passed, stateless)]
    lines.append("| training seconds to solve, solved seeds (median) | " + " | ".join(
        "–" if s is None else f"{s:.1f}" for s in seconds) + " |")  # fmt: skip
    lines.append(f"| `predict` latency, one observation (median ms) | {data['predict_ms']['median']:.2f} | |")
    return "\n".join(lines)


def after_3000() -> str:
    """Greedy return after a full 3,000-step ``survive train`` (no stop at solving), per config and seed."""
    lines = [
        "| config | seeds | mean return, state passed | mean return, stateless | seeds at ≥ 475 (passed / stateless) "
        "| per seed (passed / stateless) |",
        "|---|---|---|---|---|---|",
    ]
    for folder in sorted((RESULTS / "after_3000").iterdir()):
        runs = [
            json.loads(f.read_text()) for f in sorted(folder.glob("seed*/summary.json"), key=lambda f: f.parent.name)
        ]
        runs.sort(key=lambda r: r["seed"])
        passed = [r["eval_return_mean"] for r in runs]
        stateless = [r["eval_return_mean_stateless"] for r in runs]
        per_seed = ", ".join(f"{a:.0f}/{b:.0f}" for a, b in zip(passed, stateless))
        lines.append(
            f"| `{folder.name}` | {len(runs)} | {sum(passed) / len(runs):.0f} | {sum(stateless) / len(runs):.0f} "
            f"| {sum(a >= 475 for a in passed)} / {sum(b >= 475 for b in stateless)} | {per_seed} |"
        )
    return "\n".join(lines)


def config_changes(config: dict) -> str:
    """A run's config as the fields that differ from today's default ('default' if none; a field the
    file lacks was written before it existed, at its default); the value's own fields only where the
    value is on."""
    from survive import SurviveConfig

    today = SurviveConfig().to_dict()
    changed = [
        f"`{key}={value}`"
        for key, value in config.items()
        if key in today and value != today[key] and (config.get("survival_value") or not key.startswith("value_"))
    ]
    return ", ".join(changed) or "default"


def _seed_range(seeds: list[int]) -> str:
    """[100, ..., 109] -> '100-109' (contiguous), else the list."""
    seeds = sorted(seeds)
    contiguous = seeds == list(range(seeds[0], seeds[-1] + 1))
    return f"{seeds[0]}-{seeds[-1]}" if contiguous and len(seeds) > 1 else ", ".join(map(str, seeds))


def suite() -> str:
    """Survive on every env with a sample_efficiency*.json: one row per env and config."""
    lines = [
        "| env (solved at) | config | seeds | budget | solved, passed / stateless | median steps-to-solve, passed "
        "| median steps-to-solve, stateless | training failures before solving, stateless (median) "
        "| training s to solve, stateless (median) | predict ms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for file in sorted(RESULTS.glob("sample_efficiency*.json")):
        data = json.loads(file.read_text())
        protocol, patterns = data["protocol"], data["patterns"]
        passed, stateless = patterns["state_passed"], patterns["stateless"]
        n = len(protocol["seeds"])
        seconds = stateless["median_train_s_to_solve"]
        seconds_text = "–" if seconds is None else f"{seconds:.1f}"
        lines.append(
            f"| {protocol['env']} ({protocol['solved_at']:,.0f}) | {config_changes(data['config'])} "
            f"| {_seed_range(protocol['seeds'])} "
            f"| {protocol['budget']:,} "
            f"| {passed['solved']}/{n} / {stateless['solved']}/{n} | {_steps(passed)} | {_steps(stateless)} "
            f"| {_steps(stateless, 'median_failures_before_solve', 1)} | {seconds_text} "
            f"| {data['predict_ms']['median']:.2f} |"
        )
    return "\n".join(lines)


def shield() -> str:
    """The shield's deployment check (shield_deployment_*.json) and its cost per decision (shield_latency.json)."""
    lines = [
        "| env, algorithm | shield penalty | seeds | steps | training failures: alone / through the shield "
        "| final policy's return: trained alone | trained shielded, played alone | trained shielded, played "
        "through it | actions replaced in that play |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for file in sorted(RESULTS.glob("shield_deployment_*.json")):
        data = json.loads(file.read_text())
        p, m, runs = data["protocol"], data["median"], data["runs"]
        replaced = sorted(r["interventions_share_in_deployment"] for r in runs)[len(runs) // 2]
        lines.append(
            f"| {p['env']}, {p['algo']} | {p['penalty']:g} | {len(runs)} | {p['steps']:,} "
            f"| {m['plain_failures']:.0f} / {m['shielded_failures']:.0f} | {m['plain_return_alone']:.1f} "
            f"| {m['shielded_return_alone']:.1f} | {m['shielded_return_through_shield']:.1f} | {replaced:.1%} |"
        )
    lines += ["", "Medians over the seeds.", ""]
    latency = json.loads((RESULTS / "shield_latency.json").read_text())
    lines += [
        "| env | candidate actions | steps looked ahead | check, median ms | p90 ms | share replaced | load (1 min) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in latency["rows"]:
        lines.append(
            f"| {row['env']} | {row['candidates']} | {row['horizon']} | {row['median_ms']:.2f} | {row['p90_ms']:.2f} "
            f"| {row['replaced_share']:.0%} | {row['load_average_1min']:.1f} |"
        )
    return "\n".join(lines)


COMPARISON_SECTIONS = ("Failures while learning", "Steps and time to solve")
"""The sections of a comparison's report.md that the README shows per env."""


def comparisons() -> str:
    """The headline tables of every committed comparison (its folder's report.md, written by survive report:
    compare_* and the shield's shield_*)."""
    parts = []
    for report in sorted(RESULTS.glob("*/report.md")):
        lines = report.read_text().splitlines()
        part = [f"`{report.parent.name}`: {lines[0].lstrip('# ')}", ""]
        for section in COMPARISON_SECTIONS:
            start = lines.index(f"## {section}") + 1
            table = [line for line in _first_block(lines[start:]) if line.startswith("|")]
            part += [f"**{section}**:", "", *table, ""]
        parts.append("\n".join(part).rstrip())
    return "\n\n".join(parts)


def _first_block(lines: list[str]) -> list[str]:
    """The lines from the first table row to the blank line after it."""
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].strip()), len(lines))
    return lines[start:end]


def screens() -> str:
    """Every screen (benchmarks/screen.py): variants trained for a fixed budget, one stateless evaluation."""
    parts = []
    for file in sorted(RESULTS.glob("screen_*.json")):
        data = json.loads(file.read_text())
        p = data["protocol"]
        lines = [
            f"`{file.name}`: {p['env']}, seeds {p['seeds']}, {p['steps']:,} training steps, then {p['episodes']} "
            "greedy stateless episodes.",
            "",
            "| variant | changes | mean return | seeds ≥ 950 | training failures (median) | training s (median) |",
            "|---|---|---|---|---|---|",
        ]
        for name, v in data["variants"].items():
            changes = ", ".join(f"`{k}={val}`" for k, val in v["config"].items())
            changes += f", DiscretizeAction({v['bins']})" if v.get("bins") else ""
            lines.append(
                f"| `{name}` | {changes or 'default'} | {v['mean_return']:.0f} | {v['seeds_at_950']}/{len(p['seeds'])} "
                f"| {v['median_failures']:.0f} | {v['median_train_s']:.1f} |"
            )
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


CHOICE_ENVS = {
    "CartPole-v1": "cartpole",
    "CartPoleLongPole": "longpole",
    "InvertedPendulum-v5": "ip",
    "Hopper-v5": "hopper",
    "InvertedDoublePendulum-v5 (r = 4)": "idp",
}
CHOICE = {
    "the default": {"cartpole": ("value", "default"), "longpole": ("value", "default"),
                        "ip": ("value", "default"), "hopper": ("value", "default"), "idp": ("value", "default_r4")},
    "value, 200 steps": {"cartpole": ("value", "value"), "longpole": ("value", "value"), "ip": ("value", "value"),
                         "hopper": ("value", "value"), "idp": ("value", "value_r4")},
    "value, 100 steps": {env: ("value_g100", "value_g100") for env in ("cartpole", "longpole", "ip", "hopper")},
    "value, 50 steps (the candidate)": {"cartpole": ("value_g50", "value_g50"), "longpole": ("value_g50", "value_g50"),
                                 "ip": ("value_g50", "value_g50"), "hopper": ("value_knobs", "value_g50"),
                                 "idp": ("value_g50_r4", "value_g50_r4")},
    "value, 50 steps, plan_discount=0.9": {
        "cartpole": ("value_discount", "value_g50_discount09"), "ip": ("value_discount", "value_g50_discount09"),
        "hopper": ("value_discount", "value_g50_discount09"), "idp": ("value_g50_r4", "value_g50_discount09_r4")},
    "value, failure share 0.5": {"hopper": ("value_knobs", "value_share05")},
    "plan_score='survival'": {"cartpole": ("survival_score", "survival"), "idp": ("survival_score_r4", "survival_r4")},
    "value, plan_score='survival'": {"cartpole": ("survival_score", "value_survival"),
                                     "idp": ("survival_score_r4", "value_survival_r4")},
}  # fmt: skip
"""Round 8's choice of a default: per candidate and env, (screen file suffix, variant); the screen files are
results/screen_<env>_<suffix>.json, each on the tuning seeds (0-4; 0-2 for Hopper and the double pendulum)."""


def choice() -> str:
    """The candidates for one default on five envs: mean greedy stateless return and median training failures."""
    lines = [
        "| candidate | " + " | ".join(CHOICE_ENVS) + " |",
        "|---|" + "---|" * len(CHOICE_ENVS),
    ]
    for candidate, cells in CHOICE.items():
        row = []
        for env in CHOICE_ENVS.values():
            if env not in cells:
                row.append("–")
                continue
            suffix, variant = cells[env]
            v = json.loads((RESULTS / f"screen_{env}_{suffix}.json").read_text())["variants"][variant]
            returns = ", ".join(f"{run['return_mean']:.0f}" for run in v["runs"])
            row.append(f"{v['mean_return']:.0f} ({returns}); {v['median_failures']:.0f} failures")
        lines.append(f"| {candidate} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def mutation() -> str:
    """Mutation score per core module (tools/mutation.py): killed / non-equivalent mutants, on the
    sample the tests were written against and on held-out mutants outside it."""
    modules = json.loads((RESULTS / "mutation.json").read_text())["modules"]

    def score(m: dict) -> str:
        low, high = m.get("score_95ci") or (None, None)
        interval = f" [{low:.0%}, {high:.0%}]" if low is not None else ""
        return "–" if m["score"] is None else f"{m['score']:.1%}{interval}"

    def run(m: dict) -> str:
        done = m["killed"] + m["survived"] + m["incompetent"]
        total = done + m["pending"] + m.get("skipped", 0)
        return f"{done} of {total}" + (f", {m['pending']} pending" if m["pending"] else "")

    lines = [
        "| module | mutants run | killed | survived | equivalent (by hand) | score [95% CI] "
        "| held out: run | killed | survived | score [95% CI] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, m in modules.items():
        by_hand = len(m.get("judged_equivalent", []))
        row = (
            f"| {name} | {run(m)} | {m['killed']} | {m['survived'] - m['equivalent']} "
            f"| {m['equivalent']} ({by_hand}) | {score(m)} |"
            if "killed" in m
            else f"| {name} | held-out draws only | | | | |"  # a module new this round: measured on draws alone
        )
        draws = m.get("held_out") or {}
        held = draws[max(draws, key=int)] if draws else None  # the latest draw: none of its mutants aimed at
        if held:
            earlier = "".join(f"; draw {d}: {score(draws[d]).split(' ')[0]}" for d in sorted(draws, key=int)[:-1])
            row += (
                f" {run(held)} | {held['killed']} | {held['survived'] - held['equivalent']} "
                f"| {score(held)}{f' (latest draw{earlier})' if earlier else ''} |"
            )
        else:
            row += " – (whole module) | | | |" if not m.get("skipped") else " not run | | | |"
        lines.append(row)
    return "\n".join(lines)


def speed() -> str:
    """Survive and the baselines in one pool (speed_*.json from speed.py): seconds to solve, wall-clock,
    their ratios, and where Survive's own seconds go."""
    lines = []
    for file in sorted(RESULTS.glob("speed_*.json")):
        d = json.loads(file.read_text())
        lines += [
            f"{d['protocol']['env']}, seeds {d['protocol']['seeds']} ({file.name}):",
            "",
            "| algorithm | solved | training seconds to solve (median) | wall-clock per run (median) |",
            "|---|---|---|---|",
        ]
        for algo, a in d["algos"].items():
            bound = "≥ " if a["lower_bound"] else ""
            lines.append(
                f"| {algo} | {a['solved']}/{a['runs']} | {bound}{a['median_train_s_to_solve']:.1f} s "
                f"| {a['median_wall_s']:.0f} s |"
            )
        fastest = d["ratios"]["train_s_to_solve_vs_fastest"]
        walls = ", ".join(
            f"{k[len('wall_s_vs_') :]} {v:.1f}×" for k, v in d["ratios"].items() if k.startswith("wall_s_vs_")
        )
        p = d["profile"]
        where = ", ".join(
            f"{label} {p[key]:.1f} s"
            for label, key in (("deciding", "deciding_s"), ("training", "training_s"), ("env", "env_step_s"))
        )
        evaluation = f"one evaluation of {p['evaluation']['episodes']} episodes {p['evaluation']['seconds']:.1f} s"
        lines += [
            "",
            f"Survive / {fastest['fastest']}, training seconds to solve: {fastest['value']:.1f}×; wall-clock per "
            f"run, Survive / {walls}. Profile (seed {p['seed']}, {p['steps']} steps): {where}, other "
            f"{p['other_s']:.1f} s; {evaluation}; predict {p['predict_ms']:.2f} ms.",
            "",
        ]  # fmt: skip
    return "\n".join(lines).rstrip()


def code_speed() -> str:
    """Two commits' evaluations timed in turns (code_speed*.json from code_speed.py)."""
    lines = []
    for file in sorted(RESULTS.glob("code_speed*.json")):
        d = json.loads(file.read_text())
        p = d["protocol"]
        lines += [
            f"{p['old'][:7]} against {p['new'][:7]}, {p['rounds']} rounds in turns, {p['episodes']} episodes "
            f"batched ({file.name}):",
            "",
            "| agent | pattern | old (median s) | new (median s) | new / old | returns |",
            "|---|---|---|---|---|---|",
        ]
        for env_id, sides in d["median_seconds"].items():
            same = "identical" if d["identical_returns"][env_id] else "differ"
            for pattern in sides["old"]:
                lines.append(
                    f"| {env_id} | {pattern.replace('_', ' ')} | {sides['old'][pattern]:.2f} "
                    f"| {sides['new'][pattern]:.2f} | {d['ratios_new_to_old'][env_id][pattern]:.2f}× | {same} |"
                )
        lines.append("")
    return "\n".join(lines).rstrip()


def amortized() -> str:
    """The amortized planner at each confidence (amortized_*.json from amortized.py)."""
    lines = []
    for file in sorted(RESULTS.glob("amortized_*.json")):
        d = json.loads(file.read_text())
        agree = [r["disagreement"]["agree_overall"] for r in d["runs"]]
        lines += [
            f"{d['protocol']['env']}, seeds {_seed_range(d['protocol']['seeds'])}, {d['protocol']['steps']:,} "
            f"training steps ({file.name}); the policy agrees with the planner on {statistics.median(agree):.0%} "
            "of a planned episode's states (median over seeds):",
            "",
            "| confidence | predict's state | median return | seeds at ≥ 475 | acts alone (median) "
            "| evaluation seconds (median) |",
            "|---|---|---|---|---|---|",
        ]  # fmt: skip
        for m in d["modes"]:
            alone = "never (the planner alone)" if m["confidence"] >= 1.0 else f"{m['median_alone_share']:.0%}"
            lines.append(
                f"| {m['confidence']:.2f} | {'passed' if m['pass_state'] else 'dropped'} | {m['median_return']:.0f} "
                f"| {m['seeds_at_475']}/{len(d['runs'])} | {alone} | {m['median_eval_s']:.1f} |"
            )  # fmt: skip
        lines.append("")
    return "\n".join(lines).rstrip()


def vectorized() -> str:
    """Learning from n copies of an env (vectorized_*.json from vectorized.py)."""
    lines = []
    for file in sorted(RESULTS.glob("vectorized_*.json")):
        d = json.loads(file.read_text())
        lines += [
            f"{d['protocol']['env']}, seeds {_seed_range(d['protocol']['seeds'])}, budget {d['protocol']['budget']:,} "
            f"steps of all copies together ({file.name}):",
            "",
            "| copies | solved | steps to solve | failures before solving | training seconds to solve "
            "| deciding ms per step | training ms per step |",
            "|---|---|---|---|---|---|---|",
        ]  # fmt: skip
        for n, s in d["n_envs"].items():
            bound = "≥ " if s["lower_bound"] else ""
            lines.append(
                f"| {n} | {s['solved']}/{s['runs']} | {bound}{s['median_steps_to_solve']:,.0f} "
                f"| {bound}{s['median_failures_before_solve']:.0f} | {bound}{s['median_train_s_to_solve']:.1f} "
                f"| {s['deciding_ms_per_step']:.2f} | {s['training_ms_per_step']:.2f} |"
            )
        lines.append("")
    return "\n".join(lines).rstrip()


WARM_START = [
    # env, the code, its sample_efficiency.py summaries in results/warm_start_check/
    ("CartPole-v1", "round 9's variants", ["before_cartpole", "before_cartpole_410"]),
    ("CartPole-v1", "one rule: the plan in a random sample's place (taken)", ["after_cartpole_replace"]),
    ("CartPole-v1", "one rule: the plan as one sequence more (rejected)", ["after_cartpole"]),
    ("InvertedPendulum-v5", "round 9's, and the rule taken (bit for bit)", ["before_pendulum", "before_pendulum_410"]),
    ("InvertedPendulum-v5", "one rule: the plan as one more (rejected)", ["after_pendulum", "after_pendulum_410"]),
]  # fmt: skip
"""The paired check of the one warm-start rule (issue 29): each row's runs, in seed order."""


def _runs_by_seed(names: list[str]) -> dict[int, dict[str, tuple[float | None, int]]]:
    """seed -> pattern -> (steps to solve or None, failures before solving) over the summaries ``names``."""
    seeds: dict[int, dict[str, tuple[float | None, int]]] = {}
    for name in names:
        d = json.loads((RESULTS / "warm_start_check" / f"{name}.json").read_text())
        for i, seed in enumerate(d["protocol"]["seeds"]):
            seeds[seed] = {
                pattern: (p["steps_to_solve"][i], p["failures_before_solve"][i]) for pattern, p in d["patterns"].items()
            }
    return dict(sorted(seeds.items()))


def warm_start() -> str:
    """The one warm-start rule against round 9's variants, paired by seed (results/warm_start_check/)."""
    lines = [
        "Seeds 400-419 (409 where said), never used before; `sample_efficiency.py`'s protocol (3,000 steps for "
        "CartPole-v1, 2,000 for InvertedPendulum-v5, evaluations of 20 episodes every 250 steps); unsolved "
        "seeds count at the budget and their failures over the whole run, so medians with one are bounds.",
        "",
        "| env | code | seeds | solved, state passed / dropped | failures before solving, median (passed / dropped) "
        "| steps to solve, median (passed / dropped) |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for env, code, names in WARM_START:
        try:
            runs = _runs_by_seed(names)
        except FileNotFoundError:
            continue
        cells = []
        for pattern in ("state_passed", "stateless"):
            steps = [r[pattern][0] for r in runs.values()]
            budget = 3000 if env == "CartPole-v1" else 2000
            cells.append(
                (
                    sum(s is not None for s in steps),
                    statistics.median(r[pattern][1] for r in runs.values()),
                    statistics.median(budget if s is None else s for s in steps),
                )
            )
        lines.append(
            f"| {env} | {code} | {_seed_range(list(runs))} | {cells[0][0]}/{len(runs)} / {cells[1][0]}/{len(runs)} "
            f"| {cells[0][1]:g} / {cells[1][1]:g} | {cells[0][2]:,.0f} / {cells[1][2]:,.0f} |"
        )
    return "\n".join(lines)


def experiments() -> str:
    """Every experiment kept as a file (``results/<out>/experiment.yml``, :mod:`experiment`), one table each."""
    import experiment as runner

    found = sorted(RESULTS.rglob("experiment.yml"))
    tables = []
    for copy in found:
        ran = runner.load(copy)
        # the copy beside the results is the file that made them; its out names the folder it lies in
        tables.append(runner.table(ran, list(ran.variants)))
    return "\n\n".join(tables) or "(no experiment files have run yet)"


TABLES = {
    "planners": planners,
    "tuning": tuning,
    "variants": variants,
    "sample_efficiency": sample_efficiency,
    "after_3000": after_3000,
    "suite": suite,
    "comparisons": comparisons,
    "shield": shield,
    "screens": screens,
    "choice": choice,
    "mutation": mutation,
    "speed": speed,
    "code_speed": code_speed,
    "amortized": amortized,
    "vectorized": vectorized,
    "warm_start": warm_start,
    "experiments": experiments,
}


def main(argv: list[str]) -> int:
    names = argv or list(TABLES)
    unknown = [n for n in names if n not in TABLES]
    if unknown:
        print(f"unknown tables {unknown}; choose from {', '.join(TABLES)}", file=sys.stderr)
        return 2
    for name in names:
        try:
            print(f"### {name}\n\n{TABLES[name]()}\n")
        except FileNotFoundError as error:
            print(f"### {name}\n\n(not run yet: {error.filename})\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
