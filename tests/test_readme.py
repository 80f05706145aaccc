"""The README's commands and tables: the test block CI runs, and the script that rewrites result tables."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from deco.eval.report import write_report
from deco.eval.rollout import EpisodeResult

ROOT = Path(__file__).resolve().parents[1]


def _load_script():
    spec = importlib.util.spec_from_file_location("readme_tables", ROOT / "benchmarks" / "readme_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


readme_tables = _load_script()


def _ci_block(text: str) -> list[str]:
    """The lines .ci/run executes (the same awk rule: between the markers, without the fences)."""
    m = re.search(r"^<!-- ci:test -->\n(.*?)^<!-- /ci:test -->$", text, re.S | re.M)
    assert m, "README.md has no <!-- ci:test --> ... <!-- /ci:test --> block for .ci/run"
    return [line for line in m.group(1).splitlines() if not line.startswith("```")]


def test_readme_test_block_installs_the_test_extra_and_peers_then_runs_pytest():
    text = (ROOT / "README.md").read_text()
    lines = [line.split("#")[0].strip() for line in _ci_block(text)]
    assert lines[-1] == "python -m pytest -q -n auto --dist loadfile"  # a process per core (pytest-xdist)
    assert 'pip install -e ".[test]"' in lines
    assert "pip install --no-deps -r requirements/test-peers.txt" in lines
    # The torch line is the same as the one at the top of the README.
    torch_lines = {line for line in lines if line.startswith("pip install torch")}
    top = text.split("```bash\n", 1)[1].split("```", 1)[0]
    assert torch_lines and torch_lines <= {line.split("#")[0].strip() for line in top.splitlines()}
    assert re.search(
        r'^test = \[[^\]]*"pytest-xdist', (ROOT / "pyproject.toml").read_text(), re.M
    )  # the extra
    peers = (ROOT / "requirements" / "test-peers.txt").read_text()
    assert re.search(r"^openpi-client==", peers, re.M)
    assert "awk '/^<!-- ci:test -->$/" in (ROOT / ".ci" / "run").read_text()


README = """# x

intro

<!-- results:demo -->
| old | table |
|---|---|
| 1 | 2 |
<!-- /results:demo -->

