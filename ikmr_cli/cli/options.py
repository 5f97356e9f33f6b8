"""Options several commands share (reading motion files) and how list options read."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.errors import UsageError
from ikmr_cli.io.position_layouts import LAYOUTS
from ikmr_cli.io.positions import PositionOptions
from ikmr_cli.io.readers import ReadOptions
from ikmr_cli.train.dataset import read_holdout

BODY_MODEL = typer.Option(None, "--body-model", help="Your SMPL-H/SMPL-X model .npz (exact skeleton from betas).")
JOINT_MAP = typer.Option(
    None, "--joint-map", help="JSON/YAML map of source joint -> SMPL joint for a BVH/ASF rig ikmr does not know, "
    "or of a joint-position file's keypoints (joint_names entries or column indices).")
ASF = typer.Option(None, "--asf", help="ASF skeleton for .amc files (default: the subject's .asf beside them).")
INPUT_FPS = typer.Option(None, "--input-fps", min=1.0, help="Joint positions (.npy/.npz): the frame rate of files that "
                         "do not state it [default: the npz's fps, else 20, HumanML3D's].")
UP_AXIS = typer.Option(None, "--up-axis", metavar="AXIS", help="Joint positions: the files' up axis (x, y, z, -x, -y, "
                       "-z; video lifters' camera axes are often -y) [default: the npz's up_axis, else y, HumanML3D's].")
LAYOUT = typer.Option(None, "--layout", help=f"Joint positions: the keypoint set ({', '.join(LAYOUTS)}) "
                      "[default: from the joint count: 22/24 SMPL, 17 Human3.6M].")
ENGINE = typer.Option("local", "--engine", help="local (this machine's processes) or ray (Ray tasks on a cluster; "
                      "needs the ray extra, docs/cluster.md).")
RAY_ADDRESS = typer.Option(None, "--ray-address", metavar="ADDR", help="--engine ray: join the Ray cluster at ADDR "
                           "(host:port, auto, ray://host:port); default: start a local Ray with --workers CPUs.")


def position_options(input_fps: float | None = None, up_axis: str | None = None,
                     layout: str | None = None) -> PositionOptions:
    """The joint-position settings of a command line; an unknown layout or up axis is a usage error."""
    if layout is not None and layout not in LAYOUTS:
        raise UsageError(f"--layout must be one of {', '.join(LAYOUTS)}; got {layout!r}")
    if up_axis is not None and up_axis.strip().lower().lstrip("+-") not in ("x", "y", "z"):
        raise UsageError(f"--up-axis must be one of x, y, z, -x, -y, -z; got {up_axis!r}")
    return PositionOptions(fps=input_fps, up_axis=up_axis, layout=layout)


def read_options(body_model: Path | None, joint_map: Path | None, asf: Path | None,
                 positions: PositionOptions = PositionOptions()) -> ReadOptions:
    return ReadOptions(body_model=body_model, joint_map=joint_map, asf=asf, positions=positions)


def comma_list(values: list[str] | None) -> list[str]:
    """A list option's values, given repeated or comma-separated alike (``--format npz --format mcap``
    is ``--format npz,mcap``), in order, without repeats."""
    return list(dict.fromkeys(v.strip() for value in values or () for v in value.split(",") if v.strip()))


def clip_ids(values: list[str] | None) -> tuple[str, ...]:
    """Clip ids of a list option whose values are files (one id a line) or id,id,... lists."""
    return tuple(dict.fromkeys(i for value in values or () for i in read_holdout(value)))
