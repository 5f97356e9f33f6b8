"""Output formats of ``ikmr convert``: where each file goes and how one clip is written in all of them.

The output tree mirrors the source tree: ``SRC/a/b/clip.npz`` becomes ``OUT/a/b/clip<suffix>`` for
every requested format. Formats that want another rate (BeyondMimic/holosoma at ``--fps``, the CSV at
30 fps) get the post-processed trajectory resampled, with velocities and body poses recomputed at
that rate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ikmr_cli.errors import UsageError
from ikmr_cli.io import exports
from ikmr_cli.io.mcap_writer import write_mcap
from ikmr_cli.io.native import write_native
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.robot.motion import RobotMotion
from ikmr_cli.robot.post import trajectory_arrays

SUFFIX: dict[str, str] = {
    "npz": ".npz",
    "mcap": ".mcap",
    "beyondmimic": ".beyondmimic.npz",
    "csv": ".csv",
    "gmr": ".pkl",
    "holosoma": ".holosoma.npz",
}
FORMATS: tuple[str, ...] = tuple(SUFFIX)


def parse_formats(names: Sequence[str]) -> tuple[str, ...]:
    """Format names (any case, in order, without repeats); unknown ones are refused with the list of
    known ones."""
    names = tuple(dict.fromkeys(n.lower() for n in names))
    bad = [n for n in names if n not in SUFFIX]
    if bad or not names:
        raise UsageError(f"unknown format {', '.join(bad) or 'none given'} (choose from {', '.join(FORMATS)})")
    return names


def output_paths(rel: Path, formats: tuple[str, ...]) -> dict[str, Path]:
    """Output path of each format, relative to out_dir, for a source file at ``rel`` under the source root."""
    stem = rel.name[: -len(rel.suffix)] if rel.suffix else rel.name
    return {fmt: rel.parent / f"{stem}{SUFFIX[fmt]}" for fmt in formats}


@dataclass
class ClipWriter:
    """Writes one post-processed clip in every requested format (each file atomic).

    ``native``: the clip's trajectory arrays at its own rate when already computed (the converter's,
    from the ground-alignment FK pass); every format at that rate shares them.
    """

    motion: RobotMotion
    kin: G1Kinematics
    provenance: dict
    export_fps: float = exports.BEYONDMIMIC_FPS
    native: dict | None = None
    _arrays: dict[float, dict] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        if self.native is not None:
            self._arrays[self.motion.fps] = self.native

    def arrays(self, fps: float | None = None) -> dict:
        """Native trajectory arrays at ``fps`` (default: the clip's own rate), computed once per rate."""
        fps = self.motion.fps if fps is None else fps
        if fps not in self._arrays:
            self._arrays[fps] = trajectory_arrays(exports.resample_robot(self.motion, fps), self.kin)
        return self._arrays[fps]

    def write(self, fmt: str, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "npz":
            write_native(path, self.motion, provenance=self.provenance, arrays=self.arrays())
        elif fmt == "mcap":
            write_mcap(path, self.arrays())
        elif fmt == "beyondmimic":
            exports.write_beyondmimic(path, self.arrays(self.export_fps))
        elif fmt == "holosoma":
            exports.write_holosoma(path, self.arrays(self.export_fps))
        elif fmt == "csv":
            exports.write_csv(path, self.arrays(exports.CSV_FPS))
        elif fmt == "gmr":
            exports.write_gmr(path, self.arrays())
        else:
            raise UsageError(f"unknown format {fmt!r}")