after
"""


def test_rewrites_a_block_from_a_plain_table(tmp_path):
    readme, run = tmp_path / "README.md", tmp_path / "run.json"
    readme.write_text(README)
    run.write_text(
        json.dumps(
            {
                "commit": "0123456789abcdef0123456789abcdef01234567",
                "date": "2026-12-13",
                "command": "deco quickstart",
                "columns": ["what", "params"],
                "align": ["left", "right"],
                "rows": [["DECO", 22514268], {"what": "a | b", "params": None}],
            }
        )
    )
    assert readme_tables.main(["demo", str(run), "--readme", str(readme), "--check"]) == 1
    assert readme_tables.main(["demo", str(run), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "| old |" not in text and text.startswith("# x\n\nintro\n") and text.endswith("after\n")
    assert "| what | params |\n|---|---:|\n| DECO | 22,514,268 |\n| a \\| b |  |" in text
    assert "commit `0123456789ab`" in text and "`deco quickstart`" in text and "2026-12-13" in text
    assert readme_tables.main(["demo", str(run), "--readme", str(readme), "--check"]) == 0  # idempotent
    assert readme_tables.main(["demo", str(run), "--readme", str(readme)]) == 0
    assert readme.read_text() == text


def test_rows_from_eval_reports(tmp_path):
    stages = ("lid_down", "latched", "released")
    for name, reached in (
        ("vision", [(True, True, False), (True, False, False)]),
        ("plugin", [(True,) * 3] * 2),
    ):
        results = [
            EpisodeResult(
                k, k, all(r), sum(r), stages, None if all(r) else "timeout", 9, 1.0, stages_reached=r
            )
            for k, r in enumerate(reached)
        ]
        write_report(results, tmp_path / name, task="lid_press")
    run = {
        "commit": "abcdef1-dirty",
        "evals": [
            {"label": "DECO", "eval_info": "vision/eval_info.json", "extra": {"trainable params": 10}},
            {"label": "DECO.p", "eval_info": "plugin/eval_info.json", "extra": {"trainable params": 2}},
        ],
    }
    block = readme_tables.render_block(run, "quickstart", "run.json", tmp_path)
    assert (
        "| policy (lid_press, 2 episodes) | success | Wilson 95% | lid_down | latched | released |" in block
    )
    assert "| DECO | 0/2 (0%) | [0%, 66%] | 2/2 | 1/2 | 0/2 | 10 |" in block
    assert "| DECO.p | 2/2 (100%) | [34%, 100%] | 2/2 | 2/2 | 2/2 | 2 |" in block
    assert "commit `abcdef1-dirty`" in block
    block = readme_tables.render_block({**run, "outcomes": True}, "quickstart", "run.json", tmp_path)
    assert "| trainable params | failures | touched (median speed at first touch) | steps slowed |" in block
    assert "| DECO | 0/2 (0%) | [0%, 66%] | 2/2 | 1/2 | 0/2 | 10 | timeout 2 |  | 0.0% |" in block
    assert "| DECO.p | 2/2 (100%) | [34%, 100%] | 2/2 | 2/2 | 2/2 | 2 | none |  | 0.0% |" in block
    summary = json.loads((tmp_path / "plugin/eval_info.json").read_text())["summary"]
    summary |= {"contact": {"touched_episodes": 2, "first_touch_speed_median": 0.38}, "rate_limited_steps": 9}
    one = {"commit": "abcdef1", "outcomes": True, "evals": [{"label": "DECO.p", "summary": summary}]}
    block = readme_tables.render_block(one, "quickstart", "run.json", tmp_path)
    assert "| DECO.p | 2/2 (100%) | [34%, 100%] | 2/2 | 2/2 | 2/2 | none | 2, 0.4 mm/step | 50.0% |" in block


def test_refuses_bad_input(tmp_path):
    with pytest.raises(ValueError, match="commit"):
        readme_tables.render_block({"columns": ["a"], "rows": []}, "x", "run.json", tmp_path)
    with pytest.raises(ValueError, match="2 cells for 1 columns"):
        readme_tables.render_block(
            {"commit": "abcdef1", "columns": ["a"], "rows": [[1, 2]]}, "x", "r", tmp_path
        )
    with pytest.raises(ValueError, match="Blocks in the file: \\['demo'\\]"):
        readme_tables.replace_block(README, "other", "x")
    readme, run = tmp_path / "README.md", tmp_path / "run.json"
    readme.write_text(README)
    run.write_text(json.dumps({"commit": "abcdef1", "columns": ["a"], "rows": [[1]]}))
    assert readme_tables.main(["missing", str(run), "--readme", str(readme)]) == 2
    assert readme.read_text() == README


def test_finds_the_block_in_the_readme_or_the_docs(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text(README)
    (tmp_path / "docs" / "experiments.md").write_text(
        "# log\n\n<!-- results:old -->\n<!-- /results:old -->\n"
    )
    assert readme_tables.find_document(tmp_path, "demo") == tmp_path / "README.md"
    assert readme_tables.find_document(tmp_path, "old") == tmp_path / "docs" / "experiments.md"
    with pytest.raises(ValueError, match="found in none of them"):
        readme_tables.find_document(tmp_path, "missing")
    (tmp_path / "docs" / "more.md").write_text(README)
    with pytest.raises(ValueError, match="found in README.md, docs/more.md"):
        readme_tables.find_document(tmp_path, "demo")


def test_every_results_block_of_the_repository_is_in_one_document():
    names = set()
    for f in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        names |= set(re.findall(r"^<!-- results:([\w.-]+) -->$", f.read_text(), flags=re.M))
    assert {"current", "experts", "slam", "bench"} <= names
    for name in sorted(names):
        readme_tables.find_document(ROOT, name)  # raises where a block is in two files


def _anchors(markdown: str) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation but - and _ dropped, spaces as hyphens."""
    heads = re.findall(r"^#+ (.+)$", re.sub(r"^```.*?^```", "", markdown, flags=re.M | re.S), flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


def test_links_between_the_readme_and_the_docs_resolve():
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    for doc in docs:
        for target in re.findall(r"\]\(([^)\s]+)\)", doc.read_text()):
            if re.match(r"[a-z]+:", target):
                continue  # a web address
            path, _, anchor = target.partition("#")
            file = (doc.parent / path).resolve() if path else doc
            if not file.exists():
                broken.append(f"{doc.name}: {target} (no such file)")
            elif anchor and file.suffix == ".md" and anchor not in _anchors(file.read_text()):
                broken.append(f"{doc.name}: {target} (no such heading)")
    assert not broken, broken
