"""Makes the per-worker figures of docs/cluster.md, measured in one process with one torch thread: CPU time per
frame of each stage of ``convert`` (prepare, model, finish) and of ``pairs`` (the IK teacher), and the
bytes each stage hands to the next (what ``--engine ray`` moves through the object store per frame).

    python scripts/cluster_profile.py [SRC_DIR] [--files N]
"""

from __future__ import annotations

import argparse
import pickle
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from ikmr_cli import paths
from ikmr_cli.io.readers import scan_motion_files
from ikmr_cli.model import features as ft
from ikmr_cli.model.checkpoint import feature_kind, load_checkpoint, read_card
from ikmr_cli.pipeline import work
from ikmr_cli.pipeline.infer import transfer_batch
from ikmr_cli.pipeline.outputs import output_paths
from ikmr_cli.pipeline.windows import WindowPacker, WindowSpec, cut_windows
from ikmr_cli.robot.fk import G1Kinematics
from ikmr_cli.teacher.pairs import PairJob, label_clip

SHARED = Path(__file__).resolve().parents[2] / "shared" / "motions" / "amass_like"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", nargs="?", type=Path, default=SHARED)
    ap.add_argument("--files", type=int, default=12)
    ap.add_argument("--pairs-files", type=int, default=4)
    args = ap.parse_args()
    torch.set_num_threads(1)
    files = scan_motion_files(args.src).files[: args.files]
    card = read_card(paths.DEFAULT_CHECKPOINT.with_suffix(".safetensors"))
    out = Path(tempfile.mkdtemp(prefix="ikmr_profile_"))
    settings = work.ClipSettings(out, "profile", "profile", features=feature_kind(card),
                                 norm=ft.FeatureNorm.from_dict(card["normalisation"]))
    work.configure(settings, G1Kinematics())
    spec = WindowSpec(int(card["window"]["length"]), int(card["window"]["overlap"]))

    t = time.process_time()
    clips = [work.prepare(p) for p in files]
    prep_s = time.process_time() - t
    frames = sum(c.num_frames for c in clips)
    inputs = [(cut_windows(c.xa, spec), c.root.static) for c in clips]

    model, _ = load_checkpoint(paths.DEFAULT_CHECKPOINT)
    packer = WindowPacker(batch=1024, spec=spec)
    outs = [np.empty((packer.add_windows(i, w, sa), spec.length, ft.ROBOT_DIM), np.float32)
            for i, (w, sa) in enumerate(inputs)]
    t = time.process_time()
    for batch in packer.flush():
        yb = transfer_batch(model, batch)
        for key, sel in batch.parts():
            outs[key][batch.index[sel]] = yb[sel]
    model_s = time.process_time() - t

    jobs = [work.Job(p, Path(p.name), output_paths(Path(p.name), ("npz",))) for p in files]
    t = time.process_time()
    records = work.finish_windows(list(zip(jobs, clips, outs, strict=True)), spec)
    finish_s = time.process_time() - t
    assert all(r.status == "ok" for r in records), [r.error for r in records if r.status != "ok"]

    pair_files = files[: args.pairs_files]
    t = time.process_time()
    pair_frames = sum(label_clip(PairJob(p, p.stem, out / "pairs", ft.MODEL_FPS))["frames"] for p in pair_files)
    pairs_s = time.process_time() - t

    size = {"ClipInput (to finish)": sum(len(pickle.dumps(c)) for c in clips),
            "windows + skeleton (to the model)": sum(w.nbytes + sa.nbytes for w, sa in inputs),
            "output windows (to finish)": sum(o.nbytes for o in outs),
            "records (to the driver)": sum(len(pickle.dumps(r)) for r in records),
            "native npz written": sum((out / r.outputs[0]).stat().st_size for r in records)}
    print(f"{len(files)} files, {frames} frames at {ft.MODEL_FPS:g} fps, one thread")
    for name, s, n in (("convert prepare", prep_s, frames), ("convert model (batch 1024)", model_s, frames),
                       ("convert finish (npz)", finish_s, frames), ("pairs (IK teacher)", pairs_s, pair_frames)):
        print(f"{name:<28}{n / s:>10,.0f} frames/s per core")
    for name, n in size.items():
        print(f"{name:<36}{n / frames:>8,.0f} bytes/frame")


if __name__ == "__main__":
    main()
