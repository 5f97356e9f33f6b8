"""Options several commands share (reading motion files)."""

from __future__ import annotations

from pathlib import Path

import typer

from ikmr_cli.io.readers import ReadOptions

BODY_MODEL = typer.Option(None, "--body-model", help="Your SMPL-H/SMPL-X model .npz (exact skeleton from betas).")
JOINT_MAP = typer.Option(
    None, "--joint-map", help="JSON/YAML map of source joint -> SMPL joint for a BVH/ASF rig ikmr does not know.")
ASF = typer.Option(None, "--asf", help="ASF skeleton for .amc files (default: the subject's .asf beside them).")


def read_options(body_model: Path | None, joint_map: Path | None, asf: Path | None) -> ReadOptions:
    return ReadOptions(body_model=body_model, joint_map=joint_map, asf=asf)
