"""What the docs say about the demo comes from the committed run it quotes."""

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "benchmarks" / "results" / "cartpole_seed0"


def test_the_demos_figures_in_the_readme_and_the_danger_map_page_are_the_committed_runs():
    summary = json.loads((RUN / "summary.json").read_text())
    assert summary["eval_episodes"] == 20
    passed, dropped = f"{summary['eval_return_mean']:.1f}", f"{summary['eval_return_mean_stateless']:.1f}"
    readme = " ".join((ROOT / "README.md").read_text().split())
    demo = readme.split("## Install and the demo")[1].split("##")[0]
    assert f"averages {passed} with the state passed back and {dropped} without (`summary.json` there)" in demo
    assert f"fails {summary['failures']} times in {summary['episodes']} episodes" in demo
    page = " ".join((ROOT / "docs" / "danger-maps.md").read_text().split())
    page = page.split("## The demo agent's map")[1].split("##")[0]
    assert f"averages {passed} over 20 greedy episodes with the state passed back and {dropped} without" in page
    assert f"failed {summary['failures']} times in {summary['episodes']} episodes" in page
    # no other figure of the demo's returns: the old protocol's are quoted only beside the file that has them
    for text in (demo, page):
        others = set(re.findall(r"\b\d{3}(?:\.\d)?\b(?! steps)", text)) - {passed, dropped, "000"}
        assert not others, others


def test_the_tuning_pages_search_space_is_the_codes():
    from survive.config import tuned_fields

    page = (ROOT / "docs" / "tune.md").read_text()
    table = page.split("| field | searched over | only where |")[1].split("\n\n")[0]
    rows = [line.split("|")[1:4] for line in table.strip().splitlines()[1:]]
    written = {name.strip(" `"): (over.strip(), needs.strip()) for name, over, needs in rows}
    expected = {}
    for name, (accepts, tune) in tuned_fields().items():
        if accepts.kind == "choice":
            over = ", ".join(accepts.choices)
        elif accepts.kind == "bool":
            over = "False, True"
        else:
            over = f"{tune.low:g} to {tune.high:g}" + " (log)" * tune.log + f", step {tune.step}" * (tune.step != 1)
        expected[name] = (over, tune.needs or "")
    assert written == expected
