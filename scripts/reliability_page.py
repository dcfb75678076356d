"""docs/reliability.md from the faults the tests drove (`make reliability`).

Reads the JSON lines the `reliability` fixture of tests/conftest.py wrote while the tests ran
and renders them as one table per test file, stamped with the commit and the machine.
Usage: python scripts/reliability_page.py LOG.jsonl docs/reliability.md
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

COMMAND = "make reliability"


def stamp() -> str:
    commit = subprocess.run(
        ["git", "describe", "--always", "--dirty"], capture_output=True, text=True
    ).stdout.strip()
    machine = f"{platform.machine()}, {platform.system()} {platform.release()}"
    return f"Written by `{COMMAND}` at commit `{commit or 'unknown'}` on {machine}."


def page(entries: list[dict]) -> str:
    by_file: dict[str, list[dict]] = defaultdict(list)
    for entry in entries:
        by_file[entry["test"].split("::")[0]].append(entry)
    lines = [
        "# Reliability: the inputs tried and the faults injected",
        "",
        "Each row is a fault a test of the suite drives through the command line, the exit "
        "status it saw (0 success, 1 run-time failure, 2 bad input, 130 interrupted, -9 "
        "killed) and what was kept: nothing computed is lost or mixed. The tests assert "
        "each row; this page only lists them.",
        "",
        stamp(),
    ]
    for path in sorted(by_file):
        lines += ["", f"## `{path}`", "", "| tried | status | kept | test |", "|---|---:|---|---|"]
        seen = set()
        for e in by_file[path]:
            row = (e["tried"], e["status"], e["kept"], e["test"].split("::", 1)[1])
            if row not in seen:
                seen.add(row)
                cells = [c.replace("|", "\\|").rstrip(".") for c in map(str, row)]
                lines.append(f"| {cells[0]} | {cells[1]} | {cells[2]} | `{cells[3]}` |")
    return "\n".join(lines) + "\n"


def main(log: str, out: str) -> None:
    entries = [json.loads(line) for line in Path(log).read_text().splitlines() if line]
    if not entries:
        sys.exit(f"{log}: no faults recorded; did the tests run with HEAPFOAM_RELIABILITY?")
    Path(out).write_text(page(entries))


if __name__ == "__main__":
    main(*sys.argv[1:])
