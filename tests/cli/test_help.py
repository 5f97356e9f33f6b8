"""Help that reads as written: every command's summary is one whole sentence, its paragraphs are shown
whole (the docstrings' line breaks are source formatting only), brackets are text, and a default in
the checkout shows as its path there."""

from __future__ import annotations

import pytest
import typer.main
from typer.testing import CliRunner

from ikmr_cli import __version__, paths
from ikmr_cli.cli import app
from ikmr_cli.cli.app import reflow, shipped_default, summary

GROUP = typer.main.get_command(app)
COMMANDS = sorted(GROUP.commands)
WIDE = {"COLUMNS": "400"}  # wide enough that no paragraph of any help wraps


def _help(*args: str, env: dict[str, str] = WIDE) -> str:
    res = CliRunner().invoke(app, [*args, "--help"], env=env)
    assert res.exit_code == 0, res.output
    return res.output


def test_reflow_joins_a_paragraphs_lines_and_keeps_paragraphs() -> None:
    doc = """Convert the files; exit 0 only if every
    file converted. Reruns skip them.

        Exit status 1 when some
        failed.
    """
    assert reflow(doc) == ["Convert the files; exit 0 only if every file converted. Reruns skip them.",
                           "Exit status 1 when some failed."]
    assert summary(reflow(doc)) == "Convert the files; exit 0 only if every file converted."
    assert summary(reflow("A fit, e.g. the walk. It passes.")) == "A fit, e.g. the walk."


@pytest.mark.parametrize("name", COMMANDS)
def test_each_command_reads_as_whole_sentences(name: str) -> None:
    command = GROUP.commands[name]
    out = _help(name)
    assert str(paths.ROOT) not in out, "a default shows this installation's absolute path"
    paragraphs = reflow(command.help)
    assert paragraphs, f"{name} has no help"
    for paragraph in paragraphs:  # every paragraph on one line at a wide terminal: no break inside it
        assert paragraph.replace("\\[", "[") in out
    listed = command.short_help
    assert listed == paragraphs[0] and listed.rstrip(")").endswith((".", "...")), listed
    for param in command.params:
        if getattr(param, "help", None):
            assert "\n" not in param.help.strip(), f"{name} {param.name}"


def test_the_command_list_shows_each_summary_on_one_line() -> None:
    out = _help()
    for name in COMMANDS:
        row = next(line for line in out.splitlines() if line.strip("│ ").startswith(f"{name} "))
        assert GROUP.commands[name].short_help.replace("\\[", "[") in row


def test_narrow_help_wraps_between_words_only() -> None:
    """At 60 columns the filter's long first sentence wraps, but every word stays whole."""
    words = reflow(GROUP.commands["filter"].help)[0].split()
    out = _help("filter", env={"COLUMNS": "60"})
    seen = " ".join(out.split()[: 4 + len(words) + 12])
    assert " ".join(words) in seen


def test_defaults_in_the_checkout_show_as_its_paths_and_brackets_stay_text() -> None:
    convert = _help("convert")
    assert "[default: models/ikmr_g1]" in convert
    assert shipped_default(paths.DEFAULT_CHECKPOINT) == "models/ikmr_g1"
    assert shipped_default(paths.ROOT.parent / "elsewhere.npz") is None
    assert "[default: ~/.cache/ikmr/eval]" in _help("eval")  # not swallowed as markup


def test_version() -> None:
    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.strip() == f"ikmr {__version__}"
