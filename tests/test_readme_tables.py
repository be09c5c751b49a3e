"""The generated tables of the README and the docs/ pages match the committed result files, and
the generator works."""

from __future__ import annotations

import json

import pytest

from experiments import readme_tables as rt


def test_every_page_is_in_sync_with_the_committed_results(capsys):
    """Regenerating every page gives the committed text."""
    assert rt.main(["--check"]) == 0, capsys.readouterr().err
    for page in rt.PAGES:
        text = page.read_text()
        assert rt.render(text) == (text, []), page.name


def test_every_generator_has_a_page_and_every_page_a_block():
    used = {name: [] for name in rt.BLOCKS}
    for page in rt.PAGES:
        names = [m.group("name") for m in rt.BLOCK.finditer(page.read_text())]
        assert names, f"{page.name} has no generated block"
        for name in names:
            used[name].append(page.name)
    assert all(used.values()), {k: v for k, v in used.items() if not v}
    assert "benchmark" in [m.group("name") for m in rt.BLOCK.finditer(rt.README.read_text())]


def test_shipped_rows_are_the_rl_rows_shipped_as_policies():
    rows = rt.rl_block().splitlines()
    shipped = rt.rl_block(shipped_only=True).splitlines()
    assert shipped[:2] == rows[:2]
    assert shipped[2:] == [r for r in rows[2:] if not r.endswith("| - |")]
    assert 2 < len(shipped) < len(rows)


def test_committed_benchmark_run_is_complete_and_has_the_contract_columns():
    folder = rt.RESULTS / "benchmark"
    meta = json.loads((folder / "benchmark_meta.json").read_text())
    assert meta["complete"] is True and meta["config"]["name"] == "quick"
    rows = rt._read_csv(folder / "benchmark.csv")
    assert {"observes", "knows"} <= set(rows[0])
    assert len(rows) == meta["episodes"]
    for name in ("success_map.png", "success_map.csv", "controllers.csv", "benchmark.md"):
        assert (folder / name).stat().st_size > 0, name


def test_stale_block_is_detected_and_rewritten(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(rt.BLOCKS, "demo", lambda: "| a |\n|---|\n| 1 |")
    readme = tmp_path / "README.md"
    readme.write_text(
        "intro\n<!-- BEGIN generated:demo -->\n| a |\n|---|\n| 0 |\n<!-- END generated:demo -->\n"
        "outro\n"
    )
    assert rt.main(["--check", "--page", str(readme)]) == 1
    assert "demo" in capsys.readouterr().err
    assert rt.main(["--page", str(readme)]) == 0
    text = readme.read_text()
    assert "| 1 |" in text and "| 0 |" not in text and text.startswith("intro\n")
    assert text.endswith("<!-- END generated:demo -->\noutro\n")
    assert rt.main(["--check", "--page", str(readme)]) == 0


def test_unknown_block_names_itself(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("<!-- BEGIN generated:nope -->\nx\n<!-- END generated:nope -->\n")
    with pytest.raises(ValueError, match="generated:nope"):
        rt.main(["--check", "--page", str(readme)])


def test_summary_from_csv_matches_the_run_markdown():
    """The README tables are rebuilt from the CSVs; they must equal what the run printed."""
    folder = rt.RESULTS / "benchmark"
    block = rt.benchmark_block(folder)
    md = (folder / "benchmark.md").read_text()
    tables = block.split("\n\n", 1)[1]
    assert tables in md
