"""One release name everywhere: the package, pyproject.toml and CHANGELOG.md, and every shipped
checkpoint card names a release the changelog has."""

from __future__ import annotations

import json
import re
from pathlib import Path

from ikmr_cli import __version__, paths

REPO = Path(__file__).resolve().parents[1]


def _releases() -> list[str]:
    """The versions CHANGELOG.md has a section for, newest first."""
    return re.findall(r"^## \[(\d+\.\d+\.\d+)\] - \d{4}-\d{2}-\d{2}$", (REPO / "CHANGELOG.md").read_text(), re.M)


def test_package_pyproject_and_changelog_name_the_same_release() -> None:
    declared = re.search(r'^version = "([^"]+)"$', (REPO / "pyproject.toml").read_text(), re.M)
    assert declared is not None and declared.group(1) == __version__
    assert _releases()[0] == __version__, "CHANGELOG.md's newest section is the package's version"


def test_shipped_cards_name_the_release_that_made_them() -> None:
    cards = sorted(paths.MODELS.glob("*.json"))
    assert cards
    for card in cards:
        assert json.loads(card.read_text())["ikmr_version"] in _releases(), card.name
