"""`heapfoam bench` runs the studies it is given into runs/bench/ and rewrites their blocks in
the results pages it is pointed at, stamped and with their digest; it refuses a study it does
not know and a page for a quick run, before it measures anything."""

from __future__ import annotations

from pipeline import archive
from tests.conftest import heapfoam, in_process
from tests.test_docs import block_errors

PAGE = """# A page

Prose the bench leaves alone.

<!-- begin: study cli-start -->
Not regenerated since commit 0123456: an old table.
<!-- end: study cli-start -->

More prose.
"""


def test_bench_rewrites_the_block_of_the_study_it_runs_and_nothing_else(tmp_path):
    pages = tmp_path / "pages"
    pages.mkdir()
    (pages / "page.md").write_text(PAGE)
    # a fresh process: the stamp names the command as it was typed (sys.argv)
    done = heapfoam("bench", "--study", "cli-start", "--pages", str(pages), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    text = (pages / "page.md").read_text()
    ds = archive.read(tmp_path / "runs" / "bench" / "cli-start.nc")
    dirty = ds.attrs["commit"].endswith("with local changes")  # this checkout's, as stamped
    errors = block_errors(text)  # no other than the commit's, where this checkout has changes
    assert [e.endswith("names no clean commit") for e in errors] == [True] * dirty
    head, rest = text.split("<!-- begin: study cli-start -->\n")
    block, tail = rest.split("<!-- end: study cli-start ")
    assert head == PAGE.split("<!-- begin: study")[0]
    assert tail.split(" -->\n", 1)[1] == "\nMore prose.\n"
    assert block.startswith("Measured by `") and "| heapfoam --help |" in block
    assert ds.attrs["command"] in block and ds.attrs["commit"] in block
    assert block in (tmp_path / "runs" / "bench" / "bench.md").read_text()


def test_an_unknown_study_is_refused_on_one_line(tmp_path):
    done = in_process("bench", "--study", "nope", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert "unknown study 'nope'; allowed: heap, gap-to-width" in done.stderr
    assert not (tmp_path / "runs").exists()


def test_pages_are_refused_for_a_quick_run_and_a_study_without_its_block(tmp_path):
    (tmp_path / "page.md").write_text(PAGE)
    for args in (("--quick",), ("--study", "heap")):
        done = in_process("bench", *args, "--pages", str(tmp_path), cwd=tmp_path)
        assert done.returncode == 2, args
        assert f"--pages {tmp_path}:" in done.stderr and "allowed: 1 each" in done.stderr
    assert (tmp_path / "page.md").read_text() == PAGE
    assert not (tmp_path / "runs").exists()
