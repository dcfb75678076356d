"""The documentation cannot drift from the code: the README's scene table is the one
`pipeline.scene.reference_table()` makes, every results page names the command behind its
numbers, and the README stays a page for users."""

from __future__ import annotations

import re
from pathlib import Path

from pipeline.scene import reference_table

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "docs" / "results"
START = "<!-- scene-reference: written by scripts/scene_reference.py from pipeline/scene.py -->"
END = "<!-- scene-reference end -->"
# A table's numbers are introduced by the command that measured them, or said to have none.
SOURCE = re.compile(r"^(Measured by\b|Command not recorded\b)")


def test_the_readme_scene_table_is_the_generated_one():
    text = README.read_text()
    assert START in text and END in text, "README.md lost its scene-reference markers"
    table = text.split(START + "\n", 1)[1].split(END, 1)[0]
    assert table == reference_table(), (
        "README.md's scene table differs from pipeline.scene.reference_table(); "
        "run: python scripts/scene_reference.py README.md"
    )


def test_the_reference_table_names_every_scene_key():
    import dataclasses

    from pipeline.scene import SECTIONS

    table = reference_table()
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            assert f"`[{section}] {f.name}`" in table


def test_the_readme_is_short_and_links_the_other_pages():
    text = README.read_text()
    lines = text.splitlines()
    assert len(lines) <= 300, f"README.md has {len(lines)} lines; the limit is 300"
    assert lines[2].strip().startswith("make demo") and lines[3].strip().startswith("make test")
    assert "docs/results/" in text
    assert "docs/design.md" in text


def _pages() -> list[Path]:
    pages = sorted(RESULTS.glob("*.md"))
    assert pages, "docs/results/ holds no page"
    return pages


def test_every_results_page_names_its_command():
    for page in _pages():
        lines = page.read_text().splitlines()
        assert any(line.startswith("Measured by `") for line in lines), (
            f"{page.name} names no command (a line starting with 'Measured by `')"
        )


def test_every_results_table_says_where_its_numbers_come_from():
    """Each table is preceded, since the table before it, by a line naming its command
    (`Measured by ...`) or saying it has none (`Command not recorded`)."""
    for page in _pages():
        sourced = False
        in_table = False
        for number, line in enumerate(page.read_text().splitlines(), 1):
            if SOURCE.match(line):
                sourced = True
            starts = line.startswith("|") and not in_table
            in_table = line.startswith("|")
            if starts:
                assert sourced, f"{page.name}:{number}: a table with no 'Measured by' line"
                sourced = False


def test_every_design_citation_in_the_code_names_a_section():
    """`docs/design.md, "Title"` in pipeline/ (docstrings, comments, help) names a section
    that docs/design.md has; a title may wrap across lines."""
    design = (ROOT / "docs" / "design.md").read_text()
    titles = {m[1].strip() for m in re.finditer(r"^##+ (.+)$", design, re.M)}
    cited = re.compile(r'docs/design\.md,((?:\s*(?:and|,)?\s*"[^"]+")+)')
    seen = 0
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        text = path.read_text()
        for m in cited.finditer(text):
            for title in re.findall(r'"([^"]+)"', m[1]):
                seen += 1
                title = re.sub(r"\s+", " ", title)
                assert title in titles, f"{path.relative_to(ROOT)} cites {title!r}"
    assert seen
