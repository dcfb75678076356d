"""The documentation cannot drift from the code: the README's scene table is the one
`pipeline.scene.reference_table()` makes, every results page names the command behind its
numbers, every study's block in them is as `heapfoam bench --pages docs/results` wrote it
(stamped, its digest intact) or says since when it was not regenerated, and the README stays
a page for users."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

from pipeline.scene import reference_table
from pipeline.studies import BLOCK, STUDIES

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "docs" / "results"
START = "<!-- scene-reference: written by scripts/scene_reference.py from pipeline/scene.py -->"
END = "<!-- scene-reference end -->"
# A table's numbers are introduced by the command that measured them, or said to have none.
SOURCE = re.compile(r"^(Measured by\b|Command not recorded\b)")
# A study's block opens with the stamp `heapfoam bench --pages` writes (a clean commit: one
# with local changes cannot be checked out again), or with since when it was not regenerated.
STAMP = re.compile(
    r"^Measured by `(heapfoam|python -m pipeline) bench [^`]*--pages [^`]+` "
    r"at commit [0-9a-f]{12} on .+, \d+ cores \(load [\d.]+ at the start\)\.$"
)
KEPT = re.compile(r"^Not regenerated since commit [0-9a-f]{7,40}\b")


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
    """Each table outside a study's block is preceded, since the table before it, by a line
    naming its command (`Measured by ...`) or saying it has none (`Command not recorded`)."""
    for page in _pages():
        sourced = False
        in_table = False
        text = BLOCK.sub(lambda m: "\n" * m[0].count("\n"), page.read_text())  # same numbers
        for number, line in enumerate(text.splitlines(), 1):
            if SOURCE.match(line):
                sourced = True
            starts = line.startswith("|") and not in_table
            in_table = line.startswith("|")
            if starts:
                assert sourced, f"{page.name}:{number}: a table with no 'Measured by' line"
                sourced = False


def block_errors(text: str) -> list[str]:
    """What is wrong with the study blocks in a page's `text`: a marker without its pair, a
    study not registered, a first line that is neither a stamp nor since when it was kept, a
    stamped block whose text no longer has the digest it was written with."""
    errors = []
    if len(re.findall(r"^<!-- (begin|end): study", text, re.M)) != 2 * len(BLOCK.findall(text)):
        errors.append("a marker without its pair")
    for m in BLOCK.finditer(text):
        name, body = m["name"], m["body"]
        first = body.split("\n", 1)[0]
        if name not in STUDIES:
            errors.append(f"study {name}: no such study")
        if m["digest"] is None and not KEPT.match(first):
            errors.append(f"study {name}: unstamped, and not 'Not regenerated since commit ...'")
        if m["digest"] is not None and not STAMP.match(first):
            errors.append(f"study {name}: the stamp {first!r} names no clean commit")
        if m["digest"] not in (None, hashlib.sha256(body.encode()).hexdigest()[:16]):
            errors.append(f"study {name}: edited by hand; rerun its `heapfoam bench --study`")
    return errors


def test_every_study_block_is_as_the_bench_wrote_it():
    for page in _pages():
        assert block_errors(page.read_text()) == [], page.name


def test_every_study_has_one_block_in_the_results_pages():
    held = [m["name"] for page in _pages() for m in BLOCK.finditer(page.read_text())]
    assert sorted(held) == sorted(STUDIES.choices())


def test_a_block_edited_by_hand_or_unstamped_is_caught():
    """The checks above can fail: a digit changed in a stamped block, a stamp with local
    changes, a block with no stamp at all."""
    stamped = next(m[0] for p in _pages() for m in BLOCK.finditer(p.read_text()) if m["digest"])
    edited = re.sub(r"\d(?=\.\d)", lambda d: str((int(d[0]) + 1) % 10), stamped, count=1)
    assert edited != stamped and "edited by hand" in block_errors(edited)[-1]
    dirty = stamped.replace(" on ", " with local changes on ", 1)
    assert "names no clean commit" in block_errors(dirty)[0]
    bare = "<!-- begin: study heap -->\n| a |\n<!-- end: study heap -->"
    assert "unstamped" in block_errors(bare)[0]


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
