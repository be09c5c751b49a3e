"""The documentation is self-contained: links resolve inside the repository, images resolve on
the package index page too, and the documented defaults are the code's."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from wedge_env.params import WedgeClutchParams
from wedge_env.reference import ENGAGEMENT_RANGES
from wedge_env.task import RewardWeights

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").rglob("*.md"))
PAGES = [ROOT / "README.md", *DOCS]
#: where the README's images are served from (the long description on the package index has no
#: repository beside it, so its images must be absolute)
RAW = "https://raw.githubusercontent.com/wedge-env/wedge-env/main/"
_LINK = re.compile(r"(!?)\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_HTML = re.compile(r"<(?:img|a)\s[^>]*(?:src|href)=\"([^\"]+)\"")


def _links(page: Path) -> list[tuple[bool, str]]:
    """(is image, target) of every markdown and HTML link outside code blocks."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    out = [(bang == "!", target) for bang, target in _LINK.findall(text)]
    out += [(True, target) for target in _HTML.findall(text)]
    return out


def _slugs(page: Path) -> set[str]:
    """GitHub's anchors of the page's headings."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    slugs = set()
    for title in re.findall(r"^#{1,6}\s+(.+?)\s*$", text, flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")
        slugs.add(slug)
    return slugs


def test_docs_exist():
    names = {p.name for p in DOCS}
    assert {"model.md", "task.md"} <= names


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve_inside_the_repository(page):
    if "results" not in page.parts:  # generated result tables may have no links
        assert _links(page), f"{page.name} has no links at all (is the parser broken?)"
    for _, target in _links(page):
        if re.match(r"^[a-z]+:", target):
            continue  # absolute URL
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.is_relative_to(ROOT), f"{page.name}: {target!r} leaves the repository"
        assert dest.exists(), f"{page.name}: {target!r} does not resolve"
        if anchor and dest.suffix == ".md":
            assert anchor in _slugs(dest), f"{page.name}: no heading for {target!r}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_references_outside_the_repository(page):
    text = page.read_text()
    assert "../shared" not in text and "shared/spec" not in text, page.name


def test_readme_images_are_absolute_and_exist_in_the_repository():
    images = [target for is_image, target in _links(ROOT / "README.md") if is_image]
    assert images
    for target in images:
        assert target.startswith(RAW), f"README image {target!r} is not under {RAW}"
        assert (ROOT / target[len(RAW) :]).is_file(), target


def test_readme_is_short_with_one_picture_and_links_to_every_docs_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250, "README.md: at most 250 lines (details go to docs/)"
    links = _links(ROOT / "README.md")
    assert sum(is_image for is_image, _ in links) == 1
    targets = {target.partition("#")[0] for is_image, target in links if not is_image}
    missing = {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")} - targets
    assert not missing, f"README.md does not link to {sorted(missing)}"


def test_model_parameter_table_is_the_dataclass_defaults():
    text = (ROOT / "docs" / "model.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| ([^|]+?) \|", text, flags=re.M))
    fields = {f.name: f.default for f in dataclasses.fields(WedgeClutchParams)}
    documented = {k: v for k, v in rows.items() if k in fields}
    assert set(fields) <= set(documented), sorted(set(fields) - set(documented))
    for name, value in documented.items():
        assert float(value) == pytest.approx(float(fields[name])), name


def test_task_ranges_and_reward_weights_are_the_code_defaults():
    text = (ROOT / "docs" / "task.md").read_text()
    units = {"s": 1.0, "kN": 1e3}
    for key in ("t_fill", "F_1", "t_2", "F_2"):
        m = re.search(rf"^\| `{key}` \| U\[([\d.]+), ([\d.]+)\] (\w+) \|", text, flags=re.M)
        assert m, key
        lo, hi = (float(m[i]) * units[m[3]] for i in (1, 2))
        assert (lo, hi) == pytest.approx(ENGAGEMENT_RANGES[key]), key
    m = re.search(r"^\| ramp rates \| U\[([\d.]+), ([\d.]+)\] kN/s", text, flags=re.M)
    assert m and (float(m[1]) * 1e3, float(m[2]) * 1e3) == pytest.approx(ENGAGEMENT_RANGES["rate"])
    w = RewardWeights()
    for name, value in (("w_track", w.track), ("w_current", w.current), ("w_rate", w.rate)):
        m = re.search(rf"`{name} = ([\d.e+-]+)`", text)
        assert m and float(m[1]) == pytest.approx(value), name
    m = re.search(r"`reward_clip = ([\d.]+)`", text)
    assert m and float(m[1]) == w.clip
