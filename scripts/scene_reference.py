"""Write the scene format table into a markdown file (README.md) between its markers.

    python scripts/scene_reference.py README.md

The table is `pipeline.scene.reference_table()`, made from the scene dataclasses' field
metadata; tests/test_docs.py fails when the file's table differs from it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.scene import reference_table

START = "<!-- scene-reference: written by scripts/scene_reference.py from pipeline/scene.py -->"
END = "<!-- scene-reference end -->"


def replaced(text: str) -> str:
    """`text` with the lines between START and END replaced by today's table."""
    head, start, rest = text.partition(START + "\n")
    _, end, tail = rest.partition(END)
    if not start or not end:
        raise SystemExit(f"the markers {START!r} and {END!r} are not both in the file")
    return head + start + reference_table() + end + tail


def main(argv: list[str]) -> None:
    path = Path(argv[1] if len(argv) > 1 else "README.md")
    path.write_text(replaced(path.read_text()))


if __name__ == "__main__":
    main(sys.argv)
