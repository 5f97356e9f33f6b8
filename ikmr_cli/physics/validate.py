"""Validate native trajectory files (or folders of them): what ``ikmr validate`` runs.

Exit status (``ikmr_cli.errors``): 0 when every file passes, 1 when some check fails, 2 when some input
cannot be read.
A folder contributes every native trajectory NPZ under it; other NPZ files there (exports in
another format) are skipped and counted.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from ikmr_cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from ikmr_cli.files import NpzReadError, open_npz
from ikmr_cli.io.native import TrajectoryReadError, read_native
from ikmr_cli.physics.checks import FAIL, CheckReport, CheckThresholds, check_trajectory
from ikmr_cli.robot.motion import RobotMotion

NATIVE_KEYS = frozenset({"fps", "dof_pos", "root_pos", "root_quat"})


@dataclass
class FileOutcome:
    """One input file: its report (and the motion, for plots), or the one-line reason it was unreadable."""

    path: Path
    report: CheckReport | None = None
    motion: RobotMotion | None = field(default=None, repr=False)
    error: str | None = None


@dataclass
class Validation:
    """Every file's outcome plus the NPZ files skipped in folders because they are not native trajectories."""

    outcomes: list[FileOutcome]
    skipped: list[Path]

    @property
    def exit_code(self) -> int:
        if any(o.error for o in self.outcomes):
            return EXIT_USAGE
        return EXIT_FAILED if any(not o.report.passed for o in self.outcomes) else EXIT_OK

    def summary(self) -> str:
        """One paragraph: counts of passing, failing, unreadable and skipped files, failures per check."""
        passed = sum(1 for o in self.outcomes if o.report and o.report.passed)
        failed = sum(1 for o in self.outcomes if o.report and not o.report.passed)
        errors = sum(1 for o in self.outcomes if o.error)
        text = f"{len(self.outcomes)} trajectories: {passed} pass, {failed} fail, {errors} unreadable"
        if self.skipped:
            text += f"; {len(self.skipped)} non-native NPZ skipped"
        per_check = Counter(
            r.name for o in self.outcomes if o.report for r in o.report.results if r.status == FAIL
        )
        if per_check:
            text += "\nfailing checks: " + ", ".join(f"{name} ({n})" for name, n in per_check.most_common())
        return text

    def to_dict(self) -> dict:
        return {
            "exit_code": self.exit_code,
            "files": [
                {"path": str(o.path), "error": o.error}
                if o.error
                else {"path": str(o.path), **o.report.to_dict()}
                for o in self.outcomes
            ],
            "skipped": [str(p) for p in self.skipped],
        }


def is_native_npz(path: Path) -> bool:
    """Whether an NPZ holds a native trajectory (an unreadable file counts as one, so it gets reported)."""
    try:
        with open_npz(path) as data:
            return NATIVE_KEYS <= set(data.files)
    except NpzReadError:
        return True


def collect(paths: list[str | Path]) -> tuple[list[Path], list[Path]]:
    """Files to validate (explicit files, and native NPZs found under folders) and skipped NPZs."""
    files, skipped = [], []
    for p in map(Path, paths):
        if p.is_dir():
            for f in sorted(p.rglob("*.npz")):
                (files if is_native_npz(f) else skipped).append(f)
        else:
            files.append(p)
    return files, skipped


def validate_file(path: Path, thresholds: CheckThresholds, xml: str | Path | None = None) -> FileOutcome:
    """Read and check one file; an unreadable file gives its one-line error instead of a report."""
    if not path.is_file():
        return FileOutcome(path, error=f"{path}: no such file")
    try:
        motion, _ = read_native(path)
    except TrajectoryReadError as exc:
        return FileOutcome(path, error=str(exc))
    return FileOutcome(path, check_trajectory(motion, thresholds, xml=xml), motion)


def validate_paths(
    paths: list[str | Path], thresholds: CheckThresholds = CheckThresholds(), xml: str | Path | None = None
) -> Validation:
    """Validate files and folders of native trajectories."""
    files, skipped = collect(paths)
    return Validation([validate_file(f, thresholds, xml) for f in files], skipped)
