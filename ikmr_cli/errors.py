"""The package's exceptions and the exit codes of the ``ikmr`` commands.

Every exception the package raises on purpose derives from :class:`IkmrError`: its message is one line
that names the file where there is one, and its ``exit_code`` is what a command exits with. A command
catches only these (anything else is a bug and shows its traceback). The table, the same for every
command:

0: ok; 1: some files failed, checks failed, or the outputs could not be written; 2: bad usage or unusable
input; 130: interrupted.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_FAILED = 1  # some files or checks failed, or the output side failed (a full disk): a rerun resumes
EXIT_USAGE = 2  # bad options, or an input that cannot be used (missing, unreadable, wrong content)
EXIT_INTERRUPTED = 130  # Ctrl-C


class IkmrError(Exception):
    """A problem the user can act on: a one-line message and the exit code it gives."""

    exit_code: int = EXIT_USAGE


class UsageError(IkmrError, ValueError):
    """An option value or combination that cannot work (unknown method, format, dtype, device, ...)."""


class InputError(IkmrError, ValueError):
    """An input whose content cannot be used (the message names the file and the reason)."""


class InputNotFound(IkmrError, FileNotFoundError):
    """An input that is not there (a source file or folder, a checkpoint, an index)."""


class Skipped(IkmrError):
    """An input that is no work item (e.g. an AMASS body-shape file): skipped with a notice, not failed."""


class Failed(IkmrError):
    """The run worked but what it judged did not pass (files failed, checks failed)."""

    exit_code = EXIT_FAILED


class OutputError(Failed, OSError):
    """Writing the outputs failed (a full disk, a read-only folder): the run stops; a rerun resumes.
    ``finished``: what the failing call had completed before it (for the caller to keep)."""

    finished: tuple = ()
