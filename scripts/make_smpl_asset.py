"""Makes the shipped assets/smpl/skeleton.json from ../shared/human/smpl_skeleton_facts.json.

Run from the repo root: ``python scripts/make_smpl_asset.py [--facts PATH] [--out PATH]``. The output is
committed, so that the installed package carries its own copy of the 22 body joints' names, parents
and mean-shape rest joints and never reads ../shared.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ikmr_cli.human.motion import NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS
from ikmr_cli.paths import SMPL_SKELETON_JSON

REPO = Path(__file__).resolve().parents[1]
DEFAULT_FACTS = REPO.parent / "shared" / "human" / "smpl_skeleton_facts.json"
GENDERS = ("neutral", "male", "female")


def build(facts: dict) -> dict:
    """The 22 body joints of the facts, checked against the package's SMPL topology."""
    names = tuple(facts["joint_names"][:NUM_JOINTS])
    parents = tuple(facts["parents"][:NUM_JOINTS])
    if names != SMPL_JOINTS or parents != SMPL_PARENTS:
        raise SystemExit("facts' joint names/parents disagree with ikmr_cli.human.motion.SMPL_JOINTS/SMPL_PARENTS")
    rest = {}
    for gender in GENDERS:
        joints = facts[f"rest_joints_{gender}"][:NUM_JOINTS]
        if len(joints) != NUM_JOINTS or any(len(p) != 3 for p in joints):
            raise SystemExit(f"facts' rest_joints_{gender} is not {NUM_JOINTS} x 3")
        rest[gender] = [[float(x) for x in p] for p in joints]
    return {
        "description": "SMPL 22 body joints: names, parents and rest joint positions (zero pose, betas = 0) "
        "of the neutral, male and female mean shapes. Metres, SMPL native frame (+X body left, +Y up, "
        "+Z forward), relative to the SMPL template origin.",
        "source": "written by scripts/make_smpl_asset.py from ../shared/human/smpl_skeleton_facts.json",
        "provenance": {g: facts[f"rest_joints_{g}_provenance"] for g in GENDERS},
        "joint_names": list(names),
        "parents": list(parents),
        "rest_joints": rest,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--facts", type=Path, default=DEFAULT_FACTS)
    ap.add_argument("--out", type=Path, default=SMPL_SKELETON_JSON)
    args = ap.parse_args()
    asset = build(json.loads(args.facts.read_text()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(json.dumps(asset, indent=1) + "\n")
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
