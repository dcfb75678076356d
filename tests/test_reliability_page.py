"""docs/reliability.md is written by `make reliability` from the tests that drive faults: it
names its command and its commit, and lists every such test (a new one without its row, or a
row of a test that is gone, fails here)."""

import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
PAGE = ROOT / "docs" / "reliability.md"


def fault_tests() -> set[str]:
    """Every test function that takes the `reliability` fixture, as file::name."""
    found = set()
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        for name in re.findall(r"^def (test_\w+)\([^)]*\breliability\b", path.read_text(), re.M):
            found.add(f"tests/{path.name}::{name}")
    return found


def test_the_page_names_its_command_and_commit():
    text = PAGE.read_text()
    assert re.search(r"Written by `make reliability` at commit `[0-9a-f]{7,}", text)


def test_the_page_lists_every_test_that_drives_a_fault():
    text = PAGE.read_text()
    listed = set()
    for section in re.split(r"^## ", text, flags=re.M)[1:]:
        path = section.split("`")[1]
        for name in re.findall(r"\| `(test_\w+)", section):
            listed.add(f"{path}::{name}")
    assert fault_tests() and listed == fault_tests()
