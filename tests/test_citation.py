"""The licence, the software's citation and the paper's reference agree with each other and
with the package: CITATION.cff names the package's version and licence, LICENSE is that
licence's text, and the README and every archive give the paper's title as the paper does."""

from pathlib import Path

import yaml

from pipeline import __version__, archive

ROOT = Path(__file__).parent.parent


def test_citation_file_names_this_version_and_licence():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert {"message", "title", "authors"} <= set(cff)  # what CFF 1.2.0 requires
    assert cff["version"] == __version__ and cff["license"] == "GPL-3.0-or-later"
    assert archive.PAPER_TITLE in " ".join(cff["message"].split())


def test_licence_text_and_readme_agree():
    text = (ROOT / "LICENSE").read_text()
    assert "GNU GENERAL PUBLIC LICENSE" in text and "Version 3, 29 June 2007" in text
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "GPL-3.0-or-later (`LICENSE`)" in readme
    assert archive.PAPER_TITLE in readme.replace("> ", "")
    assert archive.PAPER_TITLE in archive.REFERENCES
