"""Options several commands share (reading motion files) and how list options read."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.io.readers import ReadOptions
from ikmr_cli.train.dataset import read_holdout

BODY_MODEL = typer.Option(None, "--body-model", help="Your SMPL-H/SMPL-X model .npz (exact skeleton from betas).")
JOINT_MAP = typer.Option(
    None, "--joint-map", help="JSON/YAML map of source joint -> SMPL joint for a BVH/ASF rig ikmr does not know.")
ASF = typer.Option(None, "--asf", help="ASF skeleton for .amc files (default: the subject's .asf beside them).")
ENGINE = typer.Option("local", "--engine", help="local (this machine's processes) or ray (Ray tasks on a cluster; "
                      "needs the ray extra, docs/cluster.md).")
RAY_ADDRESS = typer.Option(None, "--ray-address", metavar="ADDR", help="--engine ray: join the Ray cluster at ADDR "
                           "(host:port, auto, ray://host:port); default: start a local Ray with --workers CPUs.")


def read_options(body_model: Path | None, joint_map: Path | None, asf: Path | None) -> ReadOptions:
    return ReadOptions(body_model=body_model, joint_map=joint_map, asf=asf)


def comma_list(values: list[str] | None) -> list[str]:
    """A list option's values, given repeated or comma-separated alike (``--format npz --format mcap``
    is ``--format npz,mcap``), in order, without repeats."""
    return list(dict.fromkeys(v.strip() for value in values or () for v in value.split(",") if v.strip()))


def clip_ids(values: list[str] | None) -> tuple[str, ...]:
    """Clip ids of a list option whose values are files (one id a line) or id,id,... lists."""
    return tuple(dict.fromkeys(i for value in values or () for i in read_holdout(value)))
