"""Makes the held-out tree that `ikmr eval` reads for docs/evaluation/: the held-out real clips
(scripts/holdout.txt) linked into one folder (run by scripts/build_models.sh).

usage: python scripts/heldout_tree.py SHARED_MOTIONS OUT_DIR

Every motion file under SHARED_MOTIONS whose pair id (``<folder>__<file stem>``, as `ikmr pairs` names
it) matches a hold-out pattern is linked at the same relative path under OUT_DIR; an .amc file's
subject .asf is linked beside it. Nothing is copied.
"""

from __future__ import annotations

import fnmatch
import sys
from pathlib import Path

from ikmr_cli.io.readers import scan_motion_files
from ikmr_cli.teacher.pairs import clip_id
from ikmr_cli.train.dataset import read_holdout

HOLDOUT = Path(__file__).resolve().parent / "holdout.txt"


def main(shared: Path, out: Path) -> int:
    patterns = read_holdout(str(HOLDOUT))
    linked = 0
    for path in scan_motion_files(shared).files:
        if not any(fnmatch.fnmatchcase(clip_id(path, shared), p) for p in patterns):
            continue
        extra = sorted(path.parent.glob("*.asf")) if path.suffix.lower() == ".amc" else []
        for src in (path, *extra):
            dst = out / src.relative_to(shared)
            dst.parent.mkdir(parents=True, exist_ok=True)
            if not dst.is_symlink():
                dst.symlink_to(src.resolve())
        linked += 1
    print(f"{linked} held-out clips linked under {out}")
    return 0 if linked else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(Path(sys.argv[1]).resolve(), Path(sys.argv[2])))
